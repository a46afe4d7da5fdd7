"""Do the bridges slow the control tick? `hexapod run` walking the benchmark arc with Foxglove, the phone page and
ROS 2 all on, each with a client connected, against the same run with none (#20: the tick median grows ≤ 5 %).

Each run is the real daemon in a child process (`hexapod run --bus fake
--input script:… --duration S`, the real-time loop on the wall clock); its
closing loop line gives the tick median / p99 (the wall time of one tick:
`Robot.step`, the record and `hub.publish`, and whatever the bridges'
threads make it wait for the interpreter) and the period error. Variants,
in rounds so that a change in the machine's load hits all alike:

- baseline: no bridge (the pinned baseline of the same run);
- all: `--foxglove 127.0.0.1:0 --web 127.0.0.1:0 --ros tcp/127.0.0.1:PORT`,
  with the official Foxglove client (tests/foxglove_client, npm) subscribed to
  every channel, one phone page (the `websockets` package: sticks at 20 Hz,
  reading the 10 Hz status) and a Zenoh router on loopback (in this process)
  that subscribes to every key the ROS bridge publishes.

The clients and the router run on the same 2 cores as the daemon here; on the
robot they would be a laptop, a phone and the ROS machine.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any

from common import daemon_loop, daemon_rounds, start_daemon
from foxglove_load import CLIENT, FOXGLOVE_ADDRESS, client_counts, start_client
from web_load import _client as page_client

VARIANTS = ("baseline", "all")


class Router:
    """A Zenoh router on a free loopback port that counts every sample published under any key."""

    def __init__(self) -> None:
        import zenoh

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        conf = zenoh.Config()
        conf.insert_json5("mode", '"router"')
        conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{self.port}"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.samples = 0
        self._subscriber = self.session.declare_subscriber("**", self._count)

    def _count(self, _sample: Any) -> None:
        self.samples += 1

    def close(self) -> None:
        self._subscriber.undeclare()
        self.session.close()


def _one(variant: str, seconds: float, script: Path, router: Router) -> dict[str, Any]:
    options = () if variant == "baseline" else ("--foxglove", "127.0.0.1:0", "--web", "127.0.0.1:0",
                                                "--ros", f"tcp/127.0.0.1:{router.port}")
    samples_before = router.samples
    proc = start_daemon(script, seconds, *options)
    out: list[str] = []
    err: list[str] = []
    page, foxglove = threading.Event(), threading.Event()
    port: list[int] = []

    def read_out() -> None:
        for line in proc.stdout:
            out.append(line)
            if "phone page is at" in line:
                page.set()

    def read_err() -> None:
        for line in proc.stderr:
            err.append(line)
            if m := FOXGLOVE_ADDRESS.search(line):
                port.append(int(m.group(1)))
                foxglove.set()

    readers = [threading.Thread(target=read_out, daemon=True), threading.Thread(target=read_err, daemon=True)]
    for reader in readers:
        reader.start()
    client, page_thread, page_counts, stop = None, None, {}, threading.Event()
    if variant == "all":
        if not (foxglove.wait(60) and page.wait(60)):
            proc.kill()
            raise RuntimeError("hexapod run: the bridges did not come up: " + "".join(out + err)[-2000:])
        client = start_client(port[0], seconds)
        m = re.search(r"http://([^/]+)/\?token=(\S+)", "".join(out))
        page_thread = threading.Thread(target=page_client, args=(f"ws://{m.group(1)}/ws?token={m.group(2)}", 20.0,
                                                                 False, stop, page_counts), daemon=True)
        page_thread.start()
    proc.wait(timeout=seconds + 120)
    stop.set()
    for reader in readers:
        reader.join(5)
    result: dict[str, Any] | None = daemon_loop("".join(out))
    if proc.returncode != 0 or result is None:
        raise RuntimeError(f"hexapod run ({variant}) failed ({proc.returncode}): {''.join(out + err)[-1000:]}")
    if variant == "all":
        page_thread.join(10)
        result["foxglove_messages"] = client_counts(client)
        result["page"] = page_counts
        result["ros_samples"] = router.samples - samples_before
    return result


def run(seconds: float, rounds: int = 3) -> dict[str, Any]:
    """`rounds` rounds of both variants, `seconds / rounds` s of walking each; medians of the rounds, and the
    growth of the tick median with all the bridges and their clients."""
    if shutil.which("node") is None or not (CLIENT / "node_modules").is_dir():
        return {"available": False, "reason": "the npm Foxglove client is not installed (make node-client)"}
    try:
        import aiohttp  # noqa: F401
        import foxglove  # noqa: F401
        import rosbags  # noqa: F401
        import websockets  # noqa: F401
        import zenoh  # noqa: F401
    except ImportError as exc:
        return {"available": False, "reason": f"{exc.name} is not installed (pip install 'hexapod[foxglove,web,ros]' "
                                              "websockets)"}
    router = Router()
    try:
        out = daemon_rounds(VARIANTS, seconds, rounds, lambda v, s, script: _one(v, s, script, router))
    finally:
        router.close()
    out["tick_median_growth"] = out["all"]["tick_median_ms"] / out["baseline"]["tick_median_ms"] - 1.0
    out["tick_p99_growth"] = out["all"]["tick_p99_ms"] / out["baseline"]["tick_p99_ms"] - 1.0
    return out


if __name__ == "__main__":
    t0 = time.perf_counter()
    result = run(float(sys.argv[1]) if len(sys.argv) > 1 else 30.0, int(sys.argv[2]) if len(sys.argv) > 2 else 3)
    print(json.dumps({k: v for k, v in result.items() if k != "runs"} | {"runs": {
        k: [{f: r.get(f) for f in ("tick_median_ms", "tick_p99_ms", "ros_samples", "page")} for r in v]
        for k, v in result.get("runs", {}).items()}}, indent=2, default=str))
    print(f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
