"""How fast `hexapod run --record` grows: bytes per minute of robot time, JSON lines and MCAP.

`hexapod run --bus sim --input script:ARC --duration S --record FILE` (the
simulation, faster than real time; a recording's time is the robot's), the
robot standing up, walking the benchmark arc and sitting down when the
duration is over; per format the file's size scaled to one minute of the
robot time it covers (its ticks × Δt: a JSON line, or an MCAP /hexapod/state
message, per tick), and for MCAP the messages per channel (read back with the
`mcap` package).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

from common import arc_script, default_config

ROOT = Path(__file__).resolve().parent.parent


def _record(path: Path, script: Path, seconds: float) -> None:
    args = [sys.executable, "-m", "hexapod", "run", "--bus", "sim", "--input", f"script:{script}", "--duration",
            str(seconds), "--record", str(path)]
    done = subprocess.run(args, capture_output=True, text=True, cwd=ROOT, timeout=600, check=False)
    if done.returncode != 0 or not path.exists():
        raise RuntimeError(f"hexapod run --record {path.name} failed ({done.returncode}): {done.stderr[-800:]}")


def _mcap_channels(path: Path) -> dict[str, int]:
    try:
        from mcap.reader import make_reader
    except ImportError:
        return {}
    counts: Counter[str] = Counter()
    with path.open("rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] += 1
    return dict(sorted(counts.items()))


def run(seconds: float = 60.0) -> dict[str, Any]:
    """{"seconds": S, "jsonl": {...}, "mcap": {...}} with bytes, robot_s, bytes_per_minute (JSON lines; MCAP's
    messages in all and per channel); {"available": False, "reason": …} without the simulator."""
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:
        return {"available": False, "reason": f"sim not available: {exc}"}
    dt = default_config().timing.dt
    out: dict[str, Any] = {"available": True, "seconds": seconds}
    with tempfile.TemporaryDirectory(prefix="hexapod-record-") as tmp:
        folder = Path(tmp)
        script = arc_script(folder)
        for fmt in ("jsonl", "mcap"):
            path = folder / f"walk.{fmt}"
            _record(path, script, seconds)
            size = path.stat().st_size
            if fmt == "mcap":
                channels = _mcap_channels(path)
                ticks = channels.get("/hexapod/state", 0)
                figures = {"messages": sum(channels.values()), "messages_per_channel": channels}
            else:
                ticks = sum(1 for _ in path.open("rb"))
                figures = {"lines": ticks}
            robot_s = ticks * dt
            out[fmt] = {"bytes": size, "robot_s": robot_s,
                        "bytes_per_minute": size * 60.0 / robot_s if robot_s else float("nan"), **figures}
    return out
