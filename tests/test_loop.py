"""The fixed-rate loop: absolute deadlines (no cumulative drift), overruns counted and skipped."""

from __future__ import annotations

import itertools
import random
import time

import pytest

from hexapod.control.loop import LoopStats, run_loop


class FakeClock:
    """Simulated monotonic time whose sleep oversleeps by a random 0–3 ms, like a loaded kernel."""

    def __init__(self, seed: int = 0) -> None:
        self.now = 1000.0
        self.rng = random.Random(seed)

    def clock(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += max(0.0, seconds) + self.rng.uniform(0.0, 0.003)


def test_2000_ticks_with_sleep_jitter_do_not_drift():
    fake = FakeClock()
    starts = []

    def tick(k):
        starts.append(fake.now)
        fake.now += 0.004  # the tick's own work
        return True

    stats = run_loop(tick, 0.02, clock=fake.clock, sleep=fake.sleep, max_ticks=2000)
    assert stats.ticks == 2000 and stats.overruns == 0
    # A relative sleep(dt) would have drifted by ≈ 2000 × (4 + 1.5) ms = 11 s; deadlines keep it within one jitter.
    assert abs(starts[-1] - (starts[0] + 1999 * 0.02)) < 0.0035
    assert abs(stats.drift) < 0.0035
    s = stats.summary()
    assert 0.0 <= s["period_error_median_ms"] < 3.0 and s["period_error_max_ms"] < 3.0


def test_overrun_is_counted_and_skipped_not_queued():
    fake = FakeClock()
    starts = []

    def tick(k):
        starts.append((k, fake.now))
        fake.now += 0.05 if k == 10 else 0.001  # tick 10 takes 2.5 Δt
        return True

    stats = run_loop(tick, 0.02, clock=fake.clock, sleep=fake.sleep, max_ticks=30)
    assert stats.overruns == 1 and stats.skipped == 2
    ks = [k for k, _ in starts]
    assert ks[10:12] == [10, 13]  # deadlines 11 and 12 were skipped …
    gaps = [b - a for (_, a), (_, b) in itertools.pairwise(starts[11:])]
    assert min(gaps) > 0.015  # … and no burst of catch-up ticks followed
    assert abs(stats.drift) < 0.0035


def test_tick_returning_false_ends_the_loop():
    fake = FakeClock()
    stats = run_loop(lambda k: k < 4, 0.02, clock=fake.clock, sleep=fake.sleep)
    assert stats.ticks == 5


@pytest.mark.slow
def test_real_clock_2000_ticks_no_drift():
    dt = 0.002
    t0 = time.monotonic()
    stats = run_loop(lambda k: True, dt, max_ticks=2000)
    elapsed = time.monotonic() - t0
    # Each deadline is t0 + k·Δt: the run ends on schedule however late individual wake-ups were.
    assert elapsed == pytest.approx(1999 * dt + stats.skipped * dt, abs=0.02)
    assert abs(stats.drift) < 0.01


def test_stats_format_mentions_everything():
    stats = LoopStats(0.02)
    stats.record(0.0, 0.0001, 0.0005)
    text = stats.format()
    assert "period error median" in text and "p99" in text and "overruns 0" in text and "drift" in text
