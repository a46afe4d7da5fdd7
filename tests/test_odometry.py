"""Odometry: the executed twist integrated exactly along its arcs, in the REP 103 odom frame; with an [imu], the
heading from the gyro."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexapod.control.attitude import ImuStatus
from hexapod.control.odometry import Odometer, vertical_rate
from hexapod.emulators import FakeMPU6050
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command, Odometry, Twist
from hexapod.robot import Robot


def _hold(pose: Odometry, twist, seconds: float, dt: float) -> Odometry:
    """Tick by tick for `seconds`: whole ticks of dt, then the remainder."""
    ticks = int(seconds // dt)
    for _ in range(ticks):
        pose = pose.advance(twist, dt)
    return pose.advance(twist, seconds - ticks * dt)


def test_a_full_circle_at_r_500_and_80_mm_s_closes_to_a_micrometre_thousandth():
    v, radius, dt = 80.0, 500.0, 0.02
    period = 2 * math.pi * radius / v  # 39.27 s: 1963 ticks and a part of one
    end = _hold(Odometry(), Command(v, radius).twist, period, dt)
    assert math.hypot(end.x, end.y) < 1e-6
    assert end.heading == pytest.approx(2 * math.pi, abs=1e-12)


def test_a_quarter_circle_to_the_left_ends_ahead_and_to_the_left():
    """REP 103: a left turn (positive radius) goes to +y and turns the heading counter-clockwise."""
    v, radius = 80.0, 500.0
    end = _hold(Odometry(), Command(v, radius).twist, math.pi / 2 * radius / v, 0.02)
    assert (end.x, end.y, end.heading) == pytest.approx((radius, radius, math.pi / 2), abs=1e-9)
    right = _hold(Odometry(), Command(v, -radius).twist, math.pi / 2 * radius / v, 0.02)
    assert (right.x, right.y, right.heading) == pytest.approx((radius, -radius, -math.pi / 2), abs=1e-9)


@given(forward=st.floats(-150, 150), yaw=st.floats(-1.0, 1.0), heading=st.floats(-7, 7),
       t=st.floats(0.001, 30.0), ticks=st.integers(1, 200))
def test_ticks_add_up_to_the_closed_form_arc(forward, yaw, heading, t, ticks):
    start = Odometry(10.0, -20.0, heading)
    stepped = start
    for _ in range(ticks):
        stepped = stepped.advance((forward, yaw), t / ticks)
    theta = yaw * t
    # The arc's chord: 2·(v/ω)·sin(θ/2) long, at heading + θ/2. Written with sin(θ/2)/(θ/2) it stays exact for
    # nearly straight arcs, where the centre (v/ω to the left) is far away and cx + R·sin(…) loses its digits.
    half = theta / 2
    chord = forward * t * (math.sin(half) / half if half else 1.0)
    x, y = start.x + chord * math.cos(heading + half), start.y + chord * math.sin(heading + half)
    assert stepped.x == pytest.approx(x, abs=1e-6)
    assert stepped.y == pytest.approx(y, abs=1e-6)
    assert stepped.heading == pytest.approx(heading + theta, abs=1e-9)


def test_spinning_in_place_only_turns():
    end = _hold(Odometry(), Command.spin(0.5).twist, 4 * math.pi, 0.02)  # one full turn
    assert (end.x, end.y) == (0.0, 0.0)
    assert end.heading == pytest.approx(2 * math.pi, abs=1e-12)


def test_the_robot_reports_the_executed_twist_integrated(config):
    """TickReport.odometry follows the ramped (executed) twist, not the command, and starts at zero."""
    robot = Robot(config, FakeBus(addresses=[b.address for b in config.boards.values()]))
    robot.start()
    while robot.state != "standing":
        report = robot.step(Command(80.0))
    assert report.odometry == Odometry()
    expected = Odometry()
    command = Command(80.0, 500.0)
    for _ in range(150):
        report = robot.step(command)
        expected = expected.advance(robot.twist, config.timing.dt)
        assert report.twist == robot.twist
        assert report.odometry == robot.odometry == expected
    assert robot.twist.forward == pytest.approx(80.0)
    assert report.odometry.y > 0 and report.odometry.heading > 0  # a left turn
    # The ramp from standing still: less than 3 s at the full command would have gone.
    assert 0 < report.odometry.x < 80.0 * 150 * config.timing.dt
    while robot.state != "standing":
        report = robot.step(Command.stop())
    held = report.odometry
    for _ in range(20):
        report = robot.step(Command.stop())
        assert report.odometry == held and report.twist == (0.0, 0.0)  # standing still: it does not creep
    robot.shutdown()  # a new start (from off: start() while running is ignored) begins at zero again
    while not robot.is_off:
        robot.step()
    robot.start()
    assert robot.odometry == Odometry()
    assert np.isfinite(held).all()


# -- the heading from the gyro ([imu]) -------------------------------------------------------------------

def test_the_vertical_rate_of_a_tilted_body_is_its_turn_about_the_earths_vertical():
    """A body pitched (or rolled) by 30° turning at ω about the vertical: its gyro z reads ω·cos 30°, the rest is
    on the other axes; the vertical rate is ω."""
    omega, tilt = 0.5, math.radians(30.0)
    c, s = math.cos(tilt / 2), math.sin(tilt / 2)
    pitched = (c, s, 0.0, 0.0)  # about the body's x (right) axis
    rolled = (c, 0.0, s, 0.0)  # about its y (forward) axis
    in_pitched = (0.0, omega * math.sin(tilt), omega * math.cos(tilt))  # Rᵀ·(0, 0, ω)
    in_rolled = (-omega * math.sin(tilt), 0.0, omega * math.cos(tilt))
    assert vertical_rate(pitched, in_pitched) == pytest.approx(omega, abs=1e-12)
    assert vertical_rate(rolled, in_rolled) == pytest.approx(omega, abs=1e-12)
    assert vertical_rate((1.0, 0.0, 0.0, 0.0), (0.1, -0.2, omega)) == omega  # level: the gyro's z


def test_the_odometer_turns_with_the_gyro_and_not_with_the_body_pose():
    """The gyro read at tick k measured tick k − 1: the stance frame's turn plus the body pose's yaw change. The
    odometer keeps the first (the body yawing over its feet does not turn the stance frame); a turn of the gyro
    while the gait is not stepping is ignored (the feet are planted), and so is a rate after a gap."""
    dt, ticks = 0.02, 100
    yaw = [0.01 * min(k, 50) for k in range(ticks)]  # the body pose yaws over the first 50 ticks, then holds
    turn = [0.0 if k < 50 else 0.2 for k in range(ticks)]  # the stance frame turns (slips) from tick 50 on
    odometer = Odometer()
    for k in range(ticks):
        rate = turn[k - 1] + (yaw[k - 1] - yaw[k - 2]) / dt if k >= 2 else 0.0
        pose = odometer.step(k, Twist(50.0, 0.0), dt, walking=True, pose_yaw=yaw[k], yaw_rate=rate)
        assert pose.heading == pytest.approx(sum(turn[:k]) * dt, abs=1e-12)  # through tick k − 1, then the twist's
    assert odometer.gyro_ticks == ticks - 1 and pose.y > 0  # a left turn, the twist said straight on
    for k in range(ticks, ticks + 50):  # standing: the gyro goes on turning, the odometry does not
        held = odometer.step(k, Twist(0.0, 0.0), dt, walking=False, pose_yaw=yaw[-1], yaw_rate=0.2)
    assert held.heading == pytest.approx(pose.heading + 0.2 * dt, abs=1e-12)  # only the last walking tick's
    assert odometer.gyro_ticks == ticks
    gap = odometer.step(ticks + 60, Twist(0.0, 0.3), dt, walking=True, yaw_rate=5.0)  # not the last tick's rate
    assert gap.heading == pytest.approx(held.heading + 0.3 * dt, abs=1e-12)


def _imu_robot(config, **chip):
    cfg = config.replace(imu=dataclasses.replace(config.imu, enabled=True))
    bus = FakeBus(addresses=[b.address for b in cfg.boards.values()])
    imu = bus.attach(FakeMPU6050(**chip))
    robot = Robot(cfg, bus)
    robot.start()
    while robot.state != "standing":
        robot.step()
    return robot, imu


def test_with_the_imu_the_robot_takes_its_heading_from_the_gyro(config):
    """Through the register-level MPU6050 (bias and noise, the real driver, the bias calibration, the AHRS):
    walking straight on while the chip turns at 10 °/s, the odometry turns at 10 °/s; when the chip freezes
    (the IMU fails), it goes on with the executed twist."""
    robot, chip = _imu_robot(config, gyro_bias_dps=(0.5, -1.0, 0.2), noise_seed=7)
    assert robot.imu.gyro_bias_dps == pytest.approx([0.5, -1.0, 0.2], abs=0.03)
    chip.set_motion((0.0, 0.0, 1.0), (0.0, 0.0, 10.0))  # the feet slip: the body turns, the gait goes straight
    for _ in range(150):
        report = robot.step(Command(80.0))
        assert report.twist.yaw_rate == 0.0
    turned = math.radians(10.0) * robot.odometer.gyro_ticks * robot.dt
    assert robot.odometer.gyro_ticks == 149
    assert report.odometry.heading == pytest.approx(turned, abs=math.radians(0.1))  # dead reckoning: 0
    assert report.odometry.y > 0.2 * report.odometry.x > 0  # the arc of 80 mm/s at 10 °/s bends left
    chip.freeze()
    for _ in range(30):
        report = robot.step(Command(80.0))
    assert report.imu is ImuStatus.FAILED
    failed, turned = report.odometry, 0.0
    for _ in range(20):
        report = robot.step(Command(80.0, 400.0))
        turned += report.twist.yaw_rate * robot.dt
    assert turned > 0.02  # the walk turns left now: by the executed twist's turn exactly, the failed chip says 10 °/s
    assert report.odometry.heading - failed.heading == pytest.approx(turned, abs=1e-12)


def test_standing_measures_the_gyros_drifted_bias_and_walking_subtracts_it(config):
    """After the calibration the chip's zero-rate offset drifts by 0.2 °/s (it warms up): standing 12 s measures
    it (the feet are planted, so the vertical rate is the bias), and a straight walk does not turn by it (0.6° in
    3 s without); a standing robot turned by hand (20 °/s) does not count as bias."""
    robot, chip = _imu_robot(config, noise_seed=11)
    chip.gyro_bias_dps = chip.gyro_bias_dps + np.array([0.0, 0.0, 0.2])
    chip.set_motion((0.0, 0.0, 1.0), (0.0, 0.0, 20.0))  # turned by hand for 2 s
    for _ in range(100):
        report = robot.step()
    assert robot.odometer.bias_samples == 0 and report.odometry == (0.0, 0.0, 0.0)
    chip.set_motion((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))
    for _ in range(600):
        robot.step()
    assert math.degrees(robot.odometer.vertical_bias) == pytest.approx(0.2, abs=0.02)
    for _ in range(150):
        report = robot.step(Command(80.0))
    assert robot.odometer.gyro_ticks == 149
    assert abs(math.degrees(report.odometry.heading)) < 0.1


def test_a_tilted_robot_counts_its_turn_about_the_vertical_not_about_its_own_z(config):
    """On a 20° slope (nose up, from power-on: the calibration and the AHRS start from that tilt) the robot turns
    at 10 °/s about the vertical: its gyro z reads only 10·cos 20° = 9.4 °/s, the rest is on y. The odometry turns
    at 10 °/s (by the body's z alone it would fall 6 % short)."""
    up = np.array([0.0, math.sin(math.radians(20.0)), math.cos(math.radians(20.0))])  # the earth's up in body axes
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    chip = bus.attach(FakeMPU6050(noise_seed=5))
    chip.set_motion(up, (0.0, 0.0, 0.0))
    robot = Robot(config.replace(imu=dataclasses.replace(config.imu, enabled=True)), bus)
    robot.start()
    while robot.state != "standing":
        robot.step()
    assert math.degrees(robot.step().tilt.pitch) == pytest.approx(20.0, abs=0.5)
    chip.set_motion(up, 10.0 * up)
    for _ in range(150):
        report = robot.step(Command(80.0))
    turned = math.radians(10.0) * robot.odometer.gyro_ticks * robot.dt
    assert report.odometry.heading == pytest.approx(turned, abs=math.radians(0.2))
    assert report.odometry.heading > turned * math.cos(math.radians(20.0)) + math.radians(1.0)
