"""Frames for the outside world, ROS REP 103: `base_link` and `odom` have x forward, y left, z up.

Inside, the body frame has x to the right and y forward (SPEC, `hexapod.kinematics`);
it is `base_link` turned −90° about z, published as the fixed link `body`.
Lengths cross this boundary in metres (ROS, Foxglove, URDF), angles in rad,
rotations as unit quaternions (x, y, z, w).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.gait import Odometry

__all__ = [
    "BASE_FRAME",
    "BODY_FRAME",
    "BODY_YAW",
    "MM",
    "ODOM_FRAME",
    "Quaternion",
    "body_to_base",
    "multiply",
    "odom_to_base",
    "rotate",
    "rpy_quaternion",
    "yaw_quaternion",
]

MM = 1e-3
"""One millimetre in metres."""

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
BODY_FRAME = "body"

BODY_YAW = -math.pi / 2
"""rad: the body frame (x right, y forward) is base_link (x forward, y left) turned by this about z."""

Quaternion = tuple[float, float, float, float]
"""(x, y, z, w), unit length."""


def body_to_base(points: ArrayLike) -> NDArray:
    """Points (..., 3) in the body frame (x right, y forward, z up) → base_link (x forward, y left, z up), same units."""
    p = np.asarray(points, dtype=float)
    return np.stack((p[..., 1], -p[..., 0], p[..., 2]), axis=-1)


def yaw_quaternion(yaw: float) -> Quaternion:
    """A rotation by `yaw` rad about z (counter-clockwise seen from above)."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def rpy_quaternion(roll: float, pitch: float, yaw: float) -> Quaternion:
    """URDF's fixed-axis roll (x), pitch (y), yaw (z), rad: R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """The rotation a·b (b first, then a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def rotate(q: Quaternion, v: ArrayLike) -> NDArray:
    """The vector v (3,) rotated by q."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def odom_to_base(odometry: Odometry, height: float) -> tuple[tuple[float, float, float], Quaternion]:
    """The transform odom → base_link: translation (m) and rotation, for a body `height` mm above the floor."""
    return (odometry.x * MM, odometry.y * MM, height * MM), yaw_quaternion(odometry.heading)
