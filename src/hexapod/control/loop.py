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
from array import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["LoopStats", "StreamingHistogram", "run_loop"]


class StreamingHistogram:
    """Counts of values in log-spaced bins: quantiles within ±0.25 % in fixed memory, exact count, min, max.

    Bins are 0.5 % wide in |value| from 10⁻⁶ to 10² (s, for the loop's timings),
    one set for each sign; smaller magnitudes count as 0, larger ones in the
    last bin. The counts live in one array allocated up front (≈ 59 kB), so a
    run of days costs the same as a run of seconds.
    """

    RELATIVE_WIDTH = 0.005
    SMALLEST = 1e-6
    LARGEST = 1e2

    def __init__(self) -> None:
        self.count = 0
        self.min = math.inf
        self.max = -math.inf
        self.total = 0.0
        self._log_width = math.log1p(self.RELATIVE_WIDTH)
        self._top = math.ceil(math.log(self.LARGEST / self.SMALLEST) / self._log_width)
        self._counts = array("q", bytes(8 * (2 * self._top + 1)))  # index top + k for bin k in −top … top

    def add(self, value: float) -> None:
        self.count += 1
        self.total += value
        self.min = min(self.min, value)
        self.max = max(self.max, value)
        magnitude = abs(value)
        if not magnitude >= self.SMALLEST:  # also NaN
            key = 0
        else:
            key = min(self._top, 1 + int(math.log(magnitude / self.SMALLEST) / self._log_width))
            key = key if value > 0 else -key
        self._counts[self._top + key] += 1

    def _value(self, key: int) -> float:
        if key == 0:
            return 0.0
        centre = self.SMALLEST * math.exp((abs(key) - 0.5) * self._log_width)
        return centre if key > 0 else -centre

    def quantile(self, q: float) -> float:
        """The ⌈q·n⌉-th smallest value (q in 0…1), within the bin width: its bin's centre, kept within min … max."""
        if self.count == 0:
            return 0.0
        if q <= 0.0:
            return self.min
        if q >= 1.0:
            return self.max
        rank = max(1, math.ceil(q * self.count))
        seen = 0
        for index, n in enumerate(self._counts):
            seen += n
            if seen >= rank:
                return min(self.max, max(self.min, self._value(index - self._top)))
        return self.max

    @property
    def bins(self) -> int:
        """Bins in use (at most 2·top + 1, ≈ 7 400)."""
        return sum(1 for n in self._counts if n)


@dataclass
class LoopStats:
    """Timing of a run. Period error = how late each tick started after its deadline (s).

    Kept in bounded memory: streaming histograms for the quantiles, the last
    `RECENT` period errors for a live display; `history` > 0 also keeps the
    last `history` errors in full (benchmarks).
    """

    RECENT = 50

    dt: float
    history: int = 0
    ticks: int = 0
    overruns: int = 0
    skipped: int = 0
    first_deadline: float = math.nan
    last_start: float = math.nan
    last_deadline: float = math.nan
    last_error: float = math.nan
    error_histogram: StreamingHistogram = field(default_factory=StreamingHistogram)
    duration_histogram: StreamingHistogram = field(default_factory=StreamingHistogram)
    recent_errors: deque = field(default_factory=lambda: deque(maxlen=LoopStats.RECENT))
    errors: deque = field(init=False)

    def __post_init__(self) -> None:
        self.errors = deque(maxlen=max(0, self.history))

    def record(self, deadline: float, started: float, duration: float) -> None:
        """A tick that started at `started` (clock s) for `deadline` and worked for `duration` s of CPU-side time."""
        if self.ticks == 0:
            self.first_deadline = deadline
        self.ticks += 1
        error = started - deadline
        self.last_error = error
        self.error_histogram.add(error)
        self.duration_histogram.add(duration)
        self.recent_errors.append(error)
        if self.history:
            self.errors.append(error)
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
        errors, durations = self.error_histogram, self.duration_histogram
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "period_error_median_ms": errors.quantile(0.5) * 1e3,
            "period_error_p99_ms": errors.quantile(0.99) * 1e3,
            "period_error_max_ms": (errors.max if errors.count else 0.0) * 1e3,
            "tick_median_ms": durations.quantile(0.5) * 1e3,
            "tick_p99_ms": durations.quantile(0.99) * 1e3,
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
