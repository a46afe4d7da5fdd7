"""`hexapod calibrate`: guided servo calibration in a terminal (works over ssh, no display needed).

Three layers, each usable on its own:

* the arithmetic — `reference_offset`, `flipped_offset`, `oscillator_from_pulse`,
  `oscillator_from_frequency`;
* `Calibration` (the editable numbers: per servo offset, direction, min, max;
  per board oscillator_hz) and `save_calibration` (writes them into the robot
  description with tomlkit, keeping every comment and the layout, after a
  backup, validated with `load_config` before the file is replaced);
* `CalibrationSession` (one selected servo, jogging, the calibration actions,
  over a `ServoArray` on any smbus2-like bus) and `CalibrationTUI`, the
  plain-ANSI terminal front end with termios raw input.

The reference pose (`pose_joint_angles(config, "zero")`): coxa perpendicular to
the body side (q1 = 0 on the right legs, 180° on the left), femur horizontal
(q2 = 0), tibia vertical (q3 = 90°). With the joint physically there at servo
angle α, the offset is  offset = α − direction·q_ref  (degrees), i.e.
α = offset + direction·q holds at the reference.

Safety: every servo starts released (all channels full OFF). A servo is driven
only once the user moves it; the first move sends it to its reference angle
under the current calibration (α_ref = offset + direction·q_ref, kept within
[min, max]), which for a fresh description is mid-travel. Calibrate with the
body on a stand, legs free. Quitting releases every servo.

Units: servo angles α and joint angles in the UI in degrees, pulse widths µs,
oscillator and PWM frequencies Hz, counts of the PCA9685's 4096-count frame.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os
import re
import select
import shutil
import signal
import sys
import tempfile
import termios
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from hexapod.app.backend import BusKind, open_backend
from hexapod.app.exitcode import ExitCode
from hexapod.config import (
    JOINT_NAMES,
    BoardConfig,
    ConfigError,
    JointConfig,
    RobotConfig,
    default_config_path,
    load_config,
)
from hexapod.drivers.servo import ServoArray
from hexapod.emulators import FakeBus
from hexapod.model.servo_mapping import joint_to_servo_degrees, servo_degrees_to_joint
from hexapod.pca9685 import COUNTS_PER_PERIOD, HardwareError, SMBusLike, actual_frequency, prescale_for
from hexapod.robot import POSE_NAMES, pose_joint_angles
from hexapod.sim import Simulation

__all__ = [
    "REFERENCE_DESCRIPTION",
    "Calibration",
    "CalibrationError",
    "CalibrationSession",
    "CalibrationTUI",
    "SaveResult",
    "ServoCalibration",
    "calibrate",
    "flipped_offset",
    "oscillator_from_frequency",
    "oscillator_from_pulse",
    "parse_measurement",
    "reference_offset",
    "save_calibration",
]

REFERENCE_DESCRIPTION = (
    "coxa perpendicular to the body side",
    "femur horizontal",
    "tibia vertical",
)
"""What the reference pose (q_ref) of each joint looks like, q1 coxa … q3 tibia."""

_OSC_LIMITS = (BoardConfig.__dataclass_fields__["oscillator_hz"].metadata["lo"],
               BoardConfig.__dataclass_fields__["oscillator_hz"].metadata["hi"])


class CalibrationError(ValueError):
    """A calibration action that cannot be done now; the message says why (shown in the UI)."""


# -- the arithmetic ------------------------------------------------------------------------------------


def reference_offset(alpha: float, direction: int, q_ref: float) -> float:
    """The offset (deg) that makes servo angle `alpha` (deg) the joint's reference angle `q_ref` (rad).

    offset = α − direction·degrees(q_ref), so that α = offset + direction·q holds at q = q_ref.
    """
    return float(alpha) - direction * math.degrees(q_ref)


def flipped_offset(offset: float, alpha_ref: float) -> float:
    """The offset (deg) after flipping a servo's direction while keeping its reference angle `alpha_ref`.

    With direction' = −direction, offset' = 2·α_ref − offset maps q_ref to the
    same servo angle as before, so a reference set with `z` survives a flip and
    the servo does not move; only the sense of every other angle is mirrored
    about the reference.
    """
    return 2.0 * float(alpha_ref) - float(offset)


def oscillator_from_pulse(counts: int, prescale: int, measured_us: float) -> float:
    """A board's real oscillator (Hz) from the width (µs) measured for a pulse of `counts` counts.

    The chip runs its frame at f = osc / (4096·(prescale + 1)) and a pulse of
    `counts` lasts counts / (4096·f) = counts·(prescale + 1) / osc seconds, so
    osc = counts·(prescale + 1)·10⁶ / measured_us. (Equivalently osc_old ·
    commanded/measured, where "commanded" is the width the counts stand for at
    osc_old — using the counts avoids their rounding error.)
    """
    if counts <= 0 or not measured_us > 0 or not math.isfinite(measured_us):
        raise CalibrationError(f"need a positive pulse ({counts} counts) and a positive measured width "
                               f"(got {measured_us!r} µs)")
    return counts * (prescale + 1) * 1e6 / measured_us


def oscillator_from_frequency(prescale: int, measured_hz: float) -> float:
    """A board's real oscillator (Hz) from its measured PWM frame rate (Hz): osc = f·4096·(prescale + 1)."""
    if not measured_hz > 0 or not math.isfinite(measured_hz):
        raise CalibrationError(f"the measured frequency must be positive, got {measured_hz!r} Hz")
    return measured_hz * COUNTS_PER_PERIOD * (prescale + 1)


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


# -- the editable numbers and saving them ------------------------------------------------------------------


@dataclass
class ServoCalibration:
    """One servo's calibration: offset (deg), direction (±1), min and max (deg)."""

    offset: float
    direction: int
    min: float
    max: float


@dataclass
class Calibration:
    """Every servo's calibration ([leg][joint], legs in config order) and every board's oscillator (Hz)."""

    servos: list[list[ServoCalibration]]
    oscillators: dict[str, float]

    @classmethod
    def from_config(cls, config: RobotConfig) -> Calibration:
        return cls([[ServoCalibration(j.offset, j.direction, j.min, j.max) for j in leg.joints] for leg in config.legs],
                   {name: board.oscillator_hz for name, board in config.boards.items()})

    def copy(self) -> Calibration:
        return copy.deepcopy(self)

    def joints(self, config: RobotConfig, leg: int) -> tuple[JointConfig, JointConfig, JointConfig]:
        """The leg's three JointConfig with these numbers (channels from `config`)."""
        return tuple(dataclasses.replace(joint, offset=s.offset, direction=s.direction, min=s.min, max=s.max)
                     for joint, s in zip(config.legs[leg].joints, self.servos[leg], strict=True))

    def apply(self, config: RobotConfig, *, full_travel: bool = False) -> RobotConfig:
        """`config` with these numbers; `full_travel` widens every servo's range to 0…travel_deg."""
        legs = []
        for leg in config.legs:
            joints = self.joints(config, leg.index)
            if full_travel:
                joints = tuple(dataclasses.replace(j, min=0.0, max=config.pwm.travel_deg) for j in joints)
            legs.append(dataclasses.replace(leg, joints=joints))
        boards = {name: dataclasses.replace(board, oscillator_hz=self.oscillators[name])
                  for name, board in config.boards.items()}
        return config.replace(legs=tuple(legs), boards=boards)

    def changes(self, config: RobotConfig, baseline: Calibration) -> list[tuple[tuple, float | int]]:
        """(TOML key path, new value) for every number that differs from `baseline`."""
        out: list[tuple[tuple, float | int]] = []
        for leg in config.legs:
            for j in range(3):
                now, was = self.servos[leg.index][j], baseline.servos[leg.index][j]
                for name in ("offset", "direction", "min", "max"):
                    if getattr(now, name) != getattr(was, name):
                        out.append((("legs", leg.name, "joints", j, name), getattr(now, name)))
        for name, hz in self.oscillators.items():
            if hz != baseline.oscillators[name]:
                out.append((("boards", name, "oscillator_hz"), hz))
        return out


def _key_text(key: tuple) -> str:
    text = ""
    for part in key:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


@dataclass(frozen=True)
class SaveResult:
    """What `save_calibration` did: the file written, its backup, and the keys changed."""

    path: Path
    backup: Path | None
    changed: tuple[str, ...]


def _toml_value(old: Any, key: tuple, value: float | int):
    import tomlkit

    if key[-1] == "direction":
        return tomlkit.item(int(value))
    if key[-1] == "oscillator_hz":
        hz = round(float(value))
        underscores = old is not None and "_" in old.as_string()
        return tomlkit.value(f"{hz:_}" if underscores else str(hz))
    return tomlkit.item(round(float(value), 3) + 0.0)  # + 0.0: never write -0.0


def _backup_path(target: Path, now: float) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    candidate = target.with_name(f"{target.name}.{stamp}.bak")
    n = 1
    while candidate.exists():
        candidate = target.with_name(f"{target.name}.{stamp}-{n}.bak")
        n += 1
    return candidate


def save_calibration(path: str | os.PathLike, changes: Iterable[tuple[tuple, float | int]], *,
                     backup: bool = True, now: float | None = None) -> SaveResult:
    """Write calibration values into the robot description at `path`, keeping its comments and layout.

    `changes` are (key path, value) pairs as from `Calibration.changes`, e.g.
    (("legs", "left_front", "joints", 1, "offset"), 137.0). The file is read
    afresh (edits made meanwhile by others survive), changed with tomlkit,
    written to a temporary file next to it, validated with `load_config`
    (ConfigError, and the file is left alone, if the result is not a usable
    description), then the original is copied to ``NAME.YYYYmmdd-HHMMSS.bak``
    and atomically replaced (os.replace). A symlinked description is written
    through to its target. No changes: nothing is written.
    """
    import tomlkit

    changes = list(changes)
    target = Path(path).resolve()
    if not changes:
        return SaveResult(target, None, ())
    text = target.read_text(encoding="utf-8")
    doc = tomlkit.parse(text)
    for key, value in changes:
        node: Any = doc
        for part in key[:-1]:
            try:
                node = node[part]
            except (KeyError, IndexError):
                raise ConfigError(f"{target}: {_key_text(key[:-1])}: not in the file, cannot save") from None
        node[key[-1]] = _toml_value(node.get(key[-1]), key, value)
    new_text = tomlkit.dumps(doc)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(new_text)
            f.flush()
            os.fsync(f.fileno())
        try:
            load_config(tmp)
        except ConfigError as exc:
            raise ConfigError(str(exc).replace(str(tmp), str(target)) + " — not saved, the file is unchanged") from None
        shutil.copymode(target, tmp)
        backup_file = None
        if backup:
            backup_file = _backup_path(target, time.time() if now is None else now)
            shutil.copy2(target, backup_file)
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
    with contextlib.suppress(OSError):  # make the rename itself durable (power loss on an SD card)
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    return SaveResult(target, backup_file, tuple(_key_text(k) for k, _ in changes))


# -- the session: one selected servo over a ServoArray ---------------------------------------------------------


@dataclass(frozen=True)
class ServoStatus:
    """Everything the screen shows about the selected servo. Angles deg, pulse µs."""

    number: int
    leg_index: int
    leg: str
    joint: int
    joint_name: str
    board: str
    address: int
    channel: int
    driven: bool
    alpha: float
    q_deg: float
    q_ref_deg: float
    counts: int
    pulse_us: float
    bus_counts: int | None
    bus_pulse_us: float | None
    calibration: ServoCalibration
    changed: bool
    oscillator_hz: float
    prescale: int
    frequency: float
    pose_alphas: dict[str, float]


class CalibrationSession:
    """Calibrate the 18 servos one at a time.

    `config` is the robot description as loaded (its `path` is where `save()`
    writes); `bus` any `SMBusLike` (the real bus, a FakeBus, the simulator's
    bus); `emulator` the FakeBus behind it, if any, whose decoded outputs the
    status then shows. Call `begin()` to initialise the boards (every servo
    released), `close()` to release them all again. Methods raise
    CalibrationError (and HardwareError from the bus) with a message for the user.
    """

    def __init__(self, config: RobotConfig, bus: SMBusLike, *, path: str | os.PathLike | None = None,
                 emulator: FakeBus | None = None) -> None:
        self.config = config
        self.bus = bus
        self.emulator = emulator
        self.path = Path(path if path is not None else config.path)
        self.saved = Calibration.from_config(config)
        self.cal = self.saved.copy()
        self.selected = 0
        """0…17: leg index·3 + joint index."""
        self.alpha = np.full((len(config.legs), 3), np.nan)
        """(6, 3) servo angle each servo is driven to (deg); NaN = released."""
        self.enforce_limits = True
        self.last_save: SaveResult | None = None
        self.q_ref = pose_joint_angles(config, "zero")
        self._poses = {name: pose_joint_angles(config, name) for name in POSE_NAMES}
        self.servos = self._make_servos()

    # -- hardware ---------------------------------------------------------------------------------------
    def _make_servos(self) -> ServoArray:
        # The session enforces the limits itself (they change while calibrating): the array may use the full travel.
        return ServoArray(self.cal.apply(self.config, full_travel=True), self.bus)

    def begin(self) -> None:
        """Initialise the boards with every channel full OFF (every servo limp)."""
        self.servos.begin()
        self.alpha[:] = np.nan

    def close(self) -> None:
        """Release every servo (ALL_LED_OFF full OFF on each board)."""
        self.servos.off()
        self.alpha[:] = np.nan

    # -- selection ------------------------------------------------------------------------------------------
    @property
    def leg(self) -> int:
        return self.selected // 3

    @property
    def joint(self) -> int:
        return self.selected % 3

    def select(self, leg: int | None = None, joint: int | None = None) -> None:
        """Select by leg index (0…5) and/or joint index (0…2); the other stays."""
        leg = self.leg if leg is None else leg
        joint = self.joint if joint is None else joint
        if not 0 <= leg < len(self.config.legs) or not 0 <= joint < 3:
            raise CalibrationError(f"no servo at leg {leg + 1}, joint {joint + 1}")
        self.selected = leg * 3 + joint

    def next(self, step: int = 1) -> None:
        self.selected = (self.selected + step) % (3 * len(self.config.legs))

    def _name(self, leg: int | None = None, joint: int | None = None) -> str:
        leg = self.leg if leg is None else leg
        joint = self.joint if joint is None else joint
        return f"{self.config.legs[leg].name} {JOINT_NAMES[joint]}"

    # -- derived numbers ------------------------------------------------------------------------------------
    def servo_cal(self, leg: int | None = None, joint: int | None = None) -> ServoCalibration:
        return self.cal.servos[self.leg if leg is None else leg][self.joint if joint is None else joint]

    def reference_alpha(self, leg: int | None = None, joint: int | None = None) -> float:
        """Servo angle (deg) of the joint's reference pose under the current calibration (not clamped)."""
        leg = self.leg if leg is None else leg
        joint = self.joint if joint is None else joint
        return float(joint_to_servo_degrees(self.q_ref[leg], self.cal.joints(self.config, leg))[joint])

    def pose_alphas(self, leg: int | None = None, joint: int | None = None) -> dict[str, float]:
        """Servo angle (deg) each named pose needs of this servo under the current calibration."""
        leg = self.leg if leg is None else leg
        joint = self.joint if joint is None else joint
        joints = self.cal.joints(self.config, leg)
        return {name: float(joint_to_servo_degrees(q[leg], joints)[joint]) for name, q in self._poses.items()}

    @property
    def dirty(self) -> bool:
        """Unsaved changes."""
        return self.cal != self.saved

    def changed(self, leg: int, joint: int) -> bool:
        return self.cal.servos[leg][joint] != self.saved.servos[leg][joint]

    def driven(self, leg: int | None = None, joint: int | None = None) -> bool:
        return bool(np.isfinite(self.alpha[self.leg if leg is None else leg, self.joint if joint is None else joint]))

    def status(self) -> ServoStatus:
        i, j = self.leg, self.joint
        leg = self.config.legs[i]
        board_name = leg.board
        board = self.servos.boards[board_name]
        alpha = float(self.alpha[i, j])
        q = math.nan
        if self.driven():
            q = float(np.degrees(servo_degrees_to_joint(alpha, self.cal.joints(self.config, i))[j])) + 0.0  # no −0.0
        bus_counts = bus_pulse = None
        if self.emulator is not None:
            c = int(self.emulator.decode_counts(self.config)[i, j])
            bus_counts = None if c < 0 else c
            p = float(self.emulator.decode_pulses_us(self.config)[i, j])
            bus_pulse = None if math.isnan(p) else p
        counts = int(self.servos.counts[i, j])
        return ServoStatus(
            number=self.selected + 1, leg_index=i, leg=leg.name, joint=j, joint_name=JOINT_NAMES[j], board=board_name,
            address=board.address, channel=leg.joints[j].channel, driven=self.driven(), alpha=alpha, q_deg=q,
            q_ref_deg=math.degrees(self.q_ref[i, j]), counts=counts,
            pulse_us=float(self.servos.pulses_us[i, j]), bus_counts=bus_counts, bus_pulse_us=bus_pulse,
            calibration=copy.copy(self.servo_cal()), changed=self.changed(i, j),
            oscillator_hz=self.cal.oscillators[board_name], prescale=board.prescale, frequency=board.actual_frequency,
            pose_alphas=self.pose_alphas())

    # -- moving -----------------------------------------------------------------------------------------------
    def _limits(self) -> tuple[float, float]:
        s = self.servo_cal()
        travel = self.config.pwm.travel_deg
        return (max(0.0, s.min), min(travel, s.max)) if self.enforce_limits else (0.0, travel)

    def _drive(self, alpha: float) -> int:
        counts = self.servos.set_servo_degrees(self.leg, self.joint, alpha)
        self.alpha[self.leg, self.joint] = float(self.servos.servo_degrees[self.leg, self.joint])
        return counts

    def engage(self) -> str:
        """Drive the selected servo to its reference angle (within the limits)."""
        lo, hi = self._limits()
        ref = self.reference_alpha()
        alpha = min(max(ref, lo), hi)
        self._drive(alpha)
        note = "" if alpha == ref else f" (the reference {ref:.1f}° lies outside [{lo:g}, {hi:g}]°)"
        return f"{self._name()} driven at {alpha:.1f}°: its reference angle{note}"

    def jog(self, delta: float) -> str:
        """Move the selected servo by `delta` degrees; a released servo is first driven to its reference angle."""
        if not self.driven():
            return self.engage() + "; move again to jog"
        lo, hi = self._limits()
        alpha = float(self.alpha[self.leg, self.joint])
        target = min(max(alpha + delta, lo), hi)
        if target == alpha:
            which = "max" if delta > 0 else "min"
            hint = " (l: jog past the limits)" if self.enforce_limits else ""
            return f"{self._name()} is at its {which} {alpha:.1f}°{hint}"
        self._drive(target)
        return ""

    def go_to(self, alpha: float) -> str:
        """Drive the selected servo to servo angle `alpha` (deg); refused outside the limits."""
        lo, hi = self._limits()
        if not math.isfinite(alpha) or not lo <= alpha <= hi:
            raise CalibrationError(f"{alpha:g}° is outside [{lo:g}, {hi:g}]° for {self._name()}"
                                   + (" (l: limits off)" if self.enforce_limits else ""))
        self._drive(alpha)
        return f"{self._name()} driven at {alpha:.1f}°"

    def release(self) -> str:
        self.servos.release_servo(self.leg, self.joint)
        self.alpha[self.leg, self.joint] = np.nan
        return f"{self._name()} released"

    def release_all(self) -> str:
        self.servos.off()
        self.alpha[:] = np.nan
        return "every servo released"

    def drive_pose(self, name: str) -> str:
        """Drive all 18 servos to a named pose under the current calibration (clamped to each servo's limits)."""
        q = self._poses[name]
        clamped = []
        for i in range(len(self.config.legs)):
            joints = self.cal.joints(self.config, i)
            alpha = joint_to_servo_degrees(q[i], joints)
            for j in range(3):
                s = self.cal.servos[i][j]
                a = float(min(max(alpha[j], s.min), s.max))
                if a != alpha[j]:
                    clamped.append(self._name(i, j))
                self.servos.set_servo_degrees(i, j, a)
                self.alpha[i, j] = a
        return f"all servos at the {name} pose" + (f"; clamped: {', '.join(clamped)}" if clamped else "")

    def toggle_limits(self) -> str:
        self.enforce_limits = not self.enforce_limits
        return ("limits enforced while jogging" if self.enforce_limits
                else f"LIMITS OFF: jogging may go anywhere in 0…{self.config.pwm.travel_deg:g}°")

    # -- calibrating --------------------------------------------------------------------------------------------
    def _require_driven(self, what: str) -> float:
        if not self.driven():
            raise CalibrationError(f"{what}: {self._name()} is released; move it first")
        return float(self.alpha[self.leg, self.joint])

    def set_reference(self) -> str:
        """The joint is physically at its reference now: offset = α − direction·q_ref."""
        alpha = self._require_driven("set the reference")
        s = self.servo_cal()
        s.offset = round(reference_offset(alpha, s.direction, self.q_ref[self.leg, self.joint]), 6)
        return (f"{self._name()}: offset {s.offset:g}° (α {alpha:g}° − {s.direction:+d}·"
                f"{math.degrees(self.q_ref[self.leg, self.joint]):g}°)" + self._pose_warning())

    def flip(self) -> str:
        """Reverse the direction, keeping the reference angle (the servo does not move)."""
        s = self.servo_cal()
        ref = self.reference_alpha()
        s.offset = round(flipped_offset(s.offset, ref), 6)
        s.direction = -s.direction
        return f"{self._name()}: direction {s.direction:+d}, offset {s.offset:g}° (reference stays at {ref:.1f}°)" \
            + self._pose_warning()

    def set_min(self) -> str:
        alpha = self._require_driven("set min")
        s = self.servo_cal()
        if alpha >= s.max:
            raise CalibrationError(f"min {alpha:g}° must be below max {s.max:g}°")
        s.min = alpha
        return f"{self._name()}: min {alpha:g}°" + self._pose_warning()

    def set_max(self) -> str:
        alpha = self._require_driven("set max")
        s = self.servo_cal()
        if alpha <= s.min:
            raise CalibrationError(f"max {alpha:g}° must be above min {s.min:g}°")
        s.max = alpha
        return f"{self._name()}: max {alpha:g}°" + self._pose_warning()

    def revert(self) -> str:
        """Undo every unsaved change of the selected servo."""
        self.cal.servos[self.leg][self.joint] = copy.copy(self.saved.servos[self.leg][self.joint])
        return f"{self._name()}: calibration as in the file"

    def _pose_warning(self) -> str:
        s = self.servo_cal()
        outside = [f"{name} {a:.1f}°" for name, a in self.pose_alphas().items()
                   if name in ("stand", "sit") and not s.min <= a <= s.max]
        return f"; note: outside [min, max]: {', '.join(outside)}" if outside else ""

    def measurement_hint(self) -> str:
        """What to put the scope on for `trim` and what is being sent there."""
        self._require_driven("trim the oscillator")
        board = self.servos.boards[self.config.legs[self.leg].board]
        st = self.status()
        return (f"scope on board {board.name} channel {st.channel}: {st.counts} counts, "
                f"{st.pulse_us:.1f} µs at {board.oscillator_hz / 1e6:.3f} MHz")

    def trim(self, kind: str, value: float) -> str:
        """Correct the selected servo's board oscillator from a measured pulse width (µs) or frame rate (Hz).

        The board is re-initialised with the new prescale and the driven servos get their pulses again.
        """
        self._require_driven("trim the oscillator")
        name = self.config.legs[self.leg].board
        board = self.servos.boards[name]
        old_osc, old_prescale = board.oscillator_hz, board.prescale
        if kind == "pulse":
            counts = int(self.servos.counts[self.leg, self.joint])
            osc = oscillator_from_pulse(counts, old_prescale, value)
            what = f"{value:g} µs measured for {counts} counts"
        elif kind == "frequency":
            osc = oscillator_from_frequency(old_prescale, value)
            what = f"{value:g} Hz measured"
        else:
            raise ValueError(f"unknown measurement kind {kind!r}")
        lo, hi = _OSC_LIMITS
        if not lo <= osc <= hi:
            raise CalibrationError(f"{what} means an oscillator of {osc / 1e6:.3f} MHz, outside {lo / 1e6:g}–"
                                   f"{hi / 1e6:g} MHz: check the measurement (board {name}, channel "
                                   f"{self.config.legs[self.leg].joints[self.joint].channel})")
        osc = float(round(osc))
        self.cal.oscillators[name] = osc
        self._rebuild()
        new_prescale = prescale_for(osc, self.config.pwm.frequency)
        return (f"board {name}: oscillator {old_osc / 1e6:.4f} → {osc / 1e6:.4f} MHz ({what}); prescale "
                f"{old_prescale} → {new_prescale}, {actual_frequency(osc, new_prescale):.2f} Hz; pulses re-sent")

    def _rebuild(self) -> None:
        """New ServoArray for new oscillators; re-initialise the boards and restore every driven servo."""
        driven = [(i, j, float(self.alpha[i, j])) for i, j in np.argwhere(np.isfinite(self.alpha))]
        self.servos = self._make_servos()
        self.servos.begin()
        self.alpha[:] = np.nan
        for i, j, alpha in driven:
            self.servos.set_servo_degrees(int(i), int(j), alpha)
            self.alpha[i, j] = alpha

    # -- saving ------------------------------------------------------------------------------------------------
    def save(self) -> SaveResult:
        """Write the changed numbers into the description (see `save_calibration`); then it is the saved state."""
        result = save_calibration(self.path, self.cal.changes(self.config, self.saved))
        self.saved = self.cal.copy()
        self.config = self.saved.apply(self.config)
        self.last_save = result
        return result


# -- the terminal ---------------------------------------------------------------------------------------------

_CSI_KEYS = {"A": "up", "B": "down", "C": "right", "D": "left", "Z": "btab", "H": "home", "F": "end",
             "5~": "pgup", "6~": "pgdn", "3~": "delete", "1~": "home", "4~": "end"}


class _Hangup(Exception):
    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class Terminal:
    """Raw key input (termios: no echo, no line editing, no signals from keys) and full-screen ANSI output.

    A context manager: the terminal settings and the main screen are restored
    on every exit path (exceptions, SIGTERM/SIGHUP turned into an exception).
    Keys come back as single characters or names: up down left right pgup pgdn
    home end tab btab enter esc backspace delete, and "ctrl-c".
    """

    ESCAPE_WAIT = 0.05  # s to wait for the rest of an escape sequence

    def __init__(self, fd_in: int, out: IO[str]) -> None:
        self.fd = fd_in
        self.out = out
        self._saved: list | None = None
        self._buffer = b""
        self._previous_handlers: dict[int, Any] = {}

    def __enter__(self) -> Terminal:
        self._saved = termios.tcgetattr(self.fd)
        mode = termios.tcgetattr(self.fd)
        mode[0] &= ~(termios.IXON | termios.ICRNL | termios.INLCR | termios.ISTRIP)
        mode[3] &= ~(termios.ECHO | termios.ICANON | termios.ISIG | termios.IEXTEN)
        mode[6] = list(mode[6])
        mode[6][termios.VMIN] = 1
        mode[6][termios.VTIME] = 0
        for sig in (signal.SIGTERM, signal.SIGHUP):
            self._previous_handlers[sig] = signal.signal(sig, self._on_signal)
        termios.tcsetattr(self.fd, termios.TCSAFLUSH, mode)
        self._write("\x1b[?1049h\x1b[?25l")  # alternate screen, cursor hidden
        return self

    def __exit__(self, *exc: object) -> None:
        self.restore()

    def restore(self) -> None:
        """Back to the user's terminal settings and screen (idempotent; survives a terminal that is gone)."""
        if self._saved is not None:
            self._write("\x1b[?25h\x1b[?1049l")
            with contextlib.suppress(termios.error, OSError):
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None
        for sig, handler in self._previous_handlers.items():
            signal.signal(sig, handler)
        self._previous_handlers.clear()

    @staticmethod
    def _on_signal(signum: int, frame: Any) -> None:
        raise _Hangup(signum)

    def _write(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.out.write(text)
            self.out.flush()

    def draw(self, lines: list[str]) -> None:
        """Redraw the whole screen."""
        self._write("\x1b[H\x1b[2J" + "\r\n".join(lines) + "\r\n")

    def _fill(self, timeout: float | None) -> bool:
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return False
        data = os.read(self.fd, 256)
        if not data:
            raise EOFError("the terminal closed")
        self._buffer += data
        return True

    def read_key(self, timeout: float | None = None) -> str | None:
        """The next key, or None when `timeout` (s) passes without one."""
        if not self._buffer and not self._fill(timeout):
            return None
        if self._buffer[:1] == b"\x1b":
            if len(self._buffer) == 1:
                self._fill(self.ESCAPE_WAIT)
            if len(self._buffer) >= 2 and self._buffer[1:2] in (b"[", b"O"):
                while not re.match(rb"\x1b[\[O][0-9;]*[A-Za-z~]", self._buffer) and len(self._buffer) < 16:
                    if not self._fill(self.ESCAPE_WAIT):
                        break
                match = re.match(rb"\x1b[\[O]([0-9;]*)([A-Za-z~])", self._buffer)
                if match:
                    self._buffer = self._buffer[match.end():]
                    params, final = match.group(1).decode(), match.group(2).decode()
                    return _CSI_KEYS.get(params + final if final == "~" else final, "unknown")
                self._buffer = self._buffer[2:]
                return "unknown"
            self._buffer = self._buffer[1:]
            return "esc"
        # One UTF-8 character (µ may be typed).
        first = self._buffer[0]
        length = 1 if first < 0x80 else 2 if first >> 5 == 0b110 else 3 if first >> 4 == 0b1110 else 4
        while len(self._buffer) < length and self._fill(self.ESCAPE_WAIT):
            pass
        raw, self._buffer = self._buffer[:length], self._buffer[length:]
        char = raw.decode("utf-8", errors="replace")
        return {"\r": "enter", "\n": "enter", "\t": "tab", "\x7f": "backspace", "\x08": "backspace",
                "\x03": "ctrl-c", "\x04": "ctrl-d"}.get(char, char)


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


# -- the command ---------------------------------------------------------------------------------------------------


def calibrate(path: str | os.PathLike, bus: BusKind, *, stdin: IO | None = None,
              stdout: IO[str] | None = None) -> int:
    """`hexapod calibrate [--config FILE] [--bus i2c|fake|sim] [--sim]` on the description at `path`.

    Returns the exit status: OK after a normal quit (saved or not), HARDWARE on
    a hardware error or a terminal that closed, CONFIG without a terminal or
    with a bad description, 128 + signal on SIGTERM/SIGHUP (the servos are
    released and nothing is saved).
    """
    stdin = stdin if stdin is not None else sys.stdin
    stdout = stdout if stdout is not None else sys.stdout
    if not os.isatty(stdin.fileno()):
        print("hexapod calibrate: needs an interactive terminal (over ssh: ssh -t)", file=sys.stderr)
        return ExitCode.CONFIG
    config = load_config(path)
    with contextlib.ExitStack() as stack:
        try:
            backend = open_backend(bus, config, stack)
            session = CalibrationSession(config, backend.bus, path=path, emulator=backend.emulator)
            session.begin()
        except HardwareError as exc:
            print(f"hexapod calibrate: {exc}", file=sys.stderr)
            return ExitCode.HARDWARE
        sim = backend.simulation
        idle = sim.advance if sim is not None else None
        code = ExitCode.OK
        summary = ""
        try:
            with Terminal(stdin.fileno(), stdout) as term:
                tui = CalibrationTUI(session, term, idle=idle, simulation=sim)
                if Path(path).resolve() == default_config_path().resolve():
                    tui.message = ("Note: this is the packaged default description; copy it to /etc/hexapod/robot.toml "
                                   "(or use --config) so that the calibration survives reinstalls. " + tui.message)
                tui.run()
        except _Hangup as exc:
            code = 128 + exc.signum
            summary = f"stopped by {exc}: "
        except EOFError:
            code = ExitCode.HARDWARE
            summary = "the terminal closed: "
        finally:
            try:
                session.close()
                released = "every servo released"
            except Exception as exc:  # the bus may be gone: say so, nothing more can be done
                released = f"could not release the servos: {exc}"
        if session.dirty:
            summary += f"unsaved changes discarded, {path} unchanged since " + (
                "the last save" if session.last_save else "start")
        elif session.last_save:
            backup = f"; backup {session.last_save.backup}" if session.last_save.backup else ""
            summary += f"saved to {session.last_save.path}{backup}"
        else:
            summary += f"nothing changed; {path} untouched"
        with contextlib.suppress(OSError, ValueError):
            print(f"hexapod calibrate: {summary}; {released}", file=stdout)
        return code
