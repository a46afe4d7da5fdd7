"""`CalibrationTUI`: the plain-ANSI full-screen front end of a `CalibrationSession` (works over ssh).

Keys come from the inputs layer's `RawTerminal` (the keyboard input reads the
same way); `Terminal` adds the screen: the alternate screen, the cursor
hidden, SIGTERM/SIGHUP turned into an exception so every exit path restores
the user's terminal.

Units: servo angles α and joint angles on the screen in degrees, pulse widths µs,
oscillator and PWM frequencies Hz, counts of the PCA9685's 4096-count frame.
"""

from __future__ import annotations

import contextlib
import math
import re
import signal
import time
from collections.abc import Callable
from typing import IO, Any

from hexapod.app.calibrate.session import CalibrationSession
from hexapod.config import JOINT_NAMES, ConfigError
from hexapod.inputs.terminal import RawTerminal
from hexapod.model.calibration import REFERENCE_DESCRIPTION, CalibrationError
from hexapod.pca9685 import HardwareError
from hexapod.robot import POSE_NAMES
from hexapod.sim import Simulation

__all__ = ["BINDINGS", "HELP", "CalibrationTUI", "Hangup", "Terminal", "parse_measurement"]

_MEASUREMENT = re.compile(r"^\s*([0-9]+(?:[.,][0-9]*)?|[.,][0-9]+)\s*(us|µs|μs|hz|khz|ms)?\s*$", re.IGNORECASE)


def parse_measurement(text: str) -> tuple[str, float]:
    """A measurement typed by the user: ("pulse", µs) or ("frequency", Hz).

    "1523", "1523us", "1.523ms" are pulse widths; "50.6Hz", "0.0506kHz" frame rates.
    """
    match = _MEASUREMENT.match(text)
    if not match:
        raise CalibrationError(f"not a measurement: {text!r} (e.g. 1523 for µs, or 50.6Hz)")
    value = float(match.group(1).replace(",", "."))
    unit = (match.group(2) or "us").lower()
    if unit in ("hz", "khz"):
        return "frequency", value * (1e3 if unit == "khz" else 1.0)
    return "pulse", value * (1e3 if unit == "ms" else 1.0)



class Hangup(Exception):
    """SIGTERM or SIGHUP arrived while the calibration screen was up."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Terminal:
    """Raw key input (`RawTerminal`: no echo, no line editing, no signals from keys) and full-screen ANSI output.

    A context manager: the terminal settings and the main screen are restored
    on every exit path (exceptions, SIGTERM/SIGHUP turned into `Hangup`).
    Keys come back as single characters or names (`KeyDecoder`): up down
    left right pgup pgdn home end tab btab enter esc backspace delete, and "ctrl-c".
    """

    def __init__(self, fd_in: int, out: IO[str]) -> None:
        self.fd = fd_in
        self.out = out
        self._keys = RawTerminal(fd_in)
        self._open = False
        self._previous_handlers: dict[int, Any] = {}

    def __enter__(self) -> Terminal:
        self._keys.open()
        self._open = True
        for sig in (signal.SIGTERM, signal.SIGHUP):
            self._previous_handlers[sig] = signal.signal(sig, self._on_signal)
        self._write("\x1b[?1049h\x1b[?25l")  # alternate screen, cursor hidden
        return self

    def __exit__(self, *exc: object) -> None:
        self.restore()

    def restore(self) -> None:
        """Back to the user's terminal settings and screen (idempotent; survives a terminal that is gone)."""
        if self._open:
            self._write("\x1b[?25h\x1b[?1049l")
            self._keys.close()
            self._open = False
        for sig, handler in self._previous_handlers.items():
            signal.signal(sig, handler)
        self._previous_handlers.clear()

    @staticmethod
    def _on_signal(signum: int, frame: Any) -> None:
        raise Hangup(signum)

    def _write(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.out.write(text)
            self.out.flush()

    def draw(self, lines: list[str]) -> None:
        """Redraw the whole screen."""
        self._write("\x1b[H\x1b[2J" + "\r\n".join(lines) + "\r\n")

    def read_key(self, timeout: float | None = None) -> str | None:
        """The next key, or None when `timeout` (s) passes without one; EOFError when the terminal closed."""
        return self._keys.read_key(timeout)


# -- the screen and the key bindings ----------------------------------------------------------------------------

HELP = (
    "Tab/→/n next  Shift-Tab/←/p prev  1-6 leg  c f t joint  ↑↓ or +- ±1°  PgUp/PgDn or ] [ ±5°",
    "a angle  g go to reference  z SET REFERENCE  d flip direction  m/x min/max = now  l limits on/off",
    "o trim board oscillator  P pose all  r release  R release all  u undo servo  s save  q quit",
)

BINDINGS: dict[str, str] = {
    "tab": "next", "right": "next", "n": "next", "btab": "prev", "left": "prev", "p": "prev",
    "c": "coxa", "f": "femur", "t": "tibia",
    "up": "+1", "+": "+1", "=": "+1", "down": "-1", "-": "-1",
    "pgup": "+5", "]": "+5", "pgdn": "-5", "[": "-5",
    "a": "angle", "g": "engage", "z": "reference", "d": "flip", "m": "min", "x": "max", "l": "limits",
    "o": "trim", "P": "pose", "r": "release", "R": "release-all", "u": "revert", "s": "save",
    "q": "quit", "ctrl-c": "quit", "ctrl-d": "quit", "h": "help", "?": "help",
}
"""Key → action of the calibration screen (1–6 select the leg)."""


def _fmt(value: float | None, spec: str, none: str = "—") -> str:
    return none if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


class CalibrationTUI:
    """The full-screen terminal front end of a `CalibrationSession`.

    `idle(seconds)` is called about every `idle_interval` s while waiting for
    keys (the simulation advances its physics there); the screen is then
    redrawn every REDRAW_INTERVAL s. Without `idle` it is redrawn once per key.
    With a `simulation`, the screen shows its joint angles too.
    """

    REDRAW_INTERVAL = 0.25

    def __init__(self, session: CalibrationSession, terminal: Terminal, *, idle: Callable[[float], None] | None = None,
                 idle_interval: float = 0.05, simulation: Simulation | None = None) -> None:
        self.session = session
        self.simulation = simulation
        self.term = terminal
        self.message = ("Every servo is released. Moving one drives it, first to its reference angle. "
                        "Body on a stand, legs free.")
        self.show_help = True
        self.prompt_text: str | None = None
        self.prompt_value = ""
        self.idle = idle
        self.idle_interval = idle_interval
        self._last_idle = time.monotonic()
        self._last_draw = -math.inf

    # -- drawing ------------------------------------------------------------------------------------------------
    def lines(self) -> list[str]:
        s = self.session
        st = s.status()
        cal = st.calibration
        dirty = "  * UNSAVED CHANGES" if s.dirty else "  (saved)" if s.last_save else ""
        out = [f"hexapod calibrate  {s.path}{dirty}", ""]
        state = "DRIVEN" if st.driven else "released"
        out.append(f"servo {st.number:2d}/18  leg {st.leg_index + 1} {st.leg}  {st.joint_name} (q{st.joint + 1})  "
                   f"board {st.board} 0x{st.address:02X} channel {st.channel}  {state}")
        limits = "enforced" if s.enforce_limits else "OFF"
        out.append(f"  servo angle  {_fmt(st.alpha, '7.1f')}°   limits [{cal.min:g}, {cal.max:g}]° ({limits})")
        out.append(f"  joint angle  {_fmt(st.q_deg, '7.1f')}°   reference {st.q_ref_deg:g}° "
                   f"({REFERENCE_DESCRIPTION[st.joint]}) = servo {s.reference_alpha():.1f}°")
        counts = st.counts if st.counts >= 0 else None
        out.append(f"  output  counts {_fmt(counts, 'd', 'OFF')}  pulse {_fmt(st.pulse_us, '.1f')} µs   board "
                   f"{st.board}: {st.oscillator_hz / 1e6:.4f} MHz, prescale {st.prescale}, {st.frequency:.2f} Hz")
        if s.emulator is not None:
            out.append(f"  emulator counts {_fmt(st.bus_counts, 'd', 'OFF')}  pulse {_fmt(st.bus_pulse_us, '.1f')} µs"
                       "   (decoded from the bus emulator's registers)")
        sim = self.simulation
        if sim is not None:
            out.append(f"  simulated joint {math.degrees(sim.joint_angles[st.leg_index, st.joint]):7.1f}°   (MuJoCo, "
                       f"t = {sim.clock():.1f} s)")
        mark = "  *changed" if st.changed else ""
        out.append(f"  calibration  offset {cal.offset:g}°  direction {cal.direction:+d}  min {cal.min:g}°  "
                   f"max {cal.max:g}°{mark}")
        out.append("  poses need  " + "  ".join(f"{k} {v:.1f}°" for k, v in st.pose_alphas.items()))
        out.append("")
        out.append(f"  {'leg':<15}" + "".join(f"{name:<21}" for name in JOINT_NAMES))
        for i, leg in enumerate(s.config.legs):
            cells = []
            for j in range(3):
                c = s.cal.servos[i][j]
                here = ">" if (i, j) == (s.leg, s.joint) else " "
                alpha = f"{s.alpha[i, j]:5.1f}" if s.driven(i, j) else "  off"
                cells.append(f"{here}{alpha} o{c.offset:<7g}{c.direction:+d}{'*' if s.changed(i, j) else ' '}   ")
            out.append(f"  {i + 1} {leg.name:<13}" + "".join(cells))
        out.append("")
        out.append(f"> {self.message}" if self.message else "")
        if self.prompt_text is not None:
            out.append(f"{self.prompt_text} {self.prompt_value}_")
        if self.show_help:
            out.extend(HELP)
        else:
            out.append("h help  s save  q quit")
        return out

    def draw(self) -> None:
        self.term.draw(self.lines())
        self._last_draw = time.monotonic()

    # -- input ----------------------------------------------------------------------------------------------------
    def _key(self) -> str:
        while True:
            if self.idle is None:
                key = self.term.read_key()
            else:
                key = self.term.read_key(self.idle_interval)
                now = time.monotonic()
                self.idle(now - self._last_idle)
                self._last_idle = now
                if key is None and now - self._last_draw >= self.REDRAW_INTERVAL:
                    self.draw()  # the simulated joints keep moving between keys
            if key is not None:
                return key

    def ask(self, text: str) -> str | None:
        """A one-line prompt: Enter accepts, Esc (or Ctrl-C) cancels (None)."""
        self.prompt_text, self.prompt_value = text, ""
        try:
            while True:
                self.draw()
                key = self._key()
                if key == "enter":
                    return self.prompt_value
                if key in ("esc", "ctrl-c"):
                    return None
                if key == "backspace":
                    self.prompt_value = self.prompt_value[:-1]
                elif len(key) == 1 and key.isprintable():
                    self.prompt_value += key
        finally:
            self.prompt_text = None

    def confirm(self, text: str) -> bool:
        answer = self.ask(f"{text} (y/n)")
        return answer is not None and answer.strip().lower() in ("y", "yes")

    def run(self) -> bool:
        """Handle keys until the user quits; True when it ended with everything saved."""
        while True:
            self.draw()
            key = self._key()
            try:
                if self.handle(key) == "quit":
                    return not self.session.dirty
            except (CalibrationError, ConfigError, HardwareError, ValueError, OSError) as exc:
                self.message = f"! {exc}"

    def handle(self, key: str) -> str | None:
        """Carry out one key; returns "quit" when the session should end."""
        s = self.session
        if len(key) == 1 and key in "123456":
            s.select(leg=int(key) - 1)
            self.message = ""
            return None
        action = BINDINGS.get(key)
        if action is None:
            self.message = f"key {key!r} does nothing here (h: help)"
            return None
        self.message = ""
        if action in ("next", "prev"):
            s.next(1 if action == "next" else -1)
        elif action in JOINT_NAMES:
            s.select(joint=JOINT_NAMES.index(action))
        elif action in ("+1", "-1", "+5", "-5"):
            self.message = s.jog(float(action))
        elif action == "angle":
            text = self.ask(f"servo angle for {s._name()} (deg):")
            if text:
                try:
                    value = float(text.replace(",", "."))
                except ValueError:
                    raise CalibrationError(f"not an angle: {text!r}") from None
                self.message = s.go_to(value)
        elif action == "engage":
            self.message = s.engage()
        elif action == "reference":
            self.message = s.set_reference()
        elif action == "flip":
            self.message = s.flip()
        elif action == "min":
            self.message = s.set_min()
        elif action == "max":
            self.message = s.set_max()
        elif action == "limits":
            self.message = s.toggle_limits()
        elif action == "trim":
            hint = s.measurement_hint()
            text = self.ask(f"{hint}. Measured width (µs) or frame rate (e.g. 50.6Hz):")
            if text:
                self.message = s.trim(*parse_measurement(text))
        elif action == "pose":
            text = self.ask(f"drive ALL servos to which pose ({', '.join(POSE_NAMES)})? They move at once:")
            if text:
                if text.strip() not in POSE_NAMES:
                    raise CalibrationError(f"unknown pose {text.strip()!r}; poses: {', '.join(POSE_NAMES)}")
                self.message = s.drive_pose(text.strip())
        elif action == "release":
            self.message = s.release()
        elif action == "release-all":
            self.message = s.release_all()
        elif action == "revert":
            self.message = s.revert()
        elif action == "save":
            if not s.dirty:
                self.message = "nothing to save"
            else:
                result = s.save()
                backup = f" (backup {result.backup.name})" if result.backup else ""
                self.message = f"saved {len(result.changed)} value(s) to {result.path}{backup}"
        elif action == "help":
            self.show_help = not self.show_help
        elif action == "quit":
            if not s.dirty or self.confirm("Unsaved changes: quit WITHOUT saving?"):
                return "quit"
            self.message = "not quitting; s saves"
        return None
