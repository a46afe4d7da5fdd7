"""`hexapod check`: validate the robot description, probe the boards, list the gamepads."""

from __future__ import annotations

import os
import sys
from contextlib import ExitStack
from typing import IO

from hexapod.app.backend import BusKind, open_backend
from hexapod.app.exitcode import ExitCode
from hexapod.config import ConfigError, load_config
from hexapod.pca9685 import PCA9685, HardwareError

__all__ = ["check"]


def check(path: str | os.PathLike, bus: BusKind, *, out: IO[str] | None = None) -> ExitCode:
    """Print what was found (to `out`, default stdout); OK when all is good, HARDWARE when a board is
    missing, CONFIG for a bad description."""
    out = out if out is not None else sys.stdout
    try:
        config = load_config(path)
    except ConfigError as exc:
        print(f"configuration: FAILED\n  {exc}", file=out)
        return ExitCode.CONFIG
    print(f"configuration: OK ({path})", file=out)
    print(f"  Δt {config.timing.dt * 1e3:g} ms, T {config.timing.gait_period:g} s, "
          f"{config.timing.integration} integration, commands act every {config.timing.responsiveness}", file=out)
    status = ExitCode.OK
    with ExitStack() as stack:
        try:
            backend = open_backend(bus, config, stack)
        except HardwareError as exc:
            print(f"i2c bus {config.i2c_bus}: FAILED\n  {exc}", file=out)
            return ExitCode.HARDWARE
        for board in config.boards.values():
            chip = PCA9685(backend.bus, board.address, oscillator_hz=board.oscillator_hz,
                           frequency=config.pwm.frequency, name=board.name, bus_number=config.i2c_bus)
            try:
                chip.probe()
            except HardwareError as exc:
                print(f"board '{board.name}' at 0x{board.address:02X}: NOT FOUND\n  {exc}", file=out)
                status = ExitCode.HARDWARE
                continue
            print(f"board '{board.name}' at 0x{board.address:02X}: found (oscillator {board.oscillator_hz / 1e6:.3f} MHz, "
                  f"prescale {chip.prescale}, actual {chip.actual_frequency:.2f} Hz)", file=out)
    try:
        from hexapod.gamepad import list_gamepads

        pads = list_gamepads()
    except Exception as exc:  # SDL missing or broken: a diagnosis, not a crash
        print(f"gamepads: cannot query SDL ({exc})", file=out)
    else:
        print(f"gamepads: {len(pads)} found" + "".join(f"\n  {p}" for p in pads), file=out)
    return status
