"""The body pose: where the body sits over its feet, relative to its neutral standing frame.

`BodyPose(x, y, z, roll, pitch, yaw)` in mm and rad, all zero by default. It is
the pose of the body relative to the neutral standing frame, the frame in which
the feet's start positions (and the gait's planned feet) are given:

- x + shifts the body to the right, y + forward, z + raises it;
- R = Rz(yaw)·Rx(pitch)·Ry(roll), right-handed about the body axes: roll about
  y (+ = right side down), pitch about x (+ = nose up), yaw about z (+ =
  counter-clockwise seen from above).

A foot at p in the neutral frame is at Rᵀ(p − t) in the body frame
(`feet_in_body`), t = (x, y, z): feet that stay put in the neutral frame stay
put in the world while the body moves over them. docs/model.md, "Body pose".

Not to be confused with `hexapod.kinematics.body_pose`, the thesis' 4×4 pose K
of the body in the world (its own rotation order).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["NEUTRAL_POSE", "POSE_AXES", "BodyPose", "pose_rotation"]

POSE_AXES = ("x", "y", "z", "roll", "pitch", "yaw")
"""The six components in order: three lengths (mm), three angles (rad)."""


def pose_rotation(roll: float, pitch: float, yaw: float) -> NDArray:
    """(3, 3) R = Rz(yaw)·Rx(pitch)·Ry(roll), angles in rad (see the module docstring for the signs)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    # Rz·Rx·Ry multiplied out.
    return np.array([
        [cy * cr - sy * sp * sr, -sy * cp, cy * sr + sy * sp * cr],
        [sy * cr + cy * sp * sr, cy * cp, sy * sr - cy * sp * cr],
        [-cp * sr, sp, cp * cr],
    ])


@dataclass(frozen=True)
class BodyPose:
    """The body's pose over its neutral standing frame: x, y, z in mm, roll, pitch, yaw in rad (module docstring)."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0

    _rows_memo = None  # [rows, answer, earlier rows, their answer]: see rows_in_body (a class attribute, not a field)

    def __post_init__(self) -> None:
        for name in POSE_AXES:
            value = getattr(self, name)
            if type(value) is not float:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                    raise TypeError(f"BodyPose.{name} must be a number ({'mm' if name in 'xyz' else 'rad'}), "
                                    f"got {value!r}")
                value = float(value)
                object.__setattr__(self, name, value)
            if not math.isfinite(value):
                raise ValueError(f"BodyPose.{name} must be finite, got {value!r}")

    # -- construction --------------------------------------------------------------------------------
    @classmethod
    def from_array(cls, values: ArrayLike) -> BodyPose:
        """From (x, y, z, roll, pitch, yaw) in mm and rad."""
        values = np.asarray(values, dtype=float).reshape(6)
        return cls(*values.tolist())

    def as_array(self) -> NDArray:
        """(6,) x, y, z (mm), roll, pitch, yaw (rad)."""
        return np.array([self.x, self.y, self.z, self.roll, self.pitch, self.yaw])

    def replace(self, **changes: float) -> BodyPose:
        """This pose with some components changed."""
        values = {name: getattr(self, name) for name in POSE_AXES}
        values.update(changes)
        return BodyPose(**values)

    def __add__(self, other: BodyPose) -> BodyPose:
        """Component-wise sum: a pose offset (e.g. a levelling correction) added to a commanded pose."""
        if not isinstance(other, BodyPose):
            return NotImplemented
        return BodyPose(self.x + other.x, self.y + other.y, self.z + other.z, self.roll + other.roll,
                        self.pitch + other.pitch, self.yaw + other.yaw)

    def scaled(self, factor: float) -> BodyPose:
        """Every component times `factor` (the pose `factor` of the way from neutral)."""
        f = float(factor)
        return BodyPose(self.x * f, self.y * f, self.z * f, self.roll * f, self.pitch * f, self.yaw * f)

    def __eq__(self, other: object) -> bool:
        """Component-wise, as the dataclass compares; the tick compares a held pose with itself, so that is quick."""
        if other is self:
            return True
        if other.__class__ is not self.__class__:
            return NotImplemented
        return (self.x == other.x and self.y == other.y and self.z == other.z and self.roll == other.roll
                and self.pitch == other.pitch and self.yaw == other.yaw)

    # -- properties ----------------------------------------------------------------------------------
    @cached_property
    def is_neutral(self) -> bool:
        """All six components zero (worked out once per pose)."""
        return not any((self.x, self.y, self.z, self.roll, self.pitch, self.yaw))

    @property
    def translation(self) -> NDArray:
        """(3,) t = (x, y, z) in mm (read-only)."""
        return self._frame[1]

    @cached_property
    def _frame(self) -> tuple[NDArray, NDArray, tuple[float, ...]]:
        """R and t as read-only arrays, and as plain floats R's nine entries row by row then the three of −Rᵀt
        (mm): worked out once per pose (the tick reuses its pose)."""
        rotation = pose_rotation(self.roll, self.pitch, self.yaw)
        translation = np.array([self.x, self.y, self.z])
        rotation.flags.writeable = translation.flags.writeable = False
        return rotation, translation, (*rotation.ravel().tolist(), *(-(translation @ rotation)).tolist())

    @property
    def rotation(self) -> NDArray:
        """(3, 3) R = Rz(yaw)·Rx(pitch)·Ry(roll): body axes in the neutral frame (read-only)."""
        return self._frame[0]

    # -- the maths -----------------------------------------------------------------------------------
    def feet_in_body(self, points: ArrayLike) -> NDArray:
        """Neutral-frame points p (mm, shape (..., 3), e.g. (6, 3)) in the body frame: Rᵀ(p − t)."""
        points = np.asarray(points, dtype=float)
        if self.is_neutral:
            return points.copy()
        return (points - self.translation) @ self.rotation  # row-vector form of Rᵀ(p − t)

    def rows_in_body(self, rows: Sequence[Sequence[float]], *, remember: bool = False,
                     recall: bool = False) -> list[tuple[float, float, float]]:
        """`feet_in_body` for rows of (x, y, z) mm in plain floats (for the tick's six feet): Rᵀp − Rᵀt.

        remember: the pose keeps the rows and the answer (the last two so kept).
        recall: the answer is taken from what the pose kept where it can
        (`_recalled`), else worked out (and not kept). Either way the rows and
        the answer are read-only (a `GaitStep`'s). The tick remembers its
        planned feet (`PoseLimiter.secure`) and recalls them and the feet at its
        start: the last tick's planned feet, to rounding.
        """
        if recall:
            memo = self._rows_memo
            if memo is not None:
                if memo[0] == rows:  # (compared, not copied: a quick look when they are the very rows)
                    return memo[1]
                if memo[2] == rows:
                    return memo[3]
                recalled = self._recalled(rows, memo)
                if recalled is not None:
                    return recalled
        elif remember:
            memo = self._rows_memo
            if memo is not None and memo[0] is rows:  # the very rows remembered last (a robot standing still)
                return memo[1]
        r00, r01, r02, r10, r11, r12, r20, r21, r22, k0, k1, k2 = self._frame[2]
        out = []
        append = out.append
        for x, y, z in rows:
            append((x * r00 + y * r10 + z * r20 + k0, x * r01 + y * r11 + z * r21 + k1,
                    x * r02 + y * r12 + z * r22 + k2))
        if remember:
            memo = self._rows_memo
            if memo is None:  # (frozen: past the dataclass's __setattr__)
                self.__dict__["_rows_memo"] = [rows, out, None, None]
            else:
                memo[:] = rows, out, memo[0], memo[1]
        return out

    def _recalled(self, rows: Sequence[Sequence[float]], memo: list) -> list[tuple[float, float, float]] | None:
        """`rows_in_body` of rows mostly the same as some the pose kept (`memo`: rows, answer, the earlier rows,
        answer), if their first row is the same point (`_same_point`) as a kept first row: the kept answers for
        every row that is the same point, the others worked out; None if no kept rows start there."""
        for seen, answer in ((memo[0], memo[1]), (memo[2], memo[3])):
            if seen is not None and len(seen) == len(rows) and _same_point(seen[0], rows[0]):
                return [answer[i] if row == seen[i] or _same_point(row, seen[i]) else self.rows_in_body((row,))[0]
                        for i, row in enumerate(rows)]
        return None

    def feet_in_neutral(self, points: ArrayLike) -> NDArray:
        """Body-frame points s (mm, (..., 3)) in the neutral frame: R·s + t, the inverse of `feet_in_body`."""
        points = np.asarray(points, dtype=float)
        if self.is_neutral:
            return points.copy()
        return points @ self.rotation.T + self.translation

    def describe(self) -> str:
        """Short form of the non-zero components, e.g. 'z +30 mm, roll +10.0°'; 'neutral' when all are zero."""
        parts = [f"{name} {value:+.0f} mm" for name, value in zip("xyz", (self.x, self.y, self.z), strict=True)
                 if value]
        parts += [f"{name} {math.degrees(value):+.1f}°" for name, value in
                  zip(("roll", "pitch", "yaw"), (self.roll, self.pitch, self.yaw), strict=True) if value]
        return ", ".join(parts) if parts else "neutral"


_SAME_POINT = 1e-12
"""mm: points this close are the same to rounding (a foot handed on as b + (f − b) for f, say)."""


def _same_point(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether two (x, y, z) mm points are equal or at most `_SAME_POINT` apart (a NaN never is)."""
    return a == b or math.dist(a, b) <= _SAME_POINT


NEUTRAL_POSE = BodyPose()
"""The neutral pose (all zero): the body standing on its start positions."""
