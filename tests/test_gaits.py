"""Gaits (issue 14): the table, its validation, the schedule, per-gait limits, margins, switching, choosing a gait.

Kinematics only (the planner and the robot on the register-level boards); the
physics of every gait is in test_sim_gaits.py.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest

from hexapod.config import ConfigError, load_config
from hexapod.emulators import FakeBus
from hexapod.gait import GAITS, THESIS_TRIPOD, Command, Gait, GaitPlanner, GaitSchedule, JointIntegrator, TripodSchedule
from hexapod.model.gaits import Anchor, min_stance
from hexapod.model.support import stability_margin, support_polygon
from hexapod.robot import Robot, RobotState

from .conftest import edit_config

# The issue's table (Syropod / Phoenix), exactly.
TABLE = {
    "tripod": (Fraction(1, 2), [0, Fraction(1, 2), 0, Fraction(1, 2), 0, Fraction(1, 2)]),
    "tetrapod": (Fraction(2, 3), [0, Fraction(2, 3), Fraction(1, 3), Fraction(1, 3), Fraction(2, 3), 0]),
    "ripple": (Fraction(2, 3), [Fraction(2, 3), Fraction(1, 3), 0, Fraction(1, 6), Fraction(5, 6), Fraction(1, 2)]),
    "wave": (Fraction(5, 6), [Fraction(1, 3), Fraction(1, 6), 0, Fraction(5, 6), Fraction(2, 3), Fraction(1, 2)]),
}
CYCLE_S = {"tripod": 1.2, "tetrapod": 1.8, "ripple": 1.8, "wave": 3.6}


def _planner(config, gait: str, responsiveness: str = "tick") -> GaitPlanner:
    planner = GaitPlanner.from_config(config, responsiveness=responsiveness)
    planner.set_command(Command(gait=gait))
    assert planner.gait.name == gait
    return planner


def _walk(planner: GaitPlanner, command: Command, ticks: int) -> list:
    planner.set_command(command)
    return [planner.step() for _ in range(ticks)]


# -- the table ---------------------------------------------------------------------------------------------

def test_the_table_is_the_issues_and_read_only():
    assert list(GAITS) == list(TABLE)
    for name, (duty, phase) in TABLE.items():
        gait = GAITS[name]
        assert gait.duty == pytest.approx(float(duty), abs=1e-15)
        np.testing.assert_allclose(gait.phase, [float(p) for p in phase], atol=1e-15)
    assert {g.anchor for g in GAITS.values()} == {Anchor.CENTRE}  # every stride centred on the start positions
    assert THESIS_TRIPOD.anchor is Anchor.START and "thesis" not in GAITS  # the thesis' strides, kept for its figures
    assert (THESIS_TRIPOD.duty, THESIS_TRIPOD.phase) == (GAITS["tripod"].duty, GAITS["tripod"].phase)
    with pytest.raises(TypeError):
        GAITS["mine"] = GAITS["wave"]  # type: ignore[index]


def test_fewest_feet_down_over_the_continuous_cycle():
    assert [min_stance(g.duty, g.phase)[0] for g in GAITS.values()] == [3, 4, 4, 5]


@pytest.mark.parametrize(("duty", "phase", "message"), [
    (1.0, (0, 0.5, 0, 0.5, 0, 0.5), r"duty β = 1.0 must lie in \(0, 1\)"),
    (0.0, (0, 0.5, 0, 0.5, 0, 0.5), r"duty β = 0.0"),
    (0.5, (0, 0.5, 0, 0.5, 0, 1.0), r"phase\[5\] \(leg 6\) = 1.0 must lie in \[0, 1\)"),
    (0.5, (0, 0.5, 0, 0.5, 0), r"needs 6 lift-off phases"),
    (0.5, (0, 0, 0, 0.5, 0.5, 0.5), r"only 3 feet"),  # fine: three down
    (0.5, (0, 0, 0, 0, 0.5, 0.5), r"only 2 feet are down"),
    (0.4, (0, 0.5, 0, 0.5, 0, 0.5), r"only 0 feet are down"),
])
def test_a_gait_is_validated(duty, phase, message):
    if message == r"only 3 feet":
        assert Gait("side", duty, phase).duty == duty
        return
    with pytest.raises(ValueError, match=message):
        Gait("bad", duty, phase)


# -- the robot description ---------------------------------------------------------------------------------

MINE = '\n[gaits.mine]\nduty = 0.75\nphase = [0.0, 0.25, 0.5, 0.5, 0.75, 0.0]\n'


def test_gaits_from_the_description_and_the_default_gait(config_text, write_config):
    text = edit_config(config_text, r'^gait = "tripod"', 'gait = "mine"') + MINE
    config = load_config(write_config(text))
    assert list(config.gaits) == [*GAITS, "mine"]
    assert config.gaits["mine"] == Gait("mine", 0.75, (0.0, 0.25, 0.5, 0.5, 0.75, 0.0), Anchor.CENTRE)
    planner = GaitPlanner.from_config(config)
    assert planner.gait.name == "mine" and planner.schedule.ticks_per_period == 120  # 0.6 s / (1 − 0.75)
    robot = Robot(config, FakeBus())
    assert robot.step().gait == "mine"


@pytest.mark.parametrize(("addition", "key", "what"), [
    ("\n[gaits.x]\nduty = 1.5\nphase = [0, 0.5, 0, 0.5, 0, 0.5]\n", "gaits.x.duty", r"must lie in \(0, 1\)"),
    ("\n[gaits.x]\nduty = 0.5\nphase = [0, 0.5, 0, 0.5, 0, -0.1]\n", r"gaits.x.phase\[5\]", r"\[0, 1\)"),
    ("\n[gaits.x]\nduty = 0.5\nphase = [0, 0.5, 0]\n", "gaits.x.phase", "list of 6 numbers"),
    ("\n[gaits.x]\nduty = 0.5\nphase = [0, 0, 0, 0, 0.5, 0.5]\n", "gaits.x.phase", "only 2 feet are down"),
    ("\n[gaits.x]\nphase = [0, 0.5, 0, 0.5, 0, 0.5]\n", "gaits.x.duty", "missing key"),
    ("\n[gaits.x]\nduty = 0.5\nphase = [0, 0.5, 0, 0.5, 0, 0.5]\nspeed = 3\n", "gaits.x.speed", "unknown key"),
    ("\n[gaits.x]\nduty = 0.5\nphase = [0, 0.5, 0, 0.5, 0, 0.5]\nanchor = 'middle'\n", "gaits.x.anchor",
     "'start', 'centre'"),
    ("\n[gaits.wave]\nduty = 0.5\nphase = [0, 0.5, 0, 0.5, 0, 0.5]\n", "gaits.wave", "built-in gait"),
    # Three down in continuous time, but on the 30-tick grid (66 ticks a cycle) both tripods swing in tick 30.
    ("\n[gaits.x]\nduty = 0.5482\nphase = [0.008, 0.46, 0.008, 0.46, 0.008, 0.46]\n", "gaits.x.phase",
     "on the control grid"),
])
def test_bad_gaits_name_the_key(config_text, write_config, addition, key, what):
    with pytest.raises(ConfigError, match=rf"robot.toml: {key}: .*{what}"):
        load_config(write_config(config_text + addition))


def test_an_unknown_default_gait_names_the_key(config_text, write_config):
    with pytest.raises(ConfigError, match=r"gait.gait: unknown gait 'trot'; known: tripod, tetrapod, ripple, wave"):
        load_config(write_config(edit_config(config_text, r'^gait = "tripod"', 'gait = "trot"')))


@pytest.mark.parametrize("name", list(GAITS))
def test_a_held_twist_plans_the_same_feet_as_re_aiming_every_tick(config, name):
    """The planner keeps each swing's aim and skips the foot-speed checks its bounds prove idle while the twist
    holds (docs/model.md, "The tripod gait" and "Limits"). A twin made to forget its last twist before every tick
    (so it re-aims every swing and checks every foot, as a changing twist does) plans the same feet to 1e-9 mm and
    executes the same twists: from standing into an arc, at the speed limit on a tight arc, reversing it, a stop."""
    kept, fresh = _planner(config, name), _planner(config, name)
    commands = ([Command(60.0, 400.0, gait=name)] * 150 + [Command(120.0, 200.0, gait=name)] * 150
                + [Command(120.0, -200.0, gait=name)] * 150 + [Command.stop()] * 200)
    swings = 0
    for command in commands:
        kept.set_command(command)
        fresh.set_command(command)
        fresh._arcs, fresh._checked = (None,), None
        step, twin = kept.step(), fresh.step()
        np.testing.assert_allclose(step.position_rows, twin.position_rows, rtol=0.0, atol=1e-9)
        assert step.twist == pytest.approx(twin.twist, rel=1e-12, abs=1e-12)
        swings += sum(step.swing_list)
    assert swings > 100 and not kept.active  # it walked, and the stop brought it home


# -- the schedule ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(GAITS))
def test_schedule_stance_fraction_and_count_match_the_table(config, name):
    planner = _planner(config, name)
    n = planner.schedule.ticks_per_period
    assert n * planner.dt == pytest.approx(CYCLE_S[name])
    steps = _walk(planner, Command(20.0, gait=name), 3 * n)[n:]  # the first cycle may hold a leg down
    swing = np.array([s.swing for s in steps])
    duty, phase = TABLE[name]
    stance_fraction = 1.0 - swing.mean(axis=0)
    assert np.all(np.abs(stance_fraction - float(duty)) <= 1.0 / n + 1e-12)
    schedule = planner.schedule
    for k in range(n):  # the planner's tables of the legs in swing and in stance, tick by tick
        swinging = schedule.swing_mask(k)
        assert schedule.swing_at[k] == tuple(swinging.tolist())
        groups = schedule.swing_groups_at[k]  # the legs in swing, by progress and touchdown fraction
        assert sorted(i for _, _, legs in groups for i in legs) == np.flatnonzero(swinging).tolist()
        for p, ahead, legs in groups:
            assert {schedule.progress(k)[i] for i in legs} == {p} and {schedule.touchdown_fraction[i] for i in legs} == {ahead}
        assert len({(p, ahead) for p, ahead, _ in groups}) == len(groups)
        assert schedule.stance_legs_at[k] == tuple(np.flatnonzero(~swinging).tolist())
        assert schedule.legs_at[k] == (schedule.swing_at[k], groups, schedule.stance_legs_at[k],
                                       schedule.lifting_at[k], schedule.landing_at[k])
        assert schedule.lifting_at[k] == tuple(i for i, p in enumerate(schedule.progress(k)) if p == 0)
        assert schedule.landing_at[k] == tuple(i for i, p in enumerate(schedule.progress(k))
                                               if p == schedule.swing_ticks)
    for k, s in zip(range(n, 3 * n), steps, strict=True):
        assert s.tick == k % n
        t = Fraction(2 * (k % n) + 1, 2 * n)  # the tick's middle, as a fraction of the cycle
        expected = sum(1 for p in phase if (t - p) % 1 >= 1 - duty)
        assert (~s.swing).sum() == expected, (k, s.swing)


def test_tripod_schedule_is_the_thesis(config):
    schedule = TripodSchedule(30)
    assert schedule == GaitSchedule(THESIS_TRIPOD, 30)
    assert schedule.liftoff == (0, 30, 0, 30, 0, 30) and schedule.touchdown_fraction == (1.0, 0.0) * 3
    walked = GaitSchedule(GAITS["tripod"], 30)  # the same swings, every touchdown half a stance ahead of home
    assert walked.liftoff == schedule.liftoff and walked.touchdown_fraction == (0.5,) * 6
    np.testing.assert_array_equal(schedule.swing_mask(0), [True, False, True, False, True, False])


@pytest.mark.parametrize("name", list(GAITS))
def test_a_swing_covers_the_stance_beta_over_one_minus_beta_as_fast(config, name):
    planner = _planner(config, name)
    n = planner.schedule.ticks_per_period
    steps = _walk(planner, Command(20.0, gait=name), 4 * n)[2 * n:]  # steady: every leg has stepped twice
    duty = float(TABLE[name][0])
    for leg in range(6):
        moves = np.array([(s.positions - s.previous)[leg, 1] for s in steps])
        swing = np.array([s.swing[leg] for s in steps])
        # Forward during the swing what it went back in stance: stance at −v, swing at +v·β/(1 − β) on average.
        assert moves[~swing].mean() / planner.dt == pytest.approx(-20.0, rel=1e-9)
        assert moves[swing].mean() / planner.dt == pytest.approx(20.0 * duty / (1 - duty), rel=0.02)
        assert moves.sum() == pytest.approx(0.0, abs=1e-6)


# -- limits ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(GAITS))
@pytest.mark.parametrize("radius", [math.inf, 500.0, -500.0, 150.0])
def test_each_gait_is_limited_so_no_swing_foot_is_too_fast(config, name, radius):
    planner = _planner(config, name)
    limited = planner.set_command(Command(200.0, radius, gait=name))
    assert limited.limited and limited.command.radius == pytest.approx(radius)
    n = planner.schedule.ticks_per_period
    steps = [planner.step() for _ in range(3 * n)]
    speeds = [np.linalg.norm((s.positions - s.previous)[:, :2], axis=1).max() / planner.dt for s in steps]
    assert max(speeds) <= config.gait.max_foot_speed * (1 + 1e-9)
    if any("fastest foot" in reason for reason in limited.reasons):
        # The limit binds: in steady walking the fastest swing foot comes close to the limit.
        assert max(speeds[n:]) > 0.9 * config.gait.max_foot_speed
    # And the strides stay reachable: inverse kinematics of every planned tick.
    integrator = JointIntegrator("exact", config.geometry, config.origins, planner.dt)
    for s in steps:
        assert np.all(np.isfinite(integrator.step(s)))


def test_slower_gaits_get_lower_top_speeds(config):
    top = {name: _planner(config, name).set_command(Command(1000.0, gait=name)).command.speed for name in GAITS}
    assert top["tripod"] == pytest.approx(config.gait.max_speed)
    # The swing foot at β/(1 − β)·v ≤ max_foot_speed: 200/2 and 200/5 mm/s.
    assert top["tetrapod"] == pytest.approx(100.0) and top["ripple"] == pytest.approx(100.0)
    assert top["wave"] == pytest.approx(40.0)


def test_plan_prints_a_gaits_cycle_limits_and_margin():
    out = subprocess.run([sys.executable, "-m", "hexapod", "plan", "--speed", "60", "--gait", "wave"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "Foot velocities" in text  # the thesis' table still comes first
    assert "cycle 3.60 s = swing 0.60 s + stance 3.00 s" in text
    assert "straight     up to 40.0 mm/s" in text
    assert "this command: scaled by 0.667 to +40 mm/s straight" in text
    assert "with at least 5 feet down" in text
    bad = subprocess.run([sys.executable, "-m", "hexapod", "plan", "--gait", "trot"], capture_output=True, text=True,
                         timeout=60)
    assert bad.returncode == 2 and "--gait trot: unknown gait; known: tripod, tetrapod, ripple, wave" in bad.stderr


# -- stability margin --------------------------------------------------------------------------------------

def _cross(a, b) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _independent_margin(points: np.ndarray) -> float:
    """Brute force: over every pair of feet whose line has all feet on one side (a hull edge), the distance of the
    origin to that line, signed by whether the origin is on the feet's side."""
    best = math.inf
    for a, b in itertools.combinations(points, 2):
        e = b - a
        side = _cross(e, points - a)
        if np.all(side >= -1e-9) or np.all(side <= 1e-9):
            inward = 1.0 if side.sum() > 0 else -1.0
            best = min(best, inward * float(_cross(e, -a)) / float(np.linalg.norm(e)))
    return best


def _expected_min_margin(config, name: str, stride: float, samples: int = 3600, *, centred: bool = True) -> float:
    """The smallest margin over a cycle of walking straight with `stride` mm, from the gait table alone
    (centred: every stride centred on the start positions; else the thesis' tripod's strides)."""
    duty, phase = (float(TABLE[name][0]), [float(p) for p in TABLE[name][1]])
    home = config.start_positions[:, :2]
    swing = 1.0 - duty
    worst = math.inf
    for k in range(samples):
        t = (k + 0.5) / samples
        feet = []
        for i, p in enumerate(phase):
            since_lift = (t - p) % 1.0
            if since_lift < swing:
                continue
            done = (since_lift - swing) / duty  # of the stance, 0 at touchdown
            # Touchdown half a stride ahead of home; in the thesis' tripod legs lifting at 0 stride ahead of
            # home, the others behind it.
            ahead = 0.5 if centred else 1.0 if p == 0 else 0.0
            feet.append(home[i] + (0.0, stride * (ahead - done)))
        worst = min(worst, _independent_margin(np.array(feet)))
    return worst


# mm, derived here for the default robot walking straight with a 60 mm stride, every stride centred on the start
# positions (the issue expects about 47, 59, 67 and 80). The thesis' tripod, whose legs 1, 3, 5 stride ahead of them
# and 2, 4, 6 behind, keeps only 20.3 mm (`test_the_thesis_tripods_margin_is_smaller`).
MARGINS = {"tripod": 46.8, "tetrapod": 59.2, "ripple": 67.1, "wave": 79.5}


@pytest.mark.parametrize("name", list(GAITS))
def test_stability_margin_of_a_60_mm_stride(config, name):
    expected = _expected_min_margin(config, name, 60.0)
    assert expected == pytest.approx(MARGINS[name], abs=0.05)
    robot = Robot(config, FakeBus(record=False))
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    cycle = CYCLE_S[name]
    stance_s = float(TABLE[name][0]) * cycle
    command = Command(60.0 / stance_s, gait=name)  # 60 mm in one stance
    n = round(cycle / robot.dt)
    reports = [robot.step(command) for _ in range(3 * n)][-n:]
    assert {r.gait for r in reports} == {name}
    assert robot.twist.forward == pytest.approx(command.speed)
    margins = np.array([r.stability_margin for r in reports])
    # The robot samples the end of each tick; the feet move v·Δt ≤ 2 mm per tick.
    assert margins.min() == pytest.approx(expected, abs=2.5)
    counts = {r.stance_count for r in reports}
    assert min(counts) == min_stance(GAITS[name].duty, GAITS[name].phase)[0]


def test_the_thesis_tripods_margin_is_smaller(config):
    expected = _expected_min_margin(config, "tripod", 60.0, centred=False)
    assert expected == pytest.approx(20.3, abs=0.05)
    robot = Robot(config.with_gait(THESIS_TRIPOD), FakeBus(record=False))
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    command = Command(60.0 / 0.6)  # 60 mm in one stance of 0.6 s
    reports = [robot.step(command) for _ in range(3 * 60)][-60:]
    assert {r.gait for r in reports} == {"thesis"}
    assert min(r.stability_margin for r in reports) == pytest.approx(expected, abs=2.5)


def test_margin_is_signed_and_the_report_carries_it(config):
    square = [(-100.0, -100.0), (100.0, -100.0), (100.0, 100.0), (-100.0, 100.0), (0.0, 0.0)]
    assert support_polygon(square) == [(-100.0, -100.0), (100.0, -100.0), (100.0, 100.0), (-100.0, 100.0)]
    assert stability_margin(square) == pytest.approx(100.0)
    assert stability_margin(square, (130.0, 0.0)) == pytest.approx(-30.0)
    assert stability_margin([(0.0, 0.0), (1.0, 1.0)]) == -math.inf
    assert stability_margin([(0.0, 0.0), (1.0, 1.0), (2.0, 2.0)]) == -math.inf
    rng = np.random.default_rng(14)
    for _ in range(200):  # triangles either way round, the centre inside or out: as the brute force says
        tri = rng.uniform(-300.0, 300.0, (3, 2))
        assert stability_margin(tri.tolist()) == pytest.approx(_independent_margin(tri), abs=1e-9)
    robot = Robot(config, FakeBus(record=False))
    off = robot.step()
    assert off.stance_count == 0 and math.isnan(off.stability_margin)
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    standing = robot.step()
    assert standing.stance_count == 6 and standing.gait == "tripod"
    assert standing.stability_margin == pytest.approx(_independent_margin(config.start_positions[:, :2]))
    walking = [robot.step(Command(80.0)) for _ in range(10)][-1]
    assert walking.stance_count == 3
    stance = walking.feet[~robot.swing]
    assert walking.stability_margin == pytest.approx(_independent_margin(stance[:, :2]), abs=0.5)


# -- choosing and switching --------------------------------------------------------------------------------

def test_command_gait_none_keeps_the_gait_and_a_bad_name_is_refused(config, caplog):
    with pytest.raises(ValueError, match=r"Command\.gait"):
        Command(80.0, gait="")
    planner = _planner(config, "wave")
    planner.set_command(Command(20.0))
    assert planner.gait.name == "wave"
    with pytest.raises(ValueError, match="unknown gait 'trot'; known: tripod, tetrapod, ripple, wave"):
        planner.set_command(Command(20.0, gait="trot"))
    robot = Robot(config, FakeBus(record=False))
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    report = robot.step(Command(gait="trot"))
    assert report.gait == "tripod" and "unknown gait 'trot' ignored" in caplog.text
    assert robot.step(Command(gait="ripple")).gait == "ripple"  # standing: at once


def _switch_run(config, plan):
    """Walk the planner through [(gait, seconds)] at 60 mm/s; per tick: (gait, twist, target, swing, positions)."""
    planner = GaitPlanner.from_config(config)
    rows = []
    for gait, seconds in plan:
        for _ in range(round(seconds / planner.dt)):
            planner.set_command(Command(60.0, gait=gait))
            step = planner.step()
            rows.append((planner.gait.name, step, planner.target.command.speed, planner.switching))
    return planner, rows


@pytest.mark.parametrize("responsiveness", ["tick", "period"])
def test_a_switch_while_walking_keeps_feet_down_and_continuous(config, responsiveness):
    config = config.replace(timing=dataclasses.replace(config.timing, responsiveness=responsiveness))
    planner, rows = _switch_run(config, [("tripod", 2.9), ("wave", 8.0), ("ripple", 4.1), ("tetrapod", 4.0),
                                         ("tripod", 3.0)])
    assert [g for g, *_ in rows][-1] == "tripod"
    seen = [g for g, _ in itertools.groupby(g for g, *_ in rows)]
    assert seen == ["tripod", "wave", "ripple", "tetrapod", "tripod"]
    dt = planner.dt
    integrator = JointIntegrator("exact", config.geometry, config.origins, dt)
    for _gait, step, _target, _switching in rows:
        assert (~step.swing).sum() >= 3
        stance = ~step.swing
        np.testing.assert_allclose(step.positions[stance, 2], config.start_positions[stance, 2])  # stance stays down
        horizontal = np.linalg.norm((step.positions - step.previous)[:, :2], axis=1)
        assert horizontal.max() <= config.gait.max_foot_speed * dt * (1 + 1e-9)
        assert np.all(np.isfinite(integrator.step(step)))  # every foot reachable


def test_after_a_switch_the_speed_is_back_within_one_new_cycle_and_the_ramp(config):
    planner, rows = _switch_run(config, [("tripod", 3.0), ("wave", 8.0), ("tripod", 4.0)])
    a = config.gait.max_acceleration
    dt = planner.dt
    for request, end, new in ((150, 550, "wave"), (550, len(rows), "tripod")):
        after = rows[request:end]
        switched = next(k for k, (g, *_) in enumerate(after) if g == new)
        assert switched * dt <= config.timing.gait_period / 2  # all feet are down within one swing
        target = after[-1][2]
        back = next(k for k, (_, step, tgt, switching) in enumerate(after)
                    if not switching and abs(step.twist.forward - target) < 1e-9)
        assert back * dt <= CYCLE_S[new] + 60.0 / a, (new, back * dt)
        assert target == pytest.approx(40.0 if new == "wave" else 60.0)


@pytest.mark.parametrize("name", list(GAITS))
def test_every_gait_stops_with_every_foot_home(config, name):
    planner = _planner(config, name)
    _walk(planner, Command(30.0, 400.0, gait=name), 100)
    planner.set_command(Command.stop())
    for _ in range(600):
        planner.step()
        if not planner.active:
            break
    assert not planner.active
    np.testing.assert_allclose(planner.positions, config.start_positions, atol=1e-9)


def test_a_switch_asked_for_while_stopping_applies_when_standing(config):
    planner = _planner(config, "tripod")
    _walk(planner, Command(60.0), 40)
    planner.set_command(Command(gait="wave"))  # a stop that also asks for the wave
    for _ in range(400):
        planner.step()
        if not planner.active:
            break
    assert planner.gait.name == "wave" and not planner.active
