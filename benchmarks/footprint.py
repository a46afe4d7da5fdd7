"""Start-up cost and memory of the controller, in a fresh interpreter.

What a Pi owner wants to know besides the tick: how long `import` and
building the Robot take before the first tick, and how much memory the
process holds (peak RSS) once it walks. Measured in a child process so that
nothing the benchmarks imported before (MuJoCo, matplotlib) counts.
"""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

_SNIPPET = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from hexapod.config import load_config
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.robot import Robot
t1 = time.perf_counter()
config = load_config()
robot = Robot(config, FakeBus(record=False))
robot.start()
t2 = time.perf_counter()
stand = 0
while robot.state != "standing":
    robot.step()
    stand += 1
for _ in range(500):
    robot.step(Command(80.0, 500.0))
t3 = time.perf_counter()
scale = 1 if sys.platform == "darwin" else 1024  # ru_maxrss: bytes on macOS, KiB on Linux
print(json.dumps({
    "import_s": t1 - t0,
    "config_and_start_s": t2 - t1,
    "stand_up_ticks": stand,
    "stand_and_500_ticks_s": t3 - t2,
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale / 2**20,
}))
"""


def run() -> dict[str, Any]:
    """Import time, config + Robot + start() time and peak RSS of a fresh interpreter (s, MB)."""
    child = subprocess.run([sys.executable, "-c", _SNIPPET], capture_output=True, text=True, check=False, timeout=120)
    if child.returncode != 0:
        raise RuntimeError(f"footprint benchmark failed:\n{child.stderr}")
    return json.loads(child.stdout)
