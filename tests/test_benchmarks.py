"""The benchmark runner works (a --quick smoke run): the JSON's structure and the deterministic I2C counts.

No timing is asserted: benchmarks are not tests.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("bench") / "results.json"
    run = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--tick-ticks", "200", "--cold-ticks", "5",
         "--growth-ticks", "50", "--startup-starts", "1", "--record-seconds", "2", "--sim-rounds", "2",
         "--baseline", "5d72c10", "--compare-chunks", "1",
         "--i2c-ticks", "120", "--power-ticks", "100", "--loop-ticks", "10", "--loop-variants", "idle,loaded",
         "--sim-seconds", "0.5", "--foxglove-seconds", "2", "--web-seconds", "2", "--bridges-seconds", "3",
         "--out", str(out)],
        capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert "| measurement" in run.stdout and "| target" in run.stdout
    return json.loads(out.read_text(encoding="utf-8"))


def test_machine_and_command_are_recorded(results):
    m = results["machine"]
    assert m["cpus"] >= 1 and m["python"] and m["numpy"] and m["cpu_model"]
    assert "run.py" in results["command"] and results["quick"] is True


def test_tick_cost_has_both_integration_modes(results):
    for case in ("jacobian/tick", "exact/tick", "jacobian/period", "exact/period", "standing", "posed", "pose moving",
                 "sensing"):
        c = results["tick"][case]
        assert c["ticks"] == 200 and c["faults"] == 0
        assert 0 < c["wall_us"]["median"] <= c["wall_us"]["p99"] <= c["wall_us"]["max"]
        assert 0 < c["cpu_us"]["median"] <= c["cpu_us"]["p99"]
    assert results["tick"]["jacobian/tick"]["state"] == "walking"
    assert results["tick"]["standing"]["state"] == "standing"
    assert "pose z -20 mm, pitch +5.0°" in results["tick"]["posed"]["command"]
    assert "⇄ x +10 mm" in results["tick"]["pose moving"]["command"]
    for case in ("sensing", "full"):
        sensing = results["tick"][case]
        assert sensing["state"] == "walking" and sensing["imu"] == "ready" and sensing["misses"] == 0
        # The emulators' own time was measured in every tick and taken off: the net is below the whole.
        assert sensing["emulator_us"]["median"] > 0 and sensing["net_cpu_us"]["median"] < sensing["cpu_us"]["median"]
    assert "pose z -20 mm, pitch +5.0°" in results["tick"]["full"]["command"]
    assert set(results["tick"]["cold"]) == {"1 ms", "5 ms", "20 ms"}
    assert all(g["ticks"] == 5 for g in results["tick"]["cold"].values())


def test_i2c_counts(results):
    i2c = results["i2c"]
    full = i2c["full_update"]
    assert full["channels_changed"] == 18
    assert (full["write_messages"], full["wire_bytes"], full["transfers"], full["read_messages"]) == (2, 76, 1, 0)
    assert i2c["unchanged_write"]["messages"] == 0
    walking = i2c["walking_tick"]
    assert walking["state"] == "walking"
    assert walking["write_messages_per_tick"]["max"] <= 2 and walking["write_bytes_per_tick"]["max"] <= 76
    assert walking["ticks_with_writes"] > 0
    standing = i2c["standing_tick"]
    assert standing["state"] == "standing"
    assert standing["write_messages_per_tick"]["max"] == 0
    # Health reads only: MODE1 of both boards (register write + 1-byte read: 2 messages, 4 bytes each) per check.
    assert standing["health_checks"] >= 1
    assert standing["health_read_messages"] == 4 * standing["health_checks"]
    assert standing["health_read_bytes"] == 8 * standing["health_checks"]


def test_loop_and_sim_sections(results):
    for variant in ("idle", "loaded"):
        s = results["loop"][variant]
        assert s["ticks"] == 10 and s["dt_ms"] == pytest.approx(20.0)
        assert s["period_error_median_ms"] <= s["period_error_p99_ms"] <= s["period_error_max_ms"]
    assert results["loop"]["loaded"]["competing_processes"] >= 1
    sim = results["sim"]
    if sim["available"]:
        assert sim["simulated_s"] > 0 and sim["real_time_factor"] > 0 and len(sim["real_time_factor_turns"]) == 2
        assert sim["state"] == "walking" and sim["streaming"]["state"] == "walking" and not sim["fell"]
        if sim["baseline"].get("available", True):  # a checkout with its history: the baseline ran alongside
            assert sim["baseline"]["state"] == "walking" and sim["speedup"] > 0
        else:
            assert "could not export 5d72c10" in sim["baseline"]["reason"]
    else:
        assert "sim not available" in sim["reason"]
    names = {t["target"] for t in results["targets"]}
    assert any("full update" in n for n in names) and any("tick p99" in n for n in names)


def test_foxglove_section(results):
    f = results["foxglove"]
    if not f["available"]:
        assert "not installed" in f["reason"]
        return
    for variant in ("baseline", "server", "client"):
        assert f[variant]["tick_median_ms"] > 0 and len(f["runs"][variant]) == f["rounds"] == 1
    assert f["client_tf_per_tick"] > 0.5  # the client really was connected and received /tf
    assert any("Foxglove client" in t["target"] for t in results["targets"])


def test_web_section(results):
    w = results["web"]
    if not w["available"]:
        assert "not installed" in w["reason"]
        return
    for variant in ("baseline", "server", "page", "flood"):
        assert w[variant]["tick_median_ms"] > 0 and len(w["runs"][variant]) == w["rounds"] == 1
    flood = w["runs"]["flood"][0]["client"]
    assert flood["sent"] > 500 and flood["dropped"] > 0.5 * flood["sent"]  # connected, flooding, and dropped
    assert w["runs"]["page"][0]["client"]["statuses"] > 5  # the page read its 10 Hz status
    assert any("flood" in t["target"] for t in results["targets"])


def test_bridges_section(results):
    b = results["bridges"]
    if not b["available"]:
        assert "not installed" in b["reason"]
        return
    for variant in ("baseline", "all"):
        assert b[variant]["tick_median_ms"] > 0 and len(b["runs"][variant]) == b["rounds"] == 1
    run = b["runs"]["all"][0]
    # Every bridge had its client: Foxglove's received /tf, the page its status, the router the ROS topics.
    assert run["foxglove_messages"].get("/tf", 0) > 0 and run["page"]["statuses"] > 5 and run["ros_samples"] > 50
    assert any("ROS on" in t["target"] for t in results["targets"])


def test_growth_per_gait_and_sensor(results):
    g = results["growth"]
    assert set(g["gaits"]) == {"tripod", "tetrapod", "ripple", "wave"}
    assert set(g["sensors"]) == {"contacts", "imu", "imu+levelling", "power", "all"}
    for case in (*g["gaits"].values(), *g["sensors"].values()):
        assert case["ticks"] == 50 and case["state"] == "walking" and case["faults"] == 0
        assert 0 < case["net_cpu_us"]["median"] <= case["net_cpu_us"]["p99"]
    assert g["gaits"]["tripod"]["growth_us"] == 0.0


def test_startup_reaches_the_first_tick_without_heavy_imports(results):
    st = results["startup"]
    assert st["fake"]["median_s"] > 0 and st["fake"]["heavy_imports"] == []
    if "sim" in st["variants"]:
        assert st["sim"]["median_s"] > 0 and st["sim"]["heavy_imports"] == ["mujoco"]
    if st["baseline"].get("available", True):
        assert st["baseline"]["commit"] == "5d72c10" and st["baseline"]["fake"]["median_s"] > 0
    else:
        assert "could not export 5d72c10" in st["baseline"]["reason"]
    assert any("imports none" in t["target"] and t["met"] for t in results["targets"])


def test_the_full_tick_is_timed_against_the_pinned_baseline(results):
    """#20's tick (posed, switches, IMU, levelling; held and with the stick moving) and the plain walk, alternating
    with 6373297's plain walk (under the same commands)."""
    c = results["compare"]
    if not c["available"]:
        assert "could not export 6373297" in c["reason"]
        return
    assert c["baseline_commit"] == "6373297" and set(c["cases"]) == {"full", "moving", "jacobian/tick"}
    full, moving = c["cases"]["full"], c["cases"]["moving"]
    assert full["case"] == "full" and full["baseline_case"] == "jacobian/tick"  # the baseline has no sensors
    # The stick moving: a new command every tick, for both trees
    assert moving["case"] == "full, stick moving" and moving["baseline_case"] == "jacobian/tick, stick moving"
    for case in c["cases"].values():
        assert case["states"] == ["walking", "walking"]
        assert 0 < case["cpu_us"]["median"] <= case["cpu_us"]["p99"]
        assert case["ratio"] == case["cpu_us"]["median"] / case["baseline_cpu_us"]["median"]
    names = [t["target"] for t in results["targets"]]
    assert any("≤ 0.45× 6373297" in n for n in names) and any("p99 ≤ 150 µs" in n for n in names)


def test_recording_sizes(results):
    rec = results["record"]
    if not rec["available"]:
        assert "sim not available" in rec["reason"]
        return
    assert rec["jsonl"]["lines"] == round(rec["jsonl"]["robot_s"] / 0.02) > 100  # one line per tick
    assert rec["mcap"]["messages_per_channel"]["/hexapod/state"] == rec["jsonl"]["lines"]
    assert rec["jsonl"]["bytes_per_minute"] > 0 and rec["mcap"]["bytes_per_minute"] > 0


def test_footprint(results):
    f = results["footprint"]
    assert f["import_s"] > 0 and f["peak_rss_mb"] > 1 and f["stand_up_ticks"] > 0


def test_battery_sampling_costs_two_word_reads(results):
    p = results["power"]
    # Per sample: two SMBus word reads (pointer write + 2-byte read each): 4 messages, 2 transfers,
    # (1 + 1) + (1 + 2) bytes each = 10 bytes; at 100 kHz 10 · 9 + 4 STARTs + 2 STOPs = 96 clocks = 0.96 ms.
    t = p["traffic_per_sample"]
    assert (t["messages"], t["transfers"], t["wire_bytes"]) == (4, 2, 10)
    assert t["wire_time_us_100khz"] == pytest.approx(960.0)
    assert p["sensor"]["every"] == 5 and p["sensor"]["sampling_ticks"]["median"] > 0
