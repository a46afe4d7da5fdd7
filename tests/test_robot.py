"""The whole stack against the register-level bus emulator: stand up, walk, stop, sit, release."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.kinematics import leg_forward, leg_to_body
from hexapod.robot import Robot, pose_joint_angles

COUNT_DEG = 270.0 / (2000.0 * 25e6 / (4096 * 122) * 4096 / 1e6)  # degrees per PCA9685 count at 50 Hz, ≈ 0.66°


def angle_error_deg(a, b):
    """Largest |a − b| in degrees over all joints, modulo whole turns."""
    return float(np.max(np.abs((np.degrees(a - b) + 180.0) % 360.0 - 180.0)))


def make(config, **kw):
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    return Robot(config, bus, **kw), bus


def run_until(robot, command, state, limit=2000):
    for _ in range(limit):
        robot.step(command)
        if robot.state == state:
            return
    raise AssertionError(f"never reached {state!r}; state {robot.state!r}")


def assert_outputs_match(robot, bus, config):
    """What the emulated boards output decodes back to the robot's joint angles, within half a count."""
    decoded = bus.decode_joint_angles(config)
    assert angle_error_deg(decoded, robot.joint_angles) <= COUNT_DEG / 2 + 1e-6
    feet = leg_to_body(leg_forward(decoded, config.geometry), config.origins)
    assert np.max(np.linalg.norm(feet - robot.foot_positions, axis=1)) < 2.5  # mm; ±half a count on each joint


def test_stand_up_is_staged_from_the_power_on_pose(config):
    robot, bus = make(config)
    assert robot.state == "off"
    robot.start()
    assert robot.state == "standing-up"
    sit = pose_joint_angles(config, "sit")
    decoded = bus.decode_joint_angles(config)
    assert angle_error_deg(decoded, sit) <= COUNT_DEG / 2 + 1e-6
    previous = robot.joint_angles
    ticks = 0
    while robot.state == "standing-up":
        robot.step(Command(100.0))  # commands are ignored until standing
        q = robot.joint_angles
        assert np.max(np.abs(q - previous)) <= config.safety.joint_speed * config.timing.dt * 1.0001
        previous = q
        ticks += 1
    assert robot.state == "standing" and ticks > 10
    np.testing.assert_allclose(robot.foot_positions, config.start_positions, atol=1e-6)
    assert_outputs_match(robot, bus, config)


@pytest.mark.parametrize("integration", ["jacobian", "exact"])
@pytest.mark.parametrize("command", [Command(80.0), Command(80.0, 500.0), Command(60.0, -400.0), Command.spin(0.5)],
                         ids=["straight", "arc-left", "arc-right", "spin"])
def test_walk_then_stop_with_outputs_checked_against_kinematics(config, integration, command):
    robot, bus = make(config, integration=integration)
    robot.start()
    run_until(robot, command, "standing")
    run_until(robot, command, "walking")
    swing_seen = np.zeros(6, dtype=bool)
    for _ in range(3 * 60):
        robot.step(command)
        assert robot.state == "walking"
        assert_outputs_match(robot, bus, config)
        feet = robot.foot_positions
        lifted = feet[:, 2] > config.start_positions[:, 2] + 1.0
        swing_seen |= lifted
        assert lifted.sum() <= 3  # a tripod: never more than three feet in the air
    assert swing_seen.all()
    robot.stop()
    run_until(robot, Command.stop(), "standing", limit=400)
    np.testing.assert_allclose(robot.foot_positions, config.start_positions, atol=1e-6)
    assert_outputs_match(robot, bus, config)


def test_arc_turns_the_right_way_in_the_stance_feet(config):
    """Stance feet sweep backwards around the arc centre: for R > 0 they rotate clockwise in the body frame."""
    robot, _ = make(config)
    robot.start()
    run_until(robot, Command(80.0, 500.0), "walking")
    for _ in range(5):
        robot.step(Command(80.0, 500.0))
    before = robot.foot_positions
    stance = np.flatnonzero(~robot.swing).tolist()
    robot.step(Command(80.0, 500.0))
    after = robot.foot_positions
    centre = np.array([-500.0, 0.0])
    angle = [math.atan2(*(a[:2] - centre)[::-1]) - math.atan2(*(b[:2] - centre)[::-1])
             for a, b in zip(after[stance], before[stance], strict=True)]
    assert all(a < 0 for a in angle)


def test_shutdown_sits_and_releases(config):
    robot, bus = make(config)
    robot.start()
    run_until(robot, Command(80.0), "walking")
    for _ in range(20):
        robot.step(Command(80.0))
    robot.shutdown()
    states = []
    for _ in range(600):
        robot.step(Command(80.0))  # the operator's command is ignored once shutting down
        states.append(robot.state)
        if robot.is_off:
            break
    assert robot.is_off
    assert "stopping" in states and "sitting-down" in states
    first_sit = states.index("sitting-down")
    assert "walking" not in states[first_sit:]
    # Released: every channel of every board full OFF (no pulse at all).
    assert np.all(np.isnan(bus.decode_pulses_us(config)))


def test_shutdown_after_a_crawl_of_a_denormal_speed_ends_off(config):
    """A foot a denormal distance from home makes the homing pace's bound infinite (found by the state machine:
    int(floor(inf)) raised OverflowError mid-shutdown)."""
    robot, _ = make(config, integration="jacobian", responsiveness="tick")
    robot.start()
    for _ in range(39):
        robot.step(Command(0.0, 0.0))
    for _ in range(22):
        robot.step(Command(7.662502525788804e-239, 1.0))
    robot.shutdown()
    for _ in range(2000):
        if robot.is_off:
            break
        robot.step(Command(0.0, 0.0))
    assert robot.is_off


def test_shutdown_with_hold_keeps_the_sitting_pulses(config):
    held = config.replace(safety=type(config.safety)(on_exit="hold"))
    robot, bus = make(held)
    robot.start()
    run_until(robot, None, "standing")
    robot.shutdown()
    run_until(robot, None, "off")
    decoded = bus.decode_joint_angles(held)
    sit = pose_joint_angles(held, "sit")
    assert np.all(np.isfinite(decoded))
    assert angle_error_deg(decoded, sit) <= COUNT_DEG / 2 + 1e-6


def test_a_stop_request_mid_swing_ends_with_all_feet_down(config):
    robot, _ = make(config)
    robot.start()
    run_until(robot, Command(100.0, 300.0), "walking")
    for _ in range(40):
        robot.step(Command(100.0, 300.0))
    assert robot.swing.any() and robot.foot_positions[:, 2].max() > -95.0
    robot.stop()
    run_until(robot, Command(100.0, 300.0), "standing")
    np.testing.assert_allclose(robot.foot_positions[:, 2], config.start_positions[:, 2], atol=1e-6)
    # stop() is a one-off request: the next deflected-stick command walks again.
    robot.step(Command(100.0, 300.0))
    assert robot.state == "walking"


def test_a_reports_feet_and_margin_are_those_of_its_own_tick(config):
    """`feet` and `stability_margin` are worked out when read: still this tick's, however many ticks later."""
    from hexapod.control.state import RobotState
    from hexapod.model.body_pose import BodyPose
    from hexapod.model.support import stability_margin

    robot, _ = make(config)
    robot.start()
    run_until(robot, None, RobotState.STANDING)
    command = Command(80.0, 500.0, pose=BodyPose(x=8.0, y=-5.0))
    for _ in range(60):
        robot.step(command)
    report = robot.step(command)
    feet, swing, pose = robot.foot_positions, robot.swing, robot.pose
    planned = robot.planner.positions[~swing]  # the stance feet as planned, neutral frame
    for _ in range(37):
        robot.step(command)
    assert not np.allclose(robot.foot_positions, feet)
    assert np.array_equal(report.feet, feet)
    assert report.stance_count == 3 and (pose.x, pose.y) == (8.0, -5.0)
    assert report.stability_margin == stability_margin(planned.tolist(), (pose.x, pose.y)) > 0.0
    standing = robot.step(Command.stop(BodyPose(x=8.0)))
    while robot.state is not RobotState.STANDING:
        standing = robot.step(Command.stop(BodyPose(x=8.0)))
    robot.step(Command.stop())
    assert standing.stance_count == 6 and standing.pose.x == 8.0  # the feet at their start, the body moved over them
    assert standing.stability_margin == stability_margin(config.start_positions.tolist(), (8.0, 0.0))
    robot.sit()
    sitting = robot.step(None)
    while sitting.state is not RobotState.SITTING_DOWN:
        sitting = robot.step(None)
    for _ in range(10):  # well into the staged move: the feet are where the joints put them
        sitting = robot.step(None)
    feet = robot.foot_positions
    for _ in range(5):
        robot.step(None)
    assert np.array_equal(sitting.feet, feet) and sitting.stance_count == 6
    assert sitting.stability_margin == stability_margin(feet.tolist(), (0.0, 0.0))
