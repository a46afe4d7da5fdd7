"""Odometry: the executed twist integrated exactly along its arcs, in the REP 103 odom frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command, Odometry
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
