"""The robot as a URDF, generated from the robot description the way the MJCF is (`hexapod urdf`).

Links: `base_link` (REP 103: x forward, y left, z up; it carries the body
plate), the fixed `body` link (the controller's body frame, x right, y
forward: base_link turned −90° about z), and per leg NAME the links
NAME_coxa, NAME_femur, NAME_tibia and NAME_foot, with revolute joints NAME_coxa,
NAME_femur, NAME_tibia (the joint angles q1, q2, q3 of `hexapod.kinematics`)
and the fixed joint NAME_foot. The joint axes and origins are exactly those
of `leg_forward` (and of the MJCF): q1 about z at the mount point, Rot(X, −π/2),
q2 and q3 about the horizontal axis across the leg; the foot point is the
tibia's tip. Limits are each servo's calibrated [min, max] as joint angles;
shapes and masses come from [sim] (cylinders for the links, a sphere for the
foot, a box for the body). URDF units: m, kg, rad.

`kinematic_tree` is the one description both the URDF text and the /tf
publisher (`link_transforms`) are made from, so they cannot disagree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.bridges.frames import BASE_FRAME, BODY_FRAME, BODY_YAW, MM, Quaternion, multiply, rpy_quaternion, yaw_quaternion
from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.model.servo_mapping import servo_degrees_to_joint, wrap_joint_degrees
from hexapod.model.shapes import FOOT_MASS_SHARE, LINK_RADII, body_extent

__all__ = [
    "URDF_PACKAGE_URL",
    "Transform",
    "UrdfJoint",
    "build_urdf",
    "joint_names",
    "joint_positions",
    "kinematic_tree",
    "link_transforms",
]

URDF_PACKAGE_URL = "package://hexapod/urdf/hexapod.urdf"
"""Where Foxglove fetches the URDF from the server (its asset handler)."""

Transform = tuple[str, str, tuple[float, float, float], Quaternion]
"""(parent frame, child frame, translation m, rotation)."""


@dataclass(frozen=True)
class UrdfJoint:
    """One joint of the tree. xyz (m) and rpy (rad) place the child in the parent at q = 0; revolute about z."""

    name: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    leg: int | None = None
    """Index of the leg, or None for the body's fixed joint."""
    joint: int | None = None
    """0, 1, 2 for q1, q2, q3 (revolute); None for a fixed joint."""
    limits: tuple[float, float] | None = None
    """(lower, upper) rad of a revolute joint."""

    @property
    def revolute(self) -> bool:
        return self.joint is not None


def joint_names(config: RobotConfig) -> list[str]:
    """The 18 revolute joints in the order of the (6, 3) joint-angle arrays: NAME_coxa, NAME_femur, NAME_tibia per leg."""
    return [f"{leg.name}_{joint}" for leg in config.legs for joint in JOINT_NAMES]


def joint_positions(config: RobotConfig, q: ArrayLike) -> NDArray:
    """(6, 3) joint angles (rad) as the URDF's joints state them: each wrapped into its servo's window.

    The controller's q1 of a left leg may sit at −π − … or π + … (it is
    unwrapped for continuity); the URDF limits are the calibrated servo windows,
    so a joint-state reader that checks them gets the equivalent angle inside.
    """
    q = np.asarray(q, dtype=float)
    return np.stack([np.radians(wrap_joint_degrees(np.degrees(q[leg.index]), leg.joints)) for leg in config.legs])


def kinematic_tree(config: RobotConfig) -> list[UrdfJoint]:
    """Every joint from base_link down, parents before children."""
    g = config.geometry
    tree = [UrdfJoint(f"{BASE_FRAME}_to_{BODY_FRAME}", BASE_FRAME, BODY_FRAME, (0.0, 0.0, 0.0), (0.0, 0.0, BODY_YAW))]
    for leg in config.legs:
        n = leg.name
        ox, oy = leg.origin
        lo = servo_degrees_to_joint([j.min for j in leg.joints], leg.joints)
        hi = servo_degrees_to_joint([j.max for j in leg.joints], leg.joints)
        limits = [(float(min(a, b)), float(max(a, b))) for a, b in zip(lo, hi, strict=True)]
        tree += [
            UrdfJoint(f"{n}_coxa", BODY_FRAME, f"{n}_coxa", (ox * MM, oy * MM, 0.0), (0.0, 0.0, 0.0), leg.index, 0, limits[0]),
            UrdfJoint(f"{n}_femur", f"{n}_coxa", f"{n}_femur", (g.coxa * MM, 0.0, 0.0), (-math.pi / 2, 0.0, 0.0),
                      leg.index, 1, limits[1]),
            UrdfJoint(f"{n}_tibia", f"{n}_femur", f"{n}_tibia", (g.femur * MM, 0.0, 0.0), (0.0, 0.0, 0.0),
                      leg.index, 2, limits[2]),
            UrdfJoint(f"{n}_foot", f"{n}_tibia", f"{n}_foot", (g.tibia * MM, 0.0, 0.0), (0.0, 0.0, 0.0), leg.index),
        ]
    return tree


def link_transforms(tree: list[UrdfJoint], q: ArrayLike) -> list[Transform]:
    """Each joint's parent → child transform for joint angles q (6, 3) rad: origin, then the rotation about z by q."""
    q = np.asarray(q, dtype=float).tolist()
    out = []
    for j in tree:
        rotation = rpy_quaternion(*j.rpy)
        if j.revolute:
            rotation = multiply(rotation, yaw_quaternion(q[j.leg][j.joint]))
        out.append((j.parent, j.child, j.xyz, rotation))
    return out


# -- the URDF text ---------------------------------------------------------------------------------------

def _v(*values: float) -> str:
    return " ".join(repr(float(v)) for v in values)  # shortest round-trip text: the FK matches to the last bit


def _inertial(mass: float, xyz: tuple[float, float, float], ixx: float, iyy: float, izz: float, rpy=(0.0, 0.0, 0.0)) -> list[str]:
    return [
        "    <inertial>",
        f'      <origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>',
        f'      <mass value="{_v(mass)}"/>',
        f'      <inertia ixx="{_v(ixx)}" ixy="0.0" ixz="0.0" iyy="{_v(iyy)}" iyz="0.0" izz="{_v(izz)}"/>',
        "    </inertial>",
    ]


def _shape(geometry: str, xyz, rpy, material: str | None = None) -> list[str]:
    out = []
    for tag in ("visual", "collision"):
        out += [f"    <{tag}>", f'      <origin xyz="{_v(*xyz)}" rpy="{_v(*rpy)}"/>',
                f"      <geometry>{geometry}</geometry>"]
        if tag == "visual" and material:
            out.append(f'      <material name="{material}"/>')
        out.append(f"    </{tag}>")
    return out


def _link_along_x(name: str, length: float, radius: float, mass: float, material: str) -> list[str]:
    """A solid cylinder from the link's origin along its x axis (m, kg)."""
    ixx = mass * radius * radius / 2
    iyy = mass * (3 * radius * radius + length * length) / 12
    along_x = (0.0, math.pi / 2, 0.0)  # a URDF cylinder's axis is z
    return [f'  <link name="{name}">',
            *_inertial(mass, (length / 2, 0.0, 0.0), ixx, iyy, iyy),
            *_shape(f'<cylinder radius="{_v(radius)}" length="{_v(length)}"/>', (length / 2, 0.0, 0.0), along_x, material),
            "  </link>"]


def build_urdf(config: RobotConfig) -> str:
    """The URDF text of the robot (see the module docstring)."""
    s, g = config.sim, config.geometry
    half_x, half_y, bottom, top = (v * MM for v in body_extent(config.origins, config.poses.sit_z, s.foot_radius))
    # The plate in base_link: its forward (x) half-length is the body frame's y, its left (y) half-width the x.
    size = (2 * half_y, 2 * half_x, top - bottom)
    centre = (0.0, 0.0, (top + bottom) / 2)
    m = s.body_mass
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by `hexapod urdf` from the robot description {Path(config.path).name.replace('--', '- -')}. -->",
        '<robot name="hexapod">',
        '  <material name="body"><color rgba="0.20 0.35 0.60 1"/></material>',
        '  <material name="link"><color rgba="0.85 0.55 0.15 1"/></material>',
        '  <material name="foot"><color rgba="0.15 0.15 0.15 1"/></material>',
        f'  <link name="{BASE_FRAME}">',
        *_inertial(m, centre, m * (size[1] ** 2 + size[2] ** 2) / 12, m * (size[0] ** 2 + size[2] ** 2) / 12,
                   m * (size[0] ** 2 + size[1] ** 2) / 12),
        *_shape(f'<box size="{_v(*size)}"/>', centre, (0.0, 0.0, 0.0), "body"),
        "  </link>",
        f'  <link name="{BODY_FRAME}"/>',
    ]
    foot_mass = s.tibia_mass * FOOT_MASS_SHARE
    r_foot = s.foot_radius * MM
    for leg in config.legs:
        n = leg.name
        lines += _link_along_x(f"{n}_coxa", g.coxa * MM, LINK_RADII[0] * MM, s.coxa_mass, "link")
        lines += _link_along_x(f"{n}_femur", g.femur * MM, LINK_RADII[1] * MM, s.femur_mass, "link")
        lines += _link_along_x(f"{n}_tibia", g.tibia * MM, LINK_RADII[2] * MM, s.tibia_mass - foot_mass, "link")
        i_foot = 2 * foot_mass * r_foot * r_foot / 5
        lines += [f'  <link name="{n}_foot">', *_inertial(foot_mass, (0.0, 0.0, 0.0), i_foot, i_foot, i_foot),
                  *_shape(f'<sphere radius="{_v(r_foot)}"/>', (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), "foot"), "  </link>"]
    torques = (s.coxa_torque, s.femur_torque, s.tibia_torque)
    for j in kinematic_tree(config):
        kind = "revolute" if j.revolute else "fixed"
        lines += [f'  <joint name="{j.name}" type="{kind}">', f'    <parent link="{j.parent}"/>',
                  f'    <child link="{j.child}"/>', f'    <origin xyz="{_v(*j.xyz)}" rpy="{_v(*j.rpy)}"/>']
        if j.revolute:
            effort = torques[j.joint] * 0.0980665  # kg·cm → N·m
            lines += ['    <axis xyz="0 0 1"/>',
                      f'    <limit lower="{_v(j.limits[0])}" upper="{_v(j.limits[1])}" effort="{_v(effort)}" '
                      f'velocity="{_v(8.0)}"/>']
        lines.append("  </joint>")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
