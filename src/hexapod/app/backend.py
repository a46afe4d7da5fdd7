"""What the command line opens: the bus backend (i2c | fake | sim), the input source and the network bridges.

`open_backend` is the one place a `--bus` choice becomes hardware: it returns
a `Backend` carrying the bus (an `SMBusLike`), the clock the robot runs on, and
the register-level emulator or the MuJoCo simulation behind the bus, if any.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import IO, Any

from hexapod.bridges import Bridge, parse_endpoint
from hexapod.config import RobotConfig
from hexapod.emulators import Battery, FakeBus, FakeMPU6050, VoltageProfile, attach_power_sensor
from hexapod.gamepad import Gamepad
from hexapod.inputs import INPUT_SPECS, Clock, InputError, InputSource, KeyboardInput, NullInput, ScriptInput
from hexapod.pca9685 import SMBusLike, open_i2c_bus
from hexapod.sim import Simulation, Terrain

__all__ = ["Backend", "BusKind", "open_backend", "open_bridges", "open_input"]


class BusKind(StrEnum):
    """`--bus`: the real boards, the built-in register-level emulator, or the MuJoCo simulation."""

    I2C = "i2c"
    FAKE = "fake"
    SIM = "sim"


class _VirtualTime:
    """A clock that moves only when slept on: an emulated robot's moves take no wall-clock time."""

    def __init__(self) -> None:
        self.t = 0.0

    def clock(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += seconds


@dataclass(frozen=True)
class Backend:
    """An opened bus backend.

    bus: where the boards are. clock (s) and sleep: the time the robot runs
    in — the wall clock on real boards, the physics' time with a simulation
    (sleeping advances it), and on the emulator either the wall clock or a
    virtual clock. emulator: the `FakeBus` behind `bus` (the simulation's
    `SimBus` is one), to decode what the servos would get; None on real
    boards. simulation: the MuJoCo model, or None. pin_factory: the gpiozero
    pin factory of the foot-contact switches — None on the robot (gpiozero's
    default, the Pi's GPIO), a `MockFactory` on the emulator (pins idle: no
    switch pressed) and in the simulation (driven by the feet's touch sensors).
    """

    kind: BusKind
    bus: SMBusLike
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep
    emulator: FakeBus | None = None
    simulation: Simulation | None = None
    pin_factory: Any = None

    @classmethod
    def hardware(cls, bus: SMBusLike) -> Backend:
        """Real boards on `bus`, on the wall clock."""
        return cls(BusKind.I2C, bus)

    @classmethod
    def emulated(cls, bus: FakeBus, *, virtual_time: bool = True, pin_factory: Any = None) -> Backend:
        """The emulator `bus`; with `virtual_time` its clock moves only when slept on (moves finish at once)."""
        if not virtual_time:
            return cls(BusKind.FAKE, bus, emulator=bus, pin_factory=pin_factory)
        t = _VirtualTime()
        return cls(BusKind.FAKE, bus, t.clock, t.sleep, emulator=bus, pin_factory=pin_factory)

    @classmethod
    def simulated(cls, simulation: Simulation, *, pin_factory: Any = None) -> Backend:
        """The simulation's boards, in lockstep with its physics (sleeping advances it).

        `pin_factory`: a gpiozero `MockFactory` whose contact pins the simulation drives (see
        `Simulation.connect_contact_pins`), None for a robot without switches.
        """
        return cls(BusKind.SIM, simulation.bus, simulation.clock, simulation.advance, emulator=simulation.bus,
                   simulation=simulation, pin_factory=pin_factory)


def _mock_pins(config: RobotConfig):
    """A gpiozero MockFactory for the contact switches, or None when [contacts] is off."""
    if not config.contacts.enabled:
        return None
    from gpiozero.pins.mock import MockFactory  # only robots with switches need gpiozero's pins

    return MockFactory()



def open_backend(kind: BusKind | str, config: RobotConfig, stack: ExitStack, *, virtual_time: bool = False,
                 battery: VoltageProfile | None = None, terrain: Terrain | None = None) -> Backend:
    """Open the backend for `--bus KIND`; `stack` closes it.

    i2c: smbus2 on /dev/i2c-N (HardwareError saying what to fix when it is
    missing); fake: the register-level emulator, with `virtual_time` on a clock
    that moves only when slept on (the real boards always run on the wall
    clock); sim: the MuJoCo model on `terrain` (default flat), in lockstep with
    its physics, its feet's touch sensors driving the contact pins. On fake and
    sim the [power] sensor is emulated too, reading a pack at [sim]
    battery_cell_volts per cell, or following `battery` (a `--battery FILE`
    profile) on the backend's clock; on fake the IMU too, level and still.
    """
    try:
        kind = BusKind(kind)
    except ValueError:
        raise ValueError(f"unknown bus {kind!r}: use i2c, fake or sim") from None
    if kind is BusKind.I2C:
        bus = open_i2c_bus(config.i2c_bus)
        stack.callback(bus.close)
        return Backend.hardware(bus)
    if kind is BusKind.FAKE:
        fake = FakeBus(addresses=[b.address for b in config.boards.values()],
                       oscillator_hz={b.address: b.oscillator_hz for b in config.boards.values()},
                       bus_number=config.i2c_bus)
        if config.imu.enabled:  # level and still, with a real chip's noise
            fake.attach(FakeMPU6050(config.imu.address, noise_seed=0))
        backend = Backend.emulated(fake, virtual_time=virtual_time, pin_factory=_mock_pins(config))
        s = config.sim
        pack = Battery(battery or VoltageProfile.constant(config.power.cells * s.battery_cell_volts), backend.clock,
                       resistance=s.battery_resistance)
        pack.load_amps = s.battery_idle_amps
        attach_power_sensor(fake, config.power, pack.reading)
        return backend
    sim = Simulation(config, battery=battery, terrain=terrain, record=False)  # bounded memory: what the summary needs
    stack.callback(sim.close)
    pins = _mock_pins(config)
    if pins is not None:
        sim.connect_contact_pins(pins, [leg.contact_pin for leg in config.legs])
    return Backend.simulated(sim, pin_factory=pins)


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


def open_bridges(config: RobotConfig, *, foxglove: str | None = None, record: Path | None = None,
                 ros: str | None = None, web: str | None = None) -> list[Bridge]:
    """The network bridges `hexapod run` was asked for, not started yet (the daemon starts and closes them).

    foxglove: `[HOST:]PORT` of the Foxglove WebSocket server (the host defaults
    to 127.0.0.1); record: a `.mcap` file gets the Foxglove channels (written by
    the Foxglove bridge, with or without a server); ros: the Zenoh endpoint of a
    ROS 2 router (`tcp/HOST:PORT`); web: `[HOST:]PORT` of the phone page.
    Raises BridgeError on an option it cannot use (a bad address).
    """
    # Each bridge's module is imported only when it is asked for (start-up time of `hexapod run`, #20).
    bridges: list[Bridge] = []
    mcap = record if record is not None and record.suffix == ".mcap" else None
    if foxglove is not None or mcap is not None:
        from hexapod.bridges.foxglove import FOXGLOVE_PORT, FoxgloveBridge

        endpoint = parse_endpoint(foxglove, default_port=FOXGLOVE_PORT, option="--foxglove") if foxglove else None
        bridges.append(FoxgloveBridge(config, endpoint, record=mcap))
    if ros is not None:
        from hexapod.bridges.ros import RosBridge

        bridges.append(RosBridge(config, ros))
    if web is not None:
        from hexapod.bridges.web import WebBridge

        bridges.append(WebBridge(config, web))
    return bridges
