"""`hexapod run` as systemd and a user run it: real subprocesses, real signals, the bus emulator."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hexapod.app import daemon
from hexapod.app.backend import Backend, BusKind
from hexapod.app.cli import main
from hexapod.app.daemon import RunOptions, run
from hexapod.emulators.pca9685 import FakeBus

from .conftest import edit_config

SCRIPT = """
[[commands]]
at = 0.0
action = "stand"

[[commands]]
at = 0.2
speed = 100.0
radius = 300.0
"""


def _records(path):
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # the line being written right now
            break
    return out


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_signal_mid_swing_walks_out_sits_down_and_exits_0(tmp_path, config, signum):
    script = tmp_path / "walk.toml"
    script.write_text(SCRIPT, encoding="utf-8")
    record = tmp_path / "rec.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input", f"script:{script}",
                             "--record", str(record)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    z0 = config.start_positions[:, 2]
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            rows = _records(record)
            # Mid-swing: walking with a foot well off the ground.
            if rows and rows[-1]["state"] == "walking" and max(f[2] for f in rows[-1]["feet"]) > z0.max() + 15:
                break
            time.sleep(0.01)
        else:
            pytest.fail("the robot never walked")
        sent = time.monotonic()
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert took < config.safety.stop_timeout + 2.0
    assert f"stopped on {signal.Signals(signum).name}" in out
    assert "period error median" in out
    rows = _records(record)
    states = [r["state"] for r in rows]
    assert states[-1] == "off"
    first_sit = states.index("sitting-down")
    assert "stopping" in states[:first_sit]
    # Sitting down starts from a pose with all six feet down at their standing height …
    before = np.array(rows[first_sit]["feet"])
    np.testing.assert_allclose(before[:, 2], z0, atol=1e-3)
    # … and while sitting down no foot ever left the floor line (x, y fixed, only z changes).
    for r in rows[first_sit:]:
        feet = np.array(r["feet"])
        np.testing.assert_allclose(feet[:, :2], config.start_positions[:, :2], atol=0.5)
    assert np.array(rows[-1]["feet"])[:, 2] == pytest.approx(config.poses.sit_z, abs=1e-3)


BAD = [
    ("missing key", r"^tibia = 150.0.*$", "", "geometry.tibia"),
    ("wrong type", r"^gait_period = 1.2", 'gait_period = "1.2"', "timing.gait_period"),
    ("negative length", r"^femur = 90.0", "femur = -90.0", "geometry.femur"),
    ("unreachable start", r"^start = \[250.0, 50.0, -100.0\]", "start = [450.0, 50.0, -100.0]",
     "legs.right_middle.start"),
    ("duplicate channel", r"\{ channel = 4, offset = 135.0", "{ channel = 3, offset = 135.0",
     "legs.left_middle.joints[1].channel"),
    ("dt not dividing the phase", r"^dt = 0.02 ", "dt = 0.035 ", "timing.dt"),
]


@pytest.mark.parametrize(("what", "pattern", "replacement", "key"), BAD, ids=[b[0] for b in BAD])
def test_bad_config_exits_2_naming_the_key_before_any_bus_traffic(tmp_path, config_text, monkeypatch, capsys,
                                                                  what, pattern, replacement, key):
    path = tmp_path / "robot.toml"
    path.write_text(edit_config(config_text, pattern, replacement), encoding="utf-8")
    opened = []
    monkeypatch.setattr(daemon, "open_backend", lambda *a, **k: opened.append(a) or Backend.emulated(FakeBus()))
    status = main(["run", "--bus", "fake", "--input", "none", "--config", str(path), "--duration", "1"])
    assert status == 2
    err = capsys.readouterr().err
    assert key in err and str(path) in err
    assert opened == []  # the bus was never even opened


def test_bad_config_subprocess_exit_status(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(edit_config(config_text, r"^coxa = 45.0", "coxa = 0.0"), encoding="utf-8")
    result = subprocess.run([sys.executable, "-m", "hexapod", "run", "--bus", "i2c", "--config", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "geometry.coxa" in result.stderr


def test_persistent_bus_fault_exits_nonzero_after_a_safe_stop_attempt(config, tmp_path, capsys, caplog):
    script = tmp_path / "walk.toml"
    script.write_text(SCRIPT, encoding="utf-8")
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    original = bus.i2c_rdwr
    calls = {"n": 0}

    def failing(*msgs):
        calls["n"] += 1
        if calls["n"] > 120:  # standing up done, walking: then the bus dies for good
            bus.nack_probability = 1.0
        return original(*msgs)

    bus.i2c_rdwr = failing
    status = run(config, RunOptions(bus=BusKind.FAKE, input=f"script:{script}", duration=20.0),
                 backend=Backend.emulated(bus, virtual_time=False))
    assert status == 1
    err = capsys.readouterr().err
    assert "hardware error" in err and ("0x40" in err or "0x41" in err)
    # The safe stop was attempted — the boards' all-off writes went out (and were refused by the dead bus).
    assert any("could not release the servos" in r.getMessage() for r in caplog.records)
    failed = [t for t in bus.transactions if t.error is not None]
    assert len(failed) > 4
    assert bus.transactions[-1].error is not None and not bus.transactions[-1].read


def test_hexapod_run_on_a_tty_shows_a_live_status_line(tmp_path):
    import pty

    script = tmp_path / "walk.toml"
    script.write_text(SCRIPT, encoding="utf-8")
    pid, fd = pty.fork()
    if pid == 0:  # child: stdout is the pty
        os.execv(sys.executable, [sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input",
                                  f"script:{script}", "--duration", "3"])
    chunks = []
    while True:
        try:
            data = os.read(fd, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    _, status = os.waitpid(pid, 0)
    text = b"".join(chunks).decode("utf-8", "replace")
    assert os.waitstatus_to_exitcode(status) == 0
    # One line rewritten in place (\r, erase to end of line) with state, speed, radius, phase and timing.
    status = [chunk for chunk in text.split("\r") if "phase" in chunk]
    assert len(status) >= 3
    # The last line may come from any state of the shutdown, "off" included (the tick that ends the run prints).
    assert any(state in status[-1] for state in ("standing", "walking", "stopping", "sitting-down", "off"))
    assert "mm/s" in status[-1] and "loop err p99" in status[-1] and "\x1b[K" in status[-1]
    assert "loop:" in text


POSED = """
[[commands]]
at = 0.0
action = "stand"

[[commands]]
at = 0.1
z = 30.0
roll = 0.17
"""


def test_sigterm_while_posed_levels_the_body_before_sitting_down(tmp_path, config):
    script = tmp_path / "posed.toml"
    script.write_text(POSED, encoding="utf-8")
    record = tmp_path / "rec.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input", f"script:{script}",
                             "--record", str(record)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            rows = _records(record)
            if rows and rows[-1]["pose"] == pytest.approx([0, 0, 30.0, 0.17, 0, 0]):
                break
            time.sleep(0.02)
        else:
            pytest.fail("the body never reached its pose")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "stopped on SIGTERM" in out
    rows = _records(record)
    states = [r["state"] for r in rows]
    assert states[-1] == "off"
    first_sit = states.index("sitting-down")
    assert rows[first_sit]["pose"] == [0.0] * 6  # level and at the standing height before the sit-down began
    np.testing.assert_allclose(np.array(rows[first_sit]["feet"]), config.start_positions, atol=1e-3)
    posed = [k for k, r in enumerate(rows) if r["pose"] == pytest.approx([0, 0, 30.0, 0.17, 0, 0])]
    levelling = rows[posed[-1]:first_sit]
    assert all(r["state"] == "standing" for r in levelling)
    dt, lim = config.timing.dt, config.pose
    for a, b in itertools.pairwise(levelling):  # back to neutral at the rate limits
        step = np.subtract(b["pose"], a["pose"])
        assert np.linalg.norm(step[:3]) <= lim.max_linear_rate * dt * 1.001
        assert np.linalg.norm(step[3:]) <= lim.max_angular_rate * dt * 1.001
    assert len(levelling) >= 30.0 / lim.max_linear_rate / dt - 1
    assert all(r["pose_scale"] == 1.0 for r in rows)
