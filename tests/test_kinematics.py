"""Leg kinematics: forward, inverse (knee-down), Jacobian and its closed-form inverse.

docs/model.md, "Leg kinematics" and "The Jacobian".
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexapod.kinematics import (
    LegGeometry,
    SingularPoseError,
    UnreachableError,
    body_pose,
    body_to_leg,
    in_workspace,
    leg_forward,
    leg_inverse,
    leg_jacobian,
    leg_jacobian_inverse,
    leg_to_body,
    mount_transform,
    planar_pose,
    transform_points,
)

GEOMETRY = LegGeometry(45.0, 90.0, 150.0)



def _r(q) -> float:
    return 45.0 + 90.0 * math.cos(q[1]) + 150.0 * math.cos(q[1] + q[2])


# Knee-down branch, away from the singularities: sin q3 and r (the foot's distance from the coxa axis)
# bounded away from 0; r < 0 is outside the inverse's domain (docs/model.md, "Leg kinematics").
knee_down = st.tuples(
    st.floats(-math.pi + 0.01, math.pi - 0.01),
    st.floats(-1.2, 0.8),
    st.floats(0.2, 2.6),
).filter(lambda q: _r(q) > 5.0)


def test_forward_matches_the_dh_product():
    """s = A1·A2·A3 applied to the origin, with the DH matrices of docs/model.md, "Leg kinematics"."""
    def rot_z(a):
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def trans_x(d):
        m = np.eye(4)
        m[0, 3] = d
        return m

    rot_x_m90 = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]])
    rng = np.random.default_rng(1)
    for q in rng.uniform(-2, 2, size=(20, 3)):
        k = (rot_z(q[0]) @ trans_x(45) @ rot_x_m90 @ rot_z(q[1]) @ trans_x(90) @ rot_z(q[2]) @ trans_x(150))
        np.testing.assert_allclose(leg_forward(q, GEOMETRY), k[:3, 3], atol=1e-9)


def test_straight_leg_and_sign_of_q2():
    np.testing.assert_allclose(leg_forward([0, 0, 0], GEOMETRY), [285.0, 0.0, 0.0])
    assert leg_forward([0, 0.3, 0], GEOMETRY)[2] < 0  # positive q2 lowers the foot


@settings(max_examples=300, deadline=None)
@given(knee_down)
def test_inverse_of_forward_is_identity_on_the_knee_down_branch(q):
    q = np.array(q)
    back = leg_inverse(leg_forward(q, GEOMETRY), GEOMETRY)
    np.testing.assert_allclose(back, q, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(knee_down)
def test_jacobian_matches_central_differences(q):
    q = np.array(q)
    h = 1e-6
    numeric = np.empty((3, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        numeric[:, j] = (leg_forward(q + dq, GEOMETRY) - leg_forward(q - dq, GEOMETRY)) / (2 * h)
    np.testing.assert_allclose(leg_jacobian(q, GEOMETRY), numeric, atol=1e-5)


@settings(max_examples=200, deadline=None)
@given(knee_down)
def test_closed_form_inverse_jacobian_inverts_j(q):
    q = np.array(q)
    product = leg_jacobian_inverse(q, GEOMETRY) @ leg_jacobian(q, GEOMETRY)
    np.testing.assert_allclose(product, np.eye(3), atol=1e-9)


def test_functions_broadcast_over_six_legs():
    rng = np.random.default_rng(2)
    q = np.column_stack((rng.uniform(-3, 3, 6), rng.uniform(-1, 0.5, 6), rng.uniform(0.5, 2.0, 6)))
    s = leg_forward(q, GEOMETRY)
    assert s.shape == (6, 3)
    assert leg_jacobian(q, GEOMETRY).shape == (6, 3, 3)
    for i in range(6):
        np.testing.assert_allclose(s[i], leg_forward(q[i], GEOMETRY))
        np.testing.assert_allclose(leg_jacobian_inverse(q, GEOMETRY)[i], leg_jacobian_inverse(q[i], GEOMETRY))
    np.testing.assert_allclose(leg_inverse(s, GEOMETRY), q, atol=1e-9)


def test_unreachable_target_raises_naming_it():
    with pytest.raises(UnreachableError, match=r"beyond the reach femur \+ tibia = 240.0 mm"):
        leg_inverse([400.0, 0.0, -50.0], GEOMETRY)
    with pytest.raises(UnreachableError, match="closer than"):
        leg_inverse([50.0, 0.0, 0.0], GEOMETRY)
    targets = np.array([[150.0, 0.0, -100.0], [150.0, 0.0, -100.0], [0.0, 500.0, 0.0]])
    with pytest.raises(UnreachableError, match=r"right_front at \(0.0, 500.0, 0.0\)"):
        leg_inverse(targets, GEOMETRY, names=["left_front", "left_middle", "right_front"])


def test_nan_target_raises_instead_of_returning_nan():
    with pytest.raises(UnreachableError, match="not finite"):
        leg_inverse([math.nan, 0.0, -100.0], GEOMETRY)


def test_singular_poses_raise():
    with pytest.raises(SingularPoseError, match="singularity"):
        leg_jacobian_inverse([0.1, -0.2, 0.0], GEOMETRY)  # stretched knee: sin q3 = 0
    # Foot over the coxa axis: r = l1 + l2 cos q2 + l3 cos(q2+q3) = 0.
    q2 = 0.0
    q3 = math.acos(-(45.0 + 90.0) / 150.0)
    with pytest.raises(SingularPoseError, match="r = "):
        leg_jacobian_inverse([0.0, q2, q3], GEOMETRY)
    # Just outside the documented tolerance it is fine.
    leg_jacobian_inverse([0.1, -0.2, 2e-3], GEOMETRY)


def test_geometry_rejects_bad_lengths():
    with pytest.raises(ValueError, match="femur"):
        LegGeometry(45.0, -1.0, 150.0)


def test_workspace_check_agrees_with_inverse():
    rng = np.random.default_rng(3)
    points = rng.uniform(-300, 300, size=(2000, 3))
    ok = in_workspace(points, GEOMETRY)
    for p, inside in zip(points[:400], ok[:400], strict=True):
        if inside:
            leg_inverse(p, GEOMETRY)  # must not raise
    assert 0 < ok.sum() < len(points)


def test_body_pose_transforms():
    pose = planar_pose(10.0, 20.0, 5.0, math.pi / 2)
    np.testing.assert_allclose(transform_points(pose, [1.0, 0.0, 0.0]), [10.0, 21.0, 5.0], atol=1e-12)
    np.testing.assert_allclose(body_pose(10.0, 20.0, 5.0, yaw=math.pi / 2), pose, atol=1e-12)
    full = body_pose(0, 0, 0, roll=0.1, pitch=0.2, yaw=0.3)
    np.testing.assert_allclose(full[:3, :3] @ full[:3, :3].T, np.eye(3), atol=1e-12)
    # Rot(Z)·Rot(Y)·Rot(X): a pure roll turns +y towards +z.
    np.testing.assert_allclose(transform_points(body_pose(0, 0, 0, roll=math.pi / 2), [0, 1, 0]), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(transform_points(body_pose(0, 0, 0, pitch=math.pi / 2), [0, 0, 1]), [1, 0, 0], atol=1e-12)


def test_mount_transform_is_the_translation_by_t_i():
    origins = np.array([[-75.0, 120.0], [90.0, 0.0]])
    feet_body = np.array([[-220.0, 200.0, -100.0], [250.0, 50.0, -100.0]])
    legs = body_to_leg(feet_body, origins)
    np.testing.assert_allclose(legs, [[-145.0, 80.0, -100.0], [160.0, 50.0, -100.0]])
    np.testing.assert_allclose(leg_to_body(legs, origins), feet_body)
    np.testing.assert_allclose(transform_points(mount_transform(origins[0]), legs[0]), feet_body[0])
