"""The sensors in physics: the MuJoCo robot walks with its foot-contact switches (gpiozero MockFactory pins
driven by the feet's touch sensors) and its MPU6050 (the emulator fed by MuJoCo's gyro and accelerometer),
through the real drivers and controller, on flat ground, a step and rough ground."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import pytest

pytest.importorskip("mujoco")
from gpiozero.pins.mock import MockFactory

from hexapod.config import load_config
from hexapod.gait import Command
from hexapod.robot import Robot
from hexapod.sim import Simulation, Terrain, stand_up, step_lockstep

pytestmark = pytest.mark.slow

CONFIG = load_config()
WALK = Command(80.0)


def sensing(*, contacts: bool = False, imu: bool = False, levelling: bool = False):
    c = CONFIG
    return c.replace(contacts=dataclasses.replace(c.contacts, enabled=contacts),
                     imu=dataclasses.replace(c.imu, enabled=imu or levelling),
                     levelling=dataclasses.replace(c.levelling, enabled=levelling))


def walk(terrain: str, seconds: float, command: Command = WALK, **sensors) -> tuple[dict, Robot, Simulation]:
    """Stand up on `terrain`, walk `command` for `seconds`: the simulation's summary of the walk, the robot, the
    simulation."""
    config = sensing(**sensors)
    sim = Simulation(config, terrain=Terrain.parse(terrain))
    pins = MockFactory()
    sim.connect_contact_pins(pins, [leg.contact_pin for leg in config.legs])
    robot = Robot(config, sim.bus, pin_factory=pins)
    t0 = stand_up(sim, robot)
    step_lockstep(sim, robot, command, seconds)
    return sim.summary(t0, sim.clock()), robot, sim


@cache
def flat_blind() -> dict:
    return walk("flat", 8.0)[0]


def test_on_flat_ground_the_feet_that_find_it_walk_as_far_as_blind_ones_within_1_percent():
    with_contacts, robot, _ = walk("flat", 8.0, contacts=True)
    blind = flat_blind()
    assert not with_contacts["fell"] and robot.ground.faults == []
    assert with_contacts["forward"] == pytest.approx(blind["forward"], rel=0.01)
    assert robot.ground.misses.max() == 0


def test_over_a_25_mm_step_with_contacts_no_fall_roll_within_3_degrees_distance_within_10_percent_of_flat():
    step, robot, sim = walk("step:25", 8.0, contacts=True)
    assert not step["fell"], step["fell_reason"]
    assert math.degrees(step["max_roll"]) <= 3.0
    assert step["forward"] == pytest.approx(flat_blind()["forward"], rel=0.10)
    # Every foot is up on the step (its centre a foot radius above the 25 mm top), and the body rose with them.
    assert sim.foot_positions[:, 2].min() > 25.0 + CONFIG.sim.foot_radius - 3.0
    assert sim.body_position[2] == pytest.approx(sim.standing_height + 25.0, abs=8.0)
    assert robot.ground.faults == []


def test_ten_seconds_on_rough_ground_of_15_mm_bumps_without_a_fall():
    rough, _, _ = walk("rough:15", 10.0, contacts=True)
    assert not rough["fell"], rough["fell_reason"]
    assert rough["forward"] > 0.9 * 80.0 * 10.0 - 50.0  # it got across, not stuck in the bumps
