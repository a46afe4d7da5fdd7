"""`hexapod run` when things go wrong from outside: late requests, bugs, full disks, signal storms, SIGKILL (issue 12).

Real subprocesses and signals where the process boundary matters, the bus emulator
underneath, and the records the daemon writes to see what the robot did.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hexapod.app.backend import Backend
from hexapod.app.cli import main
from hexapod.app.daemon import RunOptions, run
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import GaitPlanner

from .conftest import edit_config

WALK = """
[[commands]]
at = 0.0
action = "stand"

[[commands]]
at = 2.5
speed = 100.0
radius = 300.0
"""


def records(path):
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut short
            break
    return rows


def fake_bus(config):
    return FakeBus(addresses=[b.address for b in config.boards.values()])


def released(bus, config):
    return bool(np.all(np.isnan(bus.decode_pulses_us(config))))


def test_a_toggle_stand_during_the_stop_does_not_stand_the_robot_back_up(tmp_path, config):
    script = tmp_path / "late.toml"
    script.write_text('[[commands]]\nat = 0.0\naction = "stand"\n\n[[commands]]\nat = 3.0\naction = "toggle-stand"\n',
                      encoding="utf-8")
    record = tmp_path / "rec.jsonl"
    bus = fake_bus(config)
    status = run(config, RunOptions(input=f"script:{script}", duration=2.5, record=record), backend=Backend.emulated(bus))
    assert status == 0
    states = [r["state"] for r in records(record)]
    first_sit = states.index("sitting-down")
    assert "standing-up" not in states[first_sit:]
    assert states[-1] == "off"
    np.testing.assert_allclose(np.array(records(record)[-1]["feet"])[:, 2], config.poses.sit_z, atol=1e-3)
    assert released(bus, config)


def _fail_planner_at(monkeypatch, tick: int, times: int):
    """The gait planner raises an unexpected ValueError from its `tick`-th step while walking on, `times` times."""
    original = GaitPlanner.step
    calls = {"walking": 0, "raised": 0}

    def step(self):
        calls["walking"] += self.walking
        if calls["walking"] >= tick and calls["raised"] < times:
            calls["raised"] += 1
            raise ValueError("an unexpected bug in the planner")
        return original(self)

    monkeypatch.setattr(GaitPlanner, "step", step)


def test_an_unexpected_exception_mid_walk_sits_down_releases_and_exits_1_with_one_line(tmp_path, config, monkeypatch,
                                                                                     capsys, caplog):
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    record = tmp_path / "rec.jsonl"
    bus = fake_bus(config)
    _fail_planner_at(monkeypatch, tick=60, times=1)  # 1.2 s into the walk
    with caplog.at_level(logging.ERROR):
        status = run(config, RunOptions(input=f"script:{script}", duration=20.0, record=record), backend=Backend.emulated(bus))
    assert status == 1
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines == ["hexapod: stopped after an unexpected error: ValueError: an unexpected bug in the planner"]
    assert "Traceback" not in err
    assert sum("unexpected error" in r.getMessage() for r in caplog.records) == 1  # logged once
    rows = records(record)
    states = [r["state"] for r in rows]
    assert "walking" in states and states[-1] == "off"
    assert "sitting-down" in states[states.index("walking"):]
    np.testing.assert_allclose(np.array(rows[-1]["feet"])[:, 2], config.poses.sit_z, atol=1e-3)
    assert released(bus, config)
    assert rows[-1]["t"] < 10.0  # it did not walk on to the duration


@pytest.mark.parametrize("on_exit", ["release", "hold"])
def test_a_robot_that_cannot_even_stop_releases_or_holds_per_on_exit(tmp_path, config, monkeypatch, capsys, on_exit):
    held = config.replace(safety=type(config.safety)(on_exit=on_exit))
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    bus = fake_bus(held)
    _fail_planner_at(monkeypatch, tick=60, times=10**9)
    status = run(held, RunOptions(input=f"script:{script}", duration=20.0), backend=Backend.emulated(bus))
    assert status == 1
    assert "ValueError: an unexpected bug in the planner" in capsys.readouterr().err
    pulses = bus.decode_pulses_us(held)
    assert np.all(np.isnan(pulses)) if on_exit == "release" else np.all(np.isfinite(pulses))


def test_a_full_disk_under_the_record_ends_the_recording_not_the_robot(config, caplog, capsys):
    bus = fake_bus(config)
    with caplog.at_level(logging.ERROR):
        status = run(config, RunOptions(input="none", duration=1.0, record=Path("/dev/full")), backend=Backend.emulated(bus))
    assert status == 0
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "No space left on device" in errors[0] and "/dev/full" in errors[0]
    assert released(bus, config)  # it sat down and released as on any stop


def test_an_unwritable_record_path_exits_2_before_any_bus_traffic(tmp_path, config, capsys):
    bus = fake_bus(config)
    options = RunOptions(input="none", duration=1.0, record=tmp_path / "no" / "such" / "dir.jsonl")
    status = run(config, options, backend=Backend.emulated(bus))
    assert status == 2
    assert "--record" in capsys.readouterr().err
    assert bus.transactions == []


def test_the_record_rotates_at_its_size_limit(tmp_path, config):
    record = tmp_path / "rec.jsonl"
    status = run(config, RunOptions(input="none", duration=2.0, record=record, record_max_bytes=40_000),
                 backend=Backend.emulated(fake_bus(config)))
    assert status == 0
    old = record.with_name("rec.jsonl.1")
    assert old.exists() and old.stat().st_size <= 40_000 and record.stat().st_size <= 40_000
    rows = records(old) + records(record)
    assert [r["t"] for r in rows] == sorted(r["t"] for r in rows)
    assert rows[-1]["state"] == "off"


@pytest.mark.parametrize(("what", "pattern", "replacement", "key"), [
    ("tiny joint speed", r"^joint_speed = 1.0 ", "joint_speed = 5e-324 ", "safety.joint_speed"),
    ("tiny radius in the pad mapping", r"^min_radius = 150.0 ", "min_radius = 5e-324 ", "gamepad.min_radius"),
])
def test_numbers_that_overflowed_inside_start_are_refused_at_load(tmp_path, config_text, capsys, what, pattern,
                                                                   replacement, key):
    path = tmp_path / "robot.toml"
    path.write_text(edit_config(config_text, pattern, replacement), encoding="utf-8")
    assert main(["run", "--bus", "fake", "--input", "none", "--config", str(path), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert key in err and str(path) in err and len(err.strip().splitlines()) == 1


def test_a_script_radius_whose_yaw_rate_overflows_exits_2_naming_the_entry(tmp_path, capsys):
    script = tmp_path / "tiny.toml"
    script.write_text("[[commands]]\nat = 0.0\nspeed = 80.0\nradius = 5e-324\n", encoding="utf-8")
    assert main(["run", "--bus", "fake", "--input", f"script:{script}", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert "commands[0].radius" in err and str(script) in err and "overflows" in err


def _start(args, tmp_path):
    record = tmp_path / "rec.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--record", str(record), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (record.exists() and record.stat().st_size > 0):  # the handlers are installed before the first tick
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.fail(f"the daemon did not start: {proc.communicate()}")
        time.sleep(0.01)
    return proc, record


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_storm_that_outlasts_the_stop_still_exits_0(tmp_path, signum):
    proc, record = _start(["--input", "none"], tmp_path)
    try:
        sent = 0
        while proc.poll() is None:  # every 2 ms until the process is gone: through the stop, the summary and the exit
            try:
                os.kill(proc.pid, signum)
                sent += 1
            except ProcessLookupError:
                break
            time.sleep(0.002)
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert sent > 10
    assert records(record)[-1]["state"] == "off"
    assert f"stopped on {signal.Signals(signum).name}" in out


def test_sigkill_loses_at_most_the_line_being_written(tmp_path):
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    proc, record = _start(["--input", f"script:{script}"], tmp_path)
    try:
        # Written through line by line: the first tick is on disk long before the next few are made
        # (a block buffer, 8 kB, held back about 13 ticks, 0.26 s of the newest record).
        first = records(record)
        seen = time.monotonic()
        time.sleep(1.0)
        proc.send_signal(signal.SIGSTOP)  # frozen: what the file holds now is what a SIGKILL leaves
        elapsed = time.monotonic() - seen
        time.sleep(0.1)
        text = record.read_text(encoding="utf-8")
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert 1 <= len(first) <= 3
    rows = records(record)
    assert text.endswith("\n") and len(rows) == len(text.splitlines())
    assert rows[-1]["t"] >= first[-1]["t"] + elapsed - 0.1  # nothing of the last second held back
    assert record.read_text(encoding="utf-8") == text
