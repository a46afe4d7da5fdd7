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
from hexapod.model.body_pose import BodyPose, pose_rotation

__all__ = [
    "BASE_FRAME",
    "BODY_FRAME",
    "BODY_YAW",
    "MM",
    "ODOM_FRAME",
    "STANCE_FRAME",
    "Quaternion",
    "Transform",
    "body_in_odom",
    "body_to_base",
    "compose",
    "imu_to_base",
    "multiply",
    "odom_to_base",
    "pose_quaternion",
    "quaternion_rpy",
    "rotate",
    "rpy_quaternion",
    "yaw_quaternion",
]

MM = 1e-3
"""One millimetre in metres."""

ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
BODY_FRAME = "body"
STANCE_FRAME = "stance"
"""base_link with the body pose at neutral: the odometry's pose (level) at the neutral standing height."""

BODY_YAW = -math.pi / 2
"""rad: the body frame (x right, y forward) is base_link (x forward, y left) turned by this about z."""

Quaternion = tuple[float, float, float, float]
"""(x, y, z, w), unit length."""

Transform = tuple[tuple[float, float, float], Quaternion]
"""A frame in its parent: translation (m) and rotation."""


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


def odom_to_base(odometry: Odometry, height: float) -> Transform:
    """The transform odom → base_link: translation (m) and rotation, for a body `height` mm above the floor."""
    return (odometry.x * MM, odometry.y * MM, height * MM), yaw_quaternion(odometry.heading)


def pose_quaternion(pose: BodyPose) -> Quaternion:
    """The body pose's rotation in REP 103 axes: roll about x forward, pitch about y left, yaw about z.

    The body frame's roll (about y forward, + = right side down) is REP 103's
    roll; its pitch (about x right, + = nose up) is REP 103's −pitch (+ = nose
    down); yaw is the same. Rz·Rx_body·Ry_body becomes Rz·Ry·Rx, URDF's order.
    """
    return rpy_quaternion(pose.roll, -pose.pitch, pose.yaw)


def body_in_odom(odometry: Odometry, pose: BodyPose, feet: ArrayLike) -> tuple[Transform, Transform]:
    """(odom → stance, stance → base_link) from the odometry, the executed body pose and the feet (6, 3), mm, body frame.

    The feet are put back into the neutral standing frame (R·p + t, see
    `BodyPose`); the lowest is on the floor, which sets the stance frame's
    height. base_link sits in stance where the pose puts it, turned by
    `pose_quaternion`; `compose` gives odom → base_link.
    """
    t = np.array([pose.x, pose.y, pose.z])
    neutral = np.asarray(feet, dtype=float) @ pose_rotation(pose.roll, pose.pitch, pose.yaw).T + t
    offset = body_to_base(t) * MM
    return (odom_to_base(odometry, -float(neutral[:, 2].min())),
            ((float(offset[0]), float(offset[1]), float(offset[2])), pose_quaternion(pose)))


def compose(parent: Transform, child: Transform) -> Transform:
    """The transform parent ∘ child (a frame given in a frame given in the outer one): translation, rotation."""
    (pt, pq), (ct, cq) = parent, child
    xyz = np.asarray(pt, dtype=float) + rotate(pq, ct)
    return (float(xyz[0]), float(xyz[1]), float(xyz[2])), multiply(pq, cq)


def imu_to_base(orientation: ArrayLike, angular_velocity: ArrayLike,
                linear_acceleration: ArrayLike) -> tuple[Quaternion, NDArray, NDArray]:
    """An IMU reading in body axes → REP 103 (base_link axes): orientation (x, y, z, w), rad/s, m/s².

    orientation: (w, x, y, z), body axes → the filter's earth frame (z up, in
    body-style axes); the result takes base_link axes to that earth frame in
    REP 103 axes (x forward, y left), the body frame's fixed turn conjugated in.
    """
    w, x, y, z = (float(v) for v in orientation)
    turn = yaw_quaternion(BODY_YAW)
    inverse = (-turn[0], -turn[1], -turn[2], turn[3])
    return (multiply(multiply(turn, (x, y, z, w)), inverse), body_to_base(angular_velocity),
            body_to_base(linear_acceleration))


def quaternion_rpy(q: Quaternion) -> tuple[float, float, float]:
    """REP 103 roll (about x), pitch (about y), yaw (about z), rad, of q = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    x, y, z, w = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
