"""The tick's CPU cost of this tree against a pinned baseline commit, in the same run.

    .venv/bin/python benchmarks/tick_compare.py 6373297 --rounds 5 --ticks 5000

Exports the baseline with `git archive` to a temporary directory, then times
`tick_cost.measure_case` for each (integration, responsiveness) case in child
processes, alternating baseline and this tree round by round so that both see
the same machine load. Prints, per case, the median over rounds of the
per-round median and p99 of the thread's CPU time per tick (µs), and the ratio.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CASES = ("jacobian/tick", "exact/tick", "jacobian/period", "standing")

CHILD = """
import json, sys
sys.path.insert(0, {bench!r})
from tick_cost import measure_case
from common import ARC
out = {{}}
for case in {cases!r}:
    integration, responsiveness = ("jacobian", "tick") if case == "standing" else case.split("/")
    r = measure_case(integration, responsiveness, {ticks}, command=None if case == "standing" else ARC)
    out[case] = {{"median": r["cpu_us"]["median"], "p99": r["cpu_us"]["p99"], "state": r["state"]}}
print(json.dumps(out))
"""


def run_tree(tree: Path, ticks: int, cases: tuple[str, ...]) -> dict:
    code = CHILD.format(bench=str(tree / "benchmarks"), cases=cases, ticks=ticks)
    env = {"PYTHONPATH": str(tree / "src"), "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True,
                          cwd=tree)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("baseline", help="commit to compare against (e.g. 6373297)")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--ticks", type=int, default=5000, help="ticks timed per case and round")
    p.add_argument("--cases", default=",".join(CASES))
    args = p.parse_args(argv)
    cases = tuple(args.cases.split(","))
    with tempfile.TemporaryDirectory(prefix="hexapod-baseline-") as tmp:
        base = Path(tmp)
        archive = subprocess.run(["git", "archive", args.baseline], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(base)], input=archive.stdout, check=True)
        results: dict[str, dict[str, list]] = {"baseline": {}, "this tree": {}}
        for _ in range(args.rounds):
            for label, tree in (("baseline", base), ("this tree", ROOT)):
                for case, r in run_tree(tree, args.ticks, cases).items():
                    results[label].setdefault(case, []).append(r)
    print(f"tick CPU time, µs: median over {args.rounds} rounds of {args.ticks} ticks each "
          f"(baseline {args.baseline})")
    print(f"{'case':<18}{'baseline med':>14}{'p99':>9}{'this med':>12}{'p99':>9}{'ratio':>8}")
    for case in cases:
        b = results["baseline"][case]
        t = results["this tree"][case]
        bm, tm = statistics.median(r["median"] for r in b), statistics.median(r["median"] for r in t)
        bp, tp = statistics.median(r["p99"] for r in b), statistics.median(r["p99"] for r in t)
        print(f"{case:<18}{bm:>14.1f}{bp:>9.1f}{tm:>12.1f}{tp:>9.1f}{tm / bm:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
