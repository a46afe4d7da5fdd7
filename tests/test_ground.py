"""Feet that find the ground (hexapod.control.ground) against a kinematic world: the real gait planner's
ticks, a foot pressing its switch where its planned position reaches the ground under it."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from hexapod.control.ground import REACH, STUCK_AT, FootState, GroundFinder
from hexapod.gait import Command, GaitPlanner

WALK = Command(80.0)


def finder(config, **kw) -> GroundFinder:
    return GroundFinder(config.start_positions, [leg.name for leg in config.legs],
                        swing_ticks=config.timing.half_period_ticks, dt=config.timing.dt,
                        step_height=config.gait.step_height, step_depth=kw.pop("step_depth", 30.0),
                        height_rate=kw.pop("height_rate", 20.0), **kw)


class World:
    """The real planner walking `command`, the finder adapting its ticks, and the ground under each foot.

    ground(leg, y): the ground's height (mm, relative to nominal) under a foot of leg `leg` at y (mm, along
    the straight walk, y = 0 under the body's start). A foot presses its switch on or below it.
    """

    def __init__(self, config, ground, command=WALK, **kw):
        self.planner = GaitPlanner.from_config(config, responsiveness="period")  # full speed from the first tick
        self.planner.set_command(command)
        self.finder = finder(config, **kw)
        self.ground = ground
        self.nominal = config.start_positions[:, 2]
        self.feet = config.start_positions.copy()
        self.stuck = np.zeros(6, dtype=bool)
        self.travelled = 0.0  # mm the body walked

    def pressed(self) -> np.ndarray:
        under = np.array([self.ground(i, y + self.travelled) for i, y in enumerate(self.feet[:, 1])])
        return (self.feet[:, 2] - self.nominal <= under + 1e-6) | self.stuck

    def tick(self):
        planned = self.planner.step()
        step = self.finder.step(planned, self.pressed())
        self.feet = step.positions
        self.travelled += planned.twist[0] * self.planner.dt
        return planned, step


def flat(leg, y):
    return 0.0


def walk(world: World, ticks: int):
    return [world.tick() for _ in range(ticks)]


def test_on_flat_ground_a_foot_stops_where_it_touches_and_then_moves_as_a_stance_foot(config):
    world = World(config, flat)
    n = config.timing.half_period_ticks
    ticks = walk(world, 2 * n)
    planned, step = ticks[n - 1]  # the last tick of the first swing (legs 1, 3, 5)
    leg = 0
    # It touched nominal height before the swing ended and stayed there, not at the search depth below.
    assert step.positions[leg, 2] == pytest.approx(config.start_positions[leg, 2], abs=6.0)
    assert world.finder.state[leg] is FootState.STANCE
    # Touched down: from then on it moves with the stance feet (−v·Δt along y), not on along its swing.
    _, a = ticks[n - 3]
    _, b = ticks[n - 2]
    assert b.positions[leg, 1] - a.positions[leg, 1] == pytest.approx(-80.0 * config.timing.dt, abs=0.05)
    assert planned.positions[leg, 1] - ticks[n - 2][0].positions[leg, 1] > 0  # while its plan still swung forward
    assert not world.finder.faults and world.finder.stop_reason is None


def test_a_foot_over_a_hole_searches_step_depth_below_nominal_holds_there_and_two_misses_stop_the_walk(config, caplog):
    start_y = config.start_positions[:, 1]

    def hole(leg, y):  # right_middle steps beyond its start into a hole: nothing within reach
        return -100.0 if leg == 4 and y > start_y[4] + 5.0 else 0.0

    world = World(config, hole)
    n = config.timing.half_period_ticks
    with caplog.at_level(logging.WARNING):
        walk(world, n + 1)  # right_middle (group A) swings in the first phase; the tick after, it is stance
        assert world.finder.state[4] is FootState.NO_GROUND
        assert world.feet[4, 2] == pytest.approx(config.start_positions[4, 2] - 30.0, abs=0.5)
        assert world.finder.stop_reason is None
        walk(world, 2 * n)
    assert world.finder.stop_reason == "right_middle found no ground 2 swings in a row"
    assert "right_middle found no ground 30 mm below" in caplog.text
    assert world.finder.misses.tolist() == [0, 0, 0, 0, 2, 0]


def test_early_contact_up_to_step_height_is_ground(config):
    start_y = config.start_positions[:, 1]

    def block(leg, y):  # 20 mm in front of left_front's start: its swing clears the edge, then comes down on it
        return 25.0 if leg == 0 and y > start_y[0] + 20.0 else 0.0

    world = World(config, block)
    for _ in range(config.timing.half_period_ticks):
        _, step = world.tick()
        if world.finder.state[0] is FootState.STANCE:
            break
    # Stopped where it met the block: at most one tick's descent (< 3 mm) into it, not at nominal or below.
    assert 22.0 <= step.positions[0, 2] - config.start_positions[0, 2] <= 25.0
    assert world.finder.misses[0] == 0


def test_a_switch_pressed_30_percent_into_a_swing_is_a_fault_and_the_leg_walks_blind(config, caplog):
    world = World(config, flat)
    world.stuck[4] = True  # right_middle's switch shorted
    n = config.timing.half_period_ticks
    with caplog.at_level(logging.ERROR):
        walk(world, math.ceil(STUCK_AT * n) + 1)
    assert world.finder.blind[4] and world.finder.state[4] is FootState.BLIND
    assert world.finder.faults == ["right_middle: contact switch still pressed 30% into the swing (stuck or shorted?): "
                                   "that leg walks blind from now on"]
    assert "right_middle" in caplog.text
    walk(world, 3 * n)
    # Blind, it walks its planned swing: never searches, never misses, and touches down where planned.
    assert world.finder.misses[4] == 0 and world.finder.stop_reason is None
    assert len(world.finder.faults) == 1


def test_the_body_follows_the_plane_of_the_stance_feet_no_foothold_faster_than_height_rate(config):
    gf = finder(config)
    planner = GaitPlanner.from_config(config)
    step = planner.step()  # standing: every foot in stance
    # The feet found ground 20 mm higher on the right (x > 0): a plane rising to the right. (`offset` is a copy:
    # the finder's own rows are set — where it put the feet last tick, from the planner's rows then.)
    gf._planned = step.position_rows
    gf._feet = [(row[0], row[1], row[2] + 20.0) if row[0] > 0 else row for row in step.position_rows]
    previous = gf.offset[:, 2].copy()
    fastest = 0.0
    for _ in range(200):
        out = gf.step(planner.step(), np.ones(6, dtype=bool))
        fastest = max(fastest, float(np.max(np.abs(gf.offset[:, 2] - previous))))
        previous = gf.offset[:, 2].copy()
    assert fastest <= 20.0 * config.timing.dt + 1e-9
    # Followed: the plane through the feet is level again in the body frame, and the body rolled left side
    # down (negative roll) over feet that stayed put: all six within a hair of their nominal heights.
    assert np.abs(gf.offset[:, 2]).max() < 2.0
    assert abs(gf.plane[0]) < 0.5 and abs(gf.plane[1]) < math.radians(0.3)
    assert out.twist == (0.0, 0.0)
    del step


def test_a_stance_foot_whose_switch_opens_is_lowered_until_it_closes_again_at_most_reach(config):
    """Standing on six feet, the ground under leg 5 drops (the body lifted off it by a neighbour that landed
    low, or soft ground): that foot goes down at height_rate, out of the plane fit, until it presses again —
    under a 4 mm drop after 4 mm; under a 30 mm one it goes down REACH mm and no further. The others stay."""
    rate = 20.0 * config.timing.dt  # height_rate mm/s × Δt
    for drop in (4.0, 30.0):
        world = World(config, flat, command=Command.stop())
        walk(world, 5)  # standing: the planner idles, every foot on the ground
        assert world.pressed().all()
        world.ground = lambda leg, y, drop=drop: -drop if leg == 4 else 0.0
        heights = []
        while not world.pressed()[4] and len(heights) < 100:
            _, step = world.tick()
            heights.append(step.positions[4, 2] - world.nominal[4])
            assert not world.finder.on_ground[4] or heights[-1] <= -REACH + 1e-9  # out of the plane fit meanwhile
            others = np.delete(step.positions[:, 2] - world.nominal, 4)
            assert np.abs(others).max() < 1e-9
        assert world.finder.state[4] is FootState.STANCE
        assert np.diff([0.0, *heights]).min() >= -rate - 1e-9
        if drop < REACH:
            assert heights[-1] == pytest.approx(-drop, abs=1e-9) and len(heights) == round(drop / rate)
            world.tick()
            assert world.finder.on_ground[4]  # pressed again: back in the plane fit
        else:
            assert min(heights) == pytest.approx(-REACH) and heights[-1] == pytest.approx(-REACH)


def test_what_a_foot_found_rides_along_with_the_stance_feet_on_their_arc(config):
    """Walking an arc on flat ground, the feet touch down early and stay where they touched: through its stance
    a foot's offset from its plan turns with the body (by −yaw·Δt a tick) and keeps its length and height —
    the planner's stance feet and the found ones move on the same arc. (No following: height_rate 0.)"""
    world = World(config, flat, command=Command(80.0, 500.0), height_rate=0.0)
    n = config.timing.half_period_ticks
    checked = 0
    before = swung = None
    for _ in range(6 * n):
        planned, step = world.tick()
        offset = step.positions - planned.positions
        if before is not None and not planned.period_end:
            theta = -planned.twist[1] * config.timing.dt
            turn = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
            turned = before[:, :2] @ turn
            for leg in np.flatnonzero(~planned.swing & ~swung):
                assert offset[leg, :2] == pytest.approx(turned[leg], abs=1e-9)
                assert offset[leg, 2] == pytest.approx(before[leg, 2], abs=1e-12)
                checked += np.hypot(*before[leg, :2]) > 1.0  # (a foot really off its plan)
        before, swung = offset, planned.swing
    assert checked > 3 * n and theta != 0.0


def test_the_plane_fit_is_the_least_squares_plane_through_the_feet_on_the_ground(config):
    from hexapod.control.ground import _plane_fit

    xy = [(x, y) for x, y, _ in config.start_positions.tolist()]
    rng = np.random.default_rng(1)
    for down in ((True,) * 6, (True, False, True, False, True, False), (False, True, True, True, False, True)):
        m00, m01, m02, m11, m12, m22 = _plane_fit(xy, down)
        z = rng.uniform(-20.0, 20.0, 6) * down
        legs = np.flatnonzero(down)
        x, y = np.array(xy)[legs].T
        sums = z[legs].sum(), (x * z[legs]).sum(), (y * z[legs]).sum()
        fit = (m00 * sums[0] + m01 * sums[1] + m02 * sums[2], m01 * sums[0] + m11 * sums[1] + m12 * sums[2],
               m02 * sums[0] + m12 * sums[1] + m22 * sums[2])
        expected = np.linalg.lstsq(np.column_stack([np.ones(len(legs)), x, y]), z[legs], rcond=None)[0]
        assert fit == pytest.approx(expected, abs=1e-9)
    assert _plane_fit(xy, (True, True, False, False, False, False)) is None  # two feet
    assert _plane_fit([(0.0, y) for y in (-1.0, 0.0, 1.0)], (True, True, True)) is None  # three on one line
