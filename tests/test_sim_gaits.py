"""Every gait in MuJoCo physics (issue 14): straight, arcs both ways, stance against contacts, a switch while walking.

The real controller (`Robot`) walks on the `SimBus` in lockstep with the
physics; each walk is simulated once and shared. Speeds are ones each gait's
limits let through (`hexapod plan --gait NAME`): the wave's swing foot moves at
5 × its stance speed, so it walks at 25 mm/s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hexapod.gait import GAITS, THESIS_TRIPOD, Command
from hexapod.robot import Robot
from hexapod.sim import Simulation, stand_up, step_lockstep

pytestmark = pytest.mark.slow

SECONDS = 10.0
SPEED = {"tripod": 80.0, "tetrapod": 60.0, "ripple": 60.0, "wave": 25.0, "thesis": 80.0}
FEWEST_DOWN = {"tripod": 3, "tetrapod": 4, "ripple": 4, "wave": 5}
RADIUS = 500.0




@pytest.fixture(scope="module")
def walks(config):
    """walks(gait, radius) -> (sim, robot, summary after the first cycle, t0, t_end), each simulated once."""
    done = {}

    def get(gait: str, radius: float):
        if (gait, radius) not in done:
            cfg = config.with_gait(THESIS_TRIPOD) if gait == THESIS_TRIPOD.name else config
            sim = Simulation(cfg)
            robot = Robot(cfg, sim.bus)
            stand_up(sim, robot)
            robot.step(Command(gait=gait))  # standing: the gait changes at once
            sim.advance(robot.dt)
            t0 = sim.clock()
            step_lockstep(sim, robot, Command(SPEED[gait], radius, gait=gait), SECONDS)
            cycle = robot.planner.schedule.ticks_per_period * robot.dt
            done[gait, radius] = (sim, robot, sim.summary(t0 + cycle, sim.clock()), t0, sim.clock())
        return done[gait, radius]

    return get


@pytest.mark.parametrize("gait", list(GAITS))
def test_straight_for_10_s(walks, gait):
    sim, robot, _, t0, t1 = walks(gait, math.inf)
    s = sim.summary(t0, t1)
    assert s["executed_speed"] == pytest.approx(SPEED[gait], rel=0.02)  # the gait's limits let it through
    # The executed speed × time (the ramp included): the distance the plan walks.
    planned = float(np.sum(sim.record.executed[sim.record.window(t0, t1)[1:], 0])) * robot.dt
    assert s["forward"] == pytest.approx(planned, rel=0.05)
    assert abs(s["heading_change"]) < 0.05
    assert not s["fell"]


@pytest.mark.parametrize("gait", list(GAITS))
@pytest.mark.parametrize("radius", [RADIUS, -RADIUS], ids=["left", "right"])
def test_arcs_turn_the_right_way_on_the_radius(walks, gait, radius):
    sim, _, _, t0, t1 = walks(gait, radius)
    s = sim.summary(t0, t1)
    assert math.copysign(1.0, s["heading_change"]) == math.copysign(1.0, radius)
    assert abs(s["heading_change"]) > 0.4
    assert s["radius"] == pytest.approx(radius, rel=0.10)
    assert not s["fell"]


@pytest.mark.parametrize("gait", list(GAITS))
def test_planned_stance_matches_the_contacts(walks, gait):
    for radius in (math.inf, RADIUS, -RADIUS):
        _, _, s, _, _ = walks(gait, radius)
        assert s["contact_agreement"] >= 0.95, (radius, s["contact_agreement"])


@pytest.mark.parametrize("gait", list(GAITS))
def test_feet_on_the_ground(walks, gait):
    sim, robot, _, t0, t1 = walks(gait, math.inf)
    cycle = robot.planner.schedule.ticks_per_period * robot.dt
    window = sim.record.window(t0 + cycle, t1)
    touching = sim.record.contact[window]
    planned = 6 - sim.record.swing[window].sum(axis=1)
    assert planned.min() == FEWEST_DOWN[gait]
    # A landing foot jolts the body: for a tick or two a foot may hover a millimetre above the floor. On the
    # ground = touching it or within 2 mm of it; that many feet are at every sample, and touching at most.
    low = sim.record.feet[window, :, 2] <= sim.config.sim.foot_radius + 2.0
    assert (touching | low).sum(axis=1).min() >= FEWEST_DOWN[gait]
    assert np.mean(touching.sum(axis=1) >= FEWEST_DOWN[gait]) >= 0.90, np.bincount(touching.sum(axis=1))


def _turn_rates(walks, gait):
    return [walks(gait, r)[2]["yaw_rate"] for r in (RADIUS, -RADIUS)]


@pytest.mark.parametrize("gait", list(GAITS))
def test_left_and_right_arcs_agree(walks, gait):
    left, right = _turn_rates(walks, gait)
    assert abs(left + right) <= 0.05 * 0.5 * (left - right), (left, right)
    s_left, s_right = walks(gait, RADIUS)[2], walks(gait, -RADIUS)[2]
    assert abs(s_left["radius"] + s_right["radius"]) <= 0.05 * 0.5 * (s_left["radius"] - s_right["radius"])


def test_the_thesis_tripods_strides_make_left_and_right_differ(walks):
    """Why the walking tripod's strides are centred: the thesis' tripod strides ahead of its start positions with
    legs 1, 3, 5 and behind them with 2, 4, 6; mirrored, the two tripods swap roles, so a left arc is not the
    mirror image of a right one. The same schedule with strides centred on the start positions (the tripod of
    `GAITS`) turns both ways alike."""
    left, right = _turn_rates(walks, THESIS_TRIPOD.name)
    assert abs(left + right) > 0.07 * 0.5 * (left - right), (left, right)
    left_c, right_c = _turn_rates(walks, "tripod")
    assert abs(left_c + right_c) < 0.3 * abs(left + right)


def test_a_switch_tripod_wave_tripod_at_60_mm_s_does_not_stumble(config):
    sim = Simulation(config)
    robot = Robot(config, sim.bus)
    stand_up(sim, robot)
    requests, rows = [], []
    for gait, seconds in (("tripod", 4.0), ("wave", 8.0), ("tripod", 4.0)):
        requests.append((gait, sim.clock()))
        for _ in range(round(seconds / robot.dt)):
            robot.step(Command(60.0, gait=gait))
            sim.advance(robot.dt)
            rows.append((sim.clock(), robot.planner.gait.name, robot.twist.forward, robot.planner.switching))
    rec = sim.record
    a = config.gait.max_acceleration
    ends = [t for _, t in requests[1:]] + [sim.clock()]
    for (gait, t_request), t_end in zip(requests[1:], ends[1:], strict=True):
        before = rec.window(t_request - 1.2, t_request)
        during = rec.window(t_request, t_request + 2.0)
        assert rec.body[before, 2].mean() - rec.body[during, 2].min() <= 5.0  # mm
        assert np.max(np.abs(rec.rpy[during, :2])) <= math.radians(3.0)
        segment = [r for r in rows if t_request < r[0] <= t_end]
        assert segment[0][1] != gait or segment[0][0] - t_request < 0.03
        target = segment[-1][2]
        assert target == pytest.approx(40.0 if gait == "wave" else 60.0)  # the wave's limit for 60 mm/s
        back = next(t for t, g, v, switching in segment if g == gait and not switching and abs(v - target) < 1e-6)
        cycle = GAITS[gait].cycle_time(config.timing.gait_period / 2)
        assert back - t_request <= cycle + 60.0 / a, (gait, back - t_request)
    assert not sim.summary()["fell"]
    assert robot.faults == 0
