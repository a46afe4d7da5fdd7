"""Typed robot states and requests: `RobotState`, `Request`, `Robot.request`, and robot-time health checks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hexapod.control.state import Action, Request, RobotState
from hexapod.emulators.pca9685 import MODE1_POWER_ON, FakeBus
from hexapod.gait import Command
from hexapod.robot import Robot

WALK = Command(80.0, 500.0)


def make(config, **kw):
    return Robot(config, FakeBus(addresses=[b.address for b in config.boards.values()]), **kw)


def standing(config):
    robot = make(config)
    robot.start()
    step_until(robot, RobotState.STANDING)
    return robot


def step_until(robot, state, command=None, limit=2000):
    for k in range(limit):
        robot.step(command)
        if robot.state is state:
            return k + 1
    raise AssertionError(f"never reached {state}; state {robot.state}")


def test_states_are_enums_with_the_strings_records_always_had(config):
    robot = make(config)
    assert robot.state is RobotState.OFF
    robot.start()
    report = robot.step()
    assert report.state is RobotState.STANDING_UP
    assert report.state == "standing-up" and json.dumps({"state": report.state}) == '{"state": "standing-up"}'
    assert [s.value for s in RobotState] == ["off", "standing-up", "standing", "walking", "stopping",
                                             "sitting-down", "sitting", "posing"]


def test_requests_are_typed_values():
    assert Request("toggle-stand") == Request.TOGGLE_STAND and Request.TOGGLE_STAND.action is Action.TOGGLE_STAND
    assert Request.to_pose("transport") == Request(Action.POSE, "transport")
    assert str(Request.to_pose("transport")) == "pose transport" and str(Request.HOLD) == "hold"
    with pytest.raises(ValueError, match="needs"):
        Request(Action.POSE)
    with pytest.raises(ValueError, match="takes no"):
        Request(Action.SIT, "transport")
    with pytest.raises(ValueError):
        Request("pose:transport")  # the old mini-language is not a request


def test_toggle_stand_sits_a_standing_robot_and_stands_a_sitting_one(config):
    robot = standing(config)
    robot.request(Request.TOGGLE_STAND)
    assert robot.state is RobotState.SITTING_DOWN
    robot.request(Request.TOGGLE_STAND)  # on the way down: back up
    assert robot.state is RobotState.STANDING_UP
    step_until(robot, RobotState.STANDING)
    robot.request(Request.SIT)
    step_until(robot, RobotState.SITTING)
    robot.request(Request.TOGGLE_STAND)
    assert robot.state is RobotState.STANDING_UP


def test_a_pose_request_while_walking_waits_for_the_stance(config):
    robot = standing(config)
    step_until(robot, RobotState.WALKING, WALK)
    robot.request(Request.to_pose("transport"))
    assert robot.state is RobotState.STOPPING
    step_until(robot, RobotState.POSING, WALK)
    for _ in range(400):
        robot.step(WALK)
    assert robot.state is RobotState.POSING and robot.twist == (0.0, 0.0)


def test_hold_walks_out_the_steps_then_stands_and_drops_a_pending_sit(config):
    robot = standing(config)
    step_until(robot, RobotState.WALKING, WALK)
    robot.request(Request.SIT)
    robot.request(Request.HOLD)
    states = []
    for _ in range(2 * round(config.timing.gait_period / config.timing.dt)):
        states.append(robot.step(WALK).state)
        if states[-1] is RobotState.STANDING:
            break
    assert set(states) == {RobotState.STOPPING, RobotState.STANDING}  # walked out, never sat down
    step_until(robot, RobotState.WALKING, WALK, limit=5)  # then commands act again


def test_quit_is_a_shutdown(config):
    robot = standing(config)
    robot.request(Request.QUIT)
    assert robot.state is RobotState.SITTING_DOWN
    step_until(robot, RobotState.OFF)
    assert (robot.servos.counts == -1).all()  # [safety] on_exit = "release"


def test_health_checks_count_robot_time_not_the_wall_clock(config):
    """A brown-out mid-walk, stepped as fast as the CPU goes: all 18 outputs are back within 1 s of robot time."""
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    robot = Robot(config, bus)
    robot.start()
    step_until(robot, RobotState.STANDING)
    step_until(robot, RobotState.WALKING, WALK)
    for _ in range(30):
        robot.step(WALK)
    address = config.boards["right"].address
    bus.brownout(address)
    chip = bus.device(address)
    assert chip.mode1 == MODE1_POWER_ON and not chip.output_enabled
    t_brownout = robot.time
    while robot.time - t_brownout <= 1.0:
        robot.step(WALK)
        pulses = bus.decode_pulses_us(config)
        if np.allclose(pulses, robot.servos.pulses_us, atol=0.0, rtol=0.0, equal_nan=False):
            break
    else:
        raise AssertionError("the outputs never came back within 1.0 s of robot time")
    recovered_after = robot.time - t_brownout
    assert recovered_after <= config.i2c.health_interval + config.timing.dt + 1e-9
    assert robot.servos.recoveries == 1 and robot.state is RobotState.WALKING
    for _ in range(100):  # and they stay equal to the command
        robot.step(WALK)
        assert np.array_equal(bus.decode_counts(config), robot.servos.counts)


def test_health_reads_follow_the_ticks(config):
    """Exactly one MODE1 read per board every health_interval of robot time, however fast the ticks run."""
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    robot = Robot(config, bus)
    robot.start()
    step_until(robot, RobotState.STANDING)
    mark, checks = bus.mark(), robot.servos.health_checks
    seconds = 10.0
    for _ in range(round(seconds / config.timing.dt)):
        robot.step(WALK)
    assert robot.servos.health_checks - checks == pytest.approx(seconds / config.i2c.health_interval, abs=1)
    reads = [t for t in bus.transactions_since(mark) if t.read]
    assert len(reads) == len(config.boards) * (robot.servos.health_checks - checks)
