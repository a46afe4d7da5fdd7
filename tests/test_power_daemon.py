"""The battery where the operator looks: `hexapod run` (record, status line, --battery), `hexapod check`, config errors."""

from __future__ import annotations

import contextlib
import io
import json
import re
import socket
import subprocess
import sys

import numpy as np
import pytest

from hexapod.app import check as check_module
from hexapod.app.backend import Backend
from hexapod.app.cli import main
from hexapod.app.daemon import RunOptions, run
from hexapod.app.exitcode import ExitCode
from hexapod.config import load_config
from hexapod.emulators import FakeBus

from .conftest import edit_config

WALK = """
[[commands]]
at = 0.0
action = "stand"

[[commands]]
at = 1.5
speed = 100.0
"""

STEADY_9_8 = """
description = "a 3S pack at 3.27 V per cell"
[[voltage]]
at = 0.0
volts = 9.8
"""

DRAINING = """
description = "full, then below warn, then below critical"
[[voltage]]
at = 0.0
volts = 11.6
[[voltage]]
at = 3.0
volts = 11.6
[[voltage]]
at = 3.0
volts = 10.45
[[voltage]]
at = 12.0
volts = 10.45
[[voltage]]
at = 12.0
volts = 9.7
"""


def _with_sensor(text: str, sensor: str = 'sensor = "ina226"\naddress = 0x44\nshunt_ohms = 0.002') -> str:
    """The packaged description with [power]'s sensor line replaced by `sensor` (its other keys replaced too)."""
    for line in sensor.splitlines()[1:]:
        text = re.sub(rf"^{re.escape(line.split(' = ')[0])} = .*\n", "", text, count=1, flags=re.MULTILINE)
    return edit_config(text, r'^sensor = "none".*$', sensor)


@pytest.fixture()
def files(tmp_path, config_text):
    paths = {"config": tmp_path / "robot.toml", "walk": tmp_path / "walk.toml", "steady": tmp_path / "steady.toml",
             "draining": tmp_path / "draining.toml", "record": tmp_path / "rec.jsonl"}
    paths["config"].write_text(_with_sensor(config_text), encoding="utf-8")
    paths["walk"].write_text(WALK, encoding="utf-8")
    paths["steady"].write_text(STEADY_9_8, encoding="utf-8")
    paths["draining"].write_text(DRAINING, encoding="utf-8")
    return paths


def _rows(path):
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


@pytest.mark.slow
def test_steady_9_8_v_walks_out_sits_and_releases_within_stop_timeout(files):
    result = subprocess.run([sys.executable, "-m", "hexapod", "run", "--sim", "--config", str(files["config"]),
                             "--battery", str(files["steady"]), "--input", f"script:{files['walk']}",
                             "--record", str(files["record"]), "--duration", "16"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    config = load_config(files["config"])
    rows = _rows(files["record"])
    levels = [r["battery"]["level"] for r in rows]
    k = levels.index("critical")
    t_critical = rows[k]["t"]
    assert rows[k]["state"] in ("walking", "stopping")  # it was walking when the pack was found critical
    assert "battery CRITICAL" in result.stderr
    released = next(r for r in rows[k:] if r["counts"] is None)
    assert released["t"] - t_critical < config.safety.stop_timeout
    # From then on: sitting (feet down at the sit height, on their standing x, y), servos released, never up again.
    after = [r for r in rows if r["t"] >= released["t"]]
    assert {r["state"] for r in after} <= {"sitting", "off"}
    for r in after:
        feet = np.array(r["feet"])
        np.testing.assert_allclose(feet[:, 2], config.poses.sit_z, atol=1e-3)
        np.testing.assert_allclose(feet[:, :2], config.start_positions[:, :2], atol=0.5)
        assert r["counts"] is None
    # The record carries the pack: the simulated INA226 reads 9.8 V minus the sag of the servos' current.
    assert all(r["battery"]["volts"] is None or 8.5 < r["battery"]["volts"] <= 9.8 for r in rows)
    assert max(r["battery"]["amps"] or 0 for r in rows) > 2.0
    assert "battery" in result.stdout and "lowest" in result.stdout  # the simulation's summary


@pytest.mark.slow
def test_a_scripted_profile_reaches_warn_then_critical_with_the_status_line(files, tmp_path, monkeypatch):
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify"))
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    config = load_config(files["config"])
    out = io.StringIO()
    status = run(config, RunOptions(bus="sim", input=f"script:{files['walk']}", duration=24.0, realtime=False,
                                    status_line=True, record=files["record"], battery=files["draining"]), out=out)
    assert status == 0
    rows = _rows(files["record"])
    levels = [r["battery"]["level"] for r in rows]
    warn, critical = levels.index("warn"), levels.index("critical")
    assert warn < critical
    # Below warn from t = 3 s (+ the average's ≈ 0.3 s), 5 s hold: warn at ≈ 8.3 s; critical ≈ 5.x s after 12 s.
    assert 7.9 <= rows[warn]["t"] <= 9.0 and 16.5 <= rows[critical]["t"] <= 18.0
    walking_at_warn = [r for r in rows[warn + 75:critical] if r["state"] == "walking"]
    assert walking_at_warn and all(r["executed"] == "+60 mm/s straight" for r in walking_at_warn)
    assert max(r["executed"] for r in rows[:warn] if r["state"] == "walking") == "+100 mm/s straight"
    text = out.getvalue()
    assert "bat 11." in text and " WARN" in text and " CRITICAL" in text and "V/cell" in text
    # systemd hears of each change (`systemctl status hexapod`).
    notify.setblocking(False)
    datagrams = []
    with contextlib.suppress(BlockingIOError):
        while True:
            datagrams.append(notify.recv(65536))
    notify.close()
    statuses = [line for d in datagrams for line in d.decode().splitlines() if line.startswith("STATUS=battery")]
    assert [m.split(":")[0] for m in statuses] == ["STATUS=battery WARN", "STATUS=battery CRITICAL"]


def test_battery_needs_a_sensor_and_an_emulated_bus(files, config_text, write_config, capsys):
    plain = write_config(config_text, "plain.toml")
    assert main(["run", "--bus", "fake", "--config", str(plain), "--battery", str(files["steady"]),
                 "--input", "none", "--duration", "0.1"]) == ExitCode.CONFIG
    assert 'sensor = "none"' in capsys.readouterr().err
    assert main(["run", "--bus", "i2c", "--config", str(files["config"]), "--battery", str(files["steady"]),
                 "--input", "none"]) == ExitCode.CONFIG
    assert "--bus fake or --sim" in capsys.readouterr().err


def test_a_bad_battery_profile_names_the_key(files, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[voltage]]\nat = 0.0\nvolts = 11.1\n[[voltage]]\nat = 1.0\nvolts = 'low'\n", encoding="utf-8")
    assert main(["run", "--bus", "fake", "--config", str(files["config"]), "--battery", str(bad),
                 "--input", "none"]) == ExitCode.CONFIG
    err = capsys.readouterr().err
    assert str(bad) in err and "voltage[1].volts" in err


def test_run_with_an_absent_sensor_exits_1_naming_the_address(files, capsys):
    config = load_config(files["config"])
    bus = FakeBus()  # the boards, no battery sensor
    assert run(config, RunOptions(bus="fake", input="none", duration=0.2), out=io.StringIO(),
               backend=Backend.emulated(bus)) == ExitCode.HARDWARE
    assert "INA226 battery sensor at 0x44" in capsys.readouterr().err
    assert all(device.sleeping for device in bus.devices.values())  # no servo was powered


COLLISIONS = [
    ("INA219 default 0x40", 'sensor = "ina219"', "power.address: 0x40 (the INA219's default)", "boards.left.address"),
    ("the right board", 'sensor = "ina226"\naddress = 0x41', "power.address", "boards.right.address"),
    ("ALLCALL", 'sensor = "ads1115"\naddress = 0x70\ndivider = { channel = 0, ratio = 4.0 }', "power.address",
     "ALLCALL"),
]


@pytest.mark.parametrize(("what", "sensor", "key", "other"), COLLISIONS, ids=[c[0] for c in COLLISIONS])
def test_address_collisions_are_refused_at_load_naming_both(config_text, write_config, what, sensor, key, other):
    path = write_config(_with_sensor(config_text, sensor))
    result = subprocess.run([sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input", "none",
                             "--config", str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert key in result.stderr and other in result.stderr and str(path) in result.stderr


BAD_POWER = [
    ("ads1115 without divider", 'sensor = "ads1115"', "power.divider", "resistor divider"),
    ("divider without ratio", 'sensor = "ads1115"\ndivider = { channel = 1 }', "power.divider.ratio", "missing key"),
    ("divider too small", 'sensor = "ads1115"\ndivider = { channel = 2, ratio = 2.0 }', "power.divider.ratio",
     "6.52 V on the pin"),
    ("channel 4", 'sensor = "ads1115"\ndivider = { channel = 4, ratio = 4.0 }', "power.divider.channel", "at most 3"),
    ("thresholds out of order", 'sensor = "ina226"\naddress = 0x44\nwarn = 3.2', "power.warn", "critical < warn"),
    ("6S on an INA219", 'sensor = "ina219"\naddress = 0x44\ncells = 6', "power.cells", "26 V bus input"),
    ("unknown sensor", 'sensor = "ina260"', "power.sensor", "must be one of"),
    ("typo", 'sensor = "ina226"\naddress = 0x44\nshunt_ohm = 0.01', "power.shunt_ohm", "did you mean 'shunt_ohms'"),
]


@pytest.mark.parametrize(("what", "sensor", "key", "message"), BAD_POWER, ids=[b[0] for b in BAD_POWER])
def test_bad_power_settings_name_the_key(config_text, write_config, capsys, what, sensor, key, message):
    path = write_config(_with_sensor(config_text, sensor))
    assert main(["check", "--config", str(path)]) == 2
    out = capsys.readouterr().out
    assert key in out and message in out


def test_check_reads_the_sensor_and_the_pi_flags(files, config_text, tmp_path, capsys):
    flags = tmp_path / "get_throttled"
    flags.write_text("50005\n", encoding="ascii")
    text = _with_sensor(config_text).replace('throttled_path = "/sys/devices/platform/soc/soc:firmware/get_throttled"',
                                             f'throttled_path = "{flags}"')
    path = tmp_path / "pi.toml"
    path.write_text(text, encoding="utf-8")
    assert main(["check", "--bus", "fake", "--config", str(path)]) == 0
    out = capsys.readouterr().out
    # The fake bus's pack: 3 × 3.9 V at rest, minus 0.5 A idle × 0.08 Ω.
    assert "battery: INA226 battery sensor at 0x44 on I2C bus 1 (/dev/i2c-1): found, 11.66 V (3.89 V/cell), 0.50 A" \
           in out
    assert "ok (warn 10.50 V, critical 9.90 V, restore 10.80 V)" in out
    assert "Pi supply: UNDER-VOLTAGE now, throttled now, under-voltage since boot, throttled since boot " \
           f"(throttled flags 0x50005, {flags})" in out


def test_check_without_the_sensor_says_not_found(files, monkeypatch, capsys):
    monkeypatch.setattr(check_module, "open_backend", lambda kind, config, stack: Backend.emulated(FakeBus()))
    assert main(["check", "--bus", "fake", "--config", str(files["config"])]) == 1
    out = capsys.readouterr().out
    assert "INA226 battery sensor at 0x44 on I2C bus 1 (/dev/i2c-1): NOT FOUND" in out and "i2cdetect -y 1" in out
