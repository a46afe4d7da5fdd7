"""The sensors in physics: the MuJoCo robot walks with its foot-contact switches (gpiozero MockFactory pins
driven by the feet's touch sensors) and its MPU6050 (the emulator fed by MuJoCo's gyro and accelerometer),
through the real drivers and controller, on flat ground, a step and rough ground."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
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


def robot_on(terrain: str, **sensors) -> tuple[Simulation, Robot]:
    """The robot in the simulation on `terrain`, its switches on MockFactory pins the feet drive, standing up."""
    config = sensing(**sensors)
    sim = Simulation(config, terrain=Terrain.parse(terrain))
    pins = MockFactory()
    sim.connect_contact_pins(pins, [leg.contact_pin for leg in config.legs])
    robot = Robot(config, sim.bus, pin_factory=pins)
    stand_up(sim, robot, settle=0.0)
    return sim, robot


def walk(terrain: str, seconds: float, command: Command = WALK, **sensors) -> tuple[dict, Robot, Simulation]:
    """Stand up on `terrain`, walk `command` for `seconds`: the simulation's summary of the walk, the robot, the
    simulation."""
    sim, robot = robot_on(terrain, **sensors)
    t0 = sim.clock()
    step_lockstep(sim, robot, command, seconds)
    return sim.summary(t0, sim.clock()), robot, sim


def attitude_deg(sim: Simulation, start: float) -> np.ndarray:
    """(n, 2) the body's true roll and pitch (deg) in the physics since `start` (s)."""
    record = sim.record
    return np.degrees(record.rpy[record.window(start, None), :2])


@pytest.mark.parametrize("levelling", [True, False], ids=["levelling", "without"])
def test_on_an_8_degree_slope_levelling_holds_the_body_level_standing_and_walking_across(levelling):
    sim, robot = robot_on("slope:8", levelling=levelling)
    t0 = sim.clock()
    step_lockstep(sim, robot, None, 3.0)
    roll, pitch = attitude_deg(sim, sim.clock())[-1]
    if not levelling:
        assert roll == pytest.approx(8.0, abs=1.0) and abs(pitch) < 1.0
        return
    assert abs(roll) < 1.0 and abs(pitch) < 1.0, (roll, pitch)  # 3 s after standing up
    assert math.degrees(robot.pose.roll) == pytest.approx(-8.0, abs=1.0)  # through the body pose
    t1 = sim.clock()
    step_lockstep(sim, robot, WALK, 8.0)  # across the slope (it rises to the left)
    rms = np.sqrt(np.mean(attitude_deg(sim, t1) ** 2, axis=0))
    assert rms.max() < 2.0, rms
    assert sim.summary(t1, sim.clock())["forward"] > 500.0
    assert not sim.summary(t0, sim.clock())["fell"]


@cache
def flat_blind() -> dict:
    return walk("flat", 8.0)[0]


@pytest.mark.parametrize("levelling", [True, False], ids=["contacts+levelling", "contacts"])
def test_on_flat_ground_the_sensing_robot_walks_as_far_as_the_blind_one_within_1_percent(levelling):
    sensing_walk, robot, _ = walk("flat", 8.0, contacts=True, levelling=levelling)
    blind = flat_blind()
    assert not sensing_walk["fell"] and robot.ground.faults == []
    assert sensing_walk["forward"] == pytest.approx(blind["forward"], rel=0.01)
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


def test_a_robot_that_falls_stops_and_releases_its_servos():
    sim, robot = robot_on("flat", imu=True)
    step_lockstep(sim, robot, WALK, 1.0)
    # Picked up 300 mm and dropped: the accelerometer reads free fall.
    sim.data.qpos[2] += 0.3
    sim.data.qvel[:] = 0.0
    sim._mj.mj_forward(sim.model, sim.data)
    for _ in range(20):
        robot.step(WALK)
        sim.advance(robot.dt)
        if robot.is_off:
            break
    assert robot.is_off and robot.fault.startswith("free fall")
    assert sim.limp.all()  # [safety] on_exit = "release": every servo limp
