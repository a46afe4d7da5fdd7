"""Run the benchmarks, print a table and write the figures as JSON (`make bench`).

    .venv/bin/python benchmarks/run.py --out benchmarks/results.json
    .venv/bin/python benchmarks/run.py --quick            # a smoke run, seconds instead of minutes

Sections (see each module's docstring): tick (CPU cost of Robot.step),
i2c (messages and bytes per tick), power (a tick with the battery sensor
against one without), footprint (start-up time and memory),
loop (the real-time loop at Δt: idle, loaded at the same priority, loaded at
hexapod.service's nice −5, loaded with a 0.1 ms EEVDF slice, loaded in
SCHED_FIFO; 10⁴ ticks = 200 s each at 20 ms, 17 minutes in all, unless
--quick or --loop-ticks), sim (simulated s per wall-clock s, against the
baseline commit in the same run), foxglove (the
daemon's tick with and without a connected Foxglove client, 3 minutes), web (the
daemon's loop with the phone page's server, a page, and a 1 000 messages/s flood of
mostly malformed messages, 4 minutes), growth (the tick per gait and per enabled
sensor), startup (`hexapod run` to its first tick, against the baseline, and
its heavy imports), record (`--record` bytes per minute, JSON lines and MCAP), compare (issue #20's full tick —
posed, switches, IMU, levelling, the emulators' time subtracted — and the plain walking tick, alternating
with the pinned baseline 6373297's plain tick in the same run).
Benchmarks are not tests: nothing here fails on a slow machine; the table
says which targets of issues 7 and 20 were met.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import common

SECTIONS = ("tick", "i2c", "power", "footprint", "loop", "sim", "foxglove", "web", "bridges")
LOOP_LABELS = {
    "idle": "idle",
    "loaded": "loaded, nice 0",
    "loaded-nice": "loaded, nice −5 (hexapod.service)",
    "loaded-slice": "loaded, nice 0, 0.1 ms slice",
    "loaded-fifo": "loaded, SCHED_FIFO 10",
}

FULL = {"tick_ticks": 20_000, "cold_ticks": 500, "i2c_ticks": 3_000, "power_ticks": 10_000, "loop_ticks": 10_000,
        "sim_seconds": 60.0, "foxglove_seconds": 60.0, "web_seconds": 60.0, "bridges_seconds": 60.0}
QUICK = {"tick_ticks": 1_000, "cold_ticks": 50, "i2c_ticks": 300, "power_ticks": 500, "loop_ticks": 100,
         "sim_seconds": 3.0, "foxglove_seconds": 2.0, "web_seconds": 2.0, "bridges_seconds": 4.0}

# Issue 20's sections: how the tick grows per gait and sensor, start-up, recording sizes; the simulation's turns.
SECTIONS += ("growth", "startup", "record", "compare")
FULL |= {"growth_ticks": 5_000, "startup_starts": 9, "record_seconds": 60.0, "sim_rounds": 12, "compare_chunks": 40}
QUICK |= {"growth_ticks": 200, "startup_starts": 2, "record_seconds": 5.0, "sim_rounds": 3, "compare_chunks": 2}
TICK_BASELINE = "6373297"
"""The commit issue #20's tick target is measured against (main when it was filed), alternating in the same run."""
BASELINE = "5d72c10"
"""The commit the simulation's speed and the start-up are measured against, in the same run (main before #20's
simulation and start-up work)."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, help="write the results here as JSON")
    p.add_argument("--show", type=Path, metavar="JSON", help="print the table of earlier results and exit")
    p.add_argument("--quick", action="store_true", help="few ticks: a smoke run of every section")
    p.add_argument("--only", default=",".join(SECTIONS),
                   help=f"comma-separated sections to run (default all: {','.join(SECTIONS)})")
    p.add_argument("--tick-ticks", type=int, help="ticks timed per tick-cost case")
    p.add_argument("--cold-ticks", type=int, help="ticks timed per busy-wait gap (cache-cold ticks)")
    p.add_argument("--i2c-ticks", type=int, help="ticks counted walking and standing")
    p.add_argument("--power-ticks", type=int, help="ticks timed with and without the battery sensor")
    p.add_argument("--loop-ticks", type=int, help="ticks of the real-time loop, idle and loaded each")
    p.add_argument("--sim-seconds", type=float, help="simulated seconds of walking")
    p.add_argument("--sim-rounds", type=int, help="turns the simulated seconds are split into, per variant")
    p.add_argument("--growth-ticks", type=int, help="ticks timed per gait and per sensor case")
    p.add_argument("--startup-starts", type=int, help="starts of `hexapod run` timed per variant")
    p.add_argument("--record-seconds", type=float, help="seconds of robot time recorded per format")
    p.add_argument("--baseline", help=f"commit to time the simulation and the start-up against (default {BASELINE}; "
                                      "none with --quick), or 'none'")
    p.add_argument("--compare-chunks", type=int, help="turns per tree and case of the tick against its baseline")
    p.add_argument("--tick-baseline", default=TICK_BASELINE,
                   help=f"commit the full tick is timed against (default {TICK_BASELINE}, issue #20's pinned baseline)")
    p.add_argument("--foxglove-seconds", type=float,
                   help="seconds of walking per variant (baseline, server, client), split over the rounds")
    p.add_argument("--web-seconds", type=float,
                   help="seconds of walking per variant (baseline, server, page, flood), split over the rounds")
    p.add_argument("--bridges-seconds", type=float,
                   help="seconds of walking per variant (baseline, all bridges with clients), split over the rounds")
    p.add_argument("--loop-variants", default=",".join(LOOP_LABELS),
                   help=f"loop variants to run (default all: {','.join(LOOP_LABELS)})")
    args = p.parse_args(argv)
    sizes = dict(QUICK if args.quick else FULL)
    for key in sizes:
        value = getattr(args, key)
        if value is not None:
            if value <= 0:
                p.error(f"--{key.replace('_', '-')} must be positive")
            sizes[key] = value
    args.sizes = sizes
    if args.baseline is None:
        args.baseline = None if args.quick else BASELINE
    elif args.baseline.lower() == "none":
        args.baseline = None
    sections = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        p.error(f"unknown section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    args.sections = sections
    variants = tuple(v.strip() for v in args.loop_variants.split(",") if v.strip())
    known = tuple(LOOP_LABELS)
    if not variants or set(variants) - set(known):
        p.error(f"--loop-variants: choose from {', '.join(known)}")
    args.loop_variants = variants
    return args


def run(args: argparse.Namespace) -> dict[str, Any]:
    results: dict[str, Any] = {
        "command": " ".join(shlex.quote(a) for a in [Path(sys.executable).name, *sys.argv]),
        "quick": bool(args.quick),
        "sizes": args.sizes,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": common.machine_info(),
    }
    t0 = time.perf_counter()
    for section in args.sections:
        s0 = time.perf_counter()
        print(f"[{section}] running…", file=sys.stderr, flush=True)
        if section == "tick":
            import tick_cost

            results["tick"] = tick_cost.run(args.sizes["tick_ticks"], args.sizes["cold_ticks"])
        elif section == "i2c":
            import i2c_traffic

            results["i2c"] = i2c_traffic.run(args.sizes["i2c_ticks"])
        elif section == "power":
            import power_cost

            results["power"] = power_cost.run(args.sizes["power_ticks"])
        elif section == "footprint":
            import footprint

            results["footprint"] = footprint.run()
        elif section == "loop":
            import loop_timing

            results["loop"] = loop_timing.run(args.sizes["loop_ticks"], args.loop_variants)
        elif section == "sim":
            import sim_speed

            results["sim"] = sim_speed.run(args.sizes["sim_seconds"], rounds=args.sizes["sim_rounds"],
                                           baseline=args.baseline)
        elif section == "growth":
            import growth

            results["growth"] = growth.run(args.sizes["growth_ticks"])
        elif section == "startup":
            import startup

            results["startup"] = startup.run(args.sizes["startup_starts"], baseline=args.baseline)
        elif section == "record":
            import record_size

            results["record"] = record_size.run(args.sizes["record_seconds"])
        elif section == "compare":
            import tick_compare

            results["compare"] = tick_compare.compare(args.tick_baseline, chunks=args.sizes["compare_chunks"])
        elif section == "foxglove":
            import foxglove_load

            results["foxglove"] = foxglove_load.run(args.sizes["foxglove_seconds"], rounds=1 if args.quick else 3)
        elif section == "web":
            import web_load

            results["web"] = web_load.run(args.sizes["web_seconds"], rounds=1 if args.quick else 3)
        elif section == "bridges":
            import bridges_load

            results["bridges"] = bridges_load.run(args.sizes["bridges_seconds"], rounds=1 if args.quick else 3)
        print(f"[{section}] {time.perf_counter() - s0:.1f} s", file=sys.stderr, flush=True)
    results["elapsed_s"] = time.perf_counter() - t0
    results["targets"] = targets(results)
    return results


def targets(r: dict[str, Any]) -> list[dict[str, Any]]:
    """The issue's targets against what was measured (only for the sections that ran)."""
    out: list[dict[str, Any]] = []

    def add(name: str, measured: float, limit: float, unit: str, ok: bool) -> None:
        out.append({"target": name, "measured": measured, "limit": limit, "unit": unit, "met": bool(ok)})

    if "tick" in r:
        for case in ("jacobian/tick", "exact/tick"):
            c = r["tick"][case]
            limit = 0.02 * c["dt_ms"] * 1e3
            add(f"tick p99 ({case}, wall) < 2% of Δt", c["wall_us"]["p99"], limit, "µs", c["wall_us"]["p99"] < limit)
    if "compare" in r and "full" in r["compare"].get("cases", {}):
        c = r["compare"]["cases"]["full"]
        add(f"full tick median ≤ 0.45× {r['compare']['baseline_commit']}'s plain tick, same run (#20)", c["ratio"],
            0.45, "×", c["ratio"] <= 0.45)
        add("full tick median ≤ 50 µs (#20)", c["cpu_us"]["median"], 50.0, "µs", c["cpu_us"]["median"] <= 50.0)
        add("full tick p99 ≤ 150 µs (#20)", c["cpu_us"]["p99"], 150.0, "µs", c["cpu_us"]["p99"] <= 150.0)
    if "i2c" in r:
        full = r["i2c"]["full_update"]
        add("full update: write messages ≤ 2", full["write_messages"], 2, "messages", full["write_messages"] <= 2)
        add("full update: wire bytes ≤ 76", full["wire_bytes"], 76, "bytes", full["wire_bytes"] <= 76)
        still = r["i2c"]["standing_tick"]["write_messages_per_tick"]["max"]
        add("standing still: nothing written", still, 0, "messages/tick", still == 0)
        same = r["i2c"]["unchanged_write"]["messages"]
        add("unchanged angles: nothing written", same, 0, "messages", same == 0)
    if "loop" in r:
        for kind, s in r["loop"].items():
            if not s.get("available", True):
                continue
            add(f"loop period error p99 ≤ 1 ms ({kind})", s["period_error_p99_ms"], 1.0, "ms",
                s["period_error_p99_ms"] <= 1.0)
            # No cumulative drift: the last tick is no later than one tick's worst error, and the trend is flat.
            add(f"loop cumulative drift ≈ 0 ({kind}: abs(drift) ≤ max(1 ms, max period error))", s["drift_ms"],
                round(max(s["period_error_max_ms"], 1.0), 3), "ms", abs(s["drift_ms"]) <= max(s["period_error_max_ms"], 1.0))
    if "sim" in r and r["sim"].get("available"):
        f = r["sim"]["real_time_factor"]
        add("simulation ≥ 40× real time, controller included (#20)", f, 40.0, "×", f >= 40.0)
    if "startup" in r:
        heavy = r["startup"]["fake"]["heavy_imports"]
        add("hexapod run --bus fake imports none of mujoco, matplotlib, aiohttp, foxglove, zenoh, pygame", len(heavy), 0,
            "libraries", not heavy)
    if "foxglove" in r and r["foxglove"].get("available"):
        g = r["foxglove"]["client_tick_median_growth"] * 100
        add("tick median with a Foxglove client within 5 % of without", g, 5.0, "%", g <= 5.0)
    if "web" in r and r["web"].get("available"):
        w = r["web"]
        p99 = w["flood"]["period_error_p99_ms"]
        add("loop period error p99 ≤ 1 ms under a 1 000 msg/s flood of the phone page", p99, 1.0, "ms", p99 <= 1.0)
        g = (w["flood"]["tick_median_ms"] / w["baseline"]["tick_median_ms"] - 1.0) * 100
        add("tick median under the flood within 5 % of no bridge", g, 5.0, "%", g <= 5.0)
    if "bridges" in r and r["bridges"].get("available"):
        g = r["bridges"]["tick_median_growth"] * 100
        add("tick median with Foxglove, the phone page and ROS on, each with a client, within 5 % of none", g, 5.0,
            "%", g <= 5.0)
    return out


def _fmt(value: Any, digits: int = 1) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "n/a"
        return f"{value:.{digits}f}"
    return str(value)


def table(r: dict[str, Any]) -> str:
    """The results as a Markdown table (also what docs/performance.md shows)."""
    rows: list[tuple[str, str]] = []
    if "tick" in r:
        for case, c in r["tick"].items():
            if case == "cold":
                rows.append(("tick cost after a busy-wait gap of " + ", ".join(c) + " (wall µs)",
                             "; ".join(f"median {_fmt(g['wall_us']['median'])}, p99 {_fmt(g['wall_us']['p99'])}"
                                       for g in c.values())))
                continue
            label = "standing still" if case == "standing" else f"walking {c['command']}, {case}"
            rows.append((f"tick cost, {label} (wall µs)",
                         f"median {_fmt(c['wall_us']['median'])}, p99 {_fmt(c['wall_us']['p99'])}, "
                         f"max {_fmt(c['wall_us']['max'], 0)}"))
            rows.append((f"tick cost, {label} (CPU µs)",
                         f"median {_fmt(c['cpu_us']['median'])}, p99 {_fmt(c['cpu_us']['p99'])}"))
    if "compare" in r:
        c = r["compare"]
        if not c["available"]:
            rows.append((f"tick against {c['baseline_commit']}", f"not run: {c['reason']}"))
        for case, k in c.get("cases", {}).items():
            label = {"full": "the full tick (#20: posed arc, switches, IMU, levelling; net CPU µs)",
                     "moving": "the full tick with the stick moving (a new command every tick; net CPU µs)"}.get(
                case, f"tick cost, {case} (CPU µs)")
            rows.append((f"{label} against {c['baseline_commit']}'s {k['baseline_case']}, alternating",
                         f"median {_fmt(k['cpu_us']['median'])}, p99 {_fmt(k['cpu_us']['p99'])}; baseline median "
                         f"{_fmt(k['baseline_cpu_us']['median'])}, p99 {_fmt(k['baseline_cpu_us']['p99'])}: "
                         f"{_fmt(k['ratio'], 3)}×"))
    if "i2c" in r:
        i = r["i2c"]
        f = i["full_update"]
        rows.append(("I2C full update (18 servos)",
                     f"{f['write_messages']} messages in {f['transfers']} transfer, {f['wire_bytes']} bytes; "
                     f"{_fmt(f['wire_time_us_100khz'] / 1e3, 2)} ms at 100 kHz, "
                     f"{_fmt(f['wire_time_us_400khz'] / 1e3, 2)} ms at 400 kHz"))
        w = i["walking_tick"]
        rows.append(("I2C walking tick",
                     f"{_fmt(w['write_messages_per_tick']['mean'], 2)} messages, "
                     f"{_fmt(w['write_bytes_per_tick']['mean'])} bytes mean (max {w['write_bytes_per_tick']['max']}); "
                     f"bus load {_fmt(100 * w['bus_load_100khz'])}% at 100 kHz"))
        s = i["standing_tick"]
        rows.append(("I2C standing-still tick",
                     f"{_fmt(s['write_messages_per_tick']['mean'], 2)} write messages; health reads "
                     f"{_fmt(s['health_read_messages_per_s'], 0)} messages/s, {_fmt(s['health_read_bytes_per_s'], 0)} bytes/s"))
    if "power" in r:
        p = r["power"]
        s, t = p["sensor"], p["traffic_per_sample"]
        rows.append(("tick cost with the battery sensor (wall µs; none: "
                     f"median {_fmt(p['baseline_wall_us']['median'])}, p99 {_fmt(p['baseline_wall_us']['p99'])})",
                     f"sampling ticks (every {s['every']}th) median {_fmt(s['sampling_ticks']['median'])}, "
                     f"p99 {_fmt(s['sampling_ticks']['p99'])}; others median {_fmt(s['other_ticks']['median'])}, "
                     f"p99 {_fmt(s['other_ticks']['p99'])}"))
        rows.append(("I2C per battery sample (INA226)",
                     f"{_fmt(t['messages'], 0)} messages in {_fmt(t['transfers'], 0)} transfers, "
                     f"{_fmt(t['wire_bytes'], 0)} bytes; {_fmt(t['wire_time_us_100khz'] / 1e3, 2)} ms at 100 kHz, "
                     f"{_fmt(t['wire_time_us_400khz'] / 1e3, 2)} ms at 400 kHz"))
    if "footprint" in r:
        f = r["footprint"]
        rows.append(("start-up and memory (fresh interpreter)",
                     f"import {_fmt(f['import_s'] * 1e3, 0)} ms, config + Robot + start() "
                     f"{_fmt(f['config_and_start_s'] * 1e3, 0)} ms, peak RSS {_fmt(f['peak_rss_mb'])} MB"))
    if "loop" in r:
        for kind, s in r["loop"].items():
            if not s.get("available", True):
                rows.append((f"loop, {kind}", s.get("reason", "not available")))
                continue
            label = LOOP_LABELS.get(kind, kind)
            rows.append((f"loop at Δt = {_fmt(s['dt_ms'], 0)} ms, {label} ({s['ticks']} ticks)",
                         f"period error median {_fmt(s['period_error_median_ms'], 3)}, p99 "
                         f"{_fmt(s['period_error_p99_ms'], 3)}, max {_fmt(s['period_error_max_ms'], 3)} ms; "
                         f"drift {_fmt(s['drift_ms'], 3)} ms ({_fmt(s['drift_slope_ms_per_hour'], 2)} ms/h); "
                         f"overruns {s['overruns']}; tick median {_fmt(s['tick_median_ms'], 3)}, "
                         f"p99 {_fmt(s['tick_p99_ms'], 3)} ms"))
    if "sim" in r:
        s = r["sim"]
        if s.get("available"):
            rows.append((f"simulation speed, controller included (median of {s['rounds']} turns of "
                         f"{_fmt(s['seconds_each'], 0)} s)",
                         f"{_fmt(s['real_time_factor'])}× real time (turns {_fmt(min(s['real_time_factor_turns']))}–"
                         f"{_fmt(max(s['real_time_factor_turns']))}×; physics alone "
                         f"{_fmt(s['physics_real_time_factor'])}×); record=False (`hexapod run --sim`) "
                         f"{_fmt(s['streaming']['real_time_factor'])}×"))
            b = s.get("baseline")
            if b is not None:
                rows.append((f"simulation speed of {s['baseline_commit']}, the same turns alternating",
                             f"{_fmt(b['real_time_factor'])}× (physics alone {_fmt(b['physics_real_time_factor'])}×): "
                             f"this tree {_fmt(s['speedup'], 2)}× as fast" if "real_time_factor" in b
                             else b.get("reason", "not available")))
        else:
            rows.append(("simulation speed", s.get("reason", "sim not available")))
    rows += _issue20_rows(r)
    if "foxglove" in r:
        f = r["foxglove"]
        if f.get("available"):
            for variant, label in (("baseline", "no bridge"), ("server", "Foxglove server, no client"),
                                   ("client", "Foxglove client connected")):
                v = f[variant]
                rows.append((f"daemon tick walking, {label} ({f['rounds']} × {_fmt(f['seconds_each'], 0)} s)",
                             f"tick median {_fmt(v['tick_median_ms'], 3)}, p99 {_fmt(v['tick_p99_ms'], 3)} ms; "
                             f"period error median {_fmt(v['period_error_median_ms'], 3)}, "
                             f"p99 {_fmt(v['period_error_p99_ms'], 3)} ms"))
            rows.append(("Foxglove client: /tf messages per tick", _fmt(f["client_tf_per_tick"], 2)))
        else:
            rows.append(("Foxglove load", f.get("reason", "not available")))
    if "web" in r:
        w = r["web"]
        if w.get("available"):
            for variant, label in (("baseline", "no bridge"), ("server", "phone page server, no page"),
                                   ("page", "a page driving at 20 Hz"),
                                   ("flood", f"a page flooding {_fmt(w['flood_rate'], 0)} msg/s, 9 in 10 malformed")):
                v = w[variant]
                rows.append((f"daemon loop walking, {label} ({w['rounds']} × {_fmt(w['seconds_each'], 0)} s)",
                             f"tick median {_fmt(v['tick_median_ms'], 3)}, p99 {_fmt(v['tick_p99_ms'], 3)} ms; "
                             f"period error median {_fmt(v['period_error_median_ms'], 3)}, "
                             f"p99 {_fmt(v['period_error_p99_ms'], 3)} ms"))
        else:
            rows.append(("phone page load", w.get("reason", "not available")))
    if "bridges" in r:
        b = r["bridges"]
        if b.get("available"):
            for variant, label in (("baseline", "no bridge"), ("all", "Foxglove, phone page and ROS, each with a client")):
                v = b[variant]
                rows.append((f"daemon loop walking, {label} ({b['rounds']} × {_fmt(b['seconds_each'], 0)} s)",
                             f"tick median {_fmt(v['tick_median_ms'], 3)}, p99 {_fmt(v['tick_p99_ms'], 3)} ms"))
        else:
            rows.append(("bridges load", b.get("reason", "not available")))
    width = max(len(a) for a, _ in rows) if rows else 10
    lines = [f"| {'measurement'.ljust(width)} | result |", f"|{'-' * (width + 2)}|--------|"]
    lines += [f"| {a.ljust(width)} | {b} |" for a, b in rows]
    if r.get("targets"):
        lines += ["", "| target | measured | met |", "|--------|----------|-----|"]
        for t in r["targets"]:
            lines.append(f"| {t['target']} | {_fmt(float(t['measured']), 2)} {t['unit']} (limit {t['limit']}) | "
                         f"{'yes' if t['met'] else 'NO'} |")
    return "\n".join(lines)


def _issue20_rows(r: dict[str, Any]) -> list[tuple[str, str]]:
    """The table's rows of the growth, startup and record sections."""
    rows: list[tuple[str, str]] = []
    if "growth" in r:
        g = r["growth"]
        for kind, cases in (("gait", g["gaits"]), ("sensor", g["sensors"])):
            for name, c in cases.items():
                label = f"{name} gait (walking {c['executed']})" if kind == "gait" else f"tripod with {name}"
                rows.append((f"tick cost, {label} (net CPU µs)",
                             f"median {_fmt(c['net_cpu_us']['median'])}, p99 {_fmt(c['net_cpu_us']['p99'])}; "
                             + (f"{c['growth_us']:+.1f} µs against the plain tripod" if c["growth_us"] else
                                "the reference")))
    if "startup" in r:
        st = r["startup"]
        for variant in st["variants"]:
            v = st[variant]
            heavy = ", ".join(v["heavy_imports"]) or "none of the heavy libraries"
            text = f"{_fmt(v['median_s'] * 1e3, 0)} ms (median of {st['starts']}); imports {heavy}"
            b = st.get("baseline", {}).get(variant)
            if b is not None:
                text += f"; {st['baseline']['commit']}: {_fmt(b['median_s'] * 1e3, 0)} ms"
            rows.append((f"start-up of `hexapod run --bus {variant}` to its first tick", text))
    rec = r.get("record", {})
    if rec.get("available"):
        j, m = rec["jsonl"], rec["mcap"]
        rows.append((f"recording walking (`--record`, {_fmt(j['robot_s'], 0)} s of robot time)",
                     f"JSON lines {_fmt(j['bytes_per_minute'] / 1e6, 2)} MB/min; MCAP "
                     f"{_fmt(m['bytes_per_minute'] / 1e6, 2)} MB/min ({m['messages']} messages, "
                     f"{len(m['messages_per_channel'])} channels)"))
    elif rec:
        rows.append(("recording size", rec.get("reason", "not available")))
    return rows


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    results = json.loads(args.show.read_text(encoding="utf-8")) if args.show is not None else run(args)
    m = results["machine"]
    print(f"{m['cpu_model']}, {m['cpus']} CPUs, Linux {m['kernel']}, Python {m['python']}, numpy {m['numpy']}")
    print(table(results))
    if args.out is not None and args.show is None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
