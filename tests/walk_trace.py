"""A 900-tick walk on the PCA9685 emulator: the joints and every byte written, for the golden trace.

`record()` steps the default robot, walking the thesis' tripod exactly
(`THESIS_TRIPOD`), through stand-up, straight walking, arcs both ways, a spin,
a stop mid-step, backwards walking and sitting down, in both integration modes;
`python -m tests.walk_trace [GAIT…]` rewrites tests/data/walk_trace*.npz
(only when the behaviour is meant to change, and say so in the commit).
Health-check reads (MODE1) are left out of the byte record: they are timed by
the health interval, not by the walk.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hexapod.config import default_config_path, load_config
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import THESIS_TRIPOD, Command
from hexapod.robot import Robot

TRACE = Path(__file__).parent / "data" / "walk_trace.npz"
"""The thesis' tripod (`THESIS_TRIPOD`), recorded before the architecture work."""
TRACES = {THESIS_TRIPOD.name: TRACE, "tripod": Path(__file__).parent / "data" / "walk_trace_tripod.npz"}
"""Per gait walked: the thesis' tripod's trace, and the default tripod's (strides centred, quick stops), recorded
when its strides were centred."""
TICKS = 900

SCHEDULE = (  # (first tick, command); requests at SIT_AT
    (0, None),
    (120, Command(80.0)),
    (300, Command(80.0, 500.0)),
    (420, Command(60.0, -300.0)),
    (520, Command.spin(0.4)),
    (600, Command.stop()),
    (640, Command(-70.0, math.inf)),
    (760, Command(120.0, 150.0)),
    (820, Command.stop()),
)
SIT_AT = 840


def record(integration: str, gait: str = THESIS_TRIPOD.name) -> dict[str, np.ndarray]:
    """q (TICKS, 6, 3) rad after each tick, and the written messages: address, register, data bytes, tick.

    gait: "thesis" (the thesis' tripod exactly) or "tripod" (the packaged robot's default).
    """
    config = load_config(default_config_path())
    if gait == THESIS_TRIPOD.name:
        config = config.with_gait(THESIS_TRIPOD)
    bus = FakeBus()
    robot = Robot(config, bus, integration=integration)
    robot.start()
    commands = dict(SCHEDULE)
    command = None
    qs = np.empty((TICKS, 6, 3))
    for k in range(TICKS):
        command = commands.get(k, command)
        if k == SIT_AT:
            robot.sit()
        robot.step(command)
        qs[k] = robot.joint_angles
    return {"q": qs, **written(bus), "state": np.array([robot.state])}


def written(bus: FakeBus, *, skip: tuple[int, ...] = ()) -> dict[str, np.ndarray]:
    """The bus's writes as arrays — address, register (−1: none), length, the data bytes — less those of
    read transactions (the health check's register pointers) and those to the addresses in `skip`."""
    read_seqs = {t.seq for t in bus.transactions if t.read}
    writes = [t for t in bus.transactions if not t.read and t.seq not in read_seqs and t.address not in skip]
    return {
        "address": np.array([t.address for t in writes], dtype=np.int64),
        "register": np.array([-1 if t.register is None else t.register for t in writes], dtype=np.int64),
        "length": np.array([len(t.data) for t in writes], dtype=np.int64),
        "data": np.frombuffer(b"".join(t.data for t in writes), dtype=np.uint8),
    }


def main(gaits: list[str]) -> None:
    for gait in gaits:
        arrays = {}
        for mode in ("jacobian", "exact"):
            for key, value in record(mode, gait).items():
                arrays[f"{mode}_{key}"] = value
        np.savez_compressed(TRACES[gait], **arrays)
        print(f"wrote {TRACES[gait]} ({TRACES[gait].stat().st_size} bytes)")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:] or list(TRACES))
