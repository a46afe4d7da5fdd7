"""`hexapod check`: validate the robot description, probe the boards and the battery sensor, read the Pi's
supply flags, list the gamepads."""

from __future__ import annotations

import time
from contextlib import ExitStack

from hexapod.app.backend import open_bus
from hexapod.config import ConfigError, PowerConfig, find_config, load_config
from hexapod.drivers.ads1115 import NotReady
from hexapod.drivers.pi_supply import read_throttled_file, read_throttled_vcgencmd
from hexapod.drivers.power_sensor import open_power_sensor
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
        status = max(status, _check_battery(config.power, bus, config.i2c_bus))
    _check_pi_supply(config.power.throttled_path)
    try:
        from hexapod.gamepad import list_gamepads

        pads = list_gamepads()
    except Exception as exc:  # SDL missing or broken: a diagnosis, not a crash
        print(f"gamepads: cannot query SDL ({exc})")
    else:
        print(f"gamepads: {len(pads)} found" + "".join(f"\n  {p}" for p in pads))
    return status


def _check_battery(power: PowerConfig, bus, bus_number: int) -> int:
    """Probe and read the [power] sensor; 1 when it does not answer."""
    sensor = open_power_sensor(power, bus, bus_number=bus_number)
    if sensor is None:
        print("battery: no sensor ([power] sensor = \"none\"): the pack is not watched")
        return 0
    try:
        sensor.begin()
        try:
            reading = sensor.read()
        except NotReady:  # the ADS1115's first conversion takes 8 ms
            time.sleep(0.02)
            reading = sensor.read()
    except (HardwareError, NotReady) as exc:
        print(f"battery: {sensor.label}: NOT FOUND\n  {exc}")
        return 1
    v = reading.volts
    if not 0 <= v <= power.pack_max:
        verdict = f"IMPOSSIBLE for {power.cells} cells (0…{power.pack_max:.2f} V): a sensor fault — check the wiring, " \
                  "[power] cells, shunt_ohms or divider"
    elif v < power.pack_critical:
        verdict = f"below critical {power.pack_critical:.2f} V: charge the pack"
    elif v < power.pack_warn:
        verdict = f"below warn {power.pack_warn:.2f} V"
    else:
        verdict = f"ok (warn {power.pack_warn:.2f} V, critical {power.pack_critical:.2f} V, restore {power.pack_restore:.2f} V)"
    amps = "" if reading.amps is None else f", {'≥ ' if reading.saturated else ''}{reading.amps:.2f} A"
    print(f"battery: {sensor.label}: found, {v:.2f} V ({v / power.cells:.2f} V/cell){amps}: {verdict}")
    return 0


def _check_pi_supply(path: str) -> None:
    """The Pi's throttled flags from the kernel's file, else from vcgencmd."""
    try:
        flags = read_throttled_file(path) if path else None
        source = path
    except (OSError, ValueError) as exc:
        print(f"Pi supply: cannot read {path}: {exc}")
        return
    if flags is None:
        flags, source = read_throttled_vcgencmd(), "vcgencmd get_throttled"
    if flags is None:
        print(f"Pi supply: no throttled flags ({path or 'no file configured'} absent, no vcgencmd): "
              "not a Raspberry Pi?")
        return
    advice = " — the Pi's 5 V supply sags: a stronger 5 V regulator (BEC) and thicker, shorter wires" \
        if flags.under_voltage or flags.under_voltage_occurred else ""
    print(f"Pi supply: {flags.describe()} (throttled flags 0x{flags.value:X}, {source}){advice}")
