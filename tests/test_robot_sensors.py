"""The robot with its sensors on the emulators: the MPU6050 on the boards' bus (register-level FakeMPU6050,
the real driver) and the foot-contact switches on gpiozero's own MockFactory."""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pytest
from gpiozero.pins.mock import MockFactory

from hexapod.control.attitude import ImuStatus
from hexapod.control.ground import FootState
from hexapod.emulators import FakeBus, FakeMPU6050
from hexapod.gait import Command
from hexapod.pca9685 import HardwareError
from hexapod.robot import Robot, RobotState


def sensing(config, *, contacts=True, imu=True, levelling=True, **safety):
    return config.replace(contacts=dataclasses.replace(config.contacts, enabled=contacts),
                          imu=dataclasses.replace(config.imu, enabled=imu),
                          levelling=dataclasses.replace(config.levelling, enabled=levelling),
                          safety=dataclasses.replace(config.safety, **safety))


def rig(config, *, chip=True):
    """(robot, bus, chip, pins): the boards and (unless chip=False) a level, still, noisy IMU on one bus."""
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    imu = bus.attach(FakeMPU6050(gyro_bias_dps=(0.5, -1.0, 0.2), noise_seed=3)) if chip else None
    pins = MockFactory()
    return Robot(config, bus, pin_factory=pins), bus, imu, pins


def stand(robot, limit=1000):
    robot.start()
    for k in range(limit):
        robot.step()
        if robot.state is RobotState.STANDING:
            return k + 1
    raise AssertionError(f"never stood: {robot.state}")


def press(config, pins, legs):
    for leg in config.legs:
        pin = pins.pin(leg.contact_pin)
        pin.drive_low() if leg.index in legs else pin.drive_high()


def test_without_sensors_the_report_has_none_and_nothing_is_opened(config):
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    robot = Robot(config, bus)
    assert robot.contacts is None and robot.imu is None and robot.levelling is None and robot.ground is None
    robot.start()
    report = robot.step()
    assert (report.contacts, report.ground, report.imu, report.tilt, report.levelling) == (None,) * 5


def test_the_robot_opens_its_switches_and_imu_and_sits_still_while_the_gyro_bias_is_measured(config):
    cfg = sensing(config)
    robot, _, chip, pins = rig(cfg)
    assert robot.contacts.pins == (17, 27, 22, 5, 6, 13)
    assert chip.sleeping
    q0 = robot.joint_angles
    robot.start()
    assert not chip.sleeping  # begun: awake on the PLL
    for _ in range(99):
        report = robot.step()
        assert report.state is RobotState.STANDING_UP and report.imu is ImuStatus.CALIBRATING
        assert np.array_equal(robot.joint_angles, q0)  # not one joint moved during the 2 s
    ticks = stand(robot)
    assert robot.imu.gyro_bias_dps == pytest.approx([0.5, -1.0, 0.2], abs=0.05)
    press(cfg, pins, range(6))
    report = robot.step()
    assert report.imu is ImuStatus.READY and abs(report.tilt.roll) < math.radians(0.5)
    assert report.contacts.tolist() == [True] * 6 and report.ground == (FootState.STANCE,) * 6
    assert report.levelling is not None and ticks > 0


def test_an_absent_imu_is_a_hardware_error_naming_its_address_before_anything_moves(config):
    robot, _, _, _ = rig(sensing(config, contacts=False), chip=False)
    with pytest.raises(HardwareError, match="0x68"):
        robot.start()


def test_an_imu_that_stops_answering_turns_levelling_off_once_and_the_robot_walks_on(config, caplog):
    cfg = sensing(config, contacts=False)
    robot, bus, chip, _ = rig(cfg)
    stand(robot)
    for _ in range(50):
        robot.step(Command(60.0))
    assert robot.state is RobotState.WALKING
    bus.remove_device(chip.address)
    with caplog.at_level(logging.WARNING):
        reports = [robot.step(Command(60.0)) for _ in range(200)]
    assert all(r.state is RobotState.WALKING for r in reports)
    assert reports[-1].imu is ImuStatus.FAILED and reports[-1].tilt is None
    assert reports[-1].levelling == (0.0, 0.0)
    assert sum("levelling is off" in r.getMessage() for r in caplog.records) == 1


@pytest.mark.parametrize("on_exit", ["release", "hold"])
def test_a_tilt_beyond_30_degrees_stops_the_robot_as_safety_on_exit_says(config, on_exit, caplog):
    cfg = sensing(config, contacts=False, on_exit=on_exit)
    robot, bus, chip, _ = rig(cfg)
    stand(robot)
    tilt = math.radians(35.0)
    with caplog.at_level(logging.ERROR):
        for k in range(100):  # the body rolls over at 60 °/s
            roll = min(tilt, math.radians(60.0) * robot.dt * k)
            chip.set_motion([-math.sin(roll), 0.0, math.cos(roll)], [0.0, 60.0 if roll < tilt else 0.0, 0.0])
            robot.step(Command(60.0))
            if robot.is_off:
                break
    assert robot.is_off and "roll +3" in robot.fault and "stop_tilt_deg" in robot.fault
    assert "safety stop" in caplog.text
    pulses = bus.decode_counts(cfg)
    assert np.all(pulses == -1) if on_exit == "release" else np.all(pulses > 0)


def test_feet_that_find_no_ground_stop_the_walk_and_a_stuck_switch_is_named(config, caplog):
    cfg = sensing(config, imu=False, levelling=False)
    robot, _, _, pins = rig(cfg, chip=False)
    press(cfg, pins, range(6))
    stand(robot)
    press(cfg, pins, [4])  # every switch but right_middle's opens for good: the robot stands over a void
    with caplog.at_level(logging.WARNING):
        states = [robot.step(Command(60.0)).state for _ in range(300)]
    assert RobotState.STOPPING in states and states[-1] is RobotState.STANDING  # the walk was stopped …
    assert "left_front found no ground 2 swings in a row: stopping the walk" in caplog.text
    assert robot.ground.faults == ["right_middle: contact switch still pressed 30% into the swing (stuck or "
                                   "shorted?): that leg walks blind from now on"]
    assert robot.step(Command(60.0)).state is RobotState.STANDING  # … and stays stopped while the stick is held
    robot.step(Command.stop())  # let go
    assert robot.step(Command(60.0)).state is RobotState.WALKING
