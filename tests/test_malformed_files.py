"""Hostile robot descriptions and command scripts: each one exits 2 with one line naming the file and the key.

The corpora of issue 12: wrong encodings, binary noise, absurd nesting, numbers at
the ends of the float range, values of the wrong type, configs that load but can
never walk. Every case goes through the real command line (`hexapod run`, in
process) and must end in exit status 2, a single line on stderr naming the file
and the key or entry, no traceback, and nothing sent to the bus.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from hexapod.app import daemon
from hexapod.app.backend import Backend
from hexapod.app.cli import main
from hexapod.emulators.pca9685 import FakeBus

from .conftest import ROOT, edit_config

DEEP = 100_000


def _edge_start(config, gap: float) -> str:
    """legs.left_front.start moved outwards until the foot is `gap` mm inside the leg's reach (femur + tibia)."""
    leg = config.legs[0]
    g = config.geometry
    rel = np.array(leg.start[:2]) - np.array(leg.origin)
    z = leg.start[2]
    horizontal = g.coxa + math.sqrt((g.femur + g.tibia - gap) ** 2 - z * z)
    x, y = np.array(leg.origin) + rel / np.hypot(*rel) * horizontal
    return f"start = [{x:.4f}, {y:.4f}, {z}]"


def _singular_start(config) -> str:
    """left_front's foot 0.0005 mm from its coxa axis with the knee folded almost flat (still reachable)."""
    leg = config.legs[0]
    g = config.geometry
    r = 0.0005
    z = -math.sqrt((abs(g.femur - g.tibia) + 0.01) ** 2 - (r - g.coxa) ** 2)
    return f"start = [{leg.origin[0] - r}, {leg.origin[1]}, {z:.4f}]"


# (id, edit of the default text: (pattern, replacement) or a callable text -> bytes, expected key in the message)
CONFIGS = [
    ("utf-16", lambda text, config: text.encode("utf-16"), "not UTF-8"),
    ("latin-1", lambda text, config: text.replace("# hexapod", "# hexapod: Füße").encode("latin-1", errors="replace"), "line 1"),
    ("binary", lambda text, config: random.Random(1).randbytes(4096), "robot.toml"),
    ("nul bytes", lambda text, config: text.replace("[timing]", "[timing]\0").encode(), "not valid TOML"),
    ("empty", lambda text, config: b"", "timing"),
    ("deeply nested array", lambda text, config: text.replace("dt = 0.02 ", "dt = " + "[" * DEEP + "]" * DEEP + " ")
     .encode(), "nested too deeply"),
    ("moderately nested array", (r"^dt = 0.02 ", "dt = " + "[" * 200 + "]" * 200 + " "), "timing.dt"),
    ("integer of 5000 digits", (r"^retries = 3", "retries = " + "9" * 5000), "not valid TOML"),
    ("integer beyond any float", (r"^femur = 90.0", "femur = 1" + "0" * 400), "geometry.femur"),
    ("huge integer count", (r"^retries = 3", "retries = " + "9" * 30), "i2c.retries"),
    ("subnormal dt", (r"^dt = 0.02 ", "dt = 5e-324 "), "timing.dt"),
    ("nanosecond dt", (r"^dt = 0.02 ", "dt = 1e-9 "), "timing.dt"),
    ("nan dt", (r"^dt = 0.02 ", "dt = nan "), "timing.dt"),
    ("infinite dt", (r"^dt = 0.02 ", "dt = inf "), "timing.dt"),
    ("huge gait period", (r"^gait_period = 1.2 ", "gait_period = 1e308 "), "timing.gait_period"),
    ("huge femur", (r"^femur = 90.0", "femur = 1e200"), "geometry.femur"),
    ("kilometre tibia", (r"^tibia = 150.0", "tibia = 1e6"), "geometry.tibia"),
    ("subnormal joint speed", (r"^joint_speed = 1.0 ", "joint_speed = 5e-324 "), "safety.joint_speed"),
    ("huge stop timeout", (r"^stop_timeout = 8.0 ", "stop_timeout = 1e308 "), "safety.stop_timeout"),
    ("huge max speed", (r"^max_speed = 120.0 ", "max_speed = 1e308 "), "gait.max_speed"),
    ("huge max spin", (r"^max_spin = 0.6 ", "max_spin = 1e308 "), "gait.max_spin"),
    ("huge pad timeout", (r"^timeout = 2.0 ", "timeout = 1e308 "), "gamepad.timeout"),
    ("subnormal pad radius", (r"^min_radius = 150.0 ", "min_radius = 5e-324 "), "gamepad.min_radius"),
    ("huge health interval", (r"^health_interval = 0.5 ", "health_interval = 1e308 "), "i2c.health_interval"),
    ("huge servo gain", (r"^servo_kp = 60.0 ", "servo_kp = 1e308 "), "sim.servo_kp"),
    ("physics step not dividing dt", (r"^timestep = 0.002 ", "timestep = 0.003 "), "sim.timestep"),
    ("physics step longer than dt", (r"^timestep = 0.002 ", "timestep = 0.04 "), "sim.timestep"),
    ("huge oscillator", (r"^oscillator_hz = 25_000_000  #", "oscillator_hz = 1e12  #"), "boards.left.oscillator_hz"),
    ("huge pwm frequency", (r"^frequency = 50.0 ", "frequency = 1e6 "), "pwm.frequency"),
    ("huge origin", (r"^origin = \[-75.0, 120.0\]", "origin = [1e300, 120.0]"), "legs.left_front.origin[0]"),
    ("string origin", (r"^origin = \[-75.0, 120.0\]", 'origin = "front left"'), "legs.left_front.origin"),
    ("channel overflowing to inf", (r"\{ channel = 1, offset", "{ channel = 1e400, offset"),
     "legs.left_front.joints[1].channel"),
    ("two joints", (r"^  \{ channel = 2, offset = 45.0.*\n", ""), "legs.left_front.joints"),
    ("joint not a table", (r"^  \{ channel = 0, offset = -45.0.*$", "  5,"), "legs.left_front.joints[0]"),
    ("board not a table", (r"^\[boards.left\].*\naddress = 0x40\noscillator_hz = 25_000_000.*$", "[boards]\nleft = 3"),
     "boards.left"),
    ("ALLCALL address", (r"^address = 0x40", "address = 0x70"), "boards.left.address"),
    ("duplicate table", (r"^\[gait\]", "[timing]"), "not valid TOML"),
    ("unreachable sitting height", (r"^sit_z = -30.0 ", "sit_z = 1e8 "), "poses.sit_z"),
    ("huge transport angle", (r"^transport = \[-70.0, 150.0\]", "transport = [1e308, 150.0]"), "poses.transport[0]"),
    ("unknown power-on pose", (r'^power_on_pose = "sit"', 'power_on_pose = "flying"'), "safety.power_on_pose"),
    ("number for on_exit", (r'^on_exit = "release"', "on_exit = 1"), "safety.on_exit"),
    ("deadzone above 1", (r"^deadzone = 0.12", "deadzone = 5"), "gamepad.deadzone"),
    # Descriptions that load on today's main and that `hexapod check` called OK, yet can never walk:
    ("start 5 mm from the edge of its reach", lambda text, config: edit_config(
        text, r"^start = \[-220.0, 200.0, -100.0\]", _edge_start(config, 5.0)).encode(), "legs.left_front.start"),
    ("step height 1000", (r"^step_height = 30.0 ", "step_height = 1000.0 "), "gait.step_height"),
    ("singular standing pose", lambda text, config: edit_config(
        text, r"^start = \[-220.0, 200.0, -100.0\]", _singular_start(config)).encode(), "legs.left_front.start"),
    ("margin wider than the reach", (r"^workspace_margin = 10.0 ", "workspace_margin = 1e6 "), "legs.left_front.start"),
]


def _bytes(case, config_text, config) -> bytes:
    edit = case[1]
    if callable(edit):
        return edit(config_text, config)
    return edit_config(config_text, *edit).encode("utf-8")


@pytest.fixture()
def no_bus(monkeypatch):
    opened = []
    monkeypatch.setattr(daemon, "open_backend", lambda *a, **k: opened.append(a) or Backend.emulated(FakeBus()))
    return opened


def _assert_one_line_naming(err: str, path, key: str) -> None:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert str(path) in lines[0] and key in lines[0], lines[0]


@pytest.mark.parametrize("case", CONFIGS, ids=[c[0] for c in CONFIGS])
def test_a_broken_robot_description_exits_2_naming_file_and_key(tmp_path, config_text, config, capsys, no_bus, case):
    path = tmp_path / "robot.toml"
    path.write_bytes(_bytes(case, config_text, config))
    status = main(["run", "--bus", "fake", "--input", "none", "--config", str(path), "--duration", "1"])
    assert status == 2
    _assert_one_line_naming(capsys.readouterr().err, path, case[2])
    assert no_bus == []  # refused before the bus was even opened


@pytest.mark.parametrize("case", [c for c in CONFIGS if c[0] in (
    "start 5 mm from the edge of its reach", "step height 1000", "singular standing pose", "nanosecond dt")],
    ids=lambda c: c[0])
def test_hexapod_check_no_longer_calls_unwalkable_descriptions_ok(tmp_path, config_text, config, capsys, case):
    path = tmp_path / "robot.toml"
    path.write_bytes(_bytes(case, config_text, config))
    assert main(["check", "--bus", "fake", "--config", str(path)]) == 2
    out = capsys.readouterr().out
    assert "configuration: FAILED" in out and case[2] in out


def test_a_directory_as_robot_description(tmp_path, capsys, no_bus):
    assert main(["run", "--bus", "fake", "--input", "none", "--config", str(tmp_path), "--duration", "1"]) == 2
    _assert_one_line_naming(capsys.readouterr().err, tmp_path, "cannot read")


def _entry(body: str) -> bytes:
    return f"[[commands]]\n{body}\n".encode()


SCRIPTS = [
    ("utf-16", '[[commands]]\nat = 0\nspeed = 10 # "Füße"\n'.encode("utf-16"), "not UTF-8"),
    ("latin-1", '# Füße\n[[commands]]\nat = 0\nspeed = 10\n'.encode("latin-1"), "line 1"),
    ("binary", random.Random(2).randbytes(2048), "walk.toml"),
    ("nul bytes", b"[[commands]]\nat = 0\0\nspeed = 10\n", "not valid TOML"),
    ("deeply nested", _entry("at = " + "[" * DEEP + "]" * DEEP), "nested too deeply"),
    ("moderately nested", _entry("at = 0\nspeed = " + "[" * 200 + "]" * 200), "commands[0].speed"),
    ("integer of 5000 digits", _entry("at = " + "9" * 5000), "not valid TOML"),
    ("integer beyond any float: at", _entry("at = 1" + "0" * 400 + "\nspeed = 10"), "commands[0].at"),
    ("integer beyond any float: speed", _entry("at = 0\nspeed = -1" + "0" * 400), "commands[0].speed"),
    ("empty file", b"", "commands"),
    ("commands a number", b"commands = 5\n", "commands"),
    ("commands empty", b"commands = []\n", "commands"),
    ("commands of numbers", b"commands = [1, 2]\n", "commands"),
    ("commands an inline table", b"commands = { at = 0 }\n", "commands"),
    ("unknown top-level key", b"comands = 1\n", "comands"),
    ("description a number", b'description = 5\n[[commands]]\nat = 0\nspeed = 1\n', "description"),
    ("missing at", _entry("speed = 10"), "commands[0].at"),
    ("negative at", _entry("at = -1\nspeed = 10"), "commands[0].at"),
    ("string at", _entry('at = "0"\nspeed = 10'), "commands[0].at"),
    ("table at", _entry("at = { x = 1 }\nspeed = 10"), "commands[0].at"),
    ("nan at", _entry("at = nan\nspeed = 10"), "commands[0].at"),
    ("infinite at", _entry("at = inf\nspeed = 10"), "commands[0].at"),
    ("decreasing at", _entry("at = 2\nspeed = 10") + _entry("at = 1\nspeed = 10"), "commands[1].at"),
    ("speed and spin", _entry("at = 0\nspeed = 10\nspin = 0.1"), "commands[0].spin"),
    ("radius without speed", _entry("at = 0\nradius = 300"), "commands[0].radius"),
    ("zero radius", _entry("at = 0\nspeed = 50\nradius = 0"), "commands[0].radius"),
    ("subnormal radius", _entry("at = 0\nspeed = 80\nradius = 5e-324"), "commands[0].radius"),
    ("negative subnormal radius", _entry("at = 0\nspeed = -80\nradius = -5e-324"), "commands[0].radius"),
    ("string radius", _entry('at = 0\nspeed = 80\nradius = "inf"'), "commands[0].radius"),
    ("huge speed", _entry("at = 0\nspeed = 1e308"), "commands[0].speed"),
    ("nan speed", _entry("at = 0\nspeed = nan"), "commands[0].speed"),
    ("bool speed", _entry("at = 0\nspeed = true"), "commands[0].speed"),
    ("infinite spin", _entry("at = 0\nspin = inf"), "commands[0].spin"),
    ("spin too fast", _entry("at = 0\nspin = 100"), "commands[0].spin"),
    ("unknown action", _entry('at = 0\naction = "dance"'), "commands[0].action"),
    ("empty action", _entry('at = 0\naction = ""'), "commands[0].action"),
    ("number action", _entry("at = 0\naction = 1"), "commands[0].action"),
    ("unknown entry key", _entry("at = 0\nsped = 10"), "commands[0].sped"),
    ("entry does nothing", _entry("at = 0"), "commands[0]"),
    ("duplicate key", _entry("at = 0\nat = 1\nspeed = 10"), "not valid TOML"),
    ("not TOML", b"[[commands]\nat = 0\n", "not valid TOML"),
]


@pytest.mark.parametrize(("name", "content", "key"), SCRIPTS, ids=[s[0] for s in SCRIPTS])
def test_a_broken_command_script_exits_2_naming_file_and_entry(tmp_path, capsys, no_bus, name, content, key):
    path = tmp_path / "walk.toml"
    path.write_bytes(content)
    status = main(["run", "--bus", "fake", "--input", f"script:{path}", "--duration", "1"])
    assert status == 2
    _assert_one_line_naming(capsys.readouterr().err, path, key)


@pytest.mark.parametrize("what", ["missing", "directory"])
def test_a_script_that_cannot_be_read(tmp_path, capsys, no_bus, what):
    path = tmp_path / "nope.toml" if what == "missing" else tmp_path
    assert main(["run", "--bus", "fake", "--input", f"script:{path}", "--duration", "1"]) == 2
    _assert_one_line_naming(capsys.readouterr().err, path, "cannot read")


def test_the_unit_does_not_restart_on_the_exit_status_of_a_bad_file():
    """Exit 2 (bad description or script: nothing reached the servos) cannot be fixed by a restart; 1 can."""
    unit = (ROOT / "systemd" / "hexapod.service").read_text(encoding="utf-8")
    prevent = [line.split("=", 1)[1].split() for line in unit.splitlines() if line.startswith("RestartPreventExitStatus=")]
    assert prevent == [["2"]]
    assert "Restart=on-failure" in unit.splitlines()
