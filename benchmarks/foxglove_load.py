"""Does a Foxglove client slow the control tick? `hexapod run` walking the benchmark arc, with and without one.

Each run is the real daemon in a child process (`hexapod run --bus fake
--input script:… --duration S`, the real-time loop on the wall clock) and
its closing loop line gives the tick median / p99 (the work of one tick,
hub.publish included) and the period error. Variants, in rounds so that a
change in the machine's load hits all alike:

- baseline: no bridge (the pinned baseline of the same run);
- server: `--foxglove 127.0.0.1:0`, nobody connected;
- client: the same with the official Foxglove client (tests/foxglove_client,
  npm) connected and subscribed to every channel, on this machine.

The client runs on the same 2 cores here; on the robot it would be a laptop.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common import daemon_loop, daemon_rounds, start_daemon

ROOT = Path(__file__).resolve().parents[1]
CLIENT = ROOT / "tests" / "foxglove_client"
VARIANTS = ("baseline", "server", "client")


FOXGLOVE_ADDRESS = re.compile(r"Foxglove: ws://127\.0\.0\.1:(\d+)")
"""The line `hexapod run --foxglove 127.0.0.1:0` logs with the port it got."""


def start_client(port: int, seconds: float) -> subprocess.Popen:
    """The official Foxglove client (tests/foxglove_client, npm) on ws://127.0.0.1:`port`, subscribed to every
    channel, for `seconds` s at most (it ends when the server closes the connection)."""
    return subprocess.Popen(["node", str(CLIENT / "client.mjs"), f"ws://127.0.0.1:{port}",
                             json.dumps({"duration": seconds + 30, "quiet": True})], stdout=subprocess.PIPE, text=True)


def client_counts(client: subprocess.Popen) -> dict[str, int]:
    """Messages per channel the client received, from the summary it prints as it exits."""
    try:
        text = client.communicate(timeout=15)[0]
    except subprocess.TimeoutExpired:
        client.kill()
        text = client.communicate()[0]
    lines = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    summary = [e for e in lines if e["event"] == "summary"]
    return summary[0]["counts"] if summary else {}


def _one(variant: str, seconds: float, script: Path) -> dict[str, Any]:
    proc = start_daemon(script, seconds, *(() if variant == "baseline" else ("--foxglove", "127.0.0.1:0")))
    client: subprocess.Popen | None = None
    err: list[str] = []
    port = threading.Event()
    found: list[int] = []

    def read_err() -> None:
        for line in proc.stderr:
            err.append(line)
            m = FOXGLOVE_ADDRESS.search(line)
            if m:
                found.append(int(m.group(1)))
                port.set()

    threading.Thread(target=read_err, daemon=True).start()
    received = None
    if variant == "client":
        if not port.wait(60):
            proc.kill()
            raise RuntimeError("no Foxglove server came up: " + "".join(err))
        client = start_client(found[0], seconds)
    out, _ = proc.communicate(timeout=seconds + 120)
    if client is not None:
        received = client_counts(client)
    result: dict[str, Any] | None = daemon_loop(out)
    if proc.returncode != 0 or result is None:
        raise RuntimeError(f"hexapod run ({variant}) failed ({proc.returncode}): {out[-500:]} {''.join(err)[-500:]}")
    if received is not None:
        result["client_messages"] = received
    return result


def run(seconds: float, rounds: int = 3) -> dict[str, Any]:
    """`rounds` rounds of the three variants, `seconds / rounds` s of walking each; medians of the rounds."""
    if shutil.which("node") is None or not (CLIENT / "node_modules").is_dir():
        return {"available": False, "reason": "the npm Foxglove client is not installed (make node-client)"}
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return {"available": False, "reason": "foxglove-sdk is not installed (pip install 'hexapod[foxglove]')"}
    out = daemon_rounds(VARIANTS, seconds, rounds, _one)
    runs = out["runs"]
    base = out["baseline"]["tick_median_ms"]
    out["client_tick_median_growth"] = out["client"]["tick_median_ms"] / base - 1.0
    out["server_tick_median_growth"] = out["server"]["tick_median_ms"] / base - 1.0
    tf = [r["client_messages"].get("/tf", 0) / r["ticks"] for r in runs["client"] if "client_messages" in r]
    out["client_tf_per_tick"] = float(min(tf)) if tf else float("nan")
    return out


if __name__ == "__main__":
    t0 = time.perf_counter()
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else 30.0), indent=2))
    print(f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
