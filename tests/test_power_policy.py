"""The power policy as a state machine, sample by sample (robot time: one sample = 0.1 s at 10 Hz)."""

from __future__ import annotations

import math

import pytest

from hexapod.config import PowerConfig
from hexapod.control.power import BatteryPolicy, PowerLevel, cap_command
from hexapod.drivers.registers import PowerReading
from hexapod.gait import Command
from hexapod.model.body_pose import BodyPose

POWER = PowerConfig(sensor="ina226", address=0x44, cells=3)  # warn 10.5 V, critical 9.9 V, restore 10.8 V (3S)
SAMPLE = 0.1  # s between samples at 10 Hz


def _policy(**changes) -> BatteryPolicy:
    return BatteryPolicy(PowerConfig(**{**POWER.__dict__, **changes}), SAMPLE)


def _feed(policy: BatteryPolicy, volts: float, samples: int) -> list[PowerLevel | None]:
    return [policy.sample(PowerReading(volts, 1.0)) for _ in range(samples)]


def test_window_and_hold_in_samples():
    policy = _policy()
    assert (policy.window, policy.hold) == (10, 50)  # 1 s / 0.1 s, 5 s / 0.1 s


def test_warn_only_after_the_average_stayed_below_for_the_whole_hold():
    policy = _policy()
    _feed(policy, 11.1, 20)
    # k samples at 10.4 V: the 1 s average is ((10 − k)·11.1 + k·10.4)/10 = 11.1 − 0.07·k — 10.54 V at k = 8,
    # 10.47 V at k = 9: below 10.5 V from the 9th sample on, so the 50-sample hold ends at the 9 + 49 = 58th.
    changes = _feed(policy, 10.4, 70)
    assert changes.index(PowerLevel.WARN) == 57
    assert [c for c in changes if c is not None] == [PowerLevel.WARN]
    assert policy.status.level is PowerLevel.WARN
    assert policy.status.average == pytest.approx(10.4)
    assert policy.status.cell_volts == pytest.approx(10.4 / 3)


def test_a_300_ms_sag_below_critical_changes_nothing():
    policy = _policy()
    _feed(policy, 10.6, 20)
    averages = []
    for volts in [9.5] * 3 + [10.6] * 60:
        assert policy.sample(PowerReading(volts, 8.0)) is None
        averages.append(policy.status.average)
    # The three samples at 9.5 V pull the average to (7·10.6 + 3·9.5)/10 = 10.27 V at most — below warn, never
    # below critical — for 12 samples (10.49, 10.38, then 10.27 while all three are in the window, 7 more, then
    # 10.38, 10.49): 1.2 s, far short of the 50-sample hold.
    assert min(averages) == pytest.approx(10.27)
    assert sum(a < 10.5 for a in averages) == 12
    assert policy.level is PowerLevel.OK


def test_a_drop_to_critical_warns_first_and_restore_needs_the_restore_threshold():
    policy = _policy()
    _feed(policy, 11.4, 10)
    changes = _feed(policy, 9.8, 70)
    # k samples at 9.8 V: the average is 11.4 − 0.16·k — below warn from k = 6 (10.44 V), below critical from
    # k = 10 (9.80 V): WARN at the 6 + 49 = 55th sample, CRITICAL at the 10 + 49 = 59th.
    assert (changes.index(PowerLevel.WARN), changes.index(PowerLevel.CRITICAL)) == (54, 58)
    assert [c for c in changes if c is not None] == [PowerLevel.WARN, PowerLevel.CRITICAL]
    # 10.7 V is above warn and critical, but below restore (10.8 V): still critical, however long.
    assert _feed(policy, 10.7, 200) == [None] * 200
    assert policy.level is PowerLevel.CRITICAL
    changes = _feed(policy, 11.0, 70)
    # k samples at 11.0 V: the average is 10.7 + 0.03·k — 10.79 V at k = 3, 10.82 V at k = 4: at or above
    # 10.8 V from the 4th sample on, so OK comes at the 4 + 49 = 53rd.
    assert changes.index(PowerLevel.OK) == 52


def test_impossible_readings_are_faults_not_voltages():
    policy = _policy()
    _feed(policy, 11.0, 10)
    for volts in (math.nan, -0.4, 13.06):  # 13.06 V > 3 × 4.35 V = 13.05 V
        assert policy.sample(PowerReading(volts, 0.0)) is None
        assert policy.status.average == pytest.approx(11.0)  # not averaged in
        assert policy.status.volts == pytest.approx(11.0)
        assert "impossible reading" in policy.status.fault
    assert policy.faults == 3
    assert policy.status.samples == 10
    policy.sample(PowerReading(13.05, 0.0))  # a full high-voltage pack is possible
    assert policy.status.fault is None and policy.status.volts == pytest.approx(13.05)


def test_a_stuck_sensor_reading_nothing_for_the_hold_time_caps_the_speed():
    policy = _policy()
    _feed(policy, 11.4, 10)
    changes = [policy.sample(None, "[Errno 121] Remote I/O error") for _ in range(50)]
    assert changes[:49] == [None] * 49 and changes[49] is PowerLevel.WARN
    assert policy.status.fault == "[Errno 121] Remote I/O error"
    assert policy.status.average == pytest.approx(11.4)  # the last real value is still shown
    # Readings again at a healthy 11.4 V: full speed after the restore hold.
    assert _feed(policy, 11.4, 50)[-1] is PowerLevel.OK


def test_faults_neither_count_as_time_below_nor_reset_it():
    policy = _policy()
    _feed(policy, 10.3, 40)  # below warn from the first sample (the average of what there is): 40 of 50
    for _ in range(5):
        assert policy.sample(PowerReading(math.nan)) is None
    changes = _feed(policy, 10.3, 20)
    # 40 + 10 = 50: WARN at the 10th valid sample after the glitches (not the 5th, not the 50th).
    assert changes.index(PowerLevel.WARN) == 9


def test_cap_command_keeps_the_radius():
    capped, scale = cap_command(Command(100.0, 500.0), max_speed=120.0, max_spin=0.6, fraction=0.5)
    assert scale == pytest.approx(0.6)
    assert capped.speed == pytest.approx(60.0) and capped.radius == pytest.approx(500.0)
    spin, scale = cap_command(Command.spin(0.5), max_speed=120.0, max_spin=0.6, fraction=0.5)
    assert spin.turn_rate == pytest.approx(0.3) and scale == pytest.approx(0.6)
    slow, scale = cap_command(Command(40.0), max_speed=120.0, max_spin=0.6, fraction=0.5)
    assert slow == Command(40.0) and scale == 1.0
    posed = Command(-100.0, -300.0, gait="ripple", pose=BodyPose(z=-15.0))
    capped, scale = cap_command(posed, max_speed=120.0, max_spin=0.6, fraction=0.5)
    # −100 mm/s on R = −300 mm is 0.333 rad/s: the speed cap (60 mm/s) binds first, scale 0.6, yaw 0.2 rad/s.
    assert (capped.speed, capped.radius, capped.gait, capped.pose) == (pytest.approx(-60.0), -300.0, "ripple",
                                                                        BodyPose(z=-15.0))
