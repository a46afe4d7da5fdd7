"""Named poses: the joint angles of sit, stand, transport and zero (docs/model.md, "Named poses and staged moves").

Pure functions of the geometry: the robot description supplies the numbers
(`hexapod.robot.pose_joint_angles(config, name)` does that).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from hexapod.kinematics import LegGeometry, body_to_leg, leg_inverse

__all__ = ["POSE_NAMES", "PoseName", "named_pose"]


class PoseName(StrEnum):
    """The named poses; the value is the name used on the command line and in records."""

    SIT = "sit"
    STAND = "stand"
    TRANSPORT = "transport"
    ZERO = "zero"


POSE_NAMES = tuple(p.value for p in PoseName)


def named_pose(name: str | PoseName, *, start_positions: NDArray, origins: NDArray, geometry: LegGeometry,
               sit_z: float, transport_deg: Sequence[float], left: Sequence[bool],
               names: Sequence[str] | None = None) -> NDArray:
    """(6, 3) joint angles (rad) of a named pose.

    stand: the start positions (body frame, mm); sit: the start x, y at z = sit_z
    (mm, the body rests on the floor); transport: coxa as standing, femur and
    tibia at transport_deg (deg); zero: the calibration reference — coxa
    perpendicular to the body side (q1 = 0 on the right, π on the left), femur
    horizontal (q2 = 0), tibia vertical (q3 = π/2). UnreachableError names the leg.
    """
    try:
        pose = PoseName(name)
    except ValueError:
        raise ValueError(f"unknown pose {name!r}; known: {', '.join(POSE_NAMES)}") from None
    stand = leg_inverse(body_to_leg(start_positions, origins), geometry, names=names)
    if pose is PoseName.STAND:
        return stand
    if pose is PoseName.SIT:
        sit = np.array(start_positions, dtype=float)
        sit[:, 2] = sit_z
        return leg_inverse(body_to_leg(sit, origins), geometry, names=names)
    if pose is PoseName.TRANSPORT:
        q = stand.copy()
        q[:, 1:] = np.radians(transport_deg)
        return q
    q = np.zeros((6, 3))
    q[:, 0] = [math.pi if is_left else 0.0 for is_left in left]
    q[:, 2] = math.pi / 2
    return q
