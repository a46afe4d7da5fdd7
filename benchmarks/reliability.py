"""The figures of issue 12 (reliability), measured on the register-level emulator; not part of run.py.

    python benchmarks/reliability.py nacks --rates 0.01,0.05,0.1,0.2,0.3 --runs 20
    python benchmarks/reliability.py brownout --runs 20

nacks: 60 s of robot time (stand up, then walk R = 400 at 100 mm/s) through
random NACKs at each rate, per seed; a run survives when no HardwareError ends it.
brownout: a board reset mid-walk; robot time until all 18 outputs equal the command.
(The foot-speed figures: tests/test_foot_speed.py's `standing` and `fastest`.)
"""

from __future__ import annotations

import argparse
import logging

import numpy as np

from hexapod.config import default_config_path, load_config
from hexapod.drivers.servo import ServoArray
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.pca9685 import HardwareError
from hexapod.robot import Robot

CONFIG = load_config(default_config_path())
ARC = Command(100.0, 400.0)


def robot_on(bus: FakeBus, integration: str | None = None) -> Robot:
    """The robot as the daemon builds it; the retry pauses (0.5 ms of wall time each) skipped."""
    c = CONFIG
    servos = ServoArray(c, bus, retries=c.i2c.retries, health_interval=c.i2c.health_interval,
                        lost_after=c.i2c.lost_after, sleep=lambda seconds: None)
    return Robot(c, bus, servos=servos, integration=integration)


def nacks(rates: list[float], runs: int) -> None:
    for rate in rates:
        survived, failures = 0, []
        for seed in range(runs):
            robot = robot_on(FakeBus(nack_probability=rate, seed=seed, record=False))
            try:
                robot.start()
                for k in range(round(60.0 / robot.dt)):
                    robot.step(ARC if k > 150 else None)
                survived += 1
            except HardwareError as exc:
                failures.append(f"{robot.time:.1f} s: {str(exc).splitlines()[0][:90]}")
        print(f"NACK {rate:5.0%}: {survived}/{runs} runs survived 60 s" + (f"; first failure {failures[0]}"
                                                                       if failures else ""))


def brownout(runs: int) -> None:
    for rate in (0.0, 0.2):
        times = []
        for seed in range(runs):
            bus = FakeBus(nack_probability=rate, seed=seed, record=False)
            robot = robot_on(bus)
            robot.start()
            for k in range(300 + 7 * seed):  # the reset at a different point of the health interval each run
                robot.step(ARC if k > 150 else None)
            bus.brownout(0x41)
            at = robot.time
            while not np.array_equal(bus.decode_counts(CONFIG), robot.servos.counts):
                robot.step(ARC)
            times.append(robot.time - at)
        print(f"brown-out at {rate:.0%} NACKs: restored after {np.median(times):.2f} s median, {max(times):.2f} s worst "
              f"of {runs} (robot time)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    p = sub.add_parser("nacks")
    p.add_argument("--rates", default="0.01,0.05,0.1,0.2,0.3")
    p.add_argument("--runs", type=int, default=20)
    p = sub.add_parser("brownout")
    p.add_argument("--runs", type=int, default=20)
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    if args.what == "nacks":
        nacks([float(r) for r in args.rates.split(",")], args.runs)
    else:
        brownout(args.runs)


if __name__ == "__main__":
    main()
