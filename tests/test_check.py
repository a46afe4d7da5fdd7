"""`hexapod check`: the configuration, both boards and the gamepads, with a diagnosis for what is missing."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hexapod.app import check as check_module
from hexapod.app.backend import Backend
from hexapod.app.cli import main
from hexapod.emulators.pca9685 import FakeBus


def test_check_against_the_emulator_finds_both_boards():
    result = subprocess.run([sys.executable, "-m", "hexapod", "check", "--bus", "fake"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "configuration: OK" in result.stdout
    assert "board 'left' at 0x40: found" in result.stdout and "board 'right' at 0x41: found" in result.stdout
    assert "prescale 121" in result.stdout
    assert "gamepads:" in result.stdout


def test_a_missing_board_is_diagnosed(monkeypatch, capsys):
    monkeypatch.setattr(check_module, "open_backend",
                        lambda kind, config, stack: Backend.emulated(FakeBus(addresses=[0x40])))
    status = main(["check", "--bus", "fake"])
    out = capsys.readouterr().out
    assert status == 1
    assert "board 'right' at 0x41: NOT FOUND" in out
    assert "board 'left' at 0x40: found" in out
    assert "i2cdetect" in out or "I2C" in out  # the likely causes are listed


@pytest.mark.skipif(os.path.exists("/dev/i2c-1"), reason="this machine has a real I2C bus 1")
def test_no_i2c_device_is_diagnosed():
    result = subprocess.run([sys.executable, "-m", "hexapod", "check", "--bus", "i2c"], capture_output=True,
                            text=True, timeout=60)
    # This machine has no /dev/i2c-1: the check says what to do instead of a traceback.
    assert result.returncode == 1
    assert "i2c" in result.stdout.lower() and "Traceback" not in result.stderr


def test_bad_configuration_is_reported_with_its_key(tmp_path, config_text):
    bad = tmp_path / "robot.toml"
    bad.write_text(config_text.replace("max_spin = 0.6", "max_spin = -0.6"), encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "hexapod", "check", "--config", str(bad)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert "configuration: FAILED" in result.stdout and "gait.max_spin" in result.stdout
