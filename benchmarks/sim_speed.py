"""The simulated robot's speed: simulated seconds per wall-clock second, controller included.

The same loop as `hexapod run --sim` without --realtime: run_loop on the
simulation's clock, the physics advanced in its `sleep`, `Robot.step` every
Δt on the simulation's bus (the PCA9685 emulator whose latched outputs drive
the MuJoCo actuators), the simulation sampling the attached robot. The robot
stands up from its power-on pose, then walks the benchmark arc.
"""

from __future__ import annotations

import time
from typing import Any

from common import ARC, default_config
from hexapod.control.loop import run_loop
from hexapod.robot import Robot


def run(seconds: float) -> dict[str, Any]:
    """Simulate `seconds` of walking (after standing up); {"available": False, "reason": …} without the simulator."""
    try:
        from hexapod.sim import Simulation
    except ImportError as exc:  # no MuJoCo, or the simulator is not there
        return {"available": False, "reason": f"sim not available: {exc}"}
    config = default_config()
    dt = config.timing.dt
    build0 = time.perf_counter()
    sim = Simulation(config)
    build = time.perf_counter() - build0
    try:
        robot = Robot(config, sim.bus)
        sim.attach(robot)
        robot.start()

        def tick(k: int) -> bool:
            robot.step(ARC if robot.state in ("standing", "walking") else None)
            return True

        stand_ticks = 0
        while robot.state != "standing" and stand_ticks < 2000:
            robot.step()
            sim.advance(dt)
            stand_ticks += 1
        ticks = round(seconds / dt)
        sim0, wall0 = sim.clock(), time.perf_counter()
        run_loop(tick, dt, clock=sim.clock, sleep=sim.advance, max_ticks=ticks)
        wall = time.perf_counter() - wall0
        simulated = sim.clock() - sim0
        summary = sim.summary(start=sim0)
        return {
            "available": True,
            "simulated_s": simulated,
            "wall_s": wall,
            "real_time_factor": simulated / wall,
            "physics_real_time_factor": float(sim.physics_real_time_factor),
            "physics_timestep_s": float(sim.timestep),
            "model_build_s": build,
            "stand_up_ticks": stand_ticks,
            "state": robot.state,
            "walked_mm": float(summary.get("path_length", float("nan"))),
            "fell": bool(summary.get("fell", False)),
        }
    finally:
        sim.close()
