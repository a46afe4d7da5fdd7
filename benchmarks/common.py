"""Shared pieces of the benchmarks: the machine description, statistics, a robot walking an arc.

Units: times in µs or ms as the key names say; speeds mm/s, radii mm.
"""

from __future__ import annotations

import os
import platform
import re
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hexapod.config import RobotConfig, load_config
from hexapod.gait import Command
from hexapod.robot import Robot

ARC = Command(speed=80.0, radius=500.0)
"""The walking command every benchmark uses: 80 mm/s on a 500 mm arc to the left (well inside the gait's limits)."""


def default_config() -> RobotConfig:
    """The packaged robot description (config/robot.toml)."""
    return load_config()


def percentiles(values: Sequence[float] | np.ndarray, scale: float = 1.0) -> dict[str, float]:
    """median, p90, p99, p99.9, max, mean and min of `values` multiplied by `scale`."""
    a = np.asarray(values, dtype=float) * scale
    if a.size == 0:
        return {k: float("nan") for k in ("median", "p90", "p99", "p999", "max", "mean", "min")}
    return {
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "p99": float(np.percentile(a, 99)),
        "p999": float(np.percentile(a, 99.9)),
        "max": float(np.max(a)),
        "mean": float(np.mean(a)),
        "min": float(np.min(a)),
    }


def stand_up(robot: Robot, command: Command | None = None, *, max_ticks: int = 5000,
             after_tick: Callable[[], Any] | None = None) -> int:
    """Start the robot and step it until it stands (then, with `command`, until it walks); returns the ticks taken."""
    robot.start()
    ticks = 0
    while robot.state != "standing":
        robot.step()
        ticks += 1
        if after_tick is not None:
            after_tick()
        if ticks > max_ticks:
            raise RuntimeError(f"the robot did not stand up within {max_ticks} ticks (state {robot.state})")
    return ticks


def _lscpu() -> dict[str, str]:
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    out = {}
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            out[key.strip()] = value.strip()
    return out


def machine_info() -> dict[str, Any]:
    """What the figures were measured on: CPU model, cores, kernel, Python and library versions, load."""
    import numpy

    cpu = _lscpu()
    info: dict[str, Any] = {
        "cpu_model": cpu.get("Model name", platform.processor() or "unknown"),
        "architecture": cpu.get("Architecture", platform.machine()),
        "cpus": os.cpu_count(),
        "threads_per_core": cpu.get("Thread(s) per core"),
        "hypervisor": cpu.get("Hypervisor vendor"),
        "kernel": platform.release(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "numpy": numpy.__version__,
        "loadavg_at_start": list(os.getloadavg()),
    }
    try:
        import mujoco

        info["mujoco"] = mujoco.__version__
    except ImportError:
        info["mujoco"] = None
    try:
        import smbus2

        info["smbus2"] = getattr(smbus2, "__version__", "unknown")
    except ImportError:
        info["smbus2"] = None
    info["executable"] = sys.executable
    return info


DAEMON_LOOP_LINE = re.compile(r"loop: (\d+) ticks.*?period error median ([\d.]+) ms, p99 ([\d.]+) ms.*?"
                              r"tick median ([\d.]+) ms, p99 ([\d.]+) ms; overruns (\d+)")
"""The closing line `hexapod run` prints (`LoopStats.format`)."""


def arc_script(folder: Path) -> Path:
    """A command script (`--input script:FILE`) that stands up and walks `ARC` until the run ends."""
    path = folder / "arc.toml"
    path.write_text(f'[[commands]]\nat = 0.0\naction = "stand"\n\n[[commands]]\nat = 0.0\nspeed = {ARC.speed}\n'
                    f"radius = {ARC.radius}\n", encoding="utf-8")
    return path


def daemon_loop(out: str) -> dict[str, float] | None:
    """The figures of `hexapod run`'s closing loop line in `out` (ms; counts), or None when it printed none."""
    m = DAEMON_LOOP_LINE.search(out)
    if m is None:
        return None
    return {"ticks": int(m.group(1)), "period_error_median_ms": float(m.group(2)),
            "period_error_p99_ms": float(m.group(3)), "tick_median_ms": float(m.group(4)),
            "tick_p99_ms": float(m.group(5)), "overruns": int(m.group(6))}


def daemon_rounds(variants: Sequence[str], seconds: float, rounds: int,
                  one: Callable[[str, float, Path], dict[str, Any]]) -> dict[str, Any]:
    """`rounds` rounds of `one(variant, seconds_each, arc_script)` over `variants`, interleaved so that a change in
    the machine's load hits all alike; `seconds / rounds` s each (at least 2); per variant the medians of the rounds."""
    per = max(seconds / rounds, 2.0)
    runs: dict[str, list[dict[str, Any]]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        script = arc_script(Path(tmp))
        for _ in range(rounds):
            for variant in variants:
                runs[variant].append(one(variant, per, script))
    out: dict[str, Any] = {"available": True, "seconds_each": per, "rounds": rounds, "runs": runs}
    for variant, rows in runs.items():
        out[variant] = {key: float(sorted(r[key] for r in rows)[len(rows) // 2])
                        for key in ("tick_median_ms", "tick_p99_ms", "period_error_median_ms", "period_error_p99_ms")}
    return out


def start_daemon(script: Path, seconds: float, *options: str) -> subprocess.Popen:
    """`hexapod run --bus fake --input script:SCRIPT --duration S OPTIONS…` in a child process (text pipes)."""
    args = [sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input", f"script:{script}",
            "--duration", str(seconds), *options]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[1])
