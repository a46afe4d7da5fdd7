"""`ScriptInput`: a timeline of commands in TOML."""

from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from hexapod.config import ConfigError, RobotConfig, read_toml
from hexapod.control.state import Request
from hexapod.gait import Command
from hexapod.inputs.base import EVENTS, Clock

# -- script -----------------------------------------------------------------------


@dataclass(frozen=True)
class ScriptEntry:
    """One [[commands]] entry: from ``at`` (s) on, ``command`` (None: unchanged), plus an optional request."""

    at: float
    command: Command | None
    action: Request | None
    line: int


_ENTRY_KEYS = ("at", "speed", "radius", "spin", "action")
_HEADER = re.compile(r"^\s*\[\[\s*commands\s*\]\]")


def load_script(path: str | os.PathLike, config: RobotConfig | None = None) -> list[ScriptEntry]:
    """Read and validate a command timeline (see `ScriptInput`); errors raise ConfigError.

    With a config, speeds and spin rates are checked against gait.max_speed / max_spin.
    """
    path = Path(path)
    file = str(path)
    text, data = read_toml(path, "the command script")
    lines = [n for n, line in enumerate(text.splitlines(), start=1) if _HEADER.match(line)]

    def error(key: str, what: str, index: int | None = None) -> ConfigError:
        where = f" (entry at line {lines[index]})" if index is not None and index < len(lines) else ""
        return ConfigError(f"{file}: {key}: {what}{where}")

    for key in data:
        if key not in ("commands", "description"):
            raise error(key, "unknown key; a script has [[commands]] entries and an optional description")
    if "description" in data and not isinstance(data["description"], str):
        raise error("description", "must be a string")
    raw = data.get("commands")
    if raw is None:
        raise error("commands", "missing: add [[commands]] entries with at = seconds and speed/radius or spin")
    if not isinstance(raw, list) or not raw or not all(isinstance(e, dict) for e in raw):
        raise error("commands", "must be a non-empty array of tables ([[commands]] … )")

    def number(entry: dict, key: str, index: int) -> float:
        value = entry[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise error(f"commands[{index}].{key}", f"must be a number, got {value!r}", index)
        if not math.isfinite(value):
            raise error(f"commands[{index}].{key}", f"must be finite, got {value!r}", index)
        return float(value)

    entries: list[ScriptEntry] = []
    previous = 0.0
    for index, entry in enumerate(raw):
        name = f"commands[{index}]"
        for key in entry:
            if key not in _ENTRY_KEYS:
                raise error(f"{name}.{key}", f"unknown key; known keys: {', '.join(_ENTRY_KEYS)}", index)
        if "at" not in entry:
            raise error(f"{name}.at", "missing: when this entry starts, in seconds", index)
        at = number(entry, "at", index)
        if at < 0:
            raise error(f"{name}.at", f"must not be negative, got {at}", index)
        if at < previous:
            raise error(f"{name}.at", f"{at} s is before the previous entry's {previous} s: times must not "
                        "decrease", index)
        previous = at
        if "speed" in entry and "spin" in entry:
            raise error(f"{name}.spin", "an entry has either speed (with an optional radius) or spin, not both",
                        index)
        if "radius" in entry and "speed" not in entry:
            raise error(f"{name}.radius", "needs a speed (mm/s) in the same entry", index)
        command: Command | None = None
        if "speed" in entry:
            speed = number(entry, "speed", index)
            if config is not None and abs(speed) > config.gait.max_speed:
                raise error(f"{name}.speed", f"{speed} mm/s exceeds gait.max_speed = {config.gait.max_speed} "
                            f"mm/s of {config.path}", index)
            radius = math.inf
            if "radius" in entry:
                radius = number(entry, "radius", index)
                if radius == 0:
                    raise error(f"{name}.radius", "0 is turning in place: use spin = rad/s instead", index)
            command = Command(speed=speed, radius=radius) if speed else Command.stop()
        elif "spin" in entry:
            rate = number(entry, "spin", index)
            if config is not None and abs(rate) > config.gait.max_spin:
                raise error(f"{name}.spin", f"{rate} rad/s exceeds gait.max_spin = {config.gait.max_spin} "
                            f"rad/s of {config.path}", index)
            command = Command.spin(rate) if rate else Command.stop()
        action = entry.get("action")
        if action is not None and action not in EVENTS:
            raise error(f"{name}.action", f"must be one of {', '.join(map(repr, EVENTS))}, got {action!r}", index)
        if command is None and action is None:
            raise error(name, "does nothing: give speed (and radius), spin or action", index)
        entries.append(ScriptEntry(at=at, command=command, action=None if action is None else Request(action),
                                   line=lines[index] if index < len(lines) else 0))
    return entries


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
        at = 12.0
        action = "sit"      # optional request: "stand", "sit", "toggle-stand", "hold" or "quit"

    Each entry's motion holds until the next entry with a motion; the last one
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
        self._command = Command.stop()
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
        self._command = Command.stop()
        self._events.clear()

    def poll(self) -> Command:
        if self._closed:
            return Command.stop()
        self._advance()
        return self._command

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
                self._command = entry.command
            if entry.action is not None:
                self._events.append(entry.action)
            self._next += 1


