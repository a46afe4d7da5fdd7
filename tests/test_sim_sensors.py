"""The simulated robot's sensors and terrains: the MuJoCo gyro, accelerometer and foot touch sensors reach
the controller's own drivers (the MPU6050 driver over the SimBus, gpiozero switches on a MockFactory pin)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")
from gpiozero.pins.mock import MockFactory

from hexapod.config import load_config
from hexapod.drivers.contacts import ContactSwitches
from hexapod.drivers.mpu6050 import MPU6050
from hexapod.gait import Command
from hexapod.robot import Robot
from hexapod.sim import Simulation, Terrain, TerrainKind, stand_up

CONFIG = load_config()
PINS = (17, 27, 22, 5, 6, 13)
NAMES = [leg.name for leg in CONFIG.legs]


def tilt_from_accel(accel_g) -> tuple[float, float]:
    """(roll, pitch) rad of the body from a still accelerometer's specific force in body axes."""
    ax, ay, az = accel_g
    return math.atan2(-ax, az), math.atan2(ay, math.hypot(ax, az))


@pytest.mark.parametrize("text", ["hill", "slope", "slope:x", "slope:45", "step:-1", "rough:99", "flat:3"])
def test_bad_terrains_are_refused_saying_what_is_accepted(text):
    with pytest.raises(ValueError, match=r"terrain"):
        Terrain.parse(text)


def test_terrains_parse_and_describe_themselves():
    assert Terrain.parse("flat") == Terrain()
    assert Terrain.parse("slope:8") == Terrain(TerrainKind.SLOPE, 8.0)
    assert str(Terrain.parse("step:25")) == "step:25"
    slope = Terrain.parse("slope:8")
    assert slope.height(np.array([-250.0]), np.array([0.0]))[0] == pytest.approx(250 * math.tan(math.radians(8)))


def test_on_a_slope_the_imu_driver_reads_the_roll_the_physics_has():
    sim = Simulation(CONFIG, terrain=Terrain.parse("slope:8"))
    imu = MPU6050(sim.bus)
    imu.begin()
    sim.advance(1.0)
    roll, pitch, _ = sim.body_attitude
    measured = tilt_from_accel(imu.read().accel_g)
    assert math.degrees(roll) == pytest.approx(8.0, abs=0.5)  # resting on the slope, right side down
    assert measured[0] == pytest.approx(roll, abs=math.radians(0.3))
    assert measured[1] == pytest.approx(pitch, abs=math.radians(0.3))
    assert np.abs(imu.read().gyro_dps).max() < 1.0  # at rest


def test_the_gyro_sees_the_body_turn():
    sim = Simulation(CONFIG)
    robot = Robot(CONFIG, sim.bus)
    stand_up(sim, robot)
    imu = MPU6050(sim.bus)
    imu.begin()
    rates = []
    for _ in range(100):
        robot.step(Command.spin(0.5))
        sim.advance(CONFIG.timing.dt)
        rates.append(imu.read().gyro_dps[2])
    assert np.mean(rates[50:]) == pytest.approx(math.degrees(0.5), rel=0.25)  # counter-clockwise = +z


def test_standing_presses_all_six_switches_and_sitting_releases_them():
    sim = Simulation(CONFIG)
    factory = MockFactory()
    sim.connect_contact_pins(factory, PINS)
    switches = ContactSwitches(PINS, NAMES, pin_factory=factory)
    assert not switches.update().any()  # resting on the body, the feet carry almost nothing
    robot = Robot(CONFIG, sim.bus)
    stand_up(sim, robot)
    assert switches.update().all()
    assert sim.touch_forces.sum() == pytest.approx(9.81 * sim.model.body_subtreemass[1], rel=0.1)
    switches.close()


def test_the_step_and_the_rough_field_are_where_they_say():
    step = Simulation(CONFIG, terrain=Terrain.parse("step:25"))
    box = step.model.geom("ground_step")
    assert box.pos[2] + box.size[2] == pytest.approx(0.025)
    assert box.pos[1] - box.size[1] == pytest.approx(0.300)
    rough = Simulation(CONFIG, terrain=Terrain.parse("rough:15"))
    size = rough.model.hfield_size[0]
    low = rough.model.geom("ground").pos[2]
    assert (low, low + size[2]) == pytest.approx((-0.015, 0.015))
    data = rough.model.hfield_data
    assert data.min() == 0.0 and data.max() == 1.0 and 0.45 < data.mean() < 0.55
    assert rough.body_position[2] == pytest.approx(Simulation(CONFIG).body_position[2], abs=0.5)  # level start
