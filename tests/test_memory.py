"""Memory stays bounded however long the daemon runs (issue 12, defect 4).

Measured with tracemalloc around the real control loop (`hexapod.app.daemon.run`):
everything allocated after a warm-up and still alive 10 000 ticks later (200 s of
robot time) must stay under 64 kB. The old loop kept two floats per tick
(`LoopStats`, 2.8 kB/s) and the simulation a full record row per sample
(≈ 215 kB per simulated second).
"""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

import hexapod
from hexapod.app.backend import Backend, BusKind, open_backend
from hexapod.app.daemon import RunOptions, run
from hexapod.control.loop import LoopStats, StreamingHistogram
from hexapod.emulators.pca9685 import FakeBus

BOUND = 64 * 1024  # bytes
PACKAGE = str(Path(hexapod.__file__).parent)

WALK = """
[[commands]]
at = 0.0
action = "stand"
""" + "".join(f"""
[[commands]]
at = {3.0 + 10.0 * k}
speed = {60.0 + 10.0 * (k % 4)}
radius = {400.0 * (-1) ** k}
""" for k in range(30))


def _measured(backend, warmup: int, ticks: int) -> dict:
    """A backend whose sleep (between two ticks) starts tracemalloc after `warmup` ticks and reads it `ticks` later."""
    seen = {"ticks": 0}

    def sleep(seconds):
        backend.sleep(seconds)
        seen["ticks"] += 1
        if seen["ticks"] == warmup:
            tracemalloc.start()
        elif seen["ticks"] == warmup + ticks:
            # The program's own allocations (the test harness keeps captured log records of its own).
            snapshot = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(True, f"{PACKAGE}/*")])
            seen["grown"] = sum(stat.size for stat in snapshot.statistics("filename"))
            seen["top"] = [str(stat) for stat in snapshot.statistics("lineno")[:8]]
            tracemalloc.stop()

    return Backend(backend.kind, backend.bus, backend.clock, sleep, emulator=backend.emulator,
                   simulation=backend.simulation), seen


def test_the_control_loop_holds_its_memory_over_10000_ticks(tmp_path, config):
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    backend, seen = _measured(Backend.emulated(FakeBus(record=False)), warmup=1_000, ticks=10_000)
    try:
        status = run(config, RunOptions(input=f"script:{script}", duration=11_500 * config.timing.dt,
                                        record=tmp_path / "rec.jsonl"), backend=backend)
    finally:
        if tracemalloc.is_tracing():
            tracemalloc.stop()
    assert status == 0
    assert seen["grown"] <= BOUND, seen["top"]


@pytest.mark.slow
def test_the_simulation_under_the_daemon_holds_its_memory(tmp_path, config):
    pytest.importorskip("mujoco")
    from contextlib import ExitStack

    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    with ExitStack() as stack:
        backend, seen = _measured(open_backend(BusKind.SIM, config, stack), warmup=500, ticks=2_000)
        try:
            status = run(config, RunOptions(bus=BusKind.SIM, input=f"script:{script}", duration=2_700 * config.timing.dt,
                                            realtime=False), backend=backend)
        finally:
            if tracemalloc.is_tracing():
                tracemalloc.stop()
    assert status == 0
    assert seen["grown"] <= BOUND, seen["top"]  # a full record grew by ≈ 8.6 MB over these 40 s


def test_loop_statistics_are_a_bounded_histogram():
    stats = LoopStats(0.02)
    for k in range(20_000):
        stats.record(k * 0.02, k * 0.02 + 1e-4 * (k % 97), 3e-4 + 1e-6 * (k % 13))
    tracemalloc.start()
    try:
        for k in range(20_000, 120_000):
            stats.record(k * 0.02, k * 0.02 + 1e-4 * (k % 97), 3e-4 + 1e-6 * (k % 13))
        grown = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert grown < 4096
    s = stats.summary()
    errors = np.array([1e-1 * (k % 97) for k in range(120_000)])  # ms: 0 … 9.6, evenly
    assert s["ticks"] == 120_000
    assert s["period_error_median_ms"] == pytest.approx(np.quantile(errors, 0.5, method="inverted_cdf"), rel=0.005)
    assert s["period_error_p99_ms"] == pytest.approx(np.quantile(errors, 0.99, method="inverted_cdf"), rel=0.005)
    assert s["period_error_max_ms"] == pytest.approx(9.6, rel=1e-9)  # the maximum is exact
    assert len(stats.recent_errors) == LoopStats.RECENT


def test_the_histogram_quantiles_match_numpy_within_its_bin_width():
    rng = np.random.default_rng(4)
    values = np.concatenate((rng.lognormal(-8, 1.5, 5000), -rng.lognormal(-9, 1, 300), np.zeros(50)))
    histogram = StreamingHistogram()
    for v in values:
        histogram.add(float(v))
    for q in (0.01, 0.25, 0.5, 0.9, 0.99):
        exact = float(np.quantile(values, q, method="inverted_cdf"))
        assert histogram.quantile(q) == pytest.approx(exact, rel=histogram.RELATIVE_WIDTH, abs=histogram.SMALLEST)
    assert histogram.bins < 2 * histogram._top + 1
