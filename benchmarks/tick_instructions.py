"""Instructions per control tick, counted by callgrind: repeatable on a loaded machine where CPU time is not.

    .venv/bin/python benchmarks/tick_instructions.py                  # this tree: the plain walk and the full tick
    .venv/bin/python benchmarks/tick_instructions.py --parts          # and the full tick part by part
    git archive 6373297 | tar -x -C /tmp/base
    .venv/bin/python benchmarks/tick_instructions.py --src /tmp/base/src --cases plain   # another tree's code

Each figure is one child process under `valgrind --tool=callgrind
--collect-atstart=no --toggle-collect=functools_reduce`: the call measured
(`Robot.step`, or one part of it) is made through `functools.reduce`, so
callgrind counts the instructions inside it and nothing else (not the
start-up, not the set-up, not the switch presses between the ticks); the
count over `--ticks` ticks, divided by them. Garbage collection is off in the
child (a collection would land in some tick or other). The robots are those
of `tick_cost`: "plain" walks the arc (jacobian, tick), "full" is the issue's
tick (#20), `tick_cost.sensing_robot` walking the arc posed. "…, net" is
the tick less the emulators' parts (the FakeBus entry points with the
PCA9685s and the MPU6050 behind them, the MockPins' reads), each counted the
same way — for a baseline's plain walk too, so that both sides are net. Needs valgrind; about 15 s per figure.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

PARTS = {
    "contacts": "robot.contacts.update", "attitude": "robot.attitude.update", "levelling": "robot.levelling.step",
    "pose limiter": "robot._limit_pose", "planner": "robot.planner.step", "odometer": "robot.odometer.step",
    "ground finder": "robot.ground.step", "pose check (secure)": "robot.pose_limiter.secure",
    "into the body frame": "GaitStep.in_body", "integrator": "robot.integrator.step", "servo write": "robot.servos.write",
    "health check": "robot.servos.health_check", "report": "robot._report",
}
"""The parts of the full tick (what each wraps); each count includes what it calls (the servo write: the bus)."""
EMULATORS = {"bus " + name: f"robot.servos.bus.{name}" for name in
             ("i2c_rdwr", "read_i2c_block_data", "read_byte_data", "write_byte_data")} | {"pins": "pins"}

CHILD = """
import functools, gc, sys
sys.path.insert(0, {bench!r})
from common import ARC, default_config, stand_up
try:
    from hexapod.emulators.pca9685 import FakeBus
except ImportError:  # a tree from before the layers (the baseline 6373297)
    from hexapod.fakebus import FakeBus
from hexapod.gait import GaitStep
from hexapod.robot import Robot

case, target, ticks = {case!r}, {target!r}, {ticks!r}
press = None
if case == "full":
    import tick_cost
    command = ARC.with_pose(tick_cost.POSES[0])
    robot, press, _ = tick_cost.sensing_robot(command)
else:
    command = ARC
    robot = Robot(default_config(), FakeBus(record=False))
    stand_up(robot)
    for _ in range(100):
        robot.step(command)
if target == "pins":
    wrapped = [(pin, "_get_state") for pin in robot.contacts._pins]
else:
    *owner, name = target.split(".")
    obj = eval(".".join(owner))
    wrapped = [(obj, name)]
for obj, name in wrapped:
    inner = getattr(obj, name)
    def counted(*args, _inner=inner, **kwargs):
        out = []
        functools.reduce(lambda _a, _b: out.append(_inner(*args, **kwargs)), (0,), None)
        return out[0]
    setattr(obj, name, counted)
gc.collect()
gc.disable()
for _ in range(ticks):
    robot.step(command)
    if press is not None:
        press()
"""


def count(src: Path, case: str, target: str, ticks: int) -> float:
    """Instructions per tick inside `target` (a dotted name from the child's robot, "robot.step" for the tick)."""
    with tempfile.TemporaryDirectory(prefix="hexapod-callgrind-") as tmp:
        out = Path(tmp) / "callgrind.out"
        env = {**os.environ, "PYTHONPATH": str(src), "PYTHONHASHSEED": "0"}
        run = subprocess.run(["valgrind", "--tool=callgrind", "--collect-atstart=no", "--toggle-collect=functools_reduce",
                              f"--callgrind-out-file={out}", sys.executable, "-c",
                              CHILD.format(bench=str(HERE), case=case, target=target, ticks=ticks)],
                             capture_output=True, text=True, env=env, cwd=ROOT, check=False)
        m = re.search(r"Collected : (\d+)", run.stderr)
        if run.returncode != 0 or m is None:
            raise RuntimeError(f"callgrind ({case}, {target}) failed: {run.stderr[-2000:]}")
        return int(m.group(1)) / ticks


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--src", type=Path, default=ROOT / "src", help="the tree's src directory (default this tree's)")
    p.add_argument("--cases", default="plain,full", help="plain, full or both")
    p.add_argument("--ticks", type=int, default=200, help="ticks counted per figure")
    p.add_argument("--parts", action="store_true", help="also count the full tick's parts")
    p.add_argument("--json", type=Path, help="write the figures here")
    args = p.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (apt-get install valgrind)", file=sys.stderr)
        return 2
    figures: dict[str, float] = {}
    for case in args.cases.split(","):
        figures[case] = count(args.src, case, "robot.step", args.ticks)
        print(f"{case:<28}{figures[case]:>12,.0f} instructions per tick", flush=True)
        # Less the emulators, as the timings are: the plain walk has only the bus (its PCA9685s) to subtract.
        emulated = {name: count(args.src, case, target, args.ticks) for name, target in EMULATORS.items()
                    if case == "full" or name != "pins"}
        figures |= {f"{case}: {name}": v for name, v in emulated.items()}
        figures[f"{case}, net"] = figures[case] - sum(emulated.values())
        print(f"{case + ', net (less emulators)':<28}{figures[f'{case}, net']:>12,.0f}", flush=True)
    if args.parts:
        for name, target in PARTS.items():
            figures[f"full: {name}"] = count(args.src, "full", target, args.ticks)
        for name, value in figures.items():
            if name.startswith("full: "):
                print(f"  {name[6:]:<26}{value:>12,.0f}")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
