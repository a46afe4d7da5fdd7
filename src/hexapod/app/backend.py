"""What the command line opens: the bus backend (i2c | fake | sim) and the input source."""

from __future__ import annotations

import time
from contextlib import ExitStack
from typing import IO

from hexapod.config import RobotConfig
from hexapod.emulators import Battery, FakeBus, VoltageProfile, attach_power_sensor
from hexapod.gamepad import Gamepad
from hexapod.inputs import INPUT_SPECS, Clock, InputError, InputSource, KeyboardInput, NullInput, ScriptInput
from hexapod.pca9685 import open_i2c_bus
from hexapod.sim import Simulation

__all__ = ["open_bus", "open_input"]


def open_bus(kind: str, config: RobotConfig, stack: ExitStack, *, battery: VoltageProfile | None = None):
    """The bus for `--bus`: "i2c" (smbus2 on /dev/i2c-N), "fake" (the register-level emulator), "sim" (MuJoCo).

    On "fake" and "sim" the [power] sensor is emulated too, reading a pack at [sim] battery_cell_volts per
    cell, or following `battery` (a `--battery FILE` profile: wall-clock time on "fake", simulated on "sim").
    """
    if kind == "i2c":

        bus = open_i2c_bus(config.i2c_bus)  # HardwareError saying what to fix when /dev/i2c-N is missing
        stack.callback(bus.close)
        return bus
    if kind == "fake":
        bus = FakeBus(addresses=[b.address for b in config.boards.values()],
                      oscillator_hz={b.address: b.oscillator_hz for b in config.boards.values()},
                      bus_number=config.i2c_bus)
        s = config.sim
        pack = Battery(battery or VoltageProfile.constant(config.power.cells * s.battery_cell_volts), time.monotonic,
                       resistance=s.battery_resistance)
        pack.load_amps = s.battery_idle_amps
        attach_power_sensor(bus, config.power, pack.reading)
        return bus
    if kind == "sim":
        sim = Simulation(config, battery=battery)
        stack.callback(sim.close)
        return sim.bus
    raise ValueError(f"unknown bus {kind!r}: use i2c, fake or sim")


def open_input(spec: str, config: RobotConfig, *, clock: Clock = time.monotonic,
               stdin: int | IO | None = None) -> InputSource:
    """Build the input source named by ``spec`` (see the module docstring).

    clock: time in s for timeouts and for a script's timeline (the simulation passes
    its simulated time). stdin: the keyboard's terminal (fd or file; default sys.stdin).
    """
    if spec == "gamepad":

        return Gamepad(config, clock=clock)
    if spec == "keyboard":
        return KeyboardInput(config, stdin, clock=clock)
    if spec.startswith("script:"):
        path = spec.removeprefix("script:")
        if not path:
            raise InputError("--input script:FILE needs a file name, e.g. script:examples/tour.toml")
        return ScriptInput(path, config, clock=clock)
    if spec == "none":
        return NullInput()
    raise InputError(f"unknown input {spec!r}; choose one of: {', '.join(INPUT_SPECS)}")
