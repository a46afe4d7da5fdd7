"""`hexapod check`: validate the robot description, probe the boards, list the gamepads."""

from __future__ import annotations

from contextlib import ExitStack

from hexapod.app.backend import open_bus
from hexapod.config import ConfigError, find_config, load_config
from hexapod.pca9685 import PCA9685, HardwareError

__all__ = ["check"]


def check(args) -> int:
    """Print what was found; exit status 0 all good, 1 a board missing, 2 a bad description."""
    path = find_config(args.config)
    try:
        config = load_config(path)
    except ConfigError as exc:
        print(f"configuration: FAILED\n  {exc}")
        return 2
    print(f"configuration: OK ({path})")
    print(f"  Δt {config.timing.dt * 1e3:g} ms, T {config.timing.gait_period:g} s, "
          f"{config.timing.integration} integration, commands act every {config.timing.responsiveness}")
    status = 0
    bus_kind = "sim" if getattr(args, "sim", False) else args.bus
    with ExitStack() as stack:
        try:
            bus = open_bus(bus_kind, config, stack)
        except HardwareError as exc:
            print(f"i2c bus {config.i2c_bus}: FAILED\n  {exc}")
            return 1
        for board in config.boards.values():
            chip = PCA9685(bus, board.address, oscillator_hz=board.oscillator_hz, frequency=config.pwm.frequency,
                           name=board.name, bus_number=config.i2c_bus)
            try:
                chip.probe()
            except HardwareError as exc:
                print(f"board '{board.name}' at 0x{board.address:02X}: NOT FOUND\n  {exc}")
                status = 1
                continue
            print(f"board '{board.name}' at 0x{board.address:02X}: found (oscillator {board.oscillator_hz / 1e6:.3f} MHz, "
                  f"prescale {chip.prescale}, actual {chip.actual_frequency:.2f} Hz)")
    try:
        from hexapod.gamepad import list_gamepads

        pads = list_gamepads()
    except Exception as exc:  # SDL missing or broken: a diagnosis, not a crash
        print(f"gamepads: cannot query SDL ({exc})")
    else:
        print(f"gamepads: {len(pads)} found" + "".join(f"\n  {p}" for p in pads))
    return status
