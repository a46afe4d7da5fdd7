"""`KeyboardInput`: raw keys from the controlling terminal (ssh)."""

from __future__ import annotations

import dataclasses
import logging
import os
import sys
import termios
import time
from typing import IO, ClassVar

from hexapod.config import RobotConfig
from hexapod.control.state import Request
from hexapod.gait import Command
from hexapod.inputs.base import Clock, InputError
from hexapod.inputs.terminal import ESCAPE_TIMEOUT, RawTerminal
from hexapod.model.body_pose import BodyPose

# -- keyboard ---------------------------------------------------------------------

_ACTIONS = {
    "up": "up", "w": "up", "down": "down", "s": "down", "left": "left", "a": "left", "right": "right", "d": "right",
    "q": "spin-left", "e": "spin-right", " ": "stop", "x": "toggle-stand", "enter": "toggle-stand",
    "g": "next-gait",
    "r": "raise", "f": "lower", "i": "shift-forward", "k": "shift-back", "j": "shift-left", "l": "shift-right",
    "y": "nose-up", "h": "nose-down", "u": "roll-left", "o": "roll-right", "n": "yaw-left", "m": "yaw-right",
    "c": "centre",
}
"""Key (`KeyDecoder` name, letters in lower case) → action."""
_POSE_KEYS = {
    "raise": ("z", 1), "lower": ("z", -1), "shift-forward": ("y", 1), "shift-back": ("y", -1),
    "shift-left": ("x", -1), "shift-right": ("x", 1), "nose-up": ("pitch", 1), "nose-down": ("pitch", -1),
    "roll-left": ("roll", -1), "roll-right": ("roll", 1), "yaw-left": ("yaw", 1), "yaw-right": ("yaw", -1),
}
"""Pose action → (component, direction): each press moves that component one step (`KeyboardInput.POSE_STEPS`)."""


class KeyboardInput:
    """Keys from a terminal, in cbreak mode without echo, read without blocking.

    Keys (letters in either case):

    ========================  ==========================================================
    ↑ / w, ↓ / s              speed one step up / down; a step is max_speed / SPEED_STEPS
                              (20 % of gait.max_speed), from −max_speed to +max_speed
    ← / a, → / d              curvature one step left / right; a step is
                              1 / (TURN_STEPS · gamepad.min_radius), so with
                              min_radius = 150 mm the arcs are 450, 225 and 150 mm
    q / e                     spin in place counter-clockwise / clockwise, one step of
                              max_spin / SPIN_STEPS each press (25 % of gait.max_spin)
    space                     stop (speed, turn and spin back to zero; the pose holds)
    r / f                     body pose: raise / lower the body one step (max_height / 4)
    i / k, j / l              body pose: shift forward / back, left / right one step
                              (max_shift / 4)
    y / h                     body pose: pitch nose up / down one step (max_tilt / 3)
    u / o                     body pose: roll the left / right side down one step
                              (max_tilt / 3)
    n / m                     body pose: yaw left / right one step (max_yaw / 4)
    c                         body pose back to neutral (the robot moves it there at
                              the [pose] rate limits)
    g                         next gait of the robot's gait table (tripod → tetrapod →
                              ripple → wave → the description's own → tripod …)
    Enter / x                 `Request.TOGGLE_STAND` (stand up / sit down)
    Ctrl-C / Ctrl-D           `Request.QUIT`, and stop
    ========================  ==========================================================

    With the [pose] defaults a step is 10 mm of shift or height, 5° of tilt
    or yaw; each component stops at its [pose] limit. The pose is held while
    standing, carried into walking (the robot halves the limits while it
    walks), and kept through a stop, a timeout and a lost terminal.

    Walking keys cancel a spin and spin keys cancel walking (speed and turn back
    to zero): the robot either walks on an arc or turns in place. Turning with
    zero speed only preselects the arc. The command is latched: it holds until
    the next key; if ``timeout`` (s) is given, no key for that long while moving
    stops the robot (for a link that may hang).

    The terminal is in raw mode (`RawTerminal`), so Ctrl-C arrives as a key and
    becomes `Request.QUIT` at a tick boundary instead of a KeyboardInterrupt
    in the middle of a servo update (Ctrl-Z and Ctrl-\\ do nothing either: a
    suspended controller would leave the servos holding). The terminal is
    restored by `close()`, by leaving a ``with`` block (also on an exception)
    and at interpreter exit (atexit); the daemon's SIGTERM handler must call `close()`.
    EOF on the terminal (the session went away) makes ``connected`` False and
    the command a stop.
    """

    SPEED_STEPS = 5
    TURN_STEPS = 3
    SPIN_STEPS = 4
    # Key presses from neutral to each pose component's [pose] limit.
    POSE_STEPS: ClassVar[dict[str, int]] = {"x": 4, "y": 4, "z": 4, "roll": 3, "pitch": 3, "yaw": 4}
    ESCAPE_WAIT = ESCAPE_TIMEOUT  # s to wait for the rest of an escape sequence before dropping it

    def __init__(self, config: RobotConfig, stdin_fd: int | IO | None = None, *, clock: Clock = time.monotonic,
                 timeout: float | None = None) -> None:
        if stdin_fd is None:
            if sys.stdin is None:
                raise InputError("--input keyboard needs a terminal on stdin, but there is no stdin")
            stdin_fd = sys.stdin
        fd = stdin_fd if isinstance(stdin_fd, int) else stdin_fd.fileno()
        if not os.isatty(fd):
            raise InputError("--input keyboard needs a terminal on stdin (log in with ssh -t, or run it in a "
                             "terminal); stdin is not a TTY. For unattended runs use --input script:FILE.")
        if timeout is not None and not timeout > 0:
            raise ValueError(f"timeout must be a positive number of seconds or None, got {timeout!r}")
        self._fd = fd
        self._clock = clock
        self._timeout = timeout
        self._max_speed = config.gait.max_speed
        self._max_spin = config.gait.max_spin
        self._min_radius = config.gamepad.min_radius
        self._gaits = list(config.gaits)
        self._gait_index = self._gaits.index(config.gait.gait)
        self._gait: str | None = None  # None until g is first pressed: the robot keeps its own gait
        p = config.pose
        self._pose_limits = {"x": p.max_shift, "y": p.max_shift, "z": p.max_height, "roll": p.max_tilt,
                             "pitch": p.max_tilt, "yaw": p.max_yaw}
        self._pose_levels = dict.fromkeys(self._pose_limits, 0)
        self._pose = BodyPose()
        self._log = logging.getLogger(__name__)
        self._speed = 0  # levels, see the class docstring
        self._turn = 0
        self._spin = 0
        self._events: list[Request] = []
        self._last_key = clock()
        self._eof = False
        self._closed = False
        self._terminal = RawTerminal(fd, clock=clock, escape_timeout=self.ESCAPE_WAIT)
        try:
            self._terminal.open()
        except termios.error as exc:
            raise InputError(f"--input keyboard: cannot set up the terminal: {exc}") from exc
        self._log.info("keyboard: ↑↓/ws speed, ←→/ad turn, q/e spin, space stop, g gait, Enter/x stand/sit, "
                       "Ctrl-C quit; pose: r/f height, i/k j/l shift, y/h pitch, u/o roll, n/m yaw, c centre")

    @property
    def connected(self) -> bool:
        return not self._eof and not self._closed

    @property
    def fd(self) -> int:
        return self._fd

    def poll(self) -> Command:
        """Read the keys typed since the last call and return the latched command."""
        if self._closed:
            return Command.stop(pose=self._pose)
        now = self._clock()
        before = self._command()
        self._read(now)
        command = self._command()
        if self._timeout is not None and not command.is_stop and now - self._last_key >= self._timeout:
            self._log.warning("keyboard: no key for %.1f s while moving; stopping", now - self._last_key)
            self._speed = self._turn = self._spin = 0
            command = Command.stop(pose=self._pose)
        if self._eof:
            command = Command.stop(pose=self._pose)
        if command != before:
            self._log.info("keyboard: %s", command.describe())
        return command

    def pop_events(self) -> list[Request]:
        if not self._closed:
            self._read(self._clock())
        events, self._events = self._events, []
        return events

    def close(self) -> None:
        """Restore the terminal (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._terminal.close()

    def __enter__(self) -> KeyboardInput:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _command(self) -> Command:
        command = self._motion()
        return command if self._gait is None else dataclasses.replace(command, gait=self._gait)

    def _motion(self) -> Command:
        pose = self._pose
        if self._spin:
            return Command.spin(self._spin / self.SPIN_STEPS * self._max_spin, pose=pose)
        if self._speed:
            speed = self._speed / self.SPEED_STEPS * self._max_speed
            if not self._turn:
                return Command(speed=speed, pose=pose)
            return Command(speed=speed, radius=self.TURN_STEPS * self._min_radius / self._turn, pose=pose)
        return Command.stop(pose=pose)

    def _read(self, now: float) -> None:
        if self._eof:
            return
        try:
            keys = self._terminal.keys()
        except EOFError:
            self._lose("end of input")
            return
        except (OSError, ValueError) as exc:  # EIO: the pty's other side closed; ValueError: a closed fd
            self._lose(f"the terminal is gone: {exc}")
            return
        for key in keys:
            self._key(key, now)

    def _lose(self, why: str) -> None:
        self._eof = True
        self._speed = self._turn = self._spin = 0
        self._log.warning("keyboard lost (%s); stopping", why)

    def _key(self, key: str, now: float) -> None:
        if key in ("ctrl-c", "ctrl-d"):
            self._speed = self._turn = self._spin = 0
            self._events.append(Request.QUIT)
            self._last_key = now
            return
        action = _ACTIONS.get(key.lower() if len(key) == 1 else key)
        if action is not None:
            self._action(action, now)

    def _action(self, key: str, now: float) -> None:
        self._last_key = now
        if key == "toggle-stand":
            self._events.append(Request.TOGGLE_STAND)
        elif key in _POSE_KEYS or key == "centre":
            self._pose_key(key)
        elif key == "next-gait":
            self._gait_index = (self._gait_index + 1) % len(self._gaits)
            self._gait = self._gaits[self._gait_index]
            self._log.info("keyboard: gait %s", self._gait)
        elif key == "stop":
            self._speed = self._turn = self._spin = 0
        elif key in ("up", "down"):
            self._spin = 0
            step = 1 if key == "up" else -1
            self._speed = max(-self.SPEED_STEPS, min(self.SPEED_STEPS, self._speed + step))
        elif key in ("left", "right"):
            self._spin = 0
            step = 1 if key == "left" else -1
            self._turn = max(-self.TURN_STEPS, min(self.TURN_STEPS, self._turn + step))
        elif key in ("spin-left", "spin-right"):
            self._speed = self._turn = 0
            step = 1 if key == "spin-left" else -1
            self._spin = max(-self.SPIN_STEPS, min(self.SPIN_STEPS, self._spin + step))

    def _pose_key(self, key: str) -> None:
        if key == "centre":
            self._pose_levels = dict.fromkeys(self._pose_levels, 0)
        else:
            axis, step = _POSE_KEYS[key]
            n = self.POSE_STEPS[axis]
            self._pose_levels[axis] = max(-n, min(n, self._pose_levels[axis] + step))
        self._pose = BodyPose(**{axis: level / self.POSE_STEPS[axis] * self._pose_limits[axis]
                                 for axis, level in self._pose_levels.items()})
