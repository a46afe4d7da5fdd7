"""Servo calibration arithmetic: the reference offset, a direction flip, a board's real oscillator.

The reference pose (`hexapod.model.poses`, "zero"): coxa perpendicular to the
body side (q1 = 0 on the right legs, 180° on the left), femur horizontal
(q2 = 0), tibia vertical (q3 = 90°). With the joint physically there at servo
angle α, the offset is  offset = α − direction·q_ref  (degrees), i.e.
α = offset + direction·q holds at the reference (docs/model.md, "Servo mapping").

Units: servo angles and offsets in degrees, joint angles rad, pulse widths µs,
frequencies Hz, counts of the PCA9685's 4096-count frame.
"""

from __future__ import annotations

import math

from hexapod.model.servo_mapping import COUNTS_PER_PERIOD

__all__ = [
    "REFERENCE_DESCRIPTION",
    "CalibrationError",
    "flipped_offset",
    "oscillator_from_frequency",
    "oscillator_from_pulse",
    "reference_offset",
]

REFERENCE_DESCRIPTION = (
    "coxa perpendicular to the body side",
    "femur horizontal",
    "tibia vertical",
)
"""What the reference pose (q_ref) of each joint looks like, q1 coxa … q3 tibia."""


class CalibrationError(ValueError):
    """A calibration action that cannot be done now; the message says why (shown in the UI)."""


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
