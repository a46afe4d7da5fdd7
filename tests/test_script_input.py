"""Scripted input: the TOML timeline, its clock, validation errors naming the entry, and open_input."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest

from hexapod.app.backend import open_input
from hexapod.config import ConfigError
from hexapod.control.state import Request
from hexapod.gait import Command
from hexapod.inputs import InputError, InputSource, NullInput, ScriptInput, load_script
from hexapod.model.body_pose import BodyPose

TOUR = Path(__file__).resolve().parents[1] / "examples" / "tour.toml"


class Clock:
    def __init__(self, t: float = 50.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def write(tmp_path, text: str, name: str = "script.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


VALID = """
    [[commands]]
    at = 1.0
    speed = 80.0

    [[commands]]
    at = 3
    speed = -40.0
    radius = -300.0
    action = "stand"

    [[commands]]
    at = 3.0
    action = "toggle-stand"

    [[commands]]
    at = 5.0
    spin = -0.3

    [[commands]]
    at = 7.5
    speed = 0.0
"""


def test_timeline_holds_each_command_until_the_next(tmp_path, config):
    clock = Clock()
    script = ScriptInput(write(tmp_path, VALID), config, clock=clock)
    assert isinstance(script, InputSource)
    assert script.duration == 7.5
    assert script.connected
    expected = [
        (0.0, Command.stop(), []),  # before the first entry
        (0.99, Command.stop(), []),
        (1.0, Command(speed=80.0), []),
        (2.99, Command(speed=80.0), []),
        (3.0, Command(speed=-40.0, radius=-300.0), [Request.STAND, Request.TOGGLE_STAND]),
        (4.0, Command(speed=-40.0, radius=-300.0), []),
        (5.0, Command.spin(-0.3), []),
        (7.5, Command.stop(), []),
        (100.0, Command.stop(), []),  # the last holds until the end
    ]
    for t, command, events in expected:
        clock.t = 50.0 + t
        assert script.poll() == command, t
        assert script.pop_events() == events, t
    assert script.finished
    script.close()
    assert not script.connected and script.poll().is_stop


def test_clock_starts_at_the_first_poll_and_steps_in_lockstep(tmp_path, config):
    sim_time = Clock(0.0)
    script = ScriptInput(write(tmp_path, VALID), config, clock=sim_time)
    sim_time.t = 1000.0  # time before the first poll does not count
    assert script.elapsed == 0.0
    assert script.poll().is_stop
    dt = 0.02
    first_walk = None
    for tick in range(1, 400):
        sim_time.t = 1000.0 + tick * dt  # simulated time, advanced by the simulation's tick
        if not script.poll().is_stop:
            first_walk = tick
            break
    assert first_walk == 50  # 50 ticks of 20 ms = 1.0 s despite the float sum
    assert script.elapsed == pytest.approx(1.0)


def test_explicit_start_and_restart(tmp_path, config):
    clock = Clock()
    script = ScriptInput(write(tmp_path, VALID), config, clock=clock)
    script.start()
    clock.t += 5.0
    assert script.poll() == Command.spin(-0.3)
    assert script.pop_events() == [Request.STAND, Request.TOGGLE_STAND]  # passed entries still report their events
    script.start()
    assert script.poll().is_stop
    clock.t += 1.0
    assert script.poll().speed == 80.0


def test_example_tour(config):
    script = ScriptInput(TOUR, config, clock=Clock())
    assert 35.0 <= script.duration <= 45.0
    kinds = []
    for entry in script.entries:
        command = entry.command
        if command is None:
            continue
        if command.turn_rate is not None:
            kinds.append("spin")
        elif command.is_stop:
            kinds.append("stop")
        elif math.isinf(command.radius):
            kinds.append("straight")
        else:
            kinds.append("left" if command.radius > 0 else "right")
    assert kinds[:5] == ["straight", "left", "right", "spin", "stop"]
    assert script.entries[-1].command.is_stop
    # The pose segment: standing raised and rolled, then pitched, a walk lowered and nose up, back to neutral.
    clock = Clock()
    script = ScriptInput(TOUR, config, clock=clock)
    script.start()
    poses = {}
    for t in (30.0, 33.0, 36.0, 40.0):
        clock.t = 50.0 + t
        poses[t] = script.poll()
    assert poses[30.0].is_stop and poses[30.0].pose == BodyPose(z=30.0, roll=0.1745)
    assert poses[33.0].is_stop and poses[33.0].pose == BodyPose(z=30.0, pitch=-0.1396)
    assert poses[36.0].speed > 0 and poses[36.0].pose == BodyPose(z=-20.0, pitch=0.0873)
    assert poses[40.0].is_stop and poses[40.0].pose.is_neutral


BAD = [
    ("unknown key in an entry", """
        [[commands]]
        at = 0
        speed = 10

        [[commands]]
        at = 1
        sped = 10
     """, r"commands\[1\]\.sped: unknown key.*line 6"),
    ("speed and spin", """
        [[commands]]
        at = 0
        speed = 10

        [[commands]]
        at = 1
        spin = 0.2

        [[commands]]
        at = 2
        speed = 10
        spin = 0.2
     """, r"commands\[2\]\.spin: .*not both.*line 10"),
    ("decreasing at", """
        [[commands]]
        at = 2
        speed = 10

        [[commands]]
        at = 1.5
        speed = 20
     """, r"commands\[1\]\.at: 1\.5 s is before the previous entry's 2\.0 s"),
    ("negative at", """
        [[commands]]
        at = -1
        speed = 10
     """, r"commands\[0\]\.at: must not be negative"),
    ("missing at", """
        [[commands]]
        speed = 10
     """, r"commands\[0\]\.at: missing"),
    ("infinite speed", """
        [[commands]]
        at = 0
        speed = inf
     """, r"commands\[0\]\.speed: must be finite"),
    ("nan spin", """
        [[commands]]
        at = 0
        spin = nan
     """, r"commands\[0\]\.spin: must be finite"),
    ("string speed", """
        [[commands]]
        at = 0
        speed = "fast"
     """, r"commands\[0\]\.speed: must be a number"),
    ("bool at", """
        [[commands]]
        at = true
        speed = 1
     """, r"commands\[0\]\.at: must be a number"),
    ("radius without speed", """
        [[commands]]
        at = 0
        radius = 300
     """, r"commands\[0\]\.radius: needs a speed"),
    ("zero radius", """
        [[commands]]
        at = 0
        speed = 50
        radius = 0
     """, r"commands\[0\]\.radius: 0 is turning in place"),
    ("too fast", """
        [[commands]]
        at = 0
        speed = 500
     """, r"commands\[0\]\.speed: 500\.0 mm/s exceeds gait\.max_speed"),
    ("spin too fast", """
        [[commands]]
        at = 0
        spin = -5
     """, r"commands\[0\]\.spin: -5\.0 rad/s exceeds gait\.max_spin"),
    ("pitch beyond max_tilt", """
        [[commands]]
        at = 0
        pitch = 0.5
     """, r"commands\[0\]\.pitch: 0\.5 rad exceeds ±pose\.max_tilt = 0\.2618 rad"),
    ("shift beyond max_shift", """
        [[commands]]
        at = 0
        speed = 10
        x = -60
     """, r"commands\[0\]\.x: -60\.0 mm exceeds ±pose\.max_shift = 40 mm"),
    ("string z", """
        [[commands]]
        at = 0
        z = "up"
     """, r"commands\[0\]\.z: must be a number"),
    ("unknown action", """
        [[commands]]
        at = 0
        action = "dance"
     """, r"commands\[0\]\.action: must be one of"),
    ("empty entry", """
        [[commands]]
        at = 0
     """, r"commands\[0\]: does nothing"),
    ("unknown top-level key", """
        comands = 1
     """, r"comands: unknown key"),
    ("no commands", """
        description = "nothing"
     """, r"commands: missing"),
    ("not an array of tables", """
        commands = [1, 2]
     """, r"commands: must be a non-empty array of tables"),
    ("not TOML", """
        [[commands]
        at = 0
     """, r"not valid TOML.*line 2"),
]


@pytest.mark.parametrize(("text", "pattern"), [case[1:] for case in BAD], ids=[case[0] for case in BAD])
def test_malformed_scripts_name_the_file_and_entry(tmp_path, config, text, pattern):
    path = write(tmp_path, text, name="bad.toml")
    with pytest.raises(ConfigError, match=pattern) as info:
        ScriptInput(path, config)
    assert str(info.value).startswith(f"{path}: ")


def test_pose_components_hold_until_set_again_and_travel_with_the_motion(tmp_path, config):
    clock = Clock()
    script = ScriptInput(write(tmp_path, """
        [[commands]]
        at = 0.0
        z = 25.0            # standing raised

        [[commands]]
        at = 1.0
        speed = 60.0        # walks on raised
        pitch = -0.05

        [[commands]]
        at = 2.0
        z = 0.0             # lowered again, pitch held, still walking

        [[commands]]
        at = 3.0
        spin = 0.3
        x = 10.0
        action = "hold"
    """), config, clock=clock)
    command = script.poll()
    assert command.is_stop and command.pose == BodyPose(z=25.0)
    clock.t += 1.0
    command = script.poll()
    assert command.speed == 60.0 and command.pose == BodyPose(z=25.0, pitch=-0.05)
    clock.t += 1.0
    command = script.poll()
    assert command.speed == 60.0 and command.pose == BodyPose(pitch=-0.05)
    clock.t += 1.0
    command = script.poll()
    assert command.twist == (0.0, 0.3) and command.pose == BodyPose(x=10.0, pitch=-0.05)
    assert script.pop_events() == [Request.HOLD]


def test_limits_are_checked_only_with_a_config(tmp_path):
    path = write(tmp_path, """
        [[commands]]
        at = 0
        speed = 500
    """)
    (entry,) = load_script(path)
    assert entry.command == Command(speed=500.0)


def test_missing_file_is_a_config_error(tmp_path, config):
    with pytest.raises(ConfigError, match=r"nope\.toml: cannot read"):
        ScriptInput(tmp_path / "nope.toml", config)


def test_open_input_specs(tmp_path, config):
    path = write(tmp_path, VALID)
    clock = Clock()
    script = open_input(f"script:{path}", config, clock=clock)
    assert isinstance(script, ScriptInput)
    assert script.poll().is_stop
    clock.t += 1.0
    assert script.poll() == Command(speed=80.0)
    none = open_input("none", config)
    assert isinstance(none, NullInput) and isinstance(none, InputSource)
    assert none.poll().is_stop and none.pop_events() == [] and none.connected
    none.close()
    with pytest.raises(InputError, match=r"unknown input 'joystick'.*gamepad, keyboard, script:FILE, none"):
        open_input("joystick", config)
    with pytest.raises(InputError, match=r"needs a file name"):
        open_input("script:", config)
    with pytest.raises(ConfigError, match=r"missing\.toml"):
        open_input(f"script:{tmp_path / 'missing.toml'}", config)


def test_a_gait_holds_until_the_next_entry_with_a_gait(tmp_path, config):
    clock = Clock()
    script = ScriptInput(write(tmp_path, """
        [[commands]]
        at = 0.0
        speed = 60.0

        [[commands]]
        at = 1.0
        gait = "wave"

        [[commands]]
        at = 2.0
        speed = 20.0
        radius = 500.0

        [[commands]]
        at = 3.0
        gait = "tripod"
        speed = 0.0
    """), config, clock=clock)
    seen = []
    for t in (50.0, 51.0, 52.0, 53.0):
        clock.t = t
        seen.append(script.poll())
    assert seen == [Command(60.0), Command(60.0, gait="wave"), Command(20.0, 500.0, gait="wave"),
                    Command(gait="tripod")]


@pytest.mark.parametrize(("gait", "pattern"), [
    ('"trot"', r"commands\[0\].gait: must be one of 'tripod', 'tetrapod', 'ripple', 'wave', got 'trot'"),
    ("3", r"commands\[0\].gait: must be a string, got 3"),
])
def test_a_bad_gait_names_the_entry(tmp_path, config, gait, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_script(write(tmp_path, f"[[commands]]\nat = 0.0\ngait = {gait}\n"), config)


def test_scripts_are_checked_by_the_robot_descriptions_reader(tmp_path, config):
    # The same TomlReader: a misspelt key gets the same suggestion as in robot.toml, with the entry's line.
    path = write(tmp_path, """
        [[commands]]
        at = 0
        sped = 50
    """)
    with pytest.raises(ConfigError, match=r"commands\[0\]\.sped: unknown key; did you mean 'speed'\? \(entry at line 2\)"):
        ScriptInput(path, config)
    path = write(tmp_path, """
        [[commands]]
        speed = 50
    """)
    with pytest.raises(ConfigError, match=r"commands\[0\]\.at: missing key \(when this entry starts, in seconds\)"):
        ScriptInput(path, config)
