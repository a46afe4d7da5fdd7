"""`hexapod check`: validate the robot description, probe the boards, the battery sensor and the IMU, read the
foot switches and the Pi's supply flags, list the gamepads."""

from __future__ import annotations

import math
import os
import sys
import time
from contextlib import ExitStack
from typing import IO

from hexapod.app.backend import Backend, BusKind, open_backend
from hexapod.app.exitcode import ExitCode
from hexapod.config import ConfigError, PowerConfig, RobotConfig, load_config
from hexapod.drivers.ads1115 import NotReady
from hexapod.drivers.contacts import ContactSwitches, Level, Pull
from hexapod.drivers.mpu6050 import MPU6050
from hexapod.drivers.pi_supply import read_throttled_file, read_throttled_vcgencmd
from hexapod.drivers.power_sensor import open_power_sensor
from hexapod.pca9685 import PCA9685, HardwareError, SMBusLike

__all__ = ["check"]


def check(path: str | os.PathLike, bus: BusKind, *, out: IO[str] | None = None) -> ExitCode:
    """Print what was found (to `out`, default stdout); OK when all is good, HARDWARE when a board, the
    battery sensor, the IMU or a switch's pin is missing, CONFIG for a bad description."""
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
        if not _check_battery(config.power, backend.bus, config.i2c_bus, out):
            status = ExitCode.HARDWARE
        if not _check_imu(config, backend, out):
            status = ExitCode.HARDWARE
        if not _check_switches(config, backend, out):
            status = ExitCode.HARDWARE
    _check_pi_supply(config.power.throttled_path, out)
    try:
        from hexapod.gamepad import list_gamepads

        pads = list_gamepads()
    except Exception as exc:  # SDL missing or broken: a diagnosis, not a crash
        print(f"gamepads: cannot query SDL ({exc})", file=out)
    else:
        print(f"gamepads: {len(pads)} found" + "".join(f"\n  {p}" for p in pads), file=out)
    return status


def _check_imu(config: RobotConfig, backend: Backend, out: IO[str]) -> bool:
    """Wake the IMU and print one reading with the tilt its accelerometer sees; False when it is missing."""
    if not config.imu.enabled:
        print("imu: none ([imu] enabled = false)", file=out)
        return True
    imu = MPU6050(backend.bus, config.imu.address, axes=config.imu.axes, bus_number=config.i2c_bus)
    if backend.simulation is not None:
        backend.sleep(0.1)  # the simulated robot is placed a hair above the floor: let it land
    try:
        imu.begin()
        sample = imu.read()
    except HardwareError as exc:
        print(f"imu at 0x{config.imu.address:02X}: NOT FOUND\n  {exc}", file=out)
        return False
    ax, ay, az = sample.accel_g
    roll, pitch = math.atan2(-ax, az), math.atan2(ay, math.hypot(ax, az))
    gx, gy, gz = sample.gyro_dps
    print(f"imu at 0x{config.imu.address:02X}: found (MPU6050); accel ({ax:+.2f}, {ay:+.2f}, {az:+.2f}) g, "
          f"gyro ({gx:+.1f}, {gy:+.1f}, {gz:+.1f}) °/s before calibration, {sample.temperature_c:.1f} °C; "
          f"roll {math.degrees(roll):+.1f}°, pitch {math.degrees(pitch):+.1f}° by the accelerometer", file=out)
    return True


def _check_switches(config: RobotConfig, backend: Backend, out: IO[str]) -> bool:
    """Print each foot-contact switch's pin and state now; False when a pin cannot be opened."""
    if not config.contacts.enabled:
        print("contact switches: none ([contacts] enabled = false)", file=out)
        return True
    c = config.contacts
    try:
        switches = ContactSwitches([leg.contact_pin for leg in config.legs], [leg.name for leg in config.legs],
                                   pull=Pull(c.pull), pressed=Level(c.pressed), pin_factory=backend.pin_factory)
    except HardwareError as exc:
        print(f"contact switches: FAILED\n  {exc}", file=out)
        return False
    try:
        print(f"contact switches (pull {c.pull}, pressed = {c.pressed}):"
              + "".join(f"\n  {line}" for line in switches.describe()), file=out)
    finally:
        switches.close()
    return True


def _check_battery(power: PowerConfig, bus: SMBusLike, bus_number: int, out: IO[str]) -> bool:
    """Probe and read the [power] sensor; False when it does not answer."""
    sensor = open_power_sensor(power, bus, bus_number=bus_number)
    if sensor is None:
        print("battery: no sensor ([power] sensor = \"none\"): the pack is not watched", file=out)
        return True
    try:
        sensor.begin()
        try:
            reading = sensor.read()
        except NotReady:  # the ADS1115's first conversion takes 8 ms
            time.sleep(0.02)
            reading = sensor.read()
    except (HardwareError, NotReady) as exc:
        print(f"battery: {sensor.label}: NOT FOUND\n  {exc}", file=out)
        return False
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
    print(f"battery: {sensor.label}: found, {v:.2f} V ({v / power.cells:.2f} V/cell){amps}: {verdict}", file=out)
    return True


def _check_pi_supply(path: str, out: IO[str]) -> None:
    """The Pi's throttled flags from the kernel's file, else from vcgencmd."""
    try:
        flags = read_throttled_file(path) if path else None
        source = path
    except (OSError, ValueError) as exc:
        print(f"Pi supply: cannot read {path}: {exc}", file=out)
        return
    if flags is None:
        flags, source = read_throttled_vcgencmd(), "vcgencmd get_throttled"
    if flags is None:
        print(f"Pi supply: no throttled flags ({path or 'no file configured'} absent, no vcgencmd): "
              "not a Raspberry Pi?", file=out)
        return
    advice = " — the Pi's 5 V supply sags: a stronger 5 V regulator (BEC) and thicker, shorter wires" \
        if flags.under_voltage or flags.under_voltage_occurred else ""
    print(f"Pi supply: {flags.describe()} (throttled flags 0x{flags.value:X}, {source}){advice}", file=out)
