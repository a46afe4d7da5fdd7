"""The real-time loop (hexapod.control.loop.run_loop) at the configured Δt, idle and with every core busy.

The tick is the daemon's work: `Robot.step` walking the benchmark arc on the
emulator. Period error = how late each tick started after its absolute
deadline t0 + k·Δt (time.monotonic). Cumulative drift is measured two ways:
LoopStats.drift (start of the last tick minus where k·Δt puts it) and the
least-squares slope of the period error over the run (ms per hour): with
absolute deadlines both stay at the size of one tick's error however long
the loop runs.

Variants, one after the other, each loop in a child process of its own (so
a priority change dies with it):

- idle: nothing else running (but whatever the machine runs anyway);
- loaded: one CPU-bound `python -c "while True: pass"` per core, the loop at
  the same priority (nice 0) — the issue's case;
- loaded-nice: the same load, the loop at nice −5, as systemd/hexapod.service
  runs the daemon (needs CAP_SYS_NICE: "not permitted" otherwise);
- loaded-slice: the same load, the loop at nice 0 asking the EEVDF scheduler
  (Linux ≥ 6.12) for a 0.1 ms time slice with sched_setattr — allowed
  without privileges;
- loaded-fifo: the same load, the loop in SCHED_FIFO at priority 10 (what
  CPUSchedulingPolicy=fifo would give the service; needs CAP_SYS_NICE).

The burners are started by the parent at the parent's priority and killed
afterwards whatever happens.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import platform
import subprocess
import sys
import time
from typing import Any

import numpy as np

from common import ARC, default_config, stand_up
from hexapod.control.loop import LoopStats, run_loop
from hexapod.emulators.pca9685 import FakeBus
from hexapod.robot import Robot

BURNER = "while True: pass"
VARIANTS = ("idle", "loaded", "loaded-nice", "loaded-slice", "loaded-fifo")
HISTOGRAM_MS = (0.0, 0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 10.0, 20.0, 1000.0)
"""Bin edges (ms) of the period-error histogram in the results."""
FIFO_PRIORITY = 10
SERVICE_NICE = -5  # systemd/hexapod.service: Nice=-5
SLICE_NS = 100_000  # the shortest EEVDF slice the kernel accepts
_SCHED_SETATTR = {"x86_64": 314, "aarch64": 274, "arm64": 274, "armv7l": 380, "armv6l": 380, "i686": 351}


class _SchedAttr(ctypes.Structure):
    _fields_ = [("size", ctypes.c_uint32), ("sched_policy", ctypes.c_uint32), ("sched_flags", ctypes.c_uint64),
                ("sched_nice", ctypes.c_int32), ("sched_priority", ctypes.c_uint32),
                ("sched_runtime", ctypes.c_uint64), ("sched_deadline", ctypes.c_uint64),
                ("sched_period", ctypes.c_uint64), ("sched_util_min", ctypes.c_uint32),
                ("sched_util_max", ctypes.c_uint32)]


def request_slice(ns: int) -> None:
    """Ask for an EEVDF time slice of `ns` (SCHED_OTHER, nice kept) via sched_setattr; OSError if refused."""
    number = _SCHED_SETATTR.get(platform.machine())
    if number is None or not sys.platform.startswith("linux"):
        raise OSError(f"sched_setattr: unsupported platform {sys.platform}/{platform.machine()}")
    attr = _SchedAttr(size=ctypes.sizeof(_SchedAttr), sched_policy=0, sched_nice=os.getpriority(os.PRIO_PROCESS, 0),
                      sched_runtime=ns)
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.syscall(number, 0, ctypes.byref(attr), 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"sched_setattr: {os.strerror(err)}")


def run_one(ticks: int) -> dict[str, Any]:
    """The loop for `ticks` ticks in this process; LoopStats.summary() plus the drift slope and the wall time."""
    config = default_config()
    dt = config.timing.dt
    robot = Robot(config, FakeBus(record=False))
    stand_up(robot)
    for _ in range(round(config.timing.gait_period / dt)):
        robot.step(ARC)

    def tick(k: int) -> bool:
        robot.step(ARC)
        return True

    load = os.getloadavg()[0]
    wall0 = time.monotonic()
    stats = run_loop(tick, dt, max_ticks=ticks, stats=LoopStats(dt, history=ticks))
    wall = time.monotonic() - wall0
    summary: dict[str, Any] = stats.summary()
    errors = np.asarray(stats.errors)
    k = np.arange(errors.size) * dt  # s since the first deadline (skipped deadlines aside)
    slope = float(np.polyfit(k, errors, 1)[0]) if errors.size > 2 else 0.0
    summary.update({
        "dt_ms": dt * 1e3,
        "wall_s": wall,
        "drift_slope_ms_per_hour": slope * 3600 * 1e3,
        "state": robot.state,
        "loadavg_before": load,
        "nice": os.getpriority(os.PRIO_PROCESS, 0),
        "period_error_histogram_ms": {
            "edges": list(HISTOGRAM_MS),
            "counts": np.histogram(errors * 1e3, bins=HISTOGRAM_MS)[0].tolist(),
        },
    })
    return summary


def _child(variant: str, ticks: int) -> dict[str, Any]:
    try:
        if variant == "loaded-nice":
            os.setpriority(os.PRIO_PROCESS, 0, SERVICE_NICE)
        elif variant == "loaded-slice":
            request_slice(SLICE_NS)
        elif variant == "loaded-fifo":
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
    except OSError as exc:
        return {"available": False, "reason": f"not permitted here: {exc}"}
    result = run_one(ticks)
    result["available"] = True
    return result


def spawn_burners(count: int) -> list[subprocess.Popen]:
    """`count` CPU-bound Python processes (one per core)."""
    return [subprocess.Popen([sys.executable, "-c", BURNER], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(count)]


def stop_burners(burners: list[subprocess.Popen]) -> None:
    for p in burners:
        if p.poll() is None:
            p.kill()
    for p in burners:
        p.wait(timeout=10)


def run_variant(variant: str, ticks: int) -> dict[str, Any]:
    """One variant: burners (if loaded) around a child process running the loop."""
    cores = os.cpu_count() or 1
    burners = spawn_burners(cores) if variant.startswith("loaded") else []
    try:
        if burners:
            time.sleep(0.5)  # let them get going
        child = subprocess.run([sys.executable, __file__, "--child", variant, "--ticks", str(ticks)],
                               capture_output=True, text=True, check=False, timeout=ticks * 0.1 + 120)
    finally:
        stop_burners(burners)
    if child.returncode != 0:
        raise RuntimeError(f"loop benchmark ({variant}) failed:\n{child.stderr}")
    result = json.loads(child.stdout)
    result["competing_processes"] = len(burners)
    return result


def run(ticks: int, variants: tuple[str, ...] = VARIANTS) -> dict[str, Any]:
    """The variants one after the other, `ticks` ticks each."""
    return {variant: run_variant(variant, ticks) for variant in variants}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="one real-time loop run (used by run.py)")
    parser.add_argument("--child", choices=VARIANTS, required=True)
    parser.add_argument("--ticks", type=int, required=True)
    args = parser.parse_args()
    print(json.dumps(_child(args.child, args.ticks)))
