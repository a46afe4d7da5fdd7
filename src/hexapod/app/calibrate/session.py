"""`CalibrationSession`: the 18 servos calibrated one at a time over a `ServoArray` on any bus.

Safety: every servo starts released (all channels full OFF). A servo is driven
only once the user moves it; the first move sends it to its reference angle
under the current calibration (α_ref = offset + direction·q_ref, kept within
[min, max]), which for a fresh description is mid-travel. Calibrate with the
body on a stand, legs free. `close()` releases every servo.

Units: servo angles α and joint angles in degrees, pulse widths µs,
oscillator and PWM frequencies Hz, counts of the PCA9685's 4096-count frame.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexapod.app.calibrate.store import Calibration, SaveResult, ServoCalibration, save_calibration
from hexapod.config import JOINT_NAMES, BoardConfig, RobotConfig
from hexapod.drivers.servo import ServoArray
from hexapod.emulators import FakeBus
from hexapod.model.calibration import (
    CalibrationError,
    flipped_offset,
    oscillator_from_frequency,
    oscillator_from_pulse,
    reference_offset,
)
from hexapod.model.servo_mapping import joint_to_servo_degrees, servo_degrees_to_joint
from hexapod.pca9685 import SMBusLike, actual_frequency, prescale_for
from hexapod.robot import POSE_NAMES, pose_joint_angles

__all__ = ["CalibrationSession", "ServoStatus"]

_OSC_LIMITS = (BoardConfig.__dataclass_fields__["oscillator_hz"].metadata["lo"],
               BoardConfig.__dataclass_fields__["oscillator_hz"].metadata["hi"])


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
