"""The robot and its battery: the real INA226 driver reading an emulated chip on the boards' FakeBus, in robot time.

The pack follows a scripted profile on the robot's own clock (ticks × Δt), so
every run here is exactly what the robot would do on those readings.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from hexapod.control.power import PowerLevel
from hexapod.emulators import Battery, FakeBus, FakeINA226, VoltageProfile
from hexapod.gait import Command
from hexapod.pca9685 import HardwareError
from hexapod.robot import Robot

ADDRESS = 0x44
WALK = Command(100.0)


def _profile(*points: tuple[float, float]) -> VoltageProfile:
    return VoltageProfile(tuple(t for t, _ in points), tuple(v for _, v in points), (0.0,) * len(points))


def _config(config, tmp_path, **safety):
    power = dataclasses.replace(config.power, sensor="ina226", address=ADDRESS, shunt_ohms=0.01,
                                throttled_path=str(tmp_path / "get_throttled"))
    return config.replace(power=power, safety=dataclasses.replace(config.safety, **safety))


class Rig:
    """A robot on a FakeBus with an INA226 whose pack follows `profile` on the robot's clock."""

    def __init__(self, config, profile: VoltageProfile) -> None:
        self.config = config
        self.bus = FakeBus(record=False)
        self.robot = Robot(config, self.bus)
        self.chip = self.bus.attach(FakeINA226(ADDRESS, shunt_ohms=0.01))
        self.pack = Battery(profile, lambda: self.robot.ticks * self.robot.dt, resistance=0.0)
        self.pack.load_amps = 2.0
        self.chip.source = self.pack.reading
        self.reports = []

    @property
    def t(self) -> float:
        return self.robot.ticks * self.robot.dt

    def run_until(self, t: float, command: Command | None = WALK) -> None:
        while self.t < t - 1e-9:
            self.reports.append(self.robot.step(command))

    def start(self) -> None:
        self.robot.start()
        self.run_until(2.0, None)
        assert self.robot.state == "standing"


def test_a_300_ms_sag_to_9_5_v_while_walking_changes_nothing(config, tmp_path):
    cfg = _config(config, tmp_path)
    runs = {}
    for name, profile in {"flat": _profile((0.0, 10.6)),
                          "sag": _profile((0.0, 10.6), (8.0, 10.6), (8.0, 9.5), (8.3, 9.5), (8.3, 10.6))}.items():
        rig = Rig(cfg, profile)
        rig.start()
        rig.run_until(16.0)
        runs[name] = rig
    flat, sag = runs["flat"].reports, runs["sag"].reports
    # The sag was seen: raw readings at 9.5 V (below critical, 9.9) and an average below warn (10.5) …
    assert np.nanmin([r.battery.volts for r in sag]) == pytest.approx(9.5, abs=0.01)
    assert np.nanmin([r.battery.average for r in sag]) < 10.5
    # … yet nothing acted on it: same states, same executed twists, full speed, the level OK throughout.
    assert [r.state for r in sag] == [r.state for r in flat]
    assert [r.executed for r in sag] == [r.executed for r in flat]
    assert all(r.battery.level is PowerLevel.OK for r in sag)
    assert max(r.executed.speed for r in sag) == pytest.approx(100.0)


def test_the_same_sag_held_for_six_seconds_does_act(config, tmp_path):
    # The control for the test above: the drop is acted on when it lasts.
    rig = Rig(_config(config, tmp_path), _profile((0.0, 10.6), (8.0, 10.6), (8.0, 9.5), (14.0, 9.5), (14.0, 10.6)))
    rig.start()
    rig.run_until(16.0)
    assert rig.robot.power.level is PowerLevel.CRITICAL
    assert rig.robot.state == "sitting"


def test_warn_caps_the_speed_at_half(config, tmp_path, caplog):
    rig = Rig(_config(config, tmp_path), _profile((0.0, 11.4), (3.0, 11.4), (3.0, 10.3)))
    rig.start()
    with caplog.at_level(logging.WARNING, logger="hexapod.control.power"):
        rig.run_until(12.0)
    levels = [r.battery.level for r in rig.reports]
    first_warn = levels.index(PowerLevel.WARN)
    t_warn = first_warn * config.timing.dt  # reports start at tick 1: index k is t = (k + 1)·Δt
    # Below warn from about t = 3.1 s (the 1 s average of 11.4 and 10.3 crosses 10.5 V after ≈ 0.9 s): + 5 s.
    assert 8.5 <= t_warn <= 9.2
    before, after = rig.reports[first_warn - 50:first_warn], rig.reports[first_warn + 50:]
    assert all(r.executed.speed == pytest.approx(100.0) and r.scale == 1.0 for r in before)
    # 50 % of max_speed = 60 mm/s: the operator's 100 mm/s is scaled by 0.6, the radius (straight) kept.
    assert all(r.executed.speed == pytest.approx(60.0) and r.scale == pytest.approx(0.6) for r in after)
    assert all(r.state == "walking" for r in after)
    assert any("speed capped at 50%" in m for m in caplog.messages)
    assert "battery low: speed capped at 50%" in rig.robot.limited.reasons


def test_critical_walks_out_sits_and_releases_then_restore_allows_standing(config, tmp_path, caplog):
    cfg = _config(config, tmp_path)
    rig = Rig(cfg, _profile((0.0, 11.4), (3.0, 11.4), (3.0, 9.6), (20.0, 9.6), (20.0, 11.2)))
    rig.start()
    rig.run_until(16.0)
    levels = [r.battery.level for r in rig.reports]
    critical = levels.index(PowerLevel.CRITICAL)
    sat = next(k for k in range(critical, len(rig.reports)) if rig.reports[k].counts is None)
    states = [r.state for r in rig.reports[critical:sat + 1]]
    assert states[0] in ("walking", "stopping") and "stopping" in states and "sitting-down" in states
    # Walked out, sat down and released within [safety] stop_timeout of the decision.
    assert (sat - critical) * cfg.timing.dt < cfg.safety.stop_timeout
    feet = rig.reports[sat].feet
    np.testing.assert_allclose(feet[:, 2], cfg.poses.sit_z, atol=1e-6)
    np.testing.assert_allclose(feet[:, :2], cfg.start_positions[:, :2], atol=0.5)
    assert np.isnan(rig.bus.decode_pulses_us(cfg)).all()  # every channel full OFF: limp
    assert rig.robot.state == "sitting"
    # A stand request is refused while the pack stays below restore; nothing is sent to the boards.
    with caplog.at_level(logging.WARNING, logger="hexapod.robot"):
        rig.robot.stand()
        rig.run_until(19.0, None)
    assert rig.robot.state == "sitting" and all(r.counts is None for r in rig.reports[-100:])
    assert any("standing up refused" in m and "battery is critical" in m for m in caplog.messages)
    # A fresh pack (11.2 V from t = 20 s): OK after the 1 s average reaches 10.8 V and 5 s at or above it.
    rig.run_until(26.0, None)
    assert rig.robot.power.level is PowerLevel.OK
    rig.robot.stand()
    rig.run_until(30.0, None)
    assert rig.robot.state == "standing"
    assert not np.isnan(rig.bus.decode_pulses_us(cfg)).any()


def test_critical_with_on_exit_hold_keeps_the_servos_powered(config, tmp_path):
    cfg = _config(config, tmp_path, on_exit="hold")
    rig = Rig(cfg, _profile((0.0, 9.6)))
    rig.start()
    rig.run_until(12.0)
    assert rig.robot.state == "sitting"
    assert rig.reports[-1].counts is not None
    np.testing.assert_allclose(rig.bus.decode_joint_angles(cfg)[:, 1:], rig.robot.joint_angles[:, 1:], atol=0.01)


def test_a_sit_that_overruns_stop_timeout_releases_at_once(config, tmp_path):
    cfg = _config(config, tmp_path, stop_timeout=0.3)  # walking out alone takes longer
    rig = Rig(cfg, _profile((0.0, 11.4), (3.0, 11.4), (3.0, 9.6)))
    rig.start()
    rig.run_until(12.0)
    levels = [r.battery.level for r in rig.reports]
    critical = levels.index(PowerLevel.CRITICAL)
    off = [r.state for r in rig.reports].index("off")
    assert (off - critical) * cfg.timing.dt == pytest.approx(0.3, abs=0.021)
    assert np.isnan(rig.bus.decode_pulses_us(cfg)).all()


def test_an_absent_sensor_stops_the_start_before_any_servo_moves(config, tmp_path):
    cfg = _config(config, tmp_path)
    bus = FakeBus()
    robot = Robot(cfg, bus)
    with pytest.raises(HardwareError, match=r"INA226 battery sensor at 0x44 on I2C bus 1 .*does not answer") as info:
        robot.start()
    assert info.value.address == ADDRESS
    assert {t.address for t in bus.transactions} == {ADDRESS}  # the boards never got a byte
    assert bus.device(0x40).sleeping and bus.device(0x41).sleeping


def test_bus_errors_and_impossible_readings_are_sensor_faults_not_crashes(config, tmp_path, caplog):
    rig = Rig(_config(config, tmp_path), _profile((0.0, 11.4)))
    rig.start()
    rig.bus.fail_next(8, address=ADDRESS)  # [i2c] retries = 3: two samples' reads fail for good
    rig.run_until(3.0)
    assert any(r.battery.fault and "Errno 121" in r.battery.fault for r in rig.reports)
    assert rig.reports[-1].battery.fault is None  # it reads again
    # A 4S pack on a 3S description: 16.4 V is beyond 3 × 4.35 V — a fault, never averaged in.
    rig.pack.profile = _profile((0.0, 16.4))
    rig.run_until(6.0)
    last = rig.reports[-1].battery
    assert "impossible reading 16.40 V" in last.fault and last.average == pytest.approx(11.4, abs=0.01)
    assert last.level is PowerLevel.OK and rig.robot.state == "walking"
    # Still nothing valid after 5 s: the robot cannot see its pack and walks at half speed.
    rig.run_until(10.0)
    assert rig.robot.power.level is PowerLevel.WARN
    assert rig.reports[-1].executed.speed == pytest.approx(60.0)


def test_pi_throttled_flags_from_a_real_file(config, tmp_path, caplog):
    flags_file = tmp_path / "get_throttled"
    flags_file.write_text("50005\n", encoding="ascii")
    rig = Rig(_config(config, tmp_path), _profile((0.0, 11.4)))
    with caplog.at_level(logging.INFO, logger="hexapod.control.power"):
        rig.start()
        flags = rig.reports[-1].pi_supply
        assert flags.value == 0x50005
        assert flags.under_voltage and flags.throttled and flags.under_voltage_occurred and flags.throttled_occurred
        assert flags.short() == "Pi UNDER-VOLTAGE"
        flags_file.write_text("50000\n", encoding="ascii")
        rig.run_until(3.5, None)
    assert rig.reports[-1].pi_supply.value == 0x50000 and rig.reports[-1].pi_supply.short() == ""
    assert any("UNDER-VOLTAGE now" in m for m in caplog.messages)
    assert any("back to normal" in m for m in caplog.messages)


def test_no_flags_file_is_said_once(config, tmp_path, caplog):
    rig = Rig(_config(config, tmp_path), _profile((0.0, 11.4)))  # tmp_path/get_throttled does not exist
    with caplog.at_level(logging.INFO, logger="hexapod.control.power"):
        rig.start()
        rig.run_until(6.0, None)
    said = [m for m in caplog.messages if "get_throttled does not exist" in m]
    assert len(said) == 1 and "not a Raspberry Pi" in said[0]
    assert rig.reports[-1].pi_supply is None


def test_no_sensor_means_no_bus_traffic_and_no_battery(config):
    bus = FakeBus()
    robot = Robot(config, bus)  # the packaged description: sensor = "none"
    robot.start()
    for _ in range(100):
        report = robot.step(WALK)
    assert report.battery is None
    assert {t.address for t in bus.transactions} == {0x40, 0x41}
