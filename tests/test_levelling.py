"""The levelling PI controller (hexapod.control.levelling): sign, deadband, limits, rate, off and back."""

from __future__ import annotations

import math

import pytest

from hexapod.config import LevellingConfig
from hexapod.control.attitude import LEVEL, Tilt
from hexapod.control.levelling import Levelling

DT = 0.02
DEG = math.radians(1.0)


def closed_loop(levelling: Levelling, slope: Tilt, seconds: float, commanded: Tilt = LEVEL) -> list[Tilt]:
    """The body on a slope tilts by the slope plus the correction (an ideal pose): the measured tilts over time."""
    out = []
    for _ in range(round(seconds / DT)):
        c = levelling.correction
        measured = Tilt(slope.roll + c.roll + commanded.roll, slope.pitch + c.pitch + commanded.pitch)
        out.append(measured)
        levelling.step(measured, commanded)
    return out


def test_on_an_8_degree_slope_the_body_comes_level_within_the_deadband():
    lv = Levelling(LevellingConfig(enabled=True), DT)
    tilts = closed_loop(lv, Tilt(8 * DEG, -3 * DEG), 3.0)
    # Within the deadband (approached from outside, the last part slowly): well inside the 1° asked for.
    assert abs(tilts[-1].roll) < 0.6 * DEG and abs(tilts[-1].pitch) < 0.6 * DEG
    assert lv.correction.roll == pytest.approx(-8 * DEG, abs=0.6 * DEG)  # right side down → roll back left
    assert lv.correction.pitch == pytest.approx(3 * DEG, abs=0.6 * DEG)


def test_the_correction_moves_at_most_20_degrees_per_second_and_stays_within_12():
    lv = Levelling(LevellingConfig(enabled=True, kp=5.0, ki=50.0), DT)
    corrections = []
    for _ in range(100):
        corrections.append(lv.step(Tilt(25 * DEG, 0.0)).roll)
    steps = [abs(b - a) for a, b in zip([0.0, *corrections], corrections, strict=False)]
    assert max(steps) <= 20 * DEG * DT + 1e-12
    assert min(corrections) == pytest.approx(-12 * DEG)


def test_within_the_deadband_nothing_happens_and_the_commanded_tilt_is_the_target():
    lv = Levelling(LevellingConfig(enabled=True), DT)
    for _ in range(100):
        lv.step(Tilt(0.4 * DEG, -0.4 * DEG))
    assert lv.correction == (0.0, 0.0)
    lv = Levelling(LevellingConfig(enabled=True), DT)
    commanded = Tilt(5 * DEG, 0.0)  # the operator leans the body 5° right: level is 5°
    tilts = closed_loop(lv, Tilt(0.0, 0.0), 3.0, commanded)
    assert tilts[-1].roll == pytest.approx(5 * DEG, abs=0.5 * DEG)
    assert abs(lv.correction.roll) < 0.5 * DEG


def test_off_or_without_a_tilt_the_correction_returns_to_zero_at_the_rate_limit():
    lv = Levelling(LevellingConfig(enabled=True), DT)
    closed_loop(lv, Tilt(8 * DEG, 0.0), 3.0)
    start = lv.correction.roll
    lv.step(Tilt(0.0, 0.0), active=False)
    assert lv.correction.roll - start == pytest.approx(20 * DEG * DT)
    for _ in range(50):
        lv.step(None)
    assert lv.correction == (0.0, 0.0)
