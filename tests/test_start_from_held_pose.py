"""A restart begins where the servos are (issue 12, defect 3).

After a crash, a SIGKILL or a watchdog kill the PCA9685s keep driving the last
pulses. The next start used to write the power-on pose in one update (a 51° servo
jump, the body dropping from 110.9 to 37.4 mm in the model). Now the boards are
read back first and the robot moves from the pulses they hold.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from hexapod.app.backend import Backend
from hexapod.app.daemon import RunOptions, run
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.robot import Robot, RobotState

ARC = Command(100.0, 400.0)


def crashed(config, bus, *, walk_ticks=100, command=ARC):
    """A robot that stood up and walked `walk_ticks` ticks on `bus`, then died without a word to the boards."""
    robot = Robot(config, bus)
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    for _ in range(walk_ticks):
        robot.step(command)
    return robot


def test_a_restart_mid_stride_starts_from_the_held_pulses_and_steps_home(config):
    bus = FakeBus()
    old = crashed(config, bus)
    held_feet = old.foot_positions
    assert held_feet[:, 2].max() > held_feet[:, 2].min() + 20  # killed mid-swing: three feet in the air
    held_counts = bus.decode_counts(config)
    robot = Robot(config, bus)
    robot.start()
    assert np.array_equal(bus.decode_counts(config), held_counts)  # the first pulses are the ones held
    ground = held_feet[:, 2].min()
    dt, limit = config.timing.dt, config.gait.max_foot_speed
    q, feet = robot.joint_angles, robot.foot_positions
    ticks = 0
    while robot.state is RobotState.STANDING_UP:
        robot.step(Command(100.0))  # commands are ignored until standing
        ticks += 1
        q_now, feet_now = robot.joint_angles, robot.foot_positions
        assert np.max(np.abs(q_now - q)) <= config.safety.joint_speed * dt * 1.001
        moved = np.hypot(*(feet_now - feet)[:, :2].T)
        assert np.max(moved) <= limit * dt * 1.001
        # No foot slides: a foot that moves sideways is off the ground before and after the tick.
        sliding = (moved > 1e-6) & ((feet[:, 2] < ground + 0.5) | (feet_now[:, 2] < ground + 0.5))
        assert not sliding.any(), (ticks, np.flatnonzero(sliding))
        q, feet = q_now, feet_now
    assert robot.state is RobotState.STANDING and ticks < 8 / dt
    np.testing.assert_allclose(robot.foot_positions, config.start_positions, atol=1e-6)


def test_a_restart_while_standing_does_not_move_at_all(config):
    bus = FakeBus()
    old = crashed(config, bus, walk_ticks=0)
    held = bus.decode_counts(config)
    mark = bus.mark()
    robot = Robot(config, bus)
    robot.start()
    for _ in range(3):
        robot.step()
    assert robot.state is RobotState.STANDING
    assert np.array_equal(bus.decode_counts(config), held)
    np.testing.assert_allclose(robot.joint_angles, old.joint_angles, atol=np.radians(0.5))
    writes = [t for t in bus.transactions_since(mark) if not t.read and t.register is not None and 6 <= t.register <= 0x45]
    assert sum(len(t.data) for t in writes) <= 2 * 16 * 4  # the preload before the wake-up; no motion after it


def test_a_restart_of_a_sitting_robot_stands_up_with_the_feet_straight_down(config):
    bus = FakeBus()
    old = crashed(config, bus, walk_ticks=0)
    old.sit()
    while old.state is not RobotState.SITTING:
        old.step()
    robot = Robot(config, bus)
    robot.start()
    first = robot.foot_positions
    while robot.state is RobotState.STANDING_UP:
        robot.step()
        feet = robot.foot_positions
        # Straight up: x, y stay within the read-back's quantisation (a count ≈ 1.5 mm at the foot) of where they were.
        assert np.max(np.hypot(*(feet - first)[:, :2].T)) < 2.0
    np.testing.assert_allclose(robot.foot_positions, config.start_positions, atol=1e-6)
    assert robot.foot_positions[:, 2].min() < first[:, 2].min() - 50  # it did rise from the sitting height


def test_released_boards_start_from_the_power_on_pose_as_before(config):
    bus = FakeBus()
    old = crashed(config, bus)
    old.release()
    robot = Robot(config, bus)
    robot.start()
    np.testing.assert_allclose(robot.foot_positions[:, 2], config.poses.sit_z, atol=1e-6)


def test_the_daemon_picks_up_where_a_killed_run_left_the_servos(tmp_path, config):
    bus = FakeBus()
    crashed(config, bus)
    held = bus.decode_counts(config)
    record = tmp_path / "rec.jsonl"
    assert run(config, RunOptions(input="none", duration=1.0, record=record), backend=Backend.emulated(bus)) == 0
    first = json.loads(record.read_text(encoding="utf-8").splitlines()[0])
    assert np.max(np.abs(np.array(first["counts"]) - held)) <= 2  # one tick's motion, not a snap to the sit pose


@pytest.mark.slow
def test_in_the_model_a_restart_mid_walk_keeps_the_body_up(config):
    pytest.importorskip("mujoco")
    from hexapod.sim import Simulation

    sim = Simulation(config)
    dt = config.timing.dt
    old = Robot(config, sim.bus)
    sim.attach(old)
    old.start()
    while old.state is not RobotState.STANDING:
        old.step()
        sim.advance(dt)
    for _ in range(200):
        old.step(Command(100.0, 400.0))
        sim.advance(dt)
    sim.advance(0.5)  # the process is gone; the boards hold the last pulses
    height = sim.body_position[2]
    assert height > 100.0
    robot = Robot(config, sim.bus)
    sim.attach(robot)
    robot.start()
    heights, targets = [], sim.bus.decode_targets()
    biggest = 0.0
    while robot.state is not RobotState.STANDING:
        robot.step()
        sim.advance(dt)
        heights.append(sim.body_position[2])
        now = sim.bus.decode_targets()
        biggest = max(biggest, float(np.nanmax(np.abs(now - targets))))
        targets = now
    roll, pitch, _ = sim.body_attitude
    assert min(heights) > height - 5.0  # the old start dropped it to 37 mm within 0.5 s
    assert max(abs(roll), abs(pitch)) < 0.05
    assert np.degrees(biggest) < 2.0  # servo targets move by at most joint_speed·Δt (+ a count), never 51°
