"""The simulated robot's speed: simulated seconds per wall-clock second, controller included.

    .venv/bin/python benchmarks/sim_speed.py                          # this tree: 60 s in 12 turns
    .venv/bin/python benchmarks/sim_speed.py --baseline 5d72c10       # against a pinned commit, same run

The same loop as `hexapod run --sim` without --realtime: run_loop on the
simulation's clock, the physics advanced in its `sleep`, `Robot.step` every
Δt on the simulation's bus (the PCA9685 emulator whose latched outputs drive
the MuJoCo actuators), the simulation sampling the attached robot. The robot
stands up from its power-on pose, then walks the benchmark arc.

One child process per variant — this tree keeping the per-sample record (what
the demo and the tests use), this tree streaming its summary (`record=False`,
what `hexapod run --sim` opens) and, with a baseline, that commit exported with
`git archive` (keeping the record) — each with its robot standing. The children
take turns, `seconds / rounds` simulated seconds each, so that all see the
same machine load; the figures are the medians over the turns.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

CHILD = r"""
import json, sys, time
sys.path.insert(0, {bench!r})
from common import ARC, default_config
from hexapod.control.loop import run_loop
from hexapod.robot import Robot
from hexapod.sim import Simulation

config = default_config()
dt = config.timing.dt
b0 = time.perf_counter()
sim = Simulation(config, record={record!r})
build = time.perf_counter() - b0
robot = Robot(config, sim.bus)
sim.attach(robot)
robot.start()
stand = 0
while robot.state != "standing" and stand < 2000:
    robot.step()
    sim.advance(dt)
    stand += 1
physics = [0.0]


def advance(seconds):
    t = time.perf_counter()
    sim.advance(seconds)
    physics[0] += time.perf_counter() - t


def tick(k):
    robot.step(ARC if robot.state in ("standing", "walking") else None)
    return True


print(json.dumps({{"model_build_s": build, "stand_up_ticks": stand}}), flush=True)
for line in sys.stdin:
    physics[0] = 0.0
    s0, w0 = sim.clock(), time.perf_counter()
    run_loop(tick, dt, clock=sim.clock, sleep=advance, max_ticks=round(float(line) / dt))
    wall = time.perf_counter() - w0
    print(json.dumps({{"simulated_s": sim.clock() - s0, "wall_s": wall, "physics_s": physics[0],
                      "state": str(robot.state)}}), flush=True)
summary = sim.summary()
print(json.dumps({{"walked_mm": float(summary.get("path_length", float("nan"))),
                  "fell": bool(summary.get("fell", False))}}), flush=True)
"""


class Child:
    """A simulated robot, standing, in a child process that walks `seconds` of simulated time on request."""

    def __init__(self, tree: Path, *, record: bool) -> None:
        code = CHILD.format(bench=str(tree / "benchmarks"), record=record)
        env = {"PYTHONPATH": str(tree / "src"), "PATH": "/usr/bin:/bin"}
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, env=env, cwd=tree)
        self.start = self._read()
        self.turns: list[dict[str, Any]] = []

    def _read(self) -> dict[str, Any]:
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the simulation child exited (status {self.proc.wait(timeout=30)})")
        return json.loads(line)

    def run(self, seconds: float) -> None:
        self.proc.stdin.write(f"{seconds}\n")
        self.proc.stdin.flush()
        self.turns.append(self._read())

    def close(self) -> dict[str, Any]:
        """The figures over all turns (medians of the turns' real-time factors)."""
        self.proc.stdin.close()
        end = self._read()
        self.proc.wait(timeout=30)
        rtf = sorted(t["simulated_s"] / t["wall_s"] for t in self.turns)
        physics = sorted(t["simulated_s"] / t["physics_s"] for t in self.turns)
        return {
            "real_time_factor": _median(rtf),
            "real_time_factor_turns": [round(f, 2) for f in rtf],
            "physics_real_time_factor": _median(physics),
            "simulated_s": sum(t["simulated_s"] for t in self.turns),
            "wall_s": sum(t["wall_s"] for t in self.turns),
            "state": self.turns[-1]["state"] if self.turns else "",
            **self.start, **end,
        }


def _median(values: list[float]) -> float:
    n = len(values)
    return float("nan") if n == 0 else (values[n // 2] + values[(n - 1) // 2]) / 2


def run(seconds: float, rounds: int = 12, baseline: str | None = None) -> dict[str, Any]:
    """Walk `seconds` per variant in `rounds` turns each; {"available": False, "reason": …} without the simulator.

    Keys: real_time_factor and physics_real_time_factor (this tree with its record, medians), simulated_s, wall_s,
    model_build_s, stand_up_ticks, state, walked_mm, fell; streaming (the same for record=False); with a baseline,
    baseline (its figures, or why not) and speedup (the ratio of the real-time factors' medians).
    """
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:  # no MuJoCo, or the simulator is not there
        return {"available": False, "reason": f"sim not available: {exc}"}
    per = seconds / rounds
    with tempfile.TemporaryDirectory(prefix="hexapod-baseline-") as tmp:
        trees: dict[str, tuple[Path, bool]] = {"this": (ROOT, True), "streaming": (ROOT, False)}
        reason = None
        if baseline is not None:
            try:
                from tick_compare import export

                trees["baseline"] = (export(baseline, Path(tmp) / "baseline"), True)
            except (OSError, subprocess.CalledProcessError) as exc:
                reason = f"could not export {baseline}: {exc}"
        children = {name: Child(tree, record=record) for name, (tree, record) in trees.items()}
        for _ in range(rounds):
            for child in children.values():
                child.run(per)
        figures = {name: child.close() for name, child in children.items()}
    out: dict[str, Any] = {"available": True, "seconds_each": per, "rounds": rounds, **figures["this"],
                           "streaming": figures["streaming"]}
    if baseline is not None:
        out["baseline_commit"] = baseline
        if "baseline" in figures:
            out["baseline"] = figures["baseline"]
            out["speedup"] = out["real_time_factor"] / figures["baseline"]["real_time_factor"]
        else:
            out["baseline"] = {"available": False, "reason": reason}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=60.0, help="simulated seconds of walking per variant")
    p.add_argument("--rounds", type=int, default=12, help="turns per variant")
    p.add_argument("--baseline", metavar="COMMIT", help="also time this commit (e.g. 5d72c10), alternating")
    args = p.parse_args(argv)
    r = run(args.seconds, args.rounds, args.baseline)
    if not r["available"]:
        print(r["reason"])
        return 1
    rows = [("this tree", r), ("this tree, record=False", r["streaming"])]
    if r.get("baseline", {}).get("real_time_factor"):
        rows.append((f"baseline {args.baseline}", r["baseline"]))
    print(f"simulated s per wall s, median of {args.rounds} turns of {r['seconds_each']:g} s each")
    print(f"{'variant':<26}{'controller incl.':>18}{'physics alone':>15}  turns")
    for label, f in rows:
        print(f"{label:<26}{f['real_time_factor']:>17.1f}×{f['physics_real_time_factor']:>14.1f}×  "
              f"{min(f['real_time_factor_turns']):.1f}–{max(f['real_time_factor_turns']):.1f}")
    if "speedup" in r:
        print(f"speed-up against {args.baseline}: {r['speedup']:.2f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())
