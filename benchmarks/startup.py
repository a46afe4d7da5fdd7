"""Start-up time of `hexapod run` to its first tick, and which heavy libraries it loads.

    .venv/bin/python benchmarks/startup.py                      # this tree, 9 starts per variant
    .venv/bin/python benchmarks/startup.py --baseline 5d72c10   # and a pinned commit, alternating

Each start is a fresh `python -m hexapod run … --duration 0.1` with
$NOTIFY_SOCKET pointing at a datagram socket of ours: the daemon sends
READY=1 (sd_notify) once the robot has started, right before the loop's first
tick, so the time from spawning the process to that datagram is the start-up
a user waits for (interpreter, imports, config, backend, Robot.start()).
Variants: the built-in emulator (`--bus fake`) and the simulation (`--bus sim`,
MuJoCo's import and the model's build included). The starts of all trees and
variants take turns; per variant the median (s). One more start per variant
under `python -X importtime` lists which of the heavy optional libraries
(mujoco, matplotlib, aiohttp, foxglove, zenoh, pygame) were imported.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
HEAVY = ("mujoco", "matplotlib", "aiohttp", "foxglove", "zenoh", "pygame")
VARIANTS = {"fake": ("--bus", "fake"), "sim": ("--bus", "sim")}
COMMON = ("--input", "none", "--duration", "0.1")


def _command(variant: str, *python_options: str) -> list[str]:
    return [sys.executable, *python_options, "-m", "hexapod", "run", *VARIANTS[variant], *COMMON]


def start_once(tree: Path, variant: str, timeout: float = 60.0) -> float:
    """s from spawning `hexapod run` (of `tree`) to its READY=1."""
    with tempfile.TemporaryDirectory(prefix="hexapod-notify-") as tmp:
        path = os.path.join(tmp, "notify")
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
            sock.bind(path)
            sock.settimeout(timeout)
            env = {"PYTHONPATH": str(tree / "src"), "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
                   "NOTIFY_SOCKET": path}
            t0 = time.perf_counter()
            proc = subprocess.Popen(_command(variant), env=env, cwd=tree, stdin=subprocess.DEVNULL,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            try:
                while b"READY=1" not in sock.recv(4096):
                    pass
                ready = time.perf_counter() - t0
            except TimeoutError:
                proc.kill()
                raise RuntimeError(f"hexapod run ({variant}) sent no READY=1 within {timeout:g} s: "
                                   f"{proc.communicate()[1][-500:]}") from None
            proc.communicate(timeout=timeout)
    return ready


def heavy_imports(tree: Path, variant: str) -> list[str]:
    """Which of HEAVY `hexapod run` (of `tree`) imports, from `python -X importtime`."""
    env = {"PYTHONPATH": str(tree / "src"), "PATH": os.environ.get("PATH", "/usr/bin:/bin")}
    err = subprocess.run(_command(variant, "-X", "importtime"), env=env, cwd=tree, capture_output=True, text=True,
                         timeout=120, check=False).stderr
    loaded = set(re.findall(r"^import time:\s+\d+ \|\s+\d+ \|\s*([\w.]+)$", err, flags=re.MULTILINE))
    return [name for name in HEAVY if any(m == name or m.startswith(name + ".") for m in loaded)]


def _median(values: list[float]) -> float:
    v = sorted(values)
    n = len(v)
    return (v[n // 2] + v[(n - 1) // 2]) / 2


def run(starts: int = 9, baseline: str | None = None) -> dict[str, Any]:
    """Per variant: median s to READY=1 over `starts` starts, every start's time, the heavy libraries loaded;
    with a baseline the same for that commit under "baseline" (or why not)."""
    variants = [v for v in VARIANTS if v != "sim" or importlib.util.find_spec("mujoco") is not None]
    out: dict[str, Any] = {"starts": starts, "variants": variants}
    with tempfile.TemporaryDirectory(prefix="hexapod-baseline-") as tmp:
        trees = {"this": ROOT}
        if baseline is not None:
            try:
                from tick_compare import export

                trees["baseline"] = export(baseline, Path(tmp) / "baseline")
            except (OSError, subprocess.CalledProcessError) as exc:
                out["baseline"] = {"available": False, "reason": f"could not export {baseline}: {exc}"}
        times: dict[tuple[str, str], list[float]] = {(t, v): [] for t in trees for v in variants}
        for _ in range(starts):
            for key in times:
                times[key].append(start_once(trees[key[0]], key[1]))
        for tree_name, tree in trees.items():
            figures = {v: {"median_s": _median(times[tree_name, v]), "starts_s": [round(t, 4) for t in times[tree_name, v]],
                           "heavy_imports": heavy_imports(tree, v)} for v in variants}
            if tree_name == "this":
                out.update(figures)
            else:
                out["baseline"] = {"commit": baseline, **figures}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--starts", type=int, default=9, help="starts per tree and variant")
    p.add_argument("--baseline", metavar="COMMIT", help="also start this commit (e.g. 5d72c10), alternating")
    args = p.parse_args(argv)
    r = run(args.starts, args.baseline)
    rows = [("this tree", r)]
    if "fake" in r.get("baseline", {}):
        rows.append((f"baseline {args.baseline}", r["baseline"]))
    print(f"hexapod run to its first tick (READY=1), median of {args.starts} starts, s")
    for label, f in rows:
        for v in r["variants"]:
            heavy = ", ".join(f[v]["heavy_imports"]) or "none"
            print(f"{label:<20} --bus {v:<5} {f[v]['median_s']:.3f}   (heavy imports: {heavy})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
