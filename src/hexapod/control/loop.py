"""The fixed-rate loop: call a tick function every Δt on absolute deadlines.

Deadline k is t0 + k·Δt on a monotonic clock, so timing errors never add up
(no cumulative drift). A tick that ends after its successor's deadline is an
overrun: the missed deadlines are counted and skipped, never queued as a
burst of catch-up ticks. Clock and sleep are injectable, so the same loop runs
against simulated time (the physics advances in `sleep`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["LoopStats", "run_loop"]


@dataclass
class LoopStats:
    """Timing of a run. Period error = how late each tick started after its deadline (s)."""

    dt: float
    ticks: int = 0
    overruns: int = 0
    skipped: int = 0
    errors: list[float] = field(default_factory=list)
    tick_durations: list[float] = field(default_factory=list)
    first_deadline: float = math.nan
    last_start: float = math.nan
    last_deadline: float = math.nan

    def record(self, deadline: float, started: float, duration: float) -> None:
        """A tick that started at `started` (clock s) for `deadline` and worked for `duration` s of CPU-side time."""
        if self.ticks == 0:
            self.first_deadline = deadline
        self.ticks += 1
        self.errors.append(started - deadline)
        self.tick_durations.append(duration)
        self.last_start = started
        self.last_deadline = deadline

    @property
    def drift(self) -> float:
        """Start of the last tick minus where k·Δt after the first deadline puts it (s); ≈ 0 when nothing drifts."""
        if self.ticks == 0:
            return 0.0
        ideal = self.first_deadline + (self.ticks - 1 + self.skipped) * self.dt
        return self.last_start - ideal

    def summary(self) -> dict[str, float]:
        """Period error median / p99 / max and tick duration median / p99, in ms; counts."""
        errors = np.asarray(self.errors) * 1e3 if self.errors else np.zeros(1)
        durations = np.asarray(self.tick_durations) * 1e3 if self.tick_durations else np.zeros(1)
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "period_error_median_ms": float(np.median(errors)),
            "period_error_p99_ms": float(np.percentile(errors, 99)),
            "period_error_max_ms": float(np.max(errors)),
            "tick_median_ms": float(np.median(durations)),
            "tick_p99_ms": float(np.percentile(durations, 99)),
            "drift_ms": self.drift * 1e3,
        }

    def format(self) -> str:
        s = self.summary()
        return (f"loop: {s['ticks']} ticks at {self.dt * 1e3:.1f} ms; period error median {s['period_error_median_ms']:.3f} ms, "
                f"p99 {s['period_error_p99_ms']:.3f} ms, max {s['period_error_max_ms']:.3f} ms; "
                f"tick median {s['tick_median_ms']:.3f} ms, p99 {s['tick_p99_ms']:.3f} ms; "
                f"overruns {s['overruns']} ({s['skipped']} deadlines skipped); drift {s['drift_ms']:.3f} ms")


def run_loop(
    tick: Callable[[int], bool],
    dt: float,
    *,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    max_ticks: int | None = None,
    stats: LoopStats | None = None,
    timer: Callable[[], float] = time.perf_counter,
) -> LoopStats:
    """Call `tick(k)` every `dt` seconds until it returns False or `max_ticks` ticks ran.

    k counts deadlines (it jumps over skipped ones). Tick durations are measured
    with `timer` (wall time even when `clock` is simulated). Returns the timing
    statistics.
    """
    stats = stats if stats is not None else LoopStats(dt)
    t0 = clock()
    k = 0
    while max_ticks is None or stats.ticks < max_ticks:
        deadline = t0 + k * dt
        now = clock()
        if now < deadline:
            sleep(deadline - now)
            now = clock()
        began = timer()
        keep_going = tick(k)
        duration = timer() - began
        finished = clock()
        stats.record(deadline, now, duration)
        if keep_going is False:
            break
        k += 1
        late = finished - (t0 + k * dt)
        if late > 0:
            missed = int(late // dt) + 1
            stats.overruns += 1
            stats.skipped += missed
            k += missed
    return stats
