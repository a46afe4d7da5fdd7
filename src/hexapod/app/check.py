"""`hexapod check`: validate the robot description, probe the boards and the IMU, read the switches, list the gamepads."""

from __future__ import annotations

import math
import os
import sys
from contextlib import ExitStack
from typing import IO

from hexapod.app.backend import Backend, BusKind, open_backend
from hexapod.app.exitcode import ExitCode
from hexapod.config import ConfigError, RobotConfig, load_config
from hexapod.drivers.contacts import ContactSwitches, Level, Pull
from hexapod.drivers.mpu6050 import MPU6050
from hexapod.pca9685 import PCA9685, HardwareError

__all__ = ["check"]


def check(path: str | os.PathLike, bus: BusKind, *, out: IO[str] | None = None) -> ExitCode:
    """Print what was found (to `out`, default stdout); OK when all is good, HARDWARE when a board, the
    IMU or a switch's pin is missing, CONFIG for a bad description."""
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
        if not _check_imu(config, backend, out):
            status = ExitCode.HARDWARE
        if not _check_switches(config, backend, out):
            status = ExitCode.HARDWARE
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
