"""The body pose: its maths, the pose limiter's three limits, and the robot carrying it (on the emulated boards)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from hexapod import BodyPose
from hexapod.control.pose import PoseLimiter
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command, GaitPlanner
from hexapod.kinematics import body_to_leg, in_workspace, leg_forward, leg_to_body
from hexapod.model.servo_mapping import joint_to_servo_degrees
from hexapod.robot import Robot, RobotState

DEG = math.pi / 180


def rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def ry(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def with_pose_limits(config, **changes):
    return config.replace(pose=dataclasses.replace(config.pose, **changes))


def make(config, **kw):
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    return Robot(config, bus, **kw), bus


def standing(config, **kw):
    robot, bus = make(config, **kw)
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    return robot, bus


def world_feet(config, report):
    """The feet the written joint angles put down, in the neutral (world) frame: R·FK(q) + t."""
    body = leg_to_body(leg_forward(report.q, config.geometry), config.origins)
    return report.pose.feet_in_neutral(body)


def random_pose(rng, limits, fraction=1.0):
    bounds = np.array([limits.max_shift, limits.max_shift, limits.max_height, limits.max_tilt, limits.max_tilt,
                       limits.max_yaw]) * fraction
    return BodyPose.from_array(rng.uniform(-bounds, bounds))


# -- the maths ---------------------------------------------------------------------------------------------

def test_rotation_is_rz_rx_ry_and_the_signs_are_the_documented_ones():
    rng = np.random.default_rng(1)
    for roll, pitch, yaw in rng.uniform(-1.0, 1.0, (50, 3)):
        r = BodyPose(roll=roll, pitch=pitch, yaw=yaw).rotation
        np.testing.assert_allclose(r, rz(yaw) @ rx(pitch) @ ry(roll), atol=1e-15)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    right, forward = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    assert (BodyPose(roll=0.1).rotation @ right)[2] < 0  # roll + : right side down
    assert (BodyPose(pitch=0.1).rotation @ forward)[2] > 0  # pitch + : nose up
    assert (BodyPose(yaw=0.1).rotation @ right)[1] > 0  # yaw + : counter-clockwise from above


def test_feet_in_body_is_rt_of_p_minus_t_and_inverts():
    rng = np.random.default_rng(2)
    feet = rng.uniform(-250, 250, (6, 3))
    pose = BodyPose(12.0, -7.0, 25.0, 0.2, -0.1, 0.3)
    expected = np.array([pose.rotation.T @ (p - pose.translation) for p in feet])
    np.testing.assert_allclose(pose.feet_in_body(feet), expected, atol=1e-12)
    np.testing.assert_allclose(pose.feet_in_neutral(pose.feet_in_body(feet)), feet, atol=1e-12)
    # z + raises the body: the feet end up lower in the body frame; x + shifts it right: the feet go left.
    assert np.all(BodyPose(z=30).feet_in_body(feet)[:, 2] == pytest.approx(feet[:, 2] - 30))
    assert np.all(BodyPose(x=10).feet_in_body(feet)[:, 0] == pytest.approx(feet[:, 0] - 10))


def test_rows_in_body_is_feet_in_body_and_recalls_the_last_two_rows_it_remembered():
    rng = np.random.default_rng(3)
    pose = BodyPose(12.0, -7.0, 25.0, 0.2, -0.1, 0.3)
    feet = rng.uniform(-250, 250, (6, 3))
    rows = feet.tolist()
    answer = pose.rows_in_body(rows, remember=True)
    np.testing.assert_allclose(answer, pose.feet_in_body(feet), rtol=0, atol=1e-12)
    assert pose.rows_in_body(feet.tolist(), recall=True) is answer  # the same values: the same answer
    assert pose.rows_in_body(feet.tolist()) is not answer  # not asked to recall: worked out
    moved = feet + np.array([0.0, 0.0, 1e-9])
    again = pose.rows_in_body(moved.tolist(), remember=True)
    assert again is not answer
    np.testing.assert_allclose(again, pose.feet_in_body(moved), rtol=0, atol=1e-12)
    elsewhere = feet + 5.0
    recalled = pose.rows_in_body(elsewhere.tolist(), recall=True)  # not kept: recalled, it is not remembered
    np.testing.assert_allclose(recalled, pose.feet_in_body(elsewhere), rtol=0, atol=1e-12)
    assert pose.rows_in_body(rows, recall=True) is answer and pose.rows_in_body(moved.tolist(), recall=True) is again
    one = moved.copy()
    one[4, 1] += 1e-9  # one foot elsewhere: the others' answers reused, that one worked out
    one[2, 0] = np.nextafter(one[2, 0], np.inf)  # and one the same point to rounding: reused
    partly = pose.rows_in_body(one.tolist(), recall=True)
    assert [a is b for a, b in zip(partly, again, strict=True)] == [True] * 4 + [False, True]
    np.testing.assert_allclose(partly, pose.feet_in_body(one), rtol=0, atol=1e-12)
    one[2, 0] += 1e-11  # 10 fm is no longer the same point
    assert [a is b for a, b in zip(pose.rows_in_body(one.tolist(), recall=True), again, strict=True)] == [
        True, True, False, True, False, True]
    pose.rows_in_body(elsewhere.tolist(), remember=True)  # a third remembered: the first is forgotten
    assert pose.rows_in_body(rows, recall=True) is not answer and pose.rows_in_body(moved.tolist(), recall=True) is again
    assert BodyPose(x=1.0).rows_in_body(rows, recall=True) != answer  # each pose remembers its own


def test_a_posed_walk_moves_each_planned_foot_into_the_body_frame_once(config, monkeypatch):
    """Each tick's planned feet go into the posed body frame once (the pose check moves them, `in_body` recalls
    them); the feet at the next tick's start are those very rows, so the chords the Jacobian integration takes
    add up to the path of the feet."""
    from hexapod.gait import GaitStep
    moved = []
    in_body = GaitStep.in_body
    monkeypatch.setattr(GaitStep, "in_body", lambda step, before, pose: moved.append(
        (step, before, pose, in_body(step, before, pose))) or moved[-1][3])
    robot, _ = standing(config)
    posed = BodyPose(z=-20.0, pitch=5 * DEG)
    for _ in range(200):
        robot.step(Command(80.0, radius=500.0, pose=posed))
    held = [(step, out) for step, before, pose, out in moved if before is pose and pose == posed]
    assert len(held) > 100 and robot.state is RobotState.WALKING
    for (_, last), (step, out) in itertools.pairwise(held):
        np.testing.assert_allclose(out.position_rows, posed.feet_in_body(step.positions), rtol=0, atol=1e-12)
        assert all(a is b for a, b in zip(out.previous_rows, last.position_rows, strict=True))


def test_poses_compare_and_hash_by_their_components():
    pose = BodyPose(1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    same = BodyPose(1, 2, 3, 0.1, 0.2, 0.3)
    assert pose == same and hash(pose) == hash(same) and {pose: 1}[same] == 1
    assert pose == pose and (pose != same) is False
    for name in ("x", "y", "z", "roll", "pitch", "yaw"):
        assert pose != pose.replace(**{name: getattr(pose, name) + 1e-12}), name
    assert pose != (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    assert BodyPose().is_neutral and not BodyPose(yaw=-1e-300).is_neutral


def test_bad_poses_are_refused_naming_the_component():
    with pytest.raises(ValueError, match=r"BodyPose\.pitch must be finite"):
        BodyPose(pitch=math.nan)
    with pytest.raises(TypeError, match=r"BodyPose\.z must be a number \(mm\)"):
        BodyPose(z="up")
    with pytest.raises(TypeError, match=r"BodyPose\.roll must be a number \(rad\)"):
        BodyPose(roll=True)
    with pytest.raises(TypeError, match=r"Command\.pose must be a BodyPose"):
        Command(80.0, pose=(0, 0, 30))


def test_the_pose_travels_in_the_command():
    pose = BodyPose(z=-20.0, pitch=5 * DEG)
    assert Command().pose.is_neutral and Command.stop().pose.is_neutral
    assert Command.stop(pose=pose).pose == pose and Command.stop(pose=pose).is_stop
    assert Command.spin(0.3, pose=pose).pose == pose
    assert Command(80.0, 500.0, pose=pose).with_pose(BodyPose()).pose.is_neutral
    assert Command(80.0, pose=pose).describe() == "+80 mm/s straight; pose z -20 mm, pitch +5.0°"
    assert (pose + BodyPose(roll=0.1)) == BodyPose(z=-20.0, roll=0.1, pitch=5 * DEG)


@pytest.mark.parametrize("mode", ["jacobian", "exact"])
def test_1000_random_poses_keep_the_stance_feet_at_their_world_positions(config, mode):
    """Feet from the written joint angles, taken back through the executed pose, are the start positions to 1e-6 mm."""
    fast = with_pose_limits(config, max_linear_rate=1e6, max_angular_rate=1e6)  # each tick a new pose
    robot, _ = standing(fast, integration=mode)
    rng = np.random.default_rng(13)
    worst, full = 0.0, 0
    for _ in range(1000):
        target = random_pose(rng, config.pose)
        report = robot.step(Command.stop(pose=target))
        assert report.state is RobotState.STANDING
        full += report.pose == target
        worst = max(worst, float(np.max(np.abs(world_feet(config, report) - config.start_positions))))
        for leg in config.legs:  # every joint within its servo's travel: nothing is clamped
            alpha = joint_to_servo_degrees(report.q[leg.index], leg)
            assert all(j.min <= a <= j.max for j, a in zip(leg.joints, alpha, strict=True)), (leg.name, report.pose)
    assert worst < 1e-6
    assert full > 800  # most of them as asked (corners of the limits' box included); the others scaled, still exact
    assert robot.faults == 0 and robot.servos.clamp_counts.sum() == 0


# -- the limits --------------------------------------------------------------------------------------------

def test_the_per_tick_change_never_exceeds_the_rate_limits(config):
    robot, _ = standing(config)
    rng = np.random.default_rng(5)
    limits, dt = config.pose, config.timing.dt
    previous = robot.pose
    reached = 0
    commands = [Command.stop(), Command(80.0), Command(60.0, 400.0), Command.spin(0.4)]
    for k in range(1600):
        if k % 100 == 0:  # a new pose every 2 s, a new motion every 4 s
            target = random_pose(rng, limits)
            motion = commands[(k // 200) % len(commands)]
        report = robot.step(motion.with_pose(target))
        step = report.pose.as_array() - previous.as_array()
        assert math.hypot(*step[:3]) <= limits.max_linear_rate * dt * (1 + 1e-9)
        assert math.hypot(*step[3:]) <= limits.max_angular_rate * dt * (1 + 1e-9)
        reached += report.pose == robot.pose_limiter.last.goal
        previous = report.pose
        assert not any("cut back" in why for why in robot.pose_limiter.last.reasons)
    assert reached > 400  # it does get there, not only slowly
    assert robot.faults == 0


def test_absolute_limits_clamp_each_component_and_halve_while_walking(config):
    robot, _ = standing(config)
    p = config.pose
    wild = BodyPose(x=-90.0, y=10.0, z=100.0, roll=0.6, pitch=-0.6, yaw=1.0)
    for _ in range(150):
        report = robot.step(Command.stop(pose=wild))
    assert report.pose == pytest.approx(BodyPose(x=-p.max_shift, y=10.0, z=p.max_height, roll=p.max_tilt,
                                                 pitch=-p.max_tilt, yaw=p.max_yaw).scaled(report.pose_scale))
    for _ in range(150):
        report = robot.step(Command(60.0, pose=wild))
    assert report.state is RobotState.WALKING
    half = p.walking_fraction
    assert report.pose == pytest.approx(BodyPose(x=-p.max_shift * half, y=10.0, z=p.max_height * half,
                                                 roll=p.max_tilt * half, pitch=-p.max_tilt * half,
                                                 yaw=p.max_yaw * half).scaled(report.pose_scale))
    assert any("beyond" in why and "(walking)" in why for why in robot.pose_limiter.last.reasons)


def test_a_pose_beyond_the_workspace_is_scaled_and_its_feet_keep_the_margin(config):
    roomy = with_pose_limits(config, max_height=200.0, max_shift=200.0)  # only the workspace limits now
    robot, _ = standing(roomy)
    margin = roomy.pose.workspace_margin
    for target in (BodyPose(z=150.0), BodyPose(x=-120.0, roll=-0.2), BodyPose(y=-120.0, yaw=0.3),
                   BodyPose(z=-60.0, roll=0.25)):
        for _ in range(400):
            report = robot.step(Command.stop(pose=target))
        assert 0.0 < report.pose_scale < 1.0
        assert report.pose == pytest.approx(target.scaled(report.pose_scale), abs=1e-9)
        legs = body_to_leg(report.feet, roomy.origins)
        assert np.all(in_workspace(legs, roomy.geometry, margin - 1e-6))  # the margin is kept …
        limiter, home = robot.pose_limiter, roomy.start_positions[None]
        assert not limiter.feasible(target.scaled(report.pose_scale + 0.002), home)  # … and no more is given away
        np.testing.assert_allclose(world_feet(roomy, report), roomy.start_positions, atol=1e-6)
        # The body's underside (sit_z below each mount) stays the margin above the feet on the floor.
        underside = np.column_stack((roomy.origins, np.full(6, roomy.poses.sit_z)))
        assert np.all(report.pose.feet_in_neutral(underside)[:, 2] >= roomy.start_positions[:, 2] + margin - 1e-6)
    assert robot.faults == 0


def test_the_limiter_alone_scales_the_whole_pose_and_keeps_its_direction(config):
    limits = with_pose_limits(config, max_height=300.0).pose
    limiter = PoseLimiter(limits, GaitPlanner.from_config(config))
    target = BodyPose(z=200.0, roll=0.1)
    result = limiter.step(target, walking=False)
    assert 0.0 < result.scale < 1.0 and "scaled by" in result.reasons[-1]
    assert result.goal == pytest.approx(target.scaled(result.scale))
    assert result.goal.roll / result.goal.z == pytest.approx(target.roll / target.z)
    goal, dt = result.goal.as_array(), config.timing.dt  # one tick from neutral towards it, on the straight line
    factor = min(limits.max_linear_rate * dt / math.hypot(*goal[:3]), limits.max_angular_rate * dt / math.hypot(*goal[3:]))
    assert result.pose.as_array() == pytest.approx(goal * factor)


def test_an_executed_pose_out_of_the_workspace_is_cut_back_at_once(config):
    limiter = PoseLimiter(with_pose_limits(config, max_height=300.0).pose, GaitPlanner.from_config(config))
    target = BodyPose(z=200.0, roll=0.1)
    limiter.pose = target  # as if the stride had grown under it
    result = limiter.step(target, walking=False)
    assert "cut back faster than the rate limits" in result.reasons[-1]
    assert limiter.feasible(result.pose, limiter.check_points((0.0, 0.0)))
    assert result.pose.z < 200.0 and result.pose.roll / result.pose.z == pytest.approx(0.1 / 200.0)


def narrow_windows(config, half_width=40.0):
    """The config with every servo allowed only ±half_width° about its angle at the start positions (so the
    windows, not the reach, bind first)."""
    planner = GaitPlanner.from_config(config)
    legs = body_to_leg(planner.start, planner.origins)
    from hexapod.kinematics import leg_inverse
    q = leg_inverse(legs, config.geometry)
    narrowed = []
    for leg in config.legs:
        alpha = joint_to_servo_degrees(q[leg.index], leg)
        joints = tuple(dataclasses.replace(j, min=float(a) - half_width, max=float(a) + half_width)
                       for j, a in zip(leg.joints, alpha, strict=True))
        narrowed.append(dataclasses.replace(leg, joints=joints))
    return config.replace(legs=tuple(narrowed))


@pytest.mark.parametrize("half_width", [25.0, 135.0])
def test_secure_proves_feet_inside_by_balls_exactly_where_the_full_check_passes(config, half_width, monkeypatch):
    """The pose check of each tick's planned feet skips the inverse kinematics for a foot inside the ball its
    last full check proved; it keeps the pose exactly when the full check (margin 0) passes, for feet that
    wander in small steps out of reach (or out of their servo windows) and back, under a held pose and a
    moving one."""
    import hexapod.control.pose as pose_module
    full_checks = []
    clearance = pose_module._clearance
    monkeypatch.setattr(pose_module, "_clearance", lambda *args: full_checks.append(args) or clearance(*args))
    limiter = PoseLimiter.from_config(narrow_windows(config, half_width))
    rng = np.random.default_rng(21)
    start = np.asarray(limiter.planner.start, dtype=float)
    feet = start.copy()
    outwards = start * [1.0, 1.0, 0.0]
    pose = BodyPose(z=-20.0, pitch=5 * DEG)
    outcomes = []
    for tick in range(2000):
        if tick % 500 == 250:  # a new pose, then a while with it moving a little every tick
            pose = BodyPose(x=rng.uniform(-10, 10), z=rng.uniform(-20, 20), roll=rng.uniform(-0.1, 0.1))
        if 250 <= tick % 500 < 350:
            pose = pose + BodyPose(z=0.2, yaw=0.002)
        drift = 0.05 * (start - feet) if tick % 1000 < 500 else 0.002 * outwards  # home, then out of reach
        feet += drift + rng.normal(0.0, 1.0, feet.shape)
        inside = limiter.feasible(pose, feet, margin=0.0)
        limiter.pose = pose
        checked = len(full_checks)
        kept = limiter.secure(feet.tolist()) is pose
        assert kept == inside, tick
        outcomes.append((inside, len(full_checks) - checked))
    inside = [checks for passed, checks in outcomes if passed]
    assert 0.1 < len(inside) / len(outcomes) < 0.9  # the feet did leave and come back
    assert sum(inside) < 0.25 * 6 * len(inside)  # most feet inside were proven without the full check


def test_secure_takes_the_very_rows_it_proved_under_the_pose_as_proven(config, monkeypatch):
    """A robot standing still hands on the same planned rows every tick: proven once under the pose, they are
    neither moved into the body frame nor checked again; other rows of the same values are."""
    import hexapod.control.pose as pose_module
    limiter = PoseLimiter.from_config(config)
    limiter.pose = pose = BodyPose(z=-20.0, pitch=5 * DEG)
    rows = np.asarray(limiter.planner.start, dtype=float).tolist()
    assert limiter.secure(rows) is pose
    moved = pose.rows_in_body(rows, recall=True)
    assert pose.rows_in_body(rows, remember=True) is moved  # the very rows: not moved again
    full_checks = []
    clearance = pose_module._clearance
    monkeypatch.setattr(pose_module, "_clearance", lambda *args: full_checks.append(args) or clearance(*args))
    limiter._balls.radii[:] = [-1.0] * 6  # no ball left: a foot tested again needs the full check
    assert limiter.secure(rows) is pose and not full_checks
    assert limiter.secure([list(row) for row in rows]) is pose and len(full_checks) == 6


@pytest.mark.parametrize(("half_width", "speeding"), [(None, 8.0), (40.0, 3.0)])
def test_a_moving_sticks_stride_is_proven_by_balls_only_where_the_full_check_passes(config, half_width, speeding,
                                                                                    monkeypatch):
    """With the stick moving (a new twist every tick), the pose limiter proves the stride's points inside the balls
    of the last ones checked instead of checking them all: it says "fits" only where the full check (the limiter's
    margin) passes, for a twist that wanders in small steps out of the workspace and back, under held poses (the
    default servo windows, and narrow ones); and most ticks need no full check of a point."""
    import hexapod.control.pose as pose_module
    full_checks = []
    clearance = pose_module._clearance
    monkeypatch.setattr(pose_module, "_clearance", lambda *args: full_checks.append(args) or clearance(*args))
    limiter = PoseLimiter.from_config(config if half_width is None else narrow_windows(config, half_width))
    rng = np.random.default_rng(23)
    forward, yaw = 0.0, 0.0
    outcomes = []
    for tick in range(2000):
        if tick % 500 == 0:
            pose = BodyPose(x=rng.uniform(-15, -5), z=rng.uniform(5, 15), roll=rng.uniform(-0.05, 0.05))
        outward = 1.0 if tick % 500 < 250 else -1.0  # faster and faster, then back
        forward = max(0.0, forward + outward * rng.uniform(0.0, speeding))
        yaw = float(np.clip(yaw + rng.normal(0.0, 0.005), -0.3, 0.3))
        stride = (forward, yaw)
        checked = len(full_checks)
        proven = limiter._stride_proven(pose, stride)
        fits = limiter.feasible(pose, limiter.check_points(stride))
        assert fits or not proven, (tick, stride)
        outcomes.append((fits, proven, len(full_checks) - checked))
    fitting = [(proven, checks) for fits, proven, checks in outcomes if fits]
    assert 0.1 < len(fitting) / len(outcomes) < 0.9  # the stride did leave the workspace and come back
    assert sum(proven for proven, _ in fitting) > 0.6 * len(fitting)  # proven where it fits, mostly
    assert sum(checks for _, checks in fitting) < 0.1 * 42 * len(fitting)  # mostly without a point's full check


def test_a_ball_of_clearance_holds_only_feet_that_pass_the_full_check(config):
    """`_clearance`: every foot within the radius it returns passes the check of margin 0, in the default
    windows and in narrow ones, for other leg proportions too; feet out of reach get None."""
    from hexapod.control.pose import _clearance
    from hexapod.kinematics import LegGeometry
    rng = np.random.default_rng(22)
    limiter = PoseLimiter.from_config(narrow_windows(config, 30.0))
    wide = PoseLimiter.from_config(config)
    geometries = [config.geometry, LegGeometry(45.0, 150.0, 90.0), LegGeometry(30.0, 100.0, 100.0)]
    balls = 0
    for geometry in geometries:
        for window in (wide._window_rows[0], wide._window_rows[4], limiter._window_rows[2], None):
            for foot in rng.uniform(-300, 300, (1500, 3)):
                radius = _clearance(tuple(foot), geometry, window)
                if not radius:
                    continue
                balls += 1
                directions = rng.normal(size=(20, 3))
                directions /= np.linalg.norm(directions, axis=1)[:, None]
                for near in foot + directions * radius * rng.uniform(0.5, 1.0, (20, 1)) * 0.999999:
                    assert _clearance(tuple(near), geometry, window) is not None, (geometry, window, foot, radius)
    assert balls > 3000
    assert _clearance((0.0, 0.0, -100.0), config.geometry, None) is None  # on the coxa axis
    assert _clearance((400.0, 0.0, 0.0), config.geometry, None) is None  # beyond reach
    assert _clearance((math.nan, 0.0, -100.0), config.geometry, None) is None


def test_a_settled_pose_cut_back_by_the_tick_check_climbs_back_at_the_rate_limits(config):
    """A pose at its goal stays there for the same target and twist at no cost; cut back by `secure` (a planned
    foot out of reach), the next steps take it back towards the goal within the rate limits."""
    from hexapod.gait import Twist
    limiter = PoseLimiter.from_config(config)
    target, twist = BodyPose(z=-20.0, pitch=5 * DEG), Twist(0.0, 0.0)
    for _ in range(300):
        settled = limiter.step(target, walking=False, twist=twist)
    assert settled.pose == target and limiter.step(target, walking=False, twist=twist) is settled
    far = np.asarray(limiter.planner.start, dtype=float) * [1.6, 1.6, 1.0]  # beyond reach under the full pose
    cut = limiter.secure(far.tolist())
    assert cut != target and "out of reach" in limiter.last.reasons[-1]
    after = limiter.step(target, walking=False, twist=twist)
    assert after.pose != cut
    step = after.pose.as_array() - cut.as_array()
    assert 0.0 < math.hypot(*step[:3]) <= config.pose.max_linear_rate * config.timing.dt + 1e-9
    assert np.all(np.sign(step) == np.sign(target.as_array() - cut.as_array()))


def test_a_shifted_raised_and_tilted_body_still_walks_more_slowly_where_the_workspace_demands(config):
    # Strides centred on the start positions fit the posed workspace up to 120 mm/s: a robot allowed 200 mm/s
    # (its feet 400 mm/s) takes strides long enough for the pose to matter.
    config = config.replace(gait=dataclasses.replace(config.gait, max_speed=200.0, max_foot_speed=400.0))
    robot, _ = standing(config)
    p = config.pose
    posed = BodyPose(x=-p.max_shift, z=p.max_height, roll=-p.max_tilt, pitch=-p.max_tilt)
    for _ in range(100):
        robot.step(Command.stop(pose=posed))
    for _ in range(250):
        report = robot.step(Command(200.0, pose=posed))  # walking: the pose limits halve
        legs = body_to_leg(report.feet, config.origins)
        assert np.all(in_workspace(legs, config.geometry, 0.0))
    assert report.state is RobotState.WALKING
    assert report.pose == pytest.approx(posed.scaled(p.walking_fraction))
    assert 0.5 < report.scale < 0.95 and robot.twist.forward == pytest.approx(200.0 * report.scale)  # slower
    assert report.twist.forward == robot.twist.forward and report.odometry.x > 300.0  # the odometry sees the walk
    assert any("with the body at x -20 mm, z +20 mm" in why for why in robot.limited.reasons)
    neutral, _ = standing(config)
    for _ in range(250):
        neutral.step(Command(200.0))
    assert neutral.limited.scale == 1.0  # the same walk without the pose is not limited
    assert robot.faults == 0


def test_the_stability_margin_is_taken_with_the_body_where_the_pose_puts_it(config):
    robot, _ = standing(config)
    level = robot.step(Command.stop()).stability_margin
    for _ in range(100):
        report = robot.step(Command.stop(pose=BodyPose(y=config.pose.max_shift)))
    # Shifted forward over the same six feet: the body centre is 40 mm nearer the front edge of the polygon.
    assert report.stability_margin == pytest.approx(level - config.pose.max_shift, abs=1e-6)


@pytest.mark.parametrize("gait", ["tetrapod", "wave"])
def test_other_gaits_walk_posed_within_reach(config, gait):
    robot, _ = standing(config)
    posed = BodyPose(z=-20.0, roll=-5 * DEG)
    for _ in range(400):
        report = robot.step(Command(40.0, gait=gait, pose=posed))
        assert np.all(in_workspace(body_to_leg(report.feet, config.origins), config.geometry, 0.0))
    assert report.gait == gait and report.state is RobotState.WALKING and report.pose == posed
    assert report.odometry.x > 100.0 and robot.faults == 0


# -- staged moves ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("request_it", ["sit", "shutdown", "transport"])
def test_the_pose_returns_to_neutral_before_a_staged_move(config, request_it):
    robot, _ = standing(config)
    posed = BodyPose(y=20.0, z=30.0, roll=10 * DEG)
    for _ in range(80):
        robot.step(Command.stop(pose=posed))
    assert robot.pose == posed
    {"sit": robot.sit, "shutdown": robot.shutdown, "transport": lambda: robot.move_to_pose("transport")}[request_it]()
    ticks = 0
    while robot.state is RobotState.STANDING:
        report = robot.step(Command.stop(pose=posed))  # the operator still asks for the pose: it waits
        ticks += 1
        assert ticks < 200
    # Back to neutral at the rate limits first (10° at 30°/s, 36 mm at 40 mm/s: 0.9 s), then the move.
    assert ticks >= math.hypot(20.0, 30.0) / config.pose.max_linear_rate / config.timing.dt - 1
    assert report.pose.is_neutral and robot.pose.is_neutral
    np.testing.assert_allclose(report.feet, config.start_positions, atol=1e-6)
    assert robot.state in (RobotState.SITTING_DOWN, RobotState.POSING)
    for _ in range(400):
        report = robot.step()
        if report.state is RobotState.SITTING_DOWN:  # the staged sit-down as ever: feet straight down
            np.testing.assert_allclose(report.feet[:, :2], config.start_positions[:, :2], atol=0.5)
    expected = {"sit": RobotState.SITTING, "shutdown": RobotState.OFF, "transport": RobotState.POSING}[request_it]
    assert robot.state is expected


def test_a_hold_walks_out_and_keeps_the_pose(config):
    robot, _ = standing(config)
    posed = BodyPose(z=-15.0, pitch=4 * DEG)  # within the halved walking limits
    for _ in range(100):
        robot.step(Command(60.0, pose=posed))
    assert robot.state is RobotState.WALKING and robot.pose == posed
    robot.hold()
    states = []
    for _ in range(150):
        report = robot.step(Command(60.0, pose=posed))
        assert report.pose == posed  # only the staged moves level the body first
        states.append(report.state)
    assert RobotState.STOPPING in states and RobotState.STANDING in states  # walked out, held, walks on


def test_standing_up_again_starts_neutral(config):
    robot, _ = standing(config)
    for _ in range(60):
        robot.step(Command.stop(pose=BodyPose(z=-30.0)))
    robot.sit()
    while robot.state is not RobotState.SITTING:
        robot.step()
    robot.stand()
    while robot.state is not RobotState.STANDING:
        report = robot.step(Command.stop(pose=BodyPose(z=-30.0)))  # ignored until standing
        assert report.pose.is_neutral
    report = robot.step(Command.stop(pose=BodyPose(z=-30.0)))
    assert report.pose.z == pytest.approx(-config.pose.max_linear_rate * config.timing.dt)
