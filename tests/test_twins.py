"""Each plain-float kernel of the control tick against its numpy twin (docs/model.md states the formulas).

The tick runs the six legs in Python floats because numpy's per-call overhead
dominates on (6, 3) arrays; the numpy functions are the reference. Hypothesis
draws the inputs; the two must agree to rounding, and raise the same error,
naming the same leg, where the input is out of reach or singular.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hexapod.drivers.servo import ServoArray
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import (
    GROUP_A,
    THESIS_TRIPOD,
    Command,
    GaitPlanner,
    GaitStep,
    JointIntegrator,
    Twist,
    arc_coefficients,
    arc_displacement,
    pose_shift,
    stride_envelope,
    stride_reach,
    stride_rows,
    stride_shift,
    swing_height,
    unwrap_coxa,
)
from hexapod.kinematics import (
    LegGeometry,
    SingularPoseError,
    UnreachableError,
    body_to_leg,
    in_workspace,
    leg_forward,
    leg_forward_rows,
    leg_forward_terms_rows,
    leg_inverse,
    leg_inverse_rows,
    leg_jacobian_inverse,
    leg_jacobian_solve_rows,
    leg_to_body,
    reach_clearances,
)
from hexapod.model.servo_mapping import servo_degrees_to_joint
from hexapod.robot import pose_joint_angles

NAMES = ["left_front", "left_middle", "left_rear", "right_front", "right_middle", "right_rear"]

geometries = st.builds(LegGeometry, st.floats(10.0, 80.0), st.floats(40.0, 150.0), st.floats(60.0, 220.0))
angle = st.floats(-math.pi, math.pi)
joint_rows = st.lists(st.tuples(angle, st.floats(-1.5, 1.5), st.floats(-3.0, 3.0)), min_size=6, max_size=6)
knee_down_rows = st.lists(st.tuples(angle, st.floats(-1.2, 0.8), st.floats(0.2, 2.6)), min_size=6, max_size=6)
twists = st.tuples(st.floats(-150.0, 150.0), st.floats(-1.0, 1.0))
SLOW = settings(max_examples=150, deadline=None)


def _r(q, g: LegGeometry) -> float:
    return g.coxa + g.femur * math.cos(q[1]) + g.tibia * math.cos(q[1] + q[2])


# -- kinematics ------------------------------------------------------------------------------------------

@SLOW
@given(joint_rows, geometries)
def test_forward_rows_are_leg_forward(q, geometry):
    np.testing.assert_allclose(leg_forward_rows(q, geometry), leg_forward(np.array(q), geometry), rtol=0, atol=1e-9)


@SLOW
@given(knee_down_rows, geometries)
def test_inverse_rows_are_leg_inverse(q, geometry):
    assume(all(_r(row, geometry) > 1.0 for row in q))
    feet = leg_forward(np.array(q), geometry)
    np.testing.assert_allclose(leg_inverse_rows(feet.tolist(), geometry), leg_inverse(feet, geometry),
                               rtol=0, atol=1e-9)


@SLOW
@given(knee_down_rows, geometries, st.integers(0, 5), st.sampled_from(["far", "axis", "nan", "inf"]))
def test_inverse_rows_raise_what_leg_inverse_raises_naming_the_leg(q, geometry, leg, how):
    """One foot pushed out of reach (along its direction to twice the leg's whole length: 5× as far is not always
    out of reach, a folded leg's foot sits near the coxa), onto the coxa axis, or to a non-finite value."""
    assume(all(_r(row, geometry) > 1.0 for row in q))
    feet = leg_forward(np.array(q), geometry)
    if how == "far":
        feet[leg] *= 2.0 * (geometry.coxa + geometry.femur + geometry.tibia) / float(np.linalg.norm(feet[leg]))
    elif how == "axis":
        feet[leg, :2] = 0.0
    else:
        feet[leg, 2 if how == "inf" else 0] = math.inf if how == "inf" else math.nan
    with pytest.raises(UnreachableError) as numpy_error:
        leg_inverse(feet, geometry, names=NAMES)
    with pytest.raises(UnreachableError) as float_error:
        leg_inverse_rows(feet.tolist(), geometry, names=NAMES)
    assert str(float_error.value) == str(numpy_error.value)
    assert str(float_error.value).startswith(NAMES[leg] + " at ")


@SLOW
@given(knee_down_rows, st.lists(st.tuples(*[st.floats(-5.0, 5.0)] * 3), min_size=6, max_size=6), geometries)
def test_jacobian_solve_rows_are_the_inverse_jacobian_times_the_step(q, ds, geometry):
    assume(all(_r(row, geometry) > 1.0 for row in q))
    expected = np.einsum("nij,nj->ni", leg_jacobian_inverse(np.array(q), geometry), np.array(ds))
    np.testing.assert_allclose(leg_jacobian_solve_rows(q, ds, geometry), expected, rtol=1e-12, atol=1e-12)


@SLOW
@given(knee_down_rows, geometries, st.integers(0, 5), st.booleans())
def test_jacobian_solve_rows_raise_what_the_inverse_jacobian_raises_naming_the_leg(q, geometry, leg, stretched):
    """One leg put at a singularity: knee stretched (sin q3 = 0) or foot over the coxa axis (r = 0)."""
    assume(all(_r(row, geometry) > 1.0 for row in q))
    q = [list(row) for row in q]
    if stretched:
        q[leg][2] = 0.0
    else:
        c = -(geometry.coxa + geometry.femur) / geometry.tibia
        assume(abs(c) <= 1.0)
        q[leg][1:] = [0.0, math.acos(c)]
    with pytest.raises(SingularPoseError) as numpy_error:
        leg_jacobian_inverse(np.array(q), geometry, names=NAMES)
    with pytest.raises(SingularPoseError) as float_error:
        leg_jacobian_solve_rows(q, [(1.0, 0.0, 0.0)] * 6, geometry, names=NAMES)
    assert str(float_error.value) == str(numpy_error.value)
    assert f"rad of {NAMES[leg]} are within" in str(float_error.value)


# -- gait: arcs, the planner, the integrator -------------------------------------------------------------

@SLOW
@given(twists, st.floats(0.0, 2.0), st.lists(st.tuples(*[st.floats(-300.0, 300.0)] * 3), min_size=1, max_size=6))
def test_arc_coefficients_are_arc_displacement(twist, t, points):
    c, s, ex, ey = arc_coefficients(*twist, t)
    moved = [(c * x - s * y + ex, s * x + c * y + ey, z) for x, y, z in points]
    np.testing.assert_allclose(moved, arc_displacement(np.array(points), twist, t), rtol=0, atol=1e-9)


@SLOW
@given(twists, st.floats(0.0, 60.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0),
       st.lists(st.tuples(*[st.floats(-300.0, 300.0)] * 3), min_size=6, max_size=6))
def test_stride_rows_are_the_stride_envelope(twist, height, ahead, behind, start):
    rows = stride_rows(start, *twist, height, ahead, behind)
    envelope = stride_envelope(np.array(start), twist, height, ahead, behind)
    assert np.array_equal(np.array(rows).reshape(envelope.shape), envelope)  # the same operations, bit for bit


@SLOW
@given(geometries, st.floats(0.0, 20.0), st.floats(0.0, 150.0),
       st.lists(st.tuples(*[st.floats(-1.0, 1.0)] * 3), min_size=6, max_size=18),
       st.lists(st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0), st.floats(-10.0, 10.0)), min_size=6,
                max_size=6), st.sampled_from([None, math.nan, math.inf]))
def test_reach_clearances_reach_what_in_workspace_reaches(geometry, margin, spread, noise, origins, spoiled):
    """`reach_clearances` has clearances exactly when all the points are reachable by their legs (point j by leg
    j mod 6), as the numpy check says — also with one coordinate NaN or infinite. The points are spread by up to
    `spread` mm about a reachable foot of each leg, so that both answers come up."""
    legs = [origins[j % 6] for j in range(len(noise))]
    foot = (geometry.coxa + 0.7 * geometry.femur, 0.3 * geometry.femur, -0.6 * geometry.tibia)
    points = [(ox + foot[0] + spread * a, oy + foot[1] + spread * b, oz + foot[2] + spread * c)
              for (a, b, c), (ox, oy, oz) in zip(noise, legs, strict=True)]
    if spoiled is not None:
        points[len(points) // 2] = (spoiled, *points[len(points) // 2][1:])
    expected = bool(np.all(in_workspace(np.array(points) - np.array(legs), geometry, margin)))
    assert (reach_clearances(points, origins, geometry, margin) is not None) is expected


def test_a_strides_points_move_no_farther_than_the_twist_bound():
    """`stride_shift`: between two twists every point of the stride (`stride_rows`, the same start) moves by at most
    the bound — which is tight to a small factor (some point goes beyond half of it)."""
    rng = np.random.default_rng(26)
    tightest = 0.0
    for _ in range(400):
        start = rng.uniform(-300.0, 300.0, (6, 3)).tolist()
        ahead, behind = rng.uniform(0.05, 1.0, 2)
        twist = (rng.uniform(-400.0, 400.0), rng.uniform(-1.5, 1.5))
        other = (twist[0] + rng.normal(0.0, 20.0), twist[1] + rng.normal(0.0, 0.05))
        if rng.uniform() < 0.3:  # a straight walk speeding up or slowing, a spin changing
            other = (other[0], twist[1]) if rng.uniform() < 0.5 else (twist[0], other[1])
        moved = np.linalg.norm(np.array(stride_rows(start, *other, 30.0, ahead, behind))
                               - np.array(stride_rows(start, *twist, 30.0, ahead, behind)), axis=1).max()
        bound = stride_shift(twist, other, stride_reach(start, ahead, behind))
        assert moved <= bound * (1 + 1e-9) + 1e-9, (twist, other, moved, bound)
        tightest = max(tightest, moved / bound)
    assert tightest > 0.5


def test_a_body_frame_point_moves_no_farther_than_the_pose_bound():
    """`pose_shift`: when the body pose changes, a neutral-frame point within `extent` of the body centre (in the
    body frame) moves in the body frame by at most the bound — tight to a small factor."""
    from hexapod.model.body_pose import BodyPose
    rng = np.random.default_rng(27)
    tightest = 0.0
    for _ in range(400):
        pose = BodyPose(*rng.uniform(-30.0, 30.0, 3), *rng.uniform(-0.3, 0.3, 3))
        step = rng.normal(0.0, [2.0, 2.0, 2.0, 0.02, 0.02, 0.02])
        if rng.uniform() < 0.5:
            step[:3] = 0.0  # a turn alone (the levelling's)
        other = BodyPose(*(np.array([pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw]) + step))
        points = rng.uniform(-350.0, 350.0, (12, 3))
        before, after = pose.feet_in_body(points), other.feet_in_body(points)
        extent = float(np.linalg.norm(before, axis=1).max())
        moved = float(np.linalg.norm(after - before, axis=1).max())
        bound = pose_shift(pose, other, extent)
        assert moved <= bound * (1 + 1e-9) + 1e-9, (pose, other, moved, bound)
        tightest = max(tightest, moved / bound)
    assert tightest > 0.5
    assert pose_shift(None, None, 100.0) == 0.0


def test_a_reach_clearance_holds_only_points_that_stay_in_the_workspace():
    """`reach_clearances`: every point moved by less than its clearance is still reachable with the margin (the
    numpy check), for other leg proportions too; and the bound is tight — moved by twice it, some are not."""
    rng = np.random.default_rng(25)
    origins = [(60.0, 120.0, 0.0), (80.0, 0.0, 0.0), (60.0, -120.0, 5.0)]
    beyond = 0
    for geometry in (LegGeometry(29.0, 84.0, 127.0), LegGeometry(45.0, 150.0, 90.0), LegGeometry(30.0, 100.0, 100.0)):
        for margin in (0.0, 10.0):
            for _ in range(300):
                legs = np.array(origins)
                points = legs + rng.uniform(-250.0, 250.0, legs.shape)
                clearances = reach_clearances(points.tolist(), origins, geometry, margin)
                if clearances is None:
                    continue
                directions = rng.normal(size=points.shape)
                directions /= np.linalg.norm(directions, axis=1)[:, None]
                radius = np.array(clearances)[:, None]
                assert np.all(in_workspace(points + directions * radius * 0.999 - legs, geometry, margin))
                beyond += not np.all(in_workspace(points + directions * radius * 2.0 - legs, geometry, margin))
    assert beyond > 50


def thesis_feet(start, twist: Twist, tick: int, ticks_per_phase: int, dt: float, step_height: float):
    """(6, 3) planned feet after `tick` ticks of a constant twist: the thesis' closed form, in numpy.

    Group A swings ahead along its arc in phase 0 (lifted by h·sin(π·t_s/(T/2))) and comes back in
    stance in phase 1; group B does the same half a period later, from one half-period's arc behind.
    """
    half = ticks_per_phase * dt
    if tick % (2 * ticks_per_phase) == 0:  # a period end: every foot is back at its start
        return np.array(start, dtype=float)
    first = tick <= ticks_per_phase
    t_s = (tick if first else tick - ticks_per_phase) * dt
    back = (-twist[0], -twist[1])
    ahead_of_start = arc_displacement(start, twist, half)
    behind_start = arc_displacement(start, back, half)
    feet = np.empty((6, 3))
    a = np.isin(np.arange(6), GROUP_A)
    if first:  # A swings from the start, B is in stance from the start
        feet[a] = arc_displacement(start[a], twist, t_s)
        feet[a, 2] += swing_height(t_s, half, step_height)
        feet[~a] = arc_displacement(start[~a], back, t_s)
    else:  # A in stance from ahead, B swings from behind
        feet[a] = arc_displacement(ahead_of_start[a], back, t_s)
        feet[~a] = arc_displacement(behind_start[~a], twist, t_s)
        feet[~a, 2] += swing_height(t_s, half, step_height)
    return feet


@settings(max_examples=40, deadline=None)
@given(st.one_of(
    st.builds(Command, st.floats(-120.0, 120.0).filter(lambda v: abs(v) > 1.0),
              st.one_of(st.just(math.inf), st.floats(150.0, 3000.0), st.floats(-3000.0, -150.0))),
    st.builds(Command.spin, st.floats(-0.6, 0.6).filter(lambda w: abs(w) > 0.01)),
))
def test_the_planner_tick_follows_the_thesis_closed_form(config, command):
    """A constant command latched per period: the float planner's feet are the numpy arcs and lift, tick by tick."""
    planner = GaitPlanner.from_config(config.with_gait(THESIS_TRIPOD), responsiveness="period")
    limited = planner.set_command(command).command
    twist = limited.twist
    n = planner.schedule.ticks_per_phase
    for tick in range(1, 2 * n + 1):
        step = planner.step()
        expected = thesis_feet(config.start_positions, twist, tick, n, planner.dt, planner.step_height)
        np.testing.assert_allclose(step.positions, expected, rtol=0, atol=1e-9, err_msg=f"tick {tick}")


@pytest.fixture(scope="module")
def stand(config):
    return pose_joint_angles(config, "stand")


@SLOW
@given(st.lists(st.tuples(*[st.floats(-0.3, 0.3)] * 3), min_size=6, max_size=6),
       st.lists(st.tuples(*[st.floats(-4.0, 4.0)] * 3), min_size=6, max_size=6),
       st.lists(st.booleans(), min_size=6, max_size=6), twists)
def test_the_integrators_float_jacobian_step_is_its_numpy_step(config, stand, dq, ds, swing, twist):
    """The tick's one pass over the legs (J⁻¹ factored, from the terms of the last joints) is q + J⁻¹(q)·Δs."""
    integrator = JointIntegrator("jacobian", config.geometry, config.origins, config.timing.dt, leg_names=NAMES)
    integrator.q = stand + np.array(dq)
    previous = integrator.feet
    step = GaitStep(previous + np.array(ds), previous, np.array(swing), 3, False, Twist(*twist))
    expected = integrator._jacobian_step_arrays(step)
    np.testing.assert_allclose(integrator.step(step), expected, rtol=0, atol=1e-12)
    # the same pass worked out the new joints' terms: exactly the kernel's forward kinematics of them
    assert np.array_equal(integrator.feet, integrator.feet_for(integrator.q))
    # and again from the joints the integrator made itself (from those terms)
    expected = integrator._jacobian_step_arrays(step)
    np.testing.assert_allclose(integrator.step(step), expected, rtol=0, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-0.3, 0.3)] * 3), min_size=6, max_size=6), st.integers(0, 5),
       st.tuples(*[st.floats(-4.0, 4.0)] * 3).filter(lambda d: max(map(abs, d)) > 1e-3))
def test_a_jacobian_step_leaves_the_legs_whose_feet_stay_exactly_as_they_were(config, stand, dq, leg, ds):
    """Δs = 0 for a foot (no twist, no plan of its own): its joints are kept as they are, not recomputed."""
    integrator = JointIntegrator("jacobian", config.geometry, config.origins, config.timing.dt, leg_names=NAMES)
    integrator.q = before = stand + np.array(dq)
    previous = integrator.feet
    moved = previous.copy()
    moved[leg] += ds
    step = GaitStep(moved, previous, np.zeros(6, bool), 3, False, Twist(0.0, 0.0))
    expected = integrator._jacobian_step_arrays(step)
    q = integrator.step(step)
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-12)
    others = np.arange(6) != leg
    assert np.array_equal(q[others], before[others]) and not np.array_equal(q[leg], before[leg])
    assert np.array_equal(integrator.feet, integrator.feet_for(q))


@pytest.mark.parametrize("moving", ["all", "the singular leg", "another leg", "none"])
def test_the_jacobian_step_names_the_leg_at_a_singularity_when_any_foot_moves(config, stand, moving):
    integrator = JointIntegrator("jacobian", config.geometry, config.origins, config.timing.dt, leg_names=NAMES)
    q = stand.copy()
    q[4, 2] = 0.0  # right_middle's knee straight: sin q3 = 0
    integrator.q = q
    previous = integrator.feet
    ds = np.zeros((6, 3))
    ds[{"all": slice(None), "the singular leg": 4, "another leg": 1, "none": []}[moving]] = (0.5, -0.3, 0.2)
    step = GaitStep(previous + ds, previous, np.zeros(6, bool), 3, False, Twist(0.0, 0.0))
    if moving == "none":
        assert integrator.step(step) is integrator.q
        return
    with pytest.raises(SingularPoseError, match="right_middle"):
        integrator.step(step)


@SLOW
@given(knee_down_rows, geometries)
def test_forward_terms_rows_are_the_feet_and_the_inverse_jacobian(q, geometry):
    """leg_forward_terms_rows: the foot (ρ·c1, ρ·s1, −a) and the terms J⁻¹ is made of (docs/model.md)."""
    assume(all(_r(row, geometry) > 1.0 for row in q))
    terms = leg_forward_terms_rows(q, geometry)
    feet = [(rho * c1, rho * s1, -a) for c1, s1, _, _, _, rho, a, _ in terms]
    np.testing.assert_allclose(feet, leg_forward(np.array(q), geometry), rtol=0, atol=1e-9)
    l2, l3 = geometry.femur, geometry.tibia
    jinv = [[[-s1 / rho, c1 / rho, 0.0],
             [c1 * c23 / (l2 * s3), s1 * c23 / (l2 * s3), -s23 / (l2 * s3)],
             [-c1 * b / (l2 * l3 * s3), -s1 * b / (l2 * l3 * s3), a / (l2 * l3 * s3)]]
            for c1, s1, c23, s23, s3, rho, a, b in terms]
    np.testing.assert_allclose(jinv, leg_jacobian_inverse(np.array(q), geometry), rtol=1e-9, atol=1e-12)


@SLOW
@given(st.lists(st.tuples(*[st.floats(-0.4, 0.4)] * 3), min_size=6, max_size=6),
       st.lists(st.floats(-7.0, 7.0), min_size=6, max_size=6))
def test_the_integrators_float_inverse_and_feet_are_the_numpy_kinematics(config, stand, dq, turns):
    """IK with q1 kept continuous (whatever whole turns the current q1 carries), and FK for the report."""
    integrator = JointIntegrator("exact", config.geometry, config.origins, config.timing.dt, leg_names=NAMES)
    q = stand + np.array(dq)
    feet = leg_to_body(leg_forward(q, config.geometry), config.origins)
    integrator.q = q.copy()
    integrator.q[:, 0] += np.round(turns) * 2 * math.pi
    expected = unwrap_coxa(leg_inverse(body_to_leg(feet, config.origins), config.geometry), integrator.q)
    np.testing.assert_allclose(integrator.inverse(feet), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(integrator.reset(feet), expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(integrator.feet, feet, rtol=0, atol=1e-9)  # FK of the joints the reset made
    integrator.q = q
    np.testing.assert_allclose(integrator.feet, feet, rtol=0, atol=1e-9)


# -- the servo mapping -----------------------------------------------------------------------------------

@SLOW
@given(st.lists(st.floats(0.0, 1.0), min_size=18, max_size=18), st.lists(st.integers(-2, 2), min_size=6, max_size=6))
def test_the_servo_writes_float_mapping_is_the_numpy_mapping(config, fractions, turns):
    """q → α → µs → counts for 18 servos anywhere in their [min, max] (q1 given with extra whole turns)."""
    servos = ServoArray(config, FakeBus())
    servos.begin()
    u = np.array(fractions).reshape(6, 3)
    lo = np.array([[j.min for j in leg.joints] for leg in config.legs])
    hi = np.array([[j.max for j in leg.joints] for leg in config.legs])
    alpha = lo + u * (hi - lo)
    q = np.stack([servo_degrees_to_joint(alpha[leg.index], leg) for leg in config.legs])
    q[:, 0] += np.array(turns) * 2 * math.pi
    expected_alpha = servos.servo_degrees_for(q)
    assume(np.all((expected_alpha >= lo) & (expected_alpha <= hi)))  # the round trip may leave [min, max] by an ulp
    expected = servos.counts_for_degrees(expected_alpha)
    counts = servos._write_floats(q)
    assert counts is not None  # in range: the float path did the write
    np.testing.assert_array_equal(counts, expected)
    np.testing.assert_allclose(servos.servo_degrees, expected_alpha, rtol=0, atol=1e-9)


@SLOW
@given(st.lists(st.floats(0.001, 0.999), min_size=18, max_size=18),
       st.lists(st.integers(-2, 2), min_size=6, max_size=6), st.integers(0, 17))
def test_the_servo_writes_affine_line_is_the_numpy_mapping(config, fractions, turns, nudged):
    """The tick's line (counts = base + gain·q per servo and turn) gives the numpy mapping's counts, takes the
    turn the float path found, and leaves servos at or past the ends of their windows to the exact paths."""
    servos = ServoArray(config, FakeBus())
    servos.begin()
    u = np.array(fractions).reshape(6, 3)
    lo = np.array([[j.min for j in leg.joints] for leg in config.legs])
    hi = np.array([[j.max for j in leg.joints] for leg in config.legs])
    q = np.stack([servo_degrees_to_joint((lo + u * (hi - lo))[leg.index], leg) for leg in config.legs])
    q[:, 0] += np.array(turns) * 2 * math.pi
    expected_alpha = servos.servo_degrees_for(q)
    expected = servos.counts_for_degrees(expected_alpha)

    def on_the_line(angles: np.ndarray) -> np.ndarray:
        counts = servos.write(angles)
        assert servos._alpha_counts is not None  # written by the line (the float path keeps its α instead)
        return counts

    first = servos.write(q)  # another turn: the float path first, which moves the line there
    assert (servos._alpha_counts is None) == any(turns)
    np.testing.assert_array_equal(first, expected)
    np.testing.assert_array_equal(on_the_line(q + 1e-12), servos.counts_for_degrees(servos.servo_degrees_for(q + 1e-12)))
    np.testing.assert_array_equal(on_the_line(q), expected)
    np.testing.assert_allclose(servos.servo_degrees, expected_alpha, rtol=0, atol=1e-9)
    i, j = divmod(nudged, 3)
    beyond = servos.servo_degrees_for(q)
    beyond[i, j] = hi[i, j] + 1e-9  # clamped, however little
    servos.write(np.stack([servo_degrees_to_joint(beyond[leg.index], leg) for leg in config.legs]))
    assert servos.clamped[i, j] and servos.clamp_counts[i, j] == 1  # the numpy path's bookkeeping saw it


def test_the_servo_writes_float_path_names_the_leg_and_joint_of_a_nan(config):
    servos = ServoArray(config, FakeBus())
    servos.begin()
    q = pose_joint_angles(config, "stand")
    q[4, 1] = math.nan
    with pytest.raises(ValueError, match=r"joint angle q2 \(femur\) of leg right_middle is nan: nothing was written"):
        servos._write_floats(q)
