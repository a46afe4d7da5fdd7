"""Servo calibration arithmetic: joint angle q (rad) ↔ servo angle α (deg) ↔ pulse (µs) ↔ counts.

α = offset + direction·degrees(q), clamped to the servo's [min, max];
pulse = min_pulse_us + α / travel_deg · (max_pulse_us − min_pulse_us);
counts = round(pulse · f_actual · 4096 / 10⁶), with f_actual the PWM frequency
the board really runs at (docs/model.md, "Servo mapping").

Pure functions of numbers and of anything shaped like a joint's calibration
(`JointCalibration`): the robot description's `JointConfig` is one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.model.numeric import wrap_angle

__all__ = [
    "COUNTS_PER_PERIOD",
    "JointCalibration",
    "LegCalibration",
    "PulseRange",
    "counts_to_pulse_us",
    "joint_to_servo_degrees",
    "pulse_us_to_counts",
    "pulse_us_to_servo_degrees",
    "servo_degrees_to_joint",
    "servo_degrees_to_pulse_us",
    "wrap_joint_degrees",
]

COUNTS_PER_PERIOD = 4096
"""Steps of the PCA9685's 12-bit PWM counter in one frame."""


class JointCalibration(Protocol):
    """One servo's calibration: α = offset + direction·degrees(q), within [min, max] (deg)."""

    @property
    def offset(self) -> float: ...
    @property
    def direction(self) -> int: ...
    @property
    def min(self) -> float: ...
    @property
    def max(self) -> float: ...


class LegCalibration(Protocol):
    """A leg's three servo calibrations (coxa, femur, tibia)."""

    @property
    def joints(self) -> Sequence[JointCalibration]: ...


class PulseRange(Protocol):
    """The servos' pulse range: α = 0 at min_pulse_us, α = travel_deg at max_pulse_us."""

    @property
    def min_pulse_us(self) -> float: ...
    @property
    def max_pulse_us(self) -> float: ...
    @property
    def travel_deg(self) -> float: ...


Joints = LegCalibration | Sequence[JointCalibration]


def _calibration(joints: Joints) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    joints = joints if isinstance(joints, tuple | list) else joints.joints
    offset = np.array([j.offset for j in joints], dtype=float)
    direction = np.array([j.direction for j in joints], dtype=float)
    lo = np.array([j.min for j in joints], dtype=float)
    hi = np.array([j.max for j in joints], dtype=float)
    return offset, direction, lo, hi


def wrap_joint_degrees(q_deg: ArrayLike, joints: Joints) -> NDArray:
    """Joint angles in degrees, each wrapped into the 360° window centred on its servo's mid-range.

    A left leg's q1 sits near ±180° where atan2 jumps by 360°; measured from
    the angle that puts the servo at the middle of [min, max], the jump falls
    on the far side of the circle, outside any servo's travel, so the mapping
    is continuous wherever the servo can go.
    """
    offset, direction, lo, hi = _calibration(joints)
    centre = direction * ((lo + hi) / 2 - offset)
    q_deg = np.asarray(q_deg, dtype=float)
    return wrap_angle(q_deg, centre, 360.0)


def joint_to_servo_degrees(q: ArrayLike, joints: Joints) -> NDArray:
    """Servo angles α (deg, not clamped) for joint angles q (rad) of one leg, shape (..., 3)."""
    offset, direction, _, _ = _calibration(joints)
    return offset + direction * wrap_joint_degrees(np.degrees(q), joints)


def servo_degrees_to_joint(alpha: ArrayLike, joints: Joints) -> NDArray:
    """Joint angles q (rad) for servo angles α (deg): the inverse of `joint_to_servo_degrees`."""
    offset, direction, _, _ = _calibration(joints)
    return np.radians((np.asarray(alpha, dtype=float) - offset) * direction)


# -- pulse widths and counts -------------------------------------------------------------------


def servo_degrees_to_pulse_us(alpha: ArrayLike, pwm: PulseRange) -> NDArray:
    """Pulse width (µs) for servo angles α (deg): min_pulse_us + α / travel_deg · (max − min) (docs/model.md, "Servo mapping")."""
    return pwm.min_pulse_us + np.asarray(alpha, dtype=float) * ((pwm.max_pulse_us - pwm.min_pulse_us) / pwm.travel_deg)


def pulse_us_to_servo_degrees(pulse_us: ArrayLike, pwm: PulseRange) -> NDArray:
    """Servo angles α (deg) for pulse widths (µs): the inverse of `servo_degrees_to_pulse_us`."""
    return (np.asarray(pulse_us, dtype=float) - pwm.min_pulse_us) * (pwm.travel_deg / (pwm.max_pulse_us - pwm.min_pulse_us))


def pulse_us_to_counts(pulse_us: ArrayLike, frequency: ArrayLike) -> NDArray[np.int64]:
    """PCA9685 counts for pulse widths (µs) at a real PWM frequency (Hz): round(pulse · f · 4096 / 10⁶).

    `frequency` must be what the chip really runs at (`PCA9685.actual_frequency`,
    ≈ 50.03 Hz for prescale 121 at 25 MHz), not the nominal 50 Hz. Rounds half
    to even (as Python's round). ValueError for NaN/inf or a pulse longer than a frame.
    """
    pulse = np.asarray(pulse_us, dtype=float)
    counts = pulse * np.asarray(frequency, dtype=float) * (COUNTS_PER_PERIOD / 1e6)
    if not np.all(np.isfinite(counts)):
        raise ValueError(f"pulse widths must be finite, got {pulse!r}")
    counts = np.rint(counts).astype(np.int64)
    if np.any(counts < 0) or np.any(counts >= COUNTS_PER_PERIOD):
        raise ValueError(f"pulse widths {pulse!r} µs do not fit in one PWM frame (0…4095 counts)")
    return counts


def counts_to_pulse_us(counts: ArrayLike, frequency: ArrayLike) -> NDArray:
    """Pulse width (µs) that `counts` produce at a real PWM frequency (Hz): counts · 10⁶ / (f · 4096)."""
    return np.asarray(counts, dtype=float) * 1e6 / (np.asarray(frequency, dtype=float) * COUNTS_PER_PERIOD)
