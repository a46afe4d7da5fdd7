"""The sensors from the command line: `hexapod check` lists the IMU and every switch, `hexapod run --sim
--terrain` walks on other ground, a --terrain without --sim is refused; real subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from .conftest import edit_config
from .test_sensors_config import enabled


def hexapod(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hexapod", *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture()
def sensing_config(config_text, write_config):
    return write_config(enabled(config_text, "contacts", "imu", "levelling"))


def test_check_lists_the_imu_reading_and_each_switch(sensing_config):
    result = hexapod("check", "--bus", "fake", "--config", str(sensing_config))
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    assert "imu at 0x68: found (MPU6050)" in out and "by the accelerometer" in out
    for name, pin in (("left_front", 17), ("left_middle", 27), ("left_rear", 22), ("right_front", 5),
                      ("right_middle", 6), ("right_rear", 13)):
        assert f"{name}: GPIO{pin} released" in out


def test_check_without_the_chip_names_its_address(config_text, write_config):
    path = write_config(edit_config(enabled(config_text, "imu"), r"^address = 0x68", "address = 0x69"))
    result = hexapod("check", "--bus", "fake", "--config", str(path))
    # The emulator puts the IMU where the description says: found at 0x69 too; a description without sensors
    # says there are none.
    assert result.returncode == 0 and "imu at 0x69: found" in result.stdout
    plain = hexapod("check", "--bus", "fake")
    assert "imu: none" in plain.stdout and "contact switches: none" in plain.stdout


def test_run_in_the_simulation_on_a_step_with_the_sensors_on(sensing_config, tmp_path):
    record = tmp_path / "walk.jsonl"
    script = tmp_path / "walk.toml"
    script.write_text('[[commands]]\nat = 0.0\nspeed = 80.0\n', encoding="utf-8")
    result = hexapod("run", "--sim", "--terrain", "step:25", "--config", str(sensing_config), "--input",
                     f"script:{script}", "--duration", "9", "--record", str(record))
    assert result.returncode == 0, result.stderr
    assert "fell: no" in result.stdout
    lines = record.read_text(encoding="utf-8").splitlines()
    last = json.loads(lines[-40])  # walking, before the sit-down at the end
    assert last["imu"] == "ready" and len(last["contacts"]) == 6 and len(last["ground"]) == 6
    assert len(last["tilt"]) == 2 and len(last["levelling"]) == 2


def test_a_terrain_needs_the_simulation():
    result = hexapod("run", "--bus", "fake", "--terrain", "slope:8", "--input", "none", "--duration", "0.1")
    assert result.returncode == 2 and "--terrain needs --sim" in result.stderr
    bad = hexapod("run", "--sim", "--terrain", "hill")
    assert bad.returncode == 2 and "unknown terrain 'hill'" in bad.stderr
