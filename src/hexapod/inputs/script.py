"""`ScriptInput`: a timeline of commands in TOML."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from hexapod.config import ConfigError, RobotConfig, TomlReader, read_toml, setting
from hexapod.control.state import Request
from hexapod.gait import GAITS, Command
from hexapod.inputs.base import EVENTS, Clock
from hexapod.model.body_pose import POSE_AXES, BodyPose

# -- script -----------------------------------------------------------------------


@dataclass(frozen=True)
class ScriptEntry:
    """One [[commands]] entry: from ``at`` (s) on, ``command`` (None: unchanged), plus an optional request."""

    at: float
    command: Command | None
    action: Request | None
    line: int
    gait: str | None = None
    pose: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class _EntryKeys:
    """The keys of one [[commands]] entry, each checked on its own by `TomlReader`."""

    at: float = setting(doc="when this entry starts, in seconds", nonnegative=True)
    speed: float | None = setting(None, "mm/s, negative: backwards; 0 = stop")
    radius: float | None = setting(None, "mm, + turns left")
    spin: float | None = setting(None, "rad/s in place, + counter-clockwise")
    gait: str | None = setting(None, "from now on walk this gait (a name of the robot's gait table)")
    x: float | None = setting(None, "body pose, mm, + shifts the body right")
    y: float | None = setting(None, "body pose, mm, + shifts the body forward")
    z: float | None = setting(None, "body pose, mm, + raises the body")
    roll: float | None = setting(None, "body pose, rad, + lowers the right side")
    pitch: float | None = setting(None, "body pose, rad, + raises the nose")
    yaw: float | None = setting(None, "body pose, rad, + turns the body counter-clockwise")
    action: str | None = setting(None, "a request", choices=EVENTS)


_HEADER = re.compile(r"^\s*\[\[\s*commands\s*\]\]")


def load_script(path: str | os.PathLike, config: RobotConfig | None = None) -> list[ScriptEntry]:
    """Read and validate a command timeline (see `ScriptInput`); errors raise ConfigError.

    With a config, speeds and spin rates are checked against gait.max_speed / max_spin, gait names
    against its gait table (without one, against the built-in gaits), and the pose components
    against the [pose] limits (max_shift, max_height, max_tilt, max_yaw).
    """
    path = Path(path)
    text, data = read_toml(path, "the command script")
    lines = [n for n, line in enumerate(text.splitlines(), start=1) if _HEADER.match(line)]
    rd = TomlReader(str(path))
    rd.unknown(data, ("commands", "description"), "")
    if "description" in data:
        rd.value(data["description"], str, "description", {})
    tables = rd.tables(data, "commands", "add [[commands]] entries with at = seconds and speed/radius or spin")
    entries: list[ScriptEntry] = []
    previous = 0.0
    for index, table in enumerate(tables):
        line = lines[index] if index < len(lines) else 0
        try:
            keys = rd.dataclass(_EntryKeys, table, f"commands[{index}]")
            command, pose = _check_entry(rd, keys, f"commands[{index}]", previous, config)
        except ConfigError as exc:
            raise ConfigError(f"{exc} (entry at line {line})" if line else str(exc)) from None
        previous = keys.at
        entries.append(ScriptEntry(at=keys.at, command=command,
                                   action=None if keys.action is None else Request(keys.action), line=line,
                                   gait=keys.gait, pose=pose))
    return entries


def _check_entry(rd: TomlReader, keys: _EntryKeys, name: str, previous: float,
                 config: RobotConfig | None) -> tuple[Command | None, tuple[tuple[str, float], ...]]:
    """Every check that relates an entry's keys to each other, to the previous entry and to the robot;
    returns the entry's motion (None: it has none) and the pose components it sets."""
    if keys.at < previous:
        raise rd.error(f"{name}.at", f"{keys.at} s is before the previous entry's {previous} s: times must not "
                       "decrease")
    if keys.speed is not None and keys.spin is not None:
        raise rd.error(f"{name}.spin", "an entry has either speed (with an optional radius) or spin, not both")
    if keys.radius is not None and keys.speed is None:
        raise rd.error(f"{name}.radius", "needs a speed (mm/s) in the same entry")
    command: Command | None = None
    if keys.speed is not None:
        if config is not None and abs(keys.speed) > config.gait.max_speed:
            raise rd.error(f"{name}.speed", f"{keys.speed} mm/s exceeds gait.max_speed = {config.gait.max_speed} "
                           f"mm/s of {config.path}")
        if keys.radius == 0:
            raise rd.error(f"{name}.radius", "0 is turning in place: use spin = rad/s instead")
        radius = math.inf if keys.radius is None else keys.radius
        try:
            command = Command(speed=keys.speed, radius=radius) if keys.speed else Command.stop()
        except ValueError as exc:  # a yaw rate speed/radius that overflows
            raise rd.error(f"{name}.radius", str(exc)) from None
    elif keys.spin is not None:
        if config is not None and abs(keys.spin) > config.gait.max_spin:
            raise rd.error(f"{name}.spin", f"{keys.spin} rad/s exceeds gait.max_spin = {config.gait.max_spin} "
                           f"rad/s of {config.path}")
        command = Command.spin(keys.spin) if keys.spin else Command.stop()
    if keys.gait is not None:
        known = config.gaits if config is not None else GAITS
        if keys.gait not in known:
            raise rd.error(f"{name}.gait", f"must be one of {', '.join(map(repr, known))}, got {keys.gait!r}")
    pose = tuple((axis, getattr(keys, axis)) for axis in POSE_AXES if getattr(keys, axis) is not None)
    if config is not None:
        for axis, value in pose:
            limit, key, unit = _pose_limit(config, axis)
            if abs(value) > limit:
                raise rd.error(f"{name}.{axis}", f"{value} {unit} exceeds ±pose.{key} = {limit:.4g} {unit} of "
                               f"{config.path}")
    if command is None and keys.action is None and keys.gait is None and not pose:
        raise rd.error(name, "does nothing: give speed (and radius), spin, gait, a pose (x, y, z, roll, pitch, yaw) "
                       "or action")
    return command, pose


def _pose_limit(config: RobotConfig, axis: str) -> tuple[float, str, str]:
    """(limit, [pose] key, unit) of one pose component."""
    key = {"x": "max_shift", "y": "max_shift", "z": "max_height", "roll": "max_tilt", "pitch": "max_tilt",
           "yaw": "max_yaw"}[axis]
    return getattr(config.pose, key), key, "mm" if axis in ("x", "y", "z") else "rad"


class ScriptInput:
    """A timeline of commands read from TOML, for demos, the simulation and tests.

    The file is an array of tables::

        [[commands]]
        at = 0.0            # s from the start of the script
        speed = 80.0        # mm/s (negative: backwards); 0 = stop
        radius = 500.0      # mm, optional (default straight); + turns left

        [[commands]]
        at = 6.0
        spin = 0.4          # rad/s in place, + counter-clockwise

        [[commands]]
        at = 9.0
        gait = "wave"       # from now on walk this gait (a name of the robot's gait table)

        [[commands]]
        at = 9.0
        z = -20.0           # body pose (optional, any of): x, y, z in mm (x + right,
        pitch = 0.087       # y + forward, z + up), roll, pitch, yaw in rad (roll + =
                            # right side down, pitch + = nose up, yaw + = left)

        [[commands]]
        at = 12.0
        action = "sit"      # optional request: "stand", "sit", "toggle-stand", "hold" or "quit"

    Each entry's motion holds until the next entry with a motion, and a gait
    until the next entry with a gait (before the first, the robot keeps its
    [gait] gait); each pose component until an entry sets it again (all start
    at 0: the pose travels with whatever motion holds, and the controller moves
    the body there within the [pose] limits, a component beyond them is an
    error); the last one
    holds until the end of the run; before the first, the command is a stop. An
    entry may combine a motion with an action. ``at`` must be ≥ 0 and not
    decrease; unknown keys, speed and spin together, radius without speed, and
    non-finite numbers are errors (ConfigError naming the file and the entry).

    Time base: the script's time 0 is the first `poll()` / `pop_events()` or an
    explicit `start()`, read from ``clock`` (pass the simulated time to run in
    lockstep with the simulation; it must not go backwards).
    """

    TOLERANCE = 1e-9  # s: an entry at 2.0 fires on a tick whose summed time reads 1.9999999999

    def __init__(self, path: str | os.PathLike, config: RobotConfig | None = None, *,
                 clock: Clock = time.monotonic) -> None:
        self.path = Path(path)
        self.entries = load_script(path, config)
        self._clock = clock
        self._t0: float | None = None
        self._next = 0
        self._motion = Command.stop()
        self._pose = BodyPose()
        self._command = Command.stop()
        self._gait: str | None = None
        self._events: list[Request] = []
        self._closed = False

    @property
    def duration(self) -> float:
        """s, time of the last entry."""
        return self.entries[-1].at

    @property
    def elapsed(self) -> float:
        """s since the script started (0 before it has)."""
        return 0.0 if self._t0 is None else self._clock() - self._t0

    @property
    def finished(self) -> bool:
        """True once every entry has been applied."""
        return self._next >= len(self.entries)

    @property
    def connected(self) -> bool:
        return not self._closed

    def start(self) -> None:
        """Set the script's time 0 to now (otherwise the first poll does)."""
        self._t0 = self._clock()
        self._next = 0
        self._motion = Command.stop()
        self._pose = BodyPose()
        self._command = Command.stop()
        self._gait = None
        self._events.clear()

    def poll(self) -> Command:
        if self._closed:
            return Command.stop()
        self._advance()
        return self._command if self._gait is None else dataclasses.replace(self._command, gait=self._gait)

    def pop_events(self) -> list[Request]:
        if not self._closed:
            self._advance()
        events, self._events = self._events, []
        return events

    def close(self) -> None:
        self._closed = True

    def _advance(self) -> None:
        if self._t0 is None:
            self.start()
        t = self._clock() - self._t0  # type: ignore[operator]
        while self._next < len(self.entries) and self.entries[self._next].at <= t + self.TOLERANCE:
            entry = self.entries[self._next]
            if entry.command is not None:
                self._motion = entry.command
            if entry.pose:
                self._pose = self._pose.replace(**dict(entry.pose))
            if entry.command is not None or entry.pose:
                self._command = self._motion.with_pose(self._pose)
            if entry.gait is not None:
                self._gait = entry.gait
            if entry.action is not None:
                self._events.append(entry.action)
            self._next += 1


