"""Leg and body kinematics (docs/model.md, "Frames", "Leg kinematics", "The Jacobian").

Units: millimetres and radians. Frames: body frame x to the robot's right,
y forward, z up; each leg frame N_i sits at the leg's mount point with axes
parallel to the body's. Every function broadcasts over leading dimensions, so
the six legs go through one call as arrays of shape (6, 3).

Joint meanings (Denavit–Hartenberg): q1 coxa yaw about z (q1 = 0
points the leg along +x), q2 femur pitch (positive lowers the foot), q3 tibia
(knee) angle; q3 > 0 is the knee-down branch used throughout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SINGULARITY_TOLERANCE",
    "LegGeometry",
    "SingularPoseError",
    "UnreachableError",
    "body_pose",
    "body_to_leg",
    "in_workspace",
    "leg_forward",
    "leg_forward_rows",
    "leg_forward_terms_rows",
    "leg_inverse",
    "leg_inverse_rows",
    "leg_jacobian",
    "leg_jacobian_inverse",
    "leg_jacobian_solve_rows",
    "leg_to_body",
    "leg_trig_rows",
    "mount_transform",
    "planar_pose",
    "transform_points",
]

SINGULARITY_TOLERANCE = 1e-3
"""Distance from a singularity at which `leg_jacobian_inverse` refuses.

Two measures, both dimensionless or in mm: |sin q3| below this (leg fully
stretched or folded) or r = l1 + l2·cos q2 + l3·cos(q2+q3) below this many mm
(foot above the coxa axis)."""


class UnreachableError(ValueError):
    """A foot target the leg cannot reach (or a non-finite one)."""


class SingularPoseError(ValueError):
    """A joint configuration where the Jacobian cannot be inverted."""


@dataclass(frozen=True, slots=True)
class LegGeometry:
    """Link lengths of one leg in mm: coxa l1, femur l2, tibia l3."""

    coxa: float
    femur: float
    tibia: float

    def __post_init__(self) -> None:
        for name in ("coxa", "femur", "tibia"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"LegGeometry.{name} must be a positive length in mm, got {value!r}")

    @property
    def reach(self) -> float:
        """Longest distance from the femur joint to the foot, mm."""
        return self.femur + self.tibia


def _split(q: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (3,):
        raise ValueError(f"joint angles need a last dimension of 3 (q1, q2, q3), got shape {q.shape}")
    return q[..., 0], q[..., 1], q[..., 2]


def leg_forward(q: ArrayLike, geometry: LegGeometry) -> NDArray:
    """Foot position (mm, leg frame N_i) for joint angles q (rad), shape (..., 3)."""
    q1, q2, q3 = _split(q)
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    r = l1 + l2 * np.cos(q2) + l3 * np.cos(q2 + q3)
    return np.stack(
        (np.cos(q1) * r, np.sin(q1) * r, -(l2 * np.sin(q2) + l3 * np.sin(q2 + q3))), axis=-1
    )


def leg_inverse(s: ArrayLike, geometry: LegGeometry, *, names: Sequence[str] | None = None) -> NDArray:
    """Joint angles (rad) that put the foot at s (mm, leg frame N_i), knee-down branch.

    q1 comes from atan2 and so lies in (−π, π]; callers that need continuity
    across ±π (left legs) unwrap it themselves. Raises UnreachableError naming
    the offending target (by `names[i]` when given) instead of returning NaN.
    """
    s = np.asarray(s, dtype=float)
    if s.shape[-1:] != (3,):
        raise ValueError(f"foot positions need a last dimension of 3 (x, y, z), got shape {s.shape}")
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    sx, sy, sz = s[..., 0], s[..., 1], s[..., 2]
    horizontal = np.hypot(sx, sy)
    big_l = horizontal - l1
    cos_q3 = (sz**2 + big_l**2 - l2**2 - l3**2) / (2 * l2 * l3)
    finite = np.all(np.isfinite(s), axis=-1)
    bad = ~finite | (np.abs(cos_q3) > 1.0) | (horizontal <= 0.0)
    if np.any(bad):
        index = _first(bad)
        raise _unreachable(_label(index, names, "target"), *(float(v) for v in s[index]), geometry)
    q3 = np.arccos(cos_q3)
    q2 = np.arctan2(-sz, big_l) - np.arctan2(l3 * np.sin(q3), l2 + l3 * np.cos(q3))
    q1 = np.arctan2(sy, sx)
    return np.stack((q1, q2, q3), axis=-1)


def _first(bad: NDArray) -> tuple[int, ...]:
    """Index of the first True in `bad` (() for a scalar)."""
    return tuple(int(i) for i in np.argwhere(np.atleast_1d(bad))[0]) if np.ndim(bad) else ()


def _label(index: tuple[int, ...], names: Sequence[str] | None, what: str) -> str:
    """The leg's name when known, else the array index: how every error names the leg at fault."""
    if names is not None and index:
        return names[index[0]]
    return f"{what} {list(index)}" if index else what


def _unreachable(label: str, x: float, y: float, z: float, geometry: LegGeometry) -> UnreachableError:
    """The error for a foot target (mm, leg frame) that `label`'s leg cannot reach, saying why."""
    where = f"{label} at ({x:.1f}, {y:.1f}, {z:.1f}) mm"
    horizontal = math.hypot(x, y)
    if not all(math.isfinite(v) for v in (x, y, z)):
        why = "the position is not finite"
    elif horizontal <= 0.0:
        why = "the foot is on the coxa axis"
    else:
        distance = math.hypot(horizontal - geometry.coxa, z)
        if distance > geometry.reach:
            why = (f"it lies {distance:.1f} mm from the femur joint, beyond the reach "
                   f"femur + tibia = {geometry.reach:.1f} mm")
        else:
            why = (f"it lies {distance:.1f} mm from the femur joint, closer than "
                   f"|femur − tibia| = {abs(geometry.femur - geometry.tibia):.1f} mm")
    return UnreachableError(f"{where} is unreachable: {why}")


def _singular(label: str, q: Sequence[float], s3: float, r: float, tolerance: float) -> SingularPoseError:
    """The error for joint angles (rad) of `label`'s leg too near a singularity of the Jacobian."""
    return SingularPoseError(f"joint angles {[round(float(v), 4) for v in q]} rad of {label} are within {tolerance} "
                             f"of a singularity (sin q3 = {s3:.2e}, r = {r:.2e} mm)")


def leg_jacobian(q: ArrayLike, geometry: LegGeometry) -> NDArray:
    """J(q) (docs/model.md, "The Jacobian") with ṡ = J·q̇ (mm/rad), shape (..., 3, 3)."""
    q1, q2, q3 = _split(q)
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    c1, s1 = np.cos(q1), np.sin(q1)
    c2, s2 = np.cos(q2), np.sin(q2)
    c23, s23 = np.cos(q2 + q3), np.sin(q2 + q3)
    r = l1 + l2 * c2 + l3 * c23
    a = l2 * s2 + l3 * s23
    zero = np.zeros_like(r)
    rows = (
        (-s1 * r, -c1 * a, -c1 * l3 * s23),
        (c1 * r, -s1 * a, -s1 * l3 * s23),
        (zero, -(l2 * c2 + l3 * c23), -l3 * c23),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def leg_jacobian_inverse(
    q: ArrayLike, geometry: LegGeometry, *, tolerance: float = SINGULARITY_TOLERANCE,
    names: Sequence[str] | None = None,
) -> NDArray:
    """Closed-form J⁻¹(q) (docs/model.md, "The Jacobian"; rad/mm), shape (..., 3, 3).

    Raises SingularPoseError where |sin q3| < tolerance or r < tolerance mm,
    naming the leg (by `names[i]` when given).
    """
    q1, q2, q3 = _split(q)
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    c1, s1 = np.cos(q1), np.sin(q1)
    c2, s2 = np.cos(q2), np.sin(q2)
    c23, s23 = np.cos(q2 + q3), np.sin(q2 + q3)
    s3 = np.sin(q3)
    r = l1 + l2 * c2 + l3 * c23
    singular = (np.abs(s3) < tolerance) | (np.abs(r) < tolerance)
    if np.any(singular):
        index = _first(singular)
        raise _singular(_label(index, names, "leg"), np.asarray(q, dtype=float)[index].tolist(),
                        float(s3[index]), float(r[index]), tolerance)
    b = l2 * c2 + l3 * c23
    a = l2 * s2 + l3 * s23
    d2 = l2 * s3
    d3 = l2 * l3 * s3
    zero = np.zeros_like(r)
    rows = (
        (-s1 / r, c1 / r, zero),
        (c1 * c23 / d2, s1 * c23 / d2, -s23 / d2),
        (-c1 * b / d3, -s1 * b / d3, a / d3),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def planar_pose(x: float, y: float, z: float, heading: float) -> NDArray:
    """Homogeneous 4×4 planar body pose (docs/model.md, "Frames"): position (mm) and heading θ about z (rad)."""
    c, s = np.cos(heading), np.sin(heading)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])


def body_pose(
    x: float, y: float, z: float, roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0
) -> NDArray:
    """Homogeneous 4×4 body pose R = Rot(Z, yaw)·Rot(Y, pitch)·Rot(X, roll) (docs/model.md, "Frames"). mm, rad."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    pose = np.eye(4)
    pose[:3, :3] = rz @ ry @ rx
    pose[:3, 3] = (x, y, z)
    return pose


def mount_transform(origin: ArrayLike) -> NDArray:
    """4×4 transform from a leg frame N_i to the body frame: a pure translation by T_i (mm).

    `origin` is (x, y) or (x, y, z); the leg frame is not rotated (docs/model.md, "Frames").
    """
    o = np.zeros(3)
    given = np.asarray(origin, dtype=float)
    o[: given.shape[-1]] = given
    pose = np.eye(4)
    pose[:3, 3] = o
    return pose


def transform_points(pose: ArrayLike, points: ArrayLike) -> NDArray:
    """Apply a 4×4 homogeneous transform to points of shape (..., 3)."""
    pose = np.asarray(pose, dtype=float)
    points = np.asarray(points, dtype=float)
    return points @ pose[:3, :3].T + pose[:3, 3]


def _origins3(origins: ArrayLike) -> NDArray:
    origins = np.asarray(origins, dtype=float)
    if origins.shape[-1] == 2:
        origins = np.concatenate((origins, np.zeros((*origins.shape[:-1], 1))), axis=-1)
    return origins


def body_to_leg(points: ArrayLike, origins: ArrayLike) -> NDArray:
    """Body-frame foot positions (mm) to leg frames: s^N = s^R − T_i. Shapes (..., 3) and (..., 2|3)."""
    return np.asarray(points, dtype=float) - _origins3(origins)


def leg_to_body(points: ArrayLike, origins: ArrayLike) -> NDArray:
    """Leg-frame foot positions (mm) to the body frame: s^R = T_i + s^N."""
    return np.asarray(points, dtype=float) + _origins3(origins)


def in_workspace(s: ArrayLike, geometry: LegGeometry, margin: float = 0.0) -> NDArray:
    """Whether leg-frame foot positions (mm) are reachable with `margin` mm to spare, shape (...).

    The foot must lie between |femur − tibia| + margin and femur + tibia − margin
    from the femur joint, and more than l1/2 + margin out from the coxa axis
    (so r stays well away from the r = 0 singularity).
    """
    s = np.asarray(s, dtype=float)
    horizontal = np.hypot(s[..., 0], s[..., 1])
    distance = np.hypot(horizontal - geometry.coxa, s[..., 2])
    inner = abs(geometry.femur - geometry.tibia) + margin
    outer = geometry.femur + geometry.tibia - margin
    return np.isfinite(distance) & (distance >= inner) & (distance <= outer) & (
        horizontal > geometry.coxa / 2 + margin
    )


# -- plain-float kernels for the control tick ------------------------------------------------------------
# The same formulas as leg_forward, leg_inverse and leg_jacobian_inverse, one leg at a time in Python floats:
# on the six legs of one tick numpy's per-call overhead dominates (figures: README, Performance). Rows are
# sequences of (q1, q2, q3) or (x, y, z); results are lists of tuples. tests/test_twins.py holds each one to
# its numpy twin.


def leg_trig_rows(q_rows) -> list[tuple[float, float, float, float, float, float, float]]:
    """(cos q1, sin q1, cos q2, sin q2, cos(q2 + q3), sin(q2 + q3), sin q3) per row of joint angles (rad): what
    `leg_forward_rows` and `leg_jacobian_solve_rows` both work out, so that one tick's joints need them once."""
    cos, sin = math.cos, math.sin
    return [(cos(q1), sin(q1), cos(q2), sin(q2), cos(q2 + q3), sin(q2 + q3), sin(q3)) for q1, q2, q3 in q_rows]


def leg_forward_rows(q_rows, geometry: LegGeometry, *, trig=None) -> list[tuple[float, float, float]]:
    """Feet (mm, leg frames) for rows of joint angles (rad): `leg_forward` in floats (`trig`: their
    `leg_trig_rows`, when known)."""
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    out = []
    for c1, s1, c2, s2, c23, s23, _ in (leg_trig_rows(q_rows) if trig is None else trig):
        r = l1 + l2 * c2 + l3 * c23
        out.append((c1 * r, s1 * r, -(l2 * s2 + l3 * s23)))
    return out


def leg_forward_terms_rows(q_rows, geometry: LegGeometry) -> list[tuple[float, ...]]:
    """What forward kinematics and J⁻¹(q) are made of, per row of joint angles (rad): (c1, s1, c23, s23, s3, ρ,
    a, b) as docs/model.md, "The Jacobian" names them (ρ, a, b in mm). The foot (leg frame) is (ρ·c1, ρ·s1, −a)."""
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    cos, sin = math.cos, math.sin
    terms = []
    for q1, q2, q3 in q_rows:
        q23 = q2 + q3
        c23, s23 = cos(q23), sin(q23)
        b = l2 * cos(q2) + l3 * c23  # femur and tibia's horizontal reach, mm
        terms.append((cos(q1), sin(q1), c23, s23, sin(q3), l1 + b, l2 * sin(q2) + l3 * s23, b))
    return terms


def reach_clearances(rows, origins, geometry: LegGeometry, margin: float = 0.0) -> list[float] | None:
    """How far (mm) each body-frame point of `rows` may move and stay reachable by its leg with `margin` mm to spare
    (`in_workspace`'s bounds: the distance from the femur joint and from the coxa axis change by no more than the
    move); None if a point is not reachable now (a NaN is not). Point j belongs to leg j mod len(origins) (the legs'
    mounts as (x, y, z) rows, mm), as a (k, 6, 3) stack of points flattens."""
    l1 = geometry.coxa
    inner, outer, out_from_axis = abs(geometry.femur - geometry.tibia) + margin, geometry.femur + geometry.tibia - margin, \
        l1 / 2 + margin
    hypot, legs = math.hypot, len(origins)
    clearances = []
    for j, (x, y, z) in enumerate(rows):
        ox, oy, oz = origins[j % legs]
        horizontal = hypot(x - ox, y - oy)
        distance = hypot(horizontal - l1, z - oz)
        if not (inner <= distance <= outer and horizontal > out_from_axis):  # NaN fails too
            return None
        near = distance - inner if distance - inner < outer - distance else outer - distance
        clearances.append(near if near < horizontal - out_from_axis else horizontal - out_from_axis)
    return clearances


def leg_inverse_rows(s_rows, geometry: LegGeometry, *,
                     names: Sequence[str] | None = None) -> list[tuple[float, float, float]]:
    """Joint angles (rad) for rows of leg-frame feet (mm): `leg_inverse` in floats.

    Raises UnreachableError naming the first unreachable or non-finite target's
    leg (`names[i]`, else its row), as `leg_inverse` does.
    """
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    k = l2 * l2 + l3 * l3
    d = 2 * l2 * l3
    atan2, sin, cos = math.atan2, math.sin, math.cos
    out = []
    for sx, sy, sz in s_rows:
        horizontal = math.hypot(sx, sy)
        big_l = horizontal - l1
        cos_q3 = (sz * sz + big_l * big_l - k) / d
        if not (abs(cos_q3) <= 1.0 and horizontal > 0.0):  # also catches NaN and inf
            raise _unreachable(_label((len(out),), names, "target"), sx, sy, sz, geometry)
        q3 = math.acos(cos_q3)
        out.append((atan2(sy, sx), atan2(-sz, big_l) - atan2(l3 * sin(q3), l2 + l3 * cos(q3)), q3))
    return out


def leg_jacobian_solve_rows(q_rows, ds_rows, geometry: LegGeometry, *, tolerance: float = SINGULARITY_TOLERANCE,
                            names: Sequence[str] | None = None, trig=None) -> list[tuple[float, float, float]]:
    """Δq = J⁻¹(q)·Δs (rad) for rows of joint angles (rad) and foot increments (mm), in floats (`trig`: the
    joints' `leg_trig_rows`, when known).

    Raises SingularPoseError naming the leg within `tolerance` of a singularity
    (as `leg_jacobian_inverse` defines it).
    """
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    out = []
    for q, (c1, s1, c2, s2, c23, s23, s3), (dx, dy, dz) in zip(
            q_rows, leg_trig_rows(q_rows) if trig is None else trig, ds_rows, strict=True):
        r = l1 + l2 * c2 + l3 * c23
        if not (abs(s3) >= tolerance and abs(r) >= tolerance):
            raise _singular(_label((len(out),), names, "leg"), tuple(q), s3, r, tolerance)
        b = l2 * c2 + l3 * c23
        a = l2 * s2 + l3 * s23
        d2 = l2 * s3
        d3 = l2 * l3 * s3
        out.append((
            -s1 / r * dx + c1 / r * dy,
            c1 * c23 / d2 * dx + s1 * c23 / d2 * dy - s23 / d2 * dz,
            -c1 * b / d3 * dx - s1 * b / d3 * dy + a / d3 * dz,
        ))
    return out
