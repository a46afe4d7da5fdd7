"""The body pose in MuJoCo physics: the real controller tilts, raises and lowers the simulated body over its feet.

Each scenario stands the robot up, then holds a command for a few simulated
seconds; the body's attitude and height come from the physics (the free
joint), the feet from the foot sites.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from hexapod import BodyPose
from hexapod.gait import Command
from hexapod.robot import Robot
from hexapod.sim import Simulation, stand_up, step_lockstep

pytestmark = pytest.mark.slow

DEG = math.pi / 180


def _hold(config, pose: BodyPose, seconds: float = 1.0):
    """Stand up, then command `pose` standing for `seconds`; returns (sim, index of the command's first sample)."""
    sim = Simulation(config)
    robot = Robot(config, sim.bus)
    stand_up(sim, robot)
    first = len(sim.record) - 1
    step_lockstep(sim, robot, Command.stop(pose=pose), seconds)
    return sim, first


def test_standing_roll_10_degrees_tilts_the_body_and_the_feet_stay_put(config):
    sim, first = _hold(config, BodyPose(roll=10 * DEG))
    record = sim.record
    assert math.degrees(record.rpy[-1, 0]) == pytest.approx(10.0, abs=1.0)  # + = right side down
    assert abs(record.rpy[-1, 1]) < 0.5 * DEG
    assert record.contact[first:].all()  # every foot stayed on the floor
    # The feet stay where they stood: the foot points (the spheres' centres) moved ≤ 2 mm over the floor.
    moved = np.hypot(*(record.feet[-1, :, :2] - record.feet[first, :, :2]).T)
    assert np.all(moved <= 2.0), moved
    # Their contact points scrub a little more: a sphere pivoting with its tibia about its centre slides by
    # r·Δφ at the floor (the tibias turn ≈ 5–10° here, r = 12 mm).
    assert np.all(record.slip[-1] - record.slip[first] < 3.0)


def test_standing_pitch_minus_8_degrees(config):
    sim, first = _hold(config, BodyPose(pitch=-8 * DEG))
    record = sim.record
    assert math.degrees(record.rpy[-1, 1]) == pytest.approx(-8.0, abs=1.0)  # nose down
    assert abs(record.rpy[-1, 0]) < 0.5 * DEG
    assert np.all(np.hypot(*(record.feet[-1, :, :2] - record.feet[first, :, :2]).T) <= 3.0)


def test_standing_z_plus_30_mm_raises_the_body(config):
    sim, first = _hold(config, BodyPose(z=30.0), seconds=1.5)  # 30 mm at 40 mm/s takes 0.75 s
    record = sim.record
    assert record.body[-1, 2] - record.body[first, 2] == pytest.approx(30.0, abs=3.0)
    assert max(abs(record.rpy[-1, 0]), abs(record.rpy[-1, 1])) < 0.5 * DEG


@pytest.fixture(scope="module")
def walks(config):
    """80 mm/s for 4.8 s (four gait periods) after 1 s standing: with the body at z −20 mm, pitch +5°, and without."""
    out = {}
    for name, pose in (("neutral", BodyPose()), ("posed", BodyPose(z=-20.0, pitch=5 * DEG))):
        sim = Simulation(config)
        robot = Robot(config, sim.bus)
        stand_up(sim, robot)
        step_lockstep(sim, robot, Command.stop(pose=pose), 1.0)
        t0 = sim.clock()
        step_lockstep(sim, robot, Command(80.0, pose=pose), 4.8)
        out[name] = (sim, sim.summary(t0, sim.clock()), robot)
    return out


def test_walking_lowered_and_nose_up_goes_as_far_as_level(walks):
    _, posed, robot = walks["posed"]
    _, neutral, _ = walks["neutral"]
    assert robot.pose == BodyPose(z=-20.0, pitch=5 * DEG)  # within the halved walking limits: not reduced
    assert posed["forward"] == pytest.approx(neutral["forward"], rel=0.05)
    assert neutral["forward"] > 300.0  # and both really walked (80 mm/s from standing, 4.8 s)
    assert abs(posed["heading_change"]) < 0.05
    assert not posed["fell"]


def test_the_walk_keeps_the_pose_in_the_physics(walks):
    sim, posed, _ = walks["posed"]
    _, neutral, _ = walks["neutral"]
    record = sim.record
    idx = record.window(posed["start"], posed["end"])
    assert np.degrees(np.mean(record.rpy[idx, 1])) == pytest.approx(5.0, abs=1.0)  # nose up while walking
    assert posed["height_mean"] - neutral["height_mean"] == pytest.approx(-20.0, abs=3.0)  # lowered while walking
    np.testing.assert_allclose(record.pose[idx[-1]], [0, 0, -20.0, 0, 5 * DEG, 0], atol=1e-9)
