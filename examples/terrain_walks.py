"""The sensing figures of the README: each terrain walked blind and with the sensors, in the MuJoCo simulation.

    .venv/bin/python examples/terrain_walks.py [SECONDS]

For each terrain (flat, an 8° slope walked across, a 25 mm step, ±15 mm rough
ground) and each setting (blind; the foot-contact switches; switches and
levelling), the robot stands up, stands 3 s, then walks 80 mm/s straight
ahead for SECONDS (default 8): the forward distance, the largest |roll| and
|pitch| and their RMS while walking (the physics' true attitude), whether it
fell, and what the ground finder reported.
"""

from __future__ import annotations

import logging
import sys

import numpy as np
from gpiozero.pins.mock import MockFactory

from hexapod import Robot, Simulation, load_config
from hexapod.app.demo import with_sensors
from hexapod.gait import Command
from hexapod.sim import Terrain, stand_up, step_lockstep

TERRAINS = ("flat", "slope:8", "step:25", "rough:15")


def walk(config, terrain: str, seconds: float) -> tuple[dict, np.ndarray, Robot]:
    sim = Simulation(config, terrain=Terrain.parse(terrain))
    pins = MockFactory()
    sim.connect_contact_pins(pins, [leg.contact_pin for leg in config.legs])
    robot = Robot(config, sim.bus, pin_factory=pins)
    stand_up(sim, robot, settle=0.0)
    step_lockstep(sim, robot, None, 3.0)
    t0 = sim.clock()
    step_lockstep(sim, robot, Command(80.0), seconds)
    record = sim.record
    attitude = np.degrees(record.rpy[record.window(t0, None), :2])
    return sim.summary(t0, sim.clock()), attitude, robot


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 8.0
    logging.basicConfig(level=logging.ERROR)
    base = load_config()
    on = with_sensors(base)
    settings = {"blind": base, "switches": on.replace(imu=base.imu, levelling=base.levelling),
                "switches + levelling": on}
    print(f"{'terrain':<10}{'sensors':<22}{'forward mm':>11}{'max|roll|°':>11}{'max|pitch|°':>12}"
          f"{'rms roll°':>10}{'rms pitch°':>11}  fell  ground finder")
    for terrain in TERRAINS:
        for name, config in settings.items():
            s, attitude, robot = walk(config, terrain, seconds)
            rms = np.sqrt(np.mean(attitude**2, axis=0))
            peak = np.abs(attitude).max(axis=0)
            finder = "—" if robot.ground is None else (f"{len(robot.ground.faults)} faults, "
                                                        f"{int(robot.ground.misses.sum())} misses")
            print(f"{terrain:<10}{name:<22}{s['forward']:11.0f}{peak[0]:11.1f}{peak[1]:12.1f}{rms[0]:10.1f}"
                  f"{rms[1]:11.1f}  {'YES ' if s['fell'] else 'no  '}  {finder}")


if __name__ == "__main__":
    main()
