"""Gait planning: the thesis' tables, the tripod schedule, integration error and limits.

docs/model.md, "Commands and the velocity field" to "Joint integration, drift and the reset".
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hexapod.gait import (
    THESIS_TRIPOD,
    Command,
    GaitPlanner,
    GaitStep,
    JointIntegrator,
    StrideBalls,
    TripodSchedule,
    Twist,
    arc_coefficients,
    arc_displacement,
    foot_velocities,
    limit_command,
    simulate_gait,
    swing_height,
    swing_step_bound,
)
from hexapod.kinematics import leg_forward, leg_to_body
from hexapod.model.body_pose import BodyPose
from hexapod.model.numeric import smoothstep

FEET = np.array([[-220, 200, 0], [-250, -50, 0], [-220, -200, 0], [220, 200, 0], [250, 50, 0], [220, -200, 0]], float)

# Thesis Tables 5.1–5.3 (docs/model.md, "Commands and the velocity field"): v = 80 mm/s, (v_x, v_y, |v|) for legs 1…6.
TABLES = {
    100.0: [(-160, -96, 186.59), (40, -120, 126.49), (160, -96, 186.59),
            (-160, 256, 301.89), (-40, 280, 282.84), (160, 256, 301.89)],
    500.0: [(-32, 44.8, 55.05), (8, 40, 40.79), (32, 44.8, 55.05),
            (-32, 115.2, 119.56), (-8, 120, 120.27), (32, 115.2, 119.56)],
    1e9: [(0, 80, 80)] * 6,
}


@pytest.mark.parametrize("radius", sorted(TABLES))
def test_foot_velocities_reproduce_thesis_tables(radius):
    v = foot_velocities(FEET, Command(80.0, radius))
    expected = np.array(TABLES[radius], dtype=float)
    np.testing.assert_allclose(v[:, :2], expected[:, :2], atol=0.01)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), expected[:, 2], atol=0.01)
    assert np.all(v[:, 2] == 0)


def test_infinite_radius_is_straight_and_negative_radius_turns_right():
    np.testing.assert_allclose(foot_velocities(FEET, Command(80.0)), foot_velocities(FEET, Command(80.0, 1e9)), atol=1e-4)
    assert Command(80.0, -500.0).twist.yaw_rate < 0 < Command(80.0, 500.0).twist.yaw_rate


def test_spin_has_no_division_by_zero_and_turns_counter_clockwise():
    spin = Command.spin(0.5)
    assert spin.twist == Twist(0.0, 0.5)
    v = foot_velocities(FEET, spin)
    assert np.all(np.isfinite(v))
    # Counter-clockwise seen from above: a foot on the +x side moves +y.
    assert v[4, 1] > 0 and v[1, 1] < 0
    np.testing.assert_allclose(np.einsum("ij,ij->i", v[:, :2], FEET[:, :2]), 0.0, atol=1e-9)  # tangential


def test_command_rejects_bad_values():
    with pytest.raises(ValueError, match="speed"):
        Command(math.nan, 500.0)
    with pytest.raises(ValueError, match="spin"):
        Command(80.0, 0.0)
    with pytest.raises(ValueError, match="NaN"):
        Command(80.0, math.nan)
    assert Command.stop().is_stop and not Command(1.0).is_stop


def test_arc_displacement_is_the_exact_flow_of_the_velocity_field():
    twist = Twist(80.0, 0.16)
    t = 0.6
    exact = arc_displacement(FEET, twist, t)
    # Fine Euler integration of ṗ = v(p) converges to it.
    p = FEET.copy()
    for _ in range(60000):
        p = p + foot_velocities(p, twist) * (t / 60000)
    np.testing.assert_allclose(exact, p, atol=1e-3)
    # Rotation about the arc centre (−R, 0): distances to it are kept.
    centre = np.array([-500.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(exact[:, :2] - centre, axis=1), np.linalg.norm(FEET[:, :2] - centre, axis=1))


def test_tripod_schedule_three_feet_in_stance_and_swap_every_half_period(config):
    planner = GaitPlanner.from_config(config)
    planner.set_command(Command(80.0, 500.0))
    n = planner.schedule.ticks_per_phase
    assert n == 30
    swings = []
    for _ in range(4 * n):
        step = planner.step()
        assert step.swing.sum() == 3
        swings.append(step.swing.copy())
    swings = np.array(swings)
    np.testing.assert_array_equal(swings[0], [True, False, True, False, True, False])  # legs 1, 3, 5 first
    changes = [k for k in range(1, len(swings)) if not np.array_equal(swings[k], swings[k - 1])]
    assert changes == [n, 2 * n, 3 * n]


def test_the_plan_is_kept_in_float_rows_and_positions_is_their_read_only_array(config):
    """The planner keeps its feet as six (x, y, z) float rows (the tick's parts hand them on without numpy);
    `positions` is the same plan as a (6, 3) array that cannot be written to, and setting it moves the rows."""
    planner = GaitPlanner.from_config(config)
    planner.set_command(Command(80.0, 500.0))
    for _ in range(45):
        step = planner.step()
        np.testing.assert_array_equal(planner.positions, step.positions)
        assert [list(row) for row in planner.position_rows] == step.positions.tolist()
    assert not np.allclose(planner.positions, config.start_positions)
    with pytest.raises(ValueError, match="read-only"):
        planner.positions[0, 0] = 0.0
    planner.positions = config.start_positions
    assert [list(row) for row in planner.position_rows] == config.start_positions.tolist()
    np.testing.assert_array_equal(planner.positions, config.start_positions)


def test_swing_height_profile():
    assert swing_height(0.0, 0.6, 30.0) == 0.0
    assert swing_height(0.3, 0.6, 30.0) == pytest.approx(30.0)
    assert swing_height(0.6, 0.6, 30.0) == pytest.approx(0.0, abs=1e-9)
    assert TripodSchedule(30).phase(45) == 1


def _jacobian_drift(config, dt, periods=1, reset=False):
    run = simulate_gait(config, Command(80.0, 500.0), periods=periods, mode="jacobian", reset_each_period=reset, dt=dt)
    return run, float(np.max(np.linalg.norm(run["actual"][-1] - run["planned"][-1], axis=1)))


def test_jacobian_mode_ends_a_period_within_3_mm_and_exactly_on_start_after_reset(config):
    config = config.with_gait(THESIS_TRIPOD)  # every foot home at the period's end
    run, before = _jacobian_drift(config, 0.02)
    assert 0.5 < before < 3.0  # the faithful method leaves about 1.7 mm
    np.testing.assert_allclose(run["planned"][-1], config.start_positions, atol=1e-9)
    reset_run, after = _jacobian_drift(config, 0.02, reset=True)
    assert after < 1e-9
    np.testing.assert_allclose(reset_run["actual"][-1], config.start_positions, atol=1e-9)


def test_jacobian_error_is_first_order_in_dt(config):
    _, e20 = _jacobian_drift(config, 0.02)
    _, e10 = _jacobian_drift(config, 0.01)
    _, e05 = _jacobian_drift(config, 0.005)
    assert e10 / e20 == pytest.approx(0.5, abs=0.05)
    assert e05 / e10 == pytest.approx(0.5, abs=0.05)


def test_exact_mode_does_not_accumulate(config):
    run = simulate_gait(config, Command(80.0, 500.0), periods=10, mode="exact", reset_each_period=False)
    assert np.max(np.linalg.norm(run["actual"] - run["planned"], axis=-1)) < 1e-9
    _, jac10 = _jacobian_drift(config, 0.02, periods=10)
    assert jac10 > 5.0  # without the reset the thesis method wanders off


def test_stance_feet_move_along_the_arc(config):
    planner = GaitPlanner.from_config(config, responsiveness="period")
    command = Command(80.0, 500.0)
    planner.set_command(command)
    n = planner.schedule.ticks_per_phase
    for _ in range(n):
        step = planner.step()
    stance = ~step.swing
    expected = arc_displacement(config.start_positions[stance], (-80.0, -0.16), 0.6)
    np.testing.assert_allclose(planner.positions[stance], expected, atol=1e-9)
    # Rigid: the stance triangle keeps its shape, rotated by −ω·T/2 = −0.096 rad.
    before = config.start_positions[stance][:, :2]
    after = planner.positions[stance][:, :2]
    np.testing.assert_allclose(np.linalg.norm(after[0] - after[1]), np.linalg.norm(before[0] - before[1]))
    heading = math.atan2(*(after[1] - after[0])[::-1]) - math.atan2(*(before[1] - before[0])[::-1])
    assert heading == pytest.approx(-0.096, abs=1e-9)


def test_a_stance_foot_keeps_its_speed_along_its_arc():
    """Why the planner checks the stance feet against max_foot_speed only when the twist changes or a foot lands
    (docs/model.md, "Limits"): a foot carried tick by tick along the stance arc of a held twist keeps its speed
    |u| under that twist — the arc is a rotation about the turning centre."""
    rng = np.random.default_rng(5)
    for _ in range(300):
        forward, yaw = rng.uniform(-150, 150), rng.choice([0.0, rng.uniform(-1.0, 1.0)])
        c, s, ex, ey = arc_coefficients(-forward, -yaw, 0.02)
        x, y = rng.uniform(-400, 400, 2)
        speed = math.hypot(yaw * y, forward + yaw * x)
        for _ in range(100):
            x, y = c * x - s * y + ex, s * x + c * y + ey
        assert math.hypot(yaw * y, forward + yaw * x) == pytest.approx(speed, rel=1e-12, abs=1e-12)


def test_a_swing_foot_following_its_aim_never_moves_farther_in_a_tick_than_its_bound(config):
    """`swing_step_bound`, sampled: while the twist holds, a swing foot at its nominal point N plus blend σ times
    its aim a moves at most chord + steepest·|a| in a tick (σ and its steepest step the planner's own swing profile;
    N along the planner's nominal arc). The bound is tight — some sample moves within 1 % of it — so a bound half
    as large (a clamp skipped twice as readily) fails here."""
    planner = GaitPlanner.from_config(config)
    profile, steepest = planner._profile, planner._steepest
    t_s = (np.arange(planner.schedule.swing_ticks) + 1) * planner.dt  # each tick's end
    blends = np.array([blend for blend, _ in profile])
    np.testing.assert_allclose(blends, [smoothstep(t / planner.half_period) for t in t_s], atol=1e-15)
    np.testing.assert_allclose([lift for _, lift in profile],
                               swing_height(t_s, planner.half_period, planner.step_height), atol=1e-12)
    assert steepest == pytest.approx(np.diff(blends).max(), rel=1e-12)
    rng = np.random.default_rng(6)
    closest = 0.0
    for _ in range(300):
        c, s, ex, ey = arc_coefficients(rng.uniform(-150, 150), rng.uniform(-1.0, 1.0),
                                        planner.dt * planner.schedule.swing_speed_ratio)  # the nominal point's arc
        (x, y), (ax, ay) = rng.uniform(-400, 400, 2), rng.normal(0.0, 60.0, 2)
        bound = swing_step_bound(math.hypot(c * x - s * y + ex - x, s * x + c * y + ey - y), math.hypot(ax, ay),
                                 steepest)
        fx, fy = x + profile[0][0] * ax, y + profile[0][0] * ay
        for blend, _ in profile[1:]:
            x, y = c * x - s * y + ex, s * x + c * y + ey
            tx, ty = x + blend * ax, y + blend * ay
            step, fx, fy = math.hypot(tx - fx, ty - fy), tx, ty
            assert step <= bound * (1 + 1e-12)
            closest = max(closest, step / bound)
    assert closest > 0.99


def _limits(config):
    g = config.gait
    return dict(half_period=config.timing.gait_period / 2, step_height=g.step_height, max_speed=g.max_speed,
                max_foot_speed=g.max_foot_speed, max_spin=g.max_spin, margin=g.workspace_margin)


def test_limits_scale_tight_turns_and_keep_the_radius(config):
    limited = limit_command(Command(80.0, 100.0), config.start_positions, config.origins, config.geometry,
                            **_limits(config))
    assert limited.limited and limited.reasons
    assert limited.command.radius == pytest.approx(100.0)
    fastest = np.max(np.linalg.norm(foot_velocities(config.start_positions, limited.command), axis=1))
    assert fastest <= config.gait.max_foot_speed + 1e-6
    ok = limit_command(Command(80.0, 500.0), config.start_positions, config.origins, config.geometry, **_limits(config))
    assert not ok.limited and ok.command == Command(80.0, 500.0)


def test_limits_keep_strides_inside_the_workspace(config):
    limits = _limits(config) | {"max_speed": 1e4, "max_foot_speed": 1e4}
    limited = limit_command(Command(1000.0), config.start_positions, config.origins, config.geometry, **limits)
    assert "workspace" in " ".join(limited.reasons)
    assert limited.scale < 0.5
    # The limited command really walks: the exact-mode inverse kinematics never fails over a period.
    run = simulate_gait(config, limited.command, periods=2, mode="exact")
    assert np.all(np.isfinite(run["q"]))


@pytest.mark.parametrize("pose", [None, BodyPose(x=-10.0, z=15.0, roll=0.05)])
def test_limits_with_reach_balls_are_the_limits_without_them(config, pose, monkeypatch):
    """With the stick moving (a new command every tick), `limit_command` proves most strides reachable from the
    balls of the last one checked: its answer is the full check's, command for command, for a twist that wanders in
    small steps out of the workspace and back (neutral and posed) — most of them without the check."""
    import hexapod.gait as gait_module
    checks = []
    clearances = gait_module.reach_clearances
    monkeypatch.setattr(gait_module, "reach_clearances", lambda *args: checks.append(1) or clearances(*args))
    limits = _limits(config) | {"max_speed": 1e4, "max_foot_speed": 1e4, "pose": pose}
    rng = np.random.default_rng(24)
    balls, forward, yaw, outcomes = StrideBalls(), 0.0, 0.0, []
    start, origins = config.start_positions, config.origins  # (the balls are kept for these very arrays)
    for tick in range(1200):
        outward = 1.0 if tick % 400 < 200 else -1.0  # faster and faster, then back
        forward = max(0.0, forward + outward * rng.uniform(0.0, 8.0))
        yaw = float(np.clip(yaw + rng.normal(0.0, 0.005), -0.3, 0.3))
        command = Command.from_twist(Twist(forward, yaw))
        before = len(checks)
        proven = limit_command(command, start, origins, config.geometry, reach=balls, **limits)
        checked = len(checks) - before
        full = limit_command(command, start, origins, config.geometry, **limits)
        assert proven == full, tick
        outcomes.append((full.scale == 1.0, checked))
    fitting = [checked for fits, checked in outcomes if fits]
    assert 0.1 < len(fitting) / len(outcomes) < 0.9  # the stride did leave the workspace and come back
    assert sum(1 for checked in fitting if checked == 0) > 0.8 * len(fitting)  # mostly proven without the check


@pytest.mark.parametrize("gait", ["tripod", "tetrapod", "ripple", "wave"])
def test_the_steps_home_at_rest_take_feet_a_denormal_distance_from_home(config, gait):
    """A walk so slow that the feet end a denormal distance from home (Hypothesis found one): the steps home at rest
    work out their pace (max_foot_speed over that distance is infinite) and the planner comes to rest."""
    planner = GaitPlanner.from_config(config, responsiveness="tick")
    planner.set_command(Command(7.66e-239, 1.0, gait=gait))
    for _ in range(30):
        planner.step()
    planner.set_command(Command.stop())
    for _ in range(400):
        planner.step()
    assert not planner.active
    np.testing.assert_allclose(planner.positions, planner.start, atol=1e-9)


def test_tick_mode_command_change_mid_phase_never_makes_a_foot_jump(config):
    planner = GaitPlanner.from_config(config, responsiveness="tick")
    planner.set_command(Command(100.0))
    steps = [planner.step() for _ in range(45)]  # 1.5 phases: mid-phase now
    planner.set_command(Command(100.0, -300.0))
    steps += [planner.step() for _ in range(10)]
    planner.set_command(Command.spin(-0.5))
    steps += [planner.step() for _ in range(60)]
    speeds = np.array([np.linalg.norm(s.positions - s.previous, axis=1) / config.timing.dt for s in steps])
    assert speeds.max() < 1.2 * config.gait.max_foot_speed + 2 * config.gait.step_height * math.pi / 0.6
    # Stance feet stay on the ground (z unchanged) and stance moves as one rigid body at every tick.
    for s in steps:
        stance = ~s.swing
        np.testing.assert_allclose(s.positions[stance, 2], config.start_positions[stance, 2])
        a, b = s.previous[stance, :2], s.positions[stance, :2]
        np.testing.assert_allclose(np.linalg.norm(a[0] - a[1]), np.linalg.norm(b[0] - b[1]), atol=1e-9)
    # Velocity continuity within a phase: the change of a foot's velocity from tick to tick is bounded by the rate limits.
    vel = np.array([(s.positions - s.previous)[:, :2] for s in steps]) / config.timing.dt
    for k in range(1, len(steps)):
        same = (steps[k].swing == steps[k - 1].swing) & ~steps[k].swing
        dv = np.linalg.norm(vel[k, same] - vel[k - 1, same], axis=1)
        assert np.all(dv < 15.0), (k, dv)


def test_start_from_standing_and_stop_back_to_a_full_stance(config):
    planner = GaitPlanner.from_config(config)
    assert not planner.active
    planner.set_command(Command(100.0))
    first = planner.step()
    stance_moves = np.linalg.norm(first.positions - first.previous, axis=1)[~first.swing]
    assert np.max(stance_moves) <= 250.0 * 0.02 * 0.02 + 1e-9  # ramps up from rest at max_acceleration
    for _ in range(50):
        planner.step()
    planner.set_command(Command.stop())
    for _ in range(200):
        planner.step()
        if not planner.active:
            break
    assert not planner.active
    np.testing.assert_allclose(planner.positions, config.start_positions, atol=1e-9)


def test_period_mode_latches_the_command_for_a_whole_period(config):
    planner = GaitPlanner.from_config(config, responsiveness="period")
    planner.set_command(Command(80.0))
    for _ in range(10):
        planner.step()
    planner.set_command(Command(80.0, 300.0))
    for _ in range(50):
        assert planner.step().twist == Twist(80.0, 0.0)
    assert planner.step().twist.yaw_rate == pytest.approx(80.0 / 300.0)


def test_integrator_rejects_unknown_mode(config):
    with pytest.raises(ValueError, match="jacobian"):
        JointIntegrator("euler", config.geometry, config.origins, 0.02)


def test_the_integrators_own_joints_are_read_only_and_joints_set_from_outside_are_read_afresh(config):
    """The integrator keeps the joints it makes in plain floats too, so the arrays it hands out are read-only;
    an array assigned from outside is its own: edited in place afterwards, the edit is what the integrator uses."""
    integrator = JointIntegrator("jacobian", config.geometry, config.origins, config.timing.dt)
    q = integrator.reset(config.start_positions)
    with pytest.raises(ValueError, match="read-only"):
        q[0, 1] = 0.0
    np.testing.assert_allclose(integrator.feet, config.start_positions, atol=1e-9)
    edited = q.copy()
    integrator.q = edited
    edited[:, 1] += 0.05  # every femur lowered a little, after the assignment
    np.testing.assert_allclose(integrator.feet, leg_to_body(leg_forward(edited, config.geometry), config.origins),
                               rtol=0, atol=1e-9)
    step = GaitStep(config.start_positions, config.start_positions, np.zeros(6, dtype=bool), 0, False, Twist(0.0, 0.0))
    np.testing.assert_array_equal(integrator.step(step), edited)  # no foot moves: the joints stay as they were set


@pytest.mark.parametrize("command", [Command(120.0), Command(80.0, 500.0), Command(60.0, -300.0), Command.spin(0.6)],
                         ids=["straight", "arc-left", "arc-right", "spin"])
def test_starting_from_standing_keeps_every_foot_within_max_foot_speed(config, command):
    """The first steps while the twist ramps: the swing feet catch up on the moving footholds, but not faster
    than the limit (without the clamp the first swing reached 233–313 mm/s against 200)."""
    planner = GaitPlanner.from_config(config, responsiveness="tick")
    planner.set_command(command)
    steps = [planner.step() for _ in range(4 * planner.schedule.ticks_per_phase)]
    horizontal = [np.linalg.norm((s.positions - s.previous)[:, :2], axis=1).max() / config.timing.dt for s in steps]
    assert max(horizontal) <= config.gait.max_foot_speed * (1 + 1e-9)
    # Walking is under way at the full (limited) command, and stopping still ends with every foot home.
    assert planner.twist == planner.target.command.twist
    planner.set_command(Command.stop())
    for _ in range(300):
        planner.step()
        if not planner.active:
            break
    np.testing.assert_allclose(planner.positions, config.start_positions, atol=1e-9)


def test_a_gait_step_carries_its_feet_as_arrays_and_as_rows():
    """The tick's parts hand the feet on as float rows; the (6, 3) arrays are the same values, built on demand."""
    rows = [[float(i), 2.0 * i, -100.0] for i in range(6)]
    step = GaitStep(position_rows=rows, previous=np.zeros((6, 3)), swing_list=[True, False] * 3, tick=2)
    assert step.positions.shape == (6, 3) and step.positions.tolist() == rows
    assert step.previous_rows == [[0.0, 0.0, 0.0]] * 6
    assert step.swing.dtype == bool and step.swing.tolist() == [True, False] * 3
    moved = step.moved([[0.0, 0.0, -90.0]] * 6, step.previous_rows, Twist(1.0, 0.0))
    assert moved.positions[:, 2].tolist() == [-90.0] * 6 and moved.twist == (1.0, 0.0)
    assert moved.previous_rows is step.previous_rows and moved.tick == 2 and step.positions.tolist() == rows
    same = GaitStep.of_rows(rows, step.previous_rows, step.swing_list, 2, False, Twist(1.0, 0.0))
    assert same.positions.tolist() == rows and same.swing.tolist() == [True, False] * 3 and same.ticks == 1
    lowered = step.moved([[0.0, 0.0, -95.0]] * 6, step.position_rows)
    assert lowered.positions[:, 2].tolist() == [-95.0] * 6 and lowered.previous.tolist() == rows
    assert lowered.twist == (0.0, 0.0) and lowered.swing.tolist() == [True, False] * 3 and lowered.tick == 2
    with pytest.raises(TypeError, match="positions, previous and swing"):
        GaitStep(previous=np.zeros((6, 3)), swing=np.zeros(6, bool))
