"""The Robot's requests in the states where they make no sense: refused, ignored or final (issue 12)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.robot import Robot, RobotStateError, pose_joint_angles


def make(config):
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    return Robot(config, bus), bus


def run_until(robot, state, command=None, limit=2000):
    states = []
    for _ in range(limit):
        robot.step(command)
        states.append(robot.state)
        if robot.state == state:
            return states
    raise AssertionError(f"never reached {state!r}; state {robot.state!r}")


def angle_error_deg(a, b):
    return float(np.max(np.abs((np.degrees(a - b) + 180.0) % 360.0 - 180.0)))


@pytest.mark.parametrize("request_name", ["stand", "toggle"])
def test_a_stand_request_during_a_shutdown_is_ignored_and_the_robot_ends_off_and_seated(config, request_name):
    robot, bus = make(config)
    robot.start()
    run_until(robot, "standing")
    robot.shutdown()
    for _ in range(10):
        robot.step()
    assert robot.state == "sitting-down"
    robot.stand()  # from a script, the gamepad's Start or the keyboard's Enter while stopping on SIGTERM
    if request_name == "toggle":
        robot.move_to_pose("stand")
    states = run_until(robot, "off")
    assert "standing-up" not in states and "posing" not in states
    np.testing.assert_allclose(robot.foot_positions[:, 2], config.poses.sit_z, atol=1e-6)
    assert np.all(np.isnan(bus.decode_pulses_us(config)))  # released, seated


def test_requests_while_walking_out_a_shutdown_do_not_cancel_it(config):
    robot, _ = make(config)
    robot.start()
    run_until(robot, "walking", Command(80.0))
    robot.shutdown()
    robot.stop()
    robot.sit()
    robot.stand()
    robot.move_to_pose("transport")
    states = run_until(robot, "off", Command(80.0))
    assert "walking" not in states and "posing" not in states and "standing-up" not in states
    np.testing.assert_allclose(robot.foot_positions[:, 2], config.poses.sit_z, atol=1e-6)


def test_after_a_shutdown_a_new_start_sits_and_stands_normally(config):
    """The old flag survived the shutdown: a later sit() became a full release."""
    robot, bus = make(config)
    robot.start()
    run_until(robot, "standing")
    robot.shutdown()
    run_until(robot, "off")
    robot.start()
    run_until(robot, "standing")
    robot.sit()
    run_until(robot, "sitting")
    for _ in range(5):
        robot.step()
    assert robot.state == "sitting"
    assert np.all(np.isfinite(bus.decode_pulses_us(config)))  # still holding, not released


def test_start_while_running_is_a_no_op_with_a_warning(config, caplog):
    robot, bus = make(config)
    robot.start()
    run_until(robot, "walking", Command(80.0))
    for _ in range(60):
        robot.step(Command(80.0))
    before = bus.decode_joint_angles(config)
    mark = bus.mark()
    with caplog.at_level(logging.WARNING, logger="hexapod.robot"):
        robot.start()
    assert robot.state == "walking"
    assert bus.transactions_since(mark) == []  # nothing re-initialised, nothing snapped
    assert any("start() ignored" in r.getMessage() for r in caplog.records)
    robot.step(Command(80.0))
    assert angle_error_deg(bus.decode_joint_angles(config), before) < 3.0  # one tick's motion, not a 44–74° snap


def test_move_to_pose_before_start_is_refused_with_a_clear_error(config):
    robot, bus = make(config)
    with pytest.raises(RobotStateError, match="start"):
        robot.move_to_pose("stand")
    report = robot.step()  # the old code raised an undocumented RuntimeError here
    assert report.state == "off" and report.counts is None
    assert bus.transactions == []
    robot.start()
    robot.move_to_pose("transport")
    run_until(robot, "posing")
    for _ in range(400):
        robot.step()
    assert angle_error_deg(robot.joint_angles, pose_joint_angles(config, "transport")) < 1e-6
