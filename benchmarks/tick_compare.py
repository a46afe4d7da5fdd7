"""The tick's CPU cost of this tree against a pinned baseline commit, in the same run.

    .venv/bin/python benchmarks/tick_compare.py 6373297 --chunks 40 --ticks 250
    .venv/bin/python benchmarks/tick_compare.py 6373297 --against 8bf8d2a   # two commits
    .venv/bin/python benchmarks/tick_compare.py 6373297 --cases full,jacobian/tick   # the issue's tick (#20)

Exports the baseline with `git archive` to a temporary directory and starts
one child process per tree and case, each with a robot walking as
`tick_cost.measure_case` sets it up (stood up, two periods of the arc). The
children then take turns: each times `--ticks` ticks (the thread's CPU time
per tick), `--chunks` times over, baseline and this tree alternating chunk
by chunk, so both see the same machine load. Prints, per case, the median and
p99 over all timed ticks (µs) and the ratio of the medians. Every case is timed
net of its emulators, on both sides: the time inside the emulated bus (and, in
the full tick, the pins' and the IMU's emulators) is subtracted tick by tick
with this tree's `emulator_clock`, loaded into the baseline's child too.

The case "full" is the issue's tick (#20): `tick_cost.sensing_robot` walking the
arc posed (`POSES[0]`) with the contact switches, the MPU6050 and the levelling
against their emulators, each tick's time in the emulators subtracted. A tree
without it (the baseline 6373297) times its plain jacobian/tick walk instead,
which is what the issue's target is measured against; the line says so. The
case "moving" is the full tick with the stick moving: the command's speed
swings ±10 mm/s over 2 s, a new command every tick, as a gamepad's sticks give
one (the baseline walks its plain tick under the same commands). The case
"levelling" is the full tick on rolling ground: the IMU feels the body's tilt
(its pose's and a ground rolling ±4° over 4 s), so the levelling's correction,
and with it the body pose, changes every tick (`sensing_robot(tilting=True)`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASES = ("jacobian/tick", "exact/tick", "jacobian/period", "standing")
"""The plain cases; "full" and "moving" (see above) are asked for by name."""

CHILD = """
import dataclasses, importlib.util, json, math, sys, time
sys.path.insert(0, {bench!r})
spec = importlib.util.spec_from_file_location("emulator_clock_of_the_bench", {clock!r})  # this tree's, both sides
emulator_clock = importlib.util.module_from_spec(spec)
spec.loader.exec_module(emulator_clock)
import tick_cost
from common import ARC, default_config, stand_up
try:
    from hexapod.emulators.pca9685 import FakeBus
except ImportError:  # before the layers
    from hexapod.fakebus import FakeBus
from hexapod.robot import Robot

case = {case!r}
press, emulators = (lambda: None), None
moving, tilting = case == "moving", case == "levelling"
if case in ("full", "moving", "levelling") and hasattr(tick_cost, "sensing_robot"):
    case = "full"
    command = ARC.with_pose(tick_cost.POSES[0])
    robot, press, emulators = (tick_cost.sensing_robot(command, tilting=True) if tilting
                               else tick_cost.sensing_robot(command))  # (a tree from before `tilting` has no such argument)
else:  # a tree without the full case (the baseline) times the plain walking tick in its place
    case = "jacobian/tick" if case in ("full", "moving", "levelling") else case
    tilting = False  # (no IMU: its plain walk)
    integration, responsiveness = ("jacobian", "tick") if case == "standing" else case.split("/")
    command = None if case == "standing" else ARC
    config = default_config()
    bus = FakeBus(record=False)
    robot = Robot(config, bus, integration=integration, responsiveness=responsiveness)
    stand_up(robot)
    for _ in range(2 * round(config.timing.gait_period / config.timing.dt)):
        robot.step(command)
    emulators = emulator_clock.EmulatorClock()  # the emulated bus's own time subtracted, as in the full tick
    for name in emulator_clock.BUS_METHODS:
        if hasattr(bus, name):
            emulators.wrap(bus, name)
# "moving": the stick moves, the command changes every tick — the speed swings ±10 mm/s over 2 s
commands = [dataclasses.replace(command, speed=command.speed + 10.0 * math.sin(math.pi * k / 50)) for k in range(100)] \
    if moving else [command]
if moving:
    case += ", stick moving"
if tilting:
    case += ", levelling at work"
step, cpu, tick = robot.step, time.thread_time_ns, 0
print("ready", case, flush=True)
for line in sys.stdin:
    n = int(line)
    times = [0] * n
    for i in range(n):
        command = commands[tick % len(commands)]
        tick += 1
        if emulators is not None:
            emulators.take()
        c0 = cpu()
        step(command)
        times[i] = cpu() - c0 - (emulators.take() if emulators is not None else 0)
        press()
    print(json.dumps([robot.state, times]), flush=True)
"""


class Child:
    """A robot in a child process that times `n` ticks on request."""

    def __init__(self, tree: Path, case: str) -> None:
        code = CHILD.format(bench=str(tree / "benchmarks"), case=case, clock=str(HERE / "emulator_clock.py"))
        env = {"PYTHONPATH": str(tree / "src"), "PATH": "/usr/bin:/bin"}
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=env, cwd=tree)
        ready, _, self.case = self.proc.stdout.readline().strip().partition(" ")
        assert ready == "ready"
        self.times: list[int] = []
        self.state = ""

    def run(self, n: int) -> None:
        self.proc.stdin.write(f"{n}\n")
        self.proc.stdin.flush()
        self.state, times = json.loads(self.proc.stdout.readline())
        self.times.extend(times)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def export(commit: str, where: Path) -> Path:
    """The tree of `commit`, extracted to `where`."""
    where.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", commit], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(where)], input=archive.stdout, check=True)
    return where


def compare(baseline: str, cases: tuple[str, ...] = ("full", "moving", "levelling", "jacobian/tick"), chunks: int = 40,
            ticks: int = 250,
            against: str | None = None) -> dict[str, Any]:
    """Per case: the baseline's and this tree's (or `against`'s) tick CPU µs (median, p99) timed alternately, the
    ratio of the medians and what each child timed; {"available": False, "reason": …} if the baseline cannot be
    exported (a shallow clone)."""
    out: dict[str, Any] = {"available": True, "baseline_commit": baseline, "chunks": chunks, "ticks": ticks,
                           "cases": {}}
    with tempfile.TemporaryDirectory(prefix="hexapod-baseline-") as tmp:
        try:
            base = export(baseline, Path(tmp) / "baseline")
        except (OSError, subprocess.CalledProcessError) as exc:
            return {"available": False, "baseline_commit": baseline, "reason": f"could not export {baseline}: {exc}"}
        tree = export(against, Path(tmp) / "against") if against else ROOT
        for case in cases:
            pair = (Child(base, case), Child(tree, case))
            for _ in range(chunks):
                for child in pair:
                    child.run(ticks)
            for child in pair:
                child.close()
            (bm, bp), (tm, tp) = (np.percentile(np.array(c.times) / 1e3, [50, 99]).tolist() for c in pair)
            out["cases"][case] = {"baseline_case": pair[0].case, "case": pair[1].case,
                                  "baseline_cpu_us": {"median": bm, "p99": bp}, "cpu_us": {"median": tm, "p99": tp},
                                  "ratio": tm / bm, "states": [pair[0].state, pair[1].state]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("baseline", help="commit to compare against (e.g. 6373297)")
    p.add_argument("--chunks", type=int, default=40, help="turns per tree and case")
    p.add_argument("--ticks", type=int, default=250, help="ticks timed per turn")
    p.add_argument("--against", metavar="COMMIT", help="time this commit instead of the working tree")
    p.add_argument("--cases", default=",".join(CASES))
    args = p.parse_args(argv)
    cases = args.cases.split(",")
    other = args.against or "this tree"
    print(f"tick CPU time, µs: {args.chunks} × {args.ticks} ticks per tree, baseline {args.baseline} and {other} "
          "alternating")
    print(f"{'case':<18}{'baseline med':>14}{'p99':>9}{'other med':>12}{'p99':>9}{'ratio':>8}  state")
    r = compare(args.baseline, tuple(cases), args.chunks, args.ticks, args.against)
    if not r["available"]:
        print(r["reason"], file=sys.stderr)
        return 2
    for case, c in r["cases"].items():
        label = case if c["case"] == c["baseline_case"] else f"{c['case']} vs {c['baseline_case']}"
        (bm, bp), (tm, tp) = ((c[key]["median"], c[key]["p99"]) for key in ("baseline_cpu_us", "cpu_us"))
        print(f"{label:<18}{bm:>14.1f}{bp:>9.1f}{tm:>12.1f}{tp:>9.1f}{c['ratio']:>8.3f}  {c['states'][0]} / "
              f"{c['states'][1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
