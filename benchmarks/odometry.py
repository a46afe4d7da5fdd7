"""The odometry against MuJoCo's body (issue 17), with and without the IMU; not part of run.py.

    python benchmarks/odometry.py walks [--seconds 10] [--stand 0]   # straight, R +500, R −500, spin 0.5 rad/s
    python benchmarks/odometry.py drift [--seconds 60]               # the gyro's heading drift standing still

walks: per scenario (80 mm/s, the spin 6 s) and source (dead reckoning = no [imu]; gyro = [imu] on), the position
error in % of the path walked (a spin: of the feet's, mean radius × angle turned) and the heading error in ° per
360° turned (° for the straight walk), measured from the last tick before walking to the end, as tests/test_sim.py
does; --stand S stands S s more before the walk (the odometer measures the gyro's residual bias standing).
drift: the simulated MPU6050 (bias 0.4, −0.6, 0.3 °/s, 0.05 °/s rms noise) after the 2 s calibration, standing: the
residual bias (°/s, the true one minus the measured), the odometer's estimate of it after 10.5 s standing, and over
the following run the vertical rate integrated (°) as calibrated and less that estimate: what a walk of that length
would drift.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np

from hexapod.config import default_config_path, load_config
from hexapod.control.odometry import BIAS_SETTLE_S, BIAS_WINDOW_S, vertical_rate
from hexapod.gait import Command
from hexapod.robot import Robot
from hexapod.sim import Simulation, stand_up, step_lockstep
from hexapod.sim.simulation import SIM_GYRO_BIAS_DPS

CONFIG = load_config(default_config_path())
SCENARIOS = {"straight": (Command(80.0), 1.0), "R +500": (Command(80.0, 500.0), 1.0),
             "R -500": (Command(80.0, -500.0), 1.0), "spin": (Command.spin(0.5), 0.6)}


def with_imu(on: bool):
    return CONFIG.replace(imu=dataclasses.replace(CONFIG.imu, enabled=on))


def truth(record) -> tuple[float, float, float, float]:
    """(ahead mm, left mm, turned rad, path mm) of the simulated body from the tick before walking to the end."""
    i0, i1 = int(np.flatnonzero(record.state == "walking")[0]) - 1, len(record) - 1
    dx, dy = record.body[i1, :2] - record.body[i0, :2]
    h0 = record.rpy[i0, 2]
    ahead, left = -math.sin(h0) * dx + math.cos(h0) * dy, -math.cos(h0) * dx - math.sin(h0) * dy
    path = float(np.sum(np.linalg.norm(np.diff(record.body[i0:i1 + 1, :2], axis=0), axis=1)))
    return ahead, left, float(record.rpy[i1, 2] - h0), path


def walks(seconds: float, stand: float) -> None:
    print(f"{'scenario':10} {'source':15} {'position %':>10} {'heading':>16} {'turned °':>9} {'gyro ticks':>10}")
    for name, (command, share) in SCENARIOS.items():
        for imu in (False, True):
            sim = Simulation(with_imu(imu))
            robot = Robot(sim.config, sim.bus)
            stand_up(sim, robot)
            step_lockstep(sim, robot, None, stand)
            step_lockstep(sim, robot, command, seconds * share)
            ahead, left, turned, path = truth(sim.record)
            if command.speed == 0.0:  # a spin: the body walks nowhere, its feet their arcs (as tests/test_sim.py)
                path = float(np.mean(np.hypot(*sim.config.start_positions[:, :2].T))) * abs(turned)
            odo = robot.odometry
            position = 100 * math.hypot(odo.x - ahead, odo.y - left) / max(path, 100.0)
            error = math.degrees(odo.heading - turned)
            heading = f"{error:+.2f}°" if name == "straight" else f"{error / (abs(turned) / (2 * math.pi)):+.2f}°/360°"
            source = "gyro" if imu else "dead reckoning"
            print(f"{name:10} {source:15} {position:10.2f} {heading:>16} {math.degrees(turned):9.1f} "
                  f"{robot.odometer.gyro_ticks:10d}")
            sim.close()


def drift(seconds: float) -> None:
    sim = Simulation(with_imu(True))
    robot = Robot(sim.config, sim.bus)
    stand_up(sim, robot)
    step_lockstep(sim, robot, None, BIAS_WINDOW_S + BIAS_SETTLE_S)  # the odometer measures the residual bias
    learnt = robot.odometer.vertical_bias
    rates = []
    for _ in range(round(seconds / robot.dt)):
        report = robot.step(None)
        sim.advance(robot.dt)
        reading = report.imu_reading
        rates.append(vertical_rate(reading.orientation, reading.angular_velocity))
    residual = np.asarray(SIM_GYRO_BIAS_DPS) - robot.imu.gyro_bias_dps
    print(f"residual bias after the calibration {np.round(residual, 4).tolist()} °/s (true "
          f"{list(SIM_GYRO_BIAS_DPS)}, measured {np.round(robot.imu.gyro_bias_dps, 4).tolist()})")
    print(f"the odometer's standing estimate after {BIAS_WINDOW_S + BIAS_SETTLE_S:g} s: {math.degrees(learnt):+.4f} °/s "
          f"about the vertical")
    turned = sim.record.rpy[-1, 2] - sim.record.rpy[-len(rates) - 1, 2]
    print(f"over the next {seconds:g} s standing the body turned {math.degrees(turned):+.3f}°; the vertical rate "
          f"integrated: {math.degrees(sum(rates) * robot.dt):+.3f}° as calibrated, "
          f"{math.degrees((sum(rates) - learnt * len(rates)) * robot.dt):+.3f}° less the standing estimate")
    sim.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("walks", "drift"))
    parser.add_argument("--seconds", type=float, default=None)
    parser.add_argument("--stand", type=float, default=0.0, help="walks: s standing before the walk (after 0.5 s)")
    args = parser.parse_args()
    if args.what == "walks":
        walks(args.seconds or 10.0, args.stand)
    else:
        drift(args.seconds or 60.0)


if __name__ == "__main__":
    main()
