"""Does the phone page slow the control loop, even under abuse? `hexapod run` walking the benchmark arc.

Each run is the real daemon in a child process (`hexapod run --bus fake
--input script:… --duration S`, the real-time loop on the wall clock); its
closing loop line gives the tick median / p99 (the work of one tick,
hub.publish included) and the period error median / p99 (how late each tick
started: what the 2 cores' load does to the loop). Variants, in rounds so
that a change in the machine's load hits all alike:

- baseline: no bridge (the pinned baseline of the same run);
- server: `--web 127.0.0.1:0`, nobody connected;
- page: one WebSocket client (the `websockets` package) behaving as the page:
  sticks at 20 Hz, the 10 Hz status read;
- flood: one client sending 1 000 messages a second, 9 in 10 malformed (bad
  JSON, NaN, 1e308, a 500-digit number, a 5 000-character frame, unknown
  keys), the rest valid sticks.

The script's walk takes precedence over the page's sticks, so every variant
walks the same arc. The clients run on the same 2 cores as the daemon here;
on the robot they would be a phone.
"""

from __future__ import annotations

import json
import re
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common import daemon_loop, daemon_rounds, start_daemon

VARIANTS = ("baseline", "server", "page", "flood")
GARBAGE = ("{", "[]", "null", '{"type": "sticks", "speed": NaN, "turn": 0, "spin": 0}',
           '{"type": "sticks", "speed": 1e308, "turn": 0, "spin": 0}',
           '{"type": "sticks", "speed": ' + "9" * 500 + ', "turn": 0, "spin": 0}',
           '{"type": "sticks", "speed": -Infinity, "turn": 0, "spin": 0}', '{"type": "take", "x": 1}', "x" * 5000)
VALID = json.dumps({"type": "sticks", "speed": 0.3, "turn": 0.1, "spin": 0.0})


def _client(url: str, rate: float, garbage: bool, stop: threading.Event, counts: dict[str, Any]) -> None:
    """Send at `rate` messages a second until `stop` (every 10th valid when `garbage`), reading the status."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    sent, started = 0, time.monotonic()
    try:
        with connect(url, max_queue=None) as ws:
            started = time.monotonic()
            while not stop.is_set():
                ws.send(GARBAGE[sent % 10] if garbage and sent % 10 != 9 else VALID)
                sent += 1
                time.sleep(max(0.0, started + sent / rate - time.monotonic()))
                try:
                    while True:
                        message = json.loads(ws.recv(timeout=0))
                        if message.get("type") == "status":
                            counts["dropped"] = message["dropped"]
                            counts["statuses"] = counts.get("statuses", 0) + 1
                except TimeoutError:
                    pass
    except ConnectionClosed:  # the daemon's run ended: it closes every page
        pass
    counts["sent"] = sent
    counts["rate"] = sent / max(time.monotonic() - started, 1e-9)


def _one(variant: str, seconds: float, script: Path) -> dict[str, Any]:
    proc = start_daemon(script, seconds, *(() if variant == "baseline" else ("--web", "127.0.0.1:0")))
    out: list[str] = []
    address = threading.Event()

    def read_out() -> None:
        for line in proc.stdout:
            out.append(line)
            if "phone page is at" in line:
                address.set()

    readers = [threading.Thread(target=read_out, daemon=True),
               threading.Thread(target=lambda: proc.stderr.read(), daemon=True)]
    for reader in readers:
        reader.start()
    counts: dict[str, Any] = {}
    stop = threading.Event()
    client = None
    if variant in ("page", "flood"):
        if not address.wait(60):
            proc.kill()
            raise RuntimeError("hexapod run --web printed no address: " + "".join(out))
        m = re.search(r"http://([^/]+)/\?token=(\S+)", "".join(out))
        url = f"ws://{m.group(1)}/ws?token={m.group(2)}"
        client = threading.Thread(target=_client, args=(url, 1000.0 if variant == "flood" else 20.0,
                                                        variant == "flood", stop, counts), daemon=True)
        client.start()
    proc.wait(timeout=seconds + 120)
    stop.set()
    if client is not None:
        client.join(10)
    readers[0].join(5)
    result: dict[str, Any] | None = daemon_loop("".join(out))
    if proc.returncode != 0 or result is None:
        raise RuntimeError(f"hexapod run ({variant}) failed ({proc.returncode}): {''.join(out)[-500:]}")
    if counts:
        result["client"] = counts
    return result


def run(seconds: float, rounds: int = 3) -> dict[str, Any]:
    """`rounds` rounds of the four variants, `seconds / rounds` s of walking each; medians of the rounds."""
    try:
        import aiohttp  # noqa: F401
        import websockets  # noqa: F401
    except ImportError as exc:
        return {"available": False, "reason": f"{exc.name} is not installed (pip install 'hexapod[web]' websockets)"}
    out = daemon_rounds(VARIANTS, seconds, rounds, _one)
    runs = out["runs"]
    flood = [r["client"] for r in runs["flood"] if "client" in r]
    out["flood_rate"] = float(min(c["rate"] for c in flood)) if flood else float("nan")
    out["flood_dropped_share"] = float(min(c.get("dropped", 0) / c["sent"] for c in flood)) if flood else float("nan")
    return out


if __name__ == "__main__":
    t0 = time.perf_counter()
    print(json.dumps(run(float(sys.argv[1]) if len(sys.argv) > 1 else 30.0), indent=2))
    print(f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
