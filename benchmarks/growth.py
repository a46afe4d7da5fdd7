"""How the tick's cost grows: per gait and per enabled sensor (thread CPU µs, the emulators' own time subtracted).

Every case is a robot on FakeBus(record=False) walking the benchmark arc,
stood up and settled for two gait periods: the four built-in gaits without
sensors, then the tripod with each sensor alone — the foot switches (gpiozero
MockFactory pins, pressed while a foot is down), the MPU6050 (its emulator,
with noise), the MPU6050 with the levelling, the INA226 battery sensor (read
every 5th tick) — and with all of them. The cases take turns, `chunk` ticks
each, so that a change in the machine's load hits all alike; the time spent
inside the emulators (the FakeBus's entry points, the pins' reads) is
subtracted tick by tick (`tick_cost.EmulatorClock`), as the real chips'
drivers in the kernel would stand in for it. Per case the median and p99 of
the net CPU time per tick, and the growth against the plain tripod (µs).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

from common import ARC, default_config, percentiles, stand_up
from hexapod.config import RobotConfig
from hexapod.emulators import FakeINA226, FakeMPU6050
from hexapod.emulators.pca9685 import FakeBus
from hexapod.robot import Robot
from tick_cost import BUS_METHODS, EmulatorClock

GAITS = ("tripod", "tetrapod", "ripple", "wave")
SENSORS = {"contacts": ("contacts",), "imu": ("imu",), "imu+levelling": ("imu", "levelling"), "power": ("power",),
           "all": ("contacts", "imu", "levelling", "power")}
"""The sensor cases (on the tripod): what each enables."""
POWER_ADDRESS = 0x44


def _configured(gait: str, sensors: tuple[str, ...]) -> RobotConfig:
    c = default_config()
    c = c.replace(gait=dataclasses.replace(c.gait, gait=gait))
    if "contacts" in sensors:
        c = c.replace(contacts=dataclasses.replace(c.contacts, enabled=True))
    if "imu" in sensors or "levelling" in sensors:
        c = c.replace(imu=dataclasses.replace(c.imu, enabled=True))
    if "levelling" in sensors:
        c = c.replace(levelling=dataclasses.replace(c.levelling, enabled=True))
    if "power" in sensors:
        c = c.replace(power=dataclasses.replace(c.power, sensor="ina226", address=POWER_ADDRESS, shunt_ohms=0.002,
                                                throttled_path=""))
    return c


class Case:
    """One robot walking the arc, ready to time `n` more ticks."""

    def __init__(self, gait: str, sensors: tuple[str, ...]) -> None:
        config = _configured(gait, sensors)
        bus = FakeBus(addresses=[b.address for b in config.boards.values()], record=False)
        if config.imu.enabled:
            bus.attach(FakeMPU6050(noise_seed=0))
        if config.power.sensor != "none":
            bus.attach(FakeINA226(POWER_ADDRESS, shunt_ohms=0.002)).set_pack(11.4, 6.0)
        pins = None
        self.press: Callable[[], None] = lambda: None
        self.clock = EmulatorClock()
        if config.contacts.enabled:
            from gpiozero.pins.mock import MockFactory

            pins = MockFactory()
        self.robot = robot = Robot(config, bus, pin_factory=pins)
        if pins is not None:
            leg_pins = [pins.pin(leg.contact_pin) for leg in config.legs]
            nominal = config.start_positions[:, 2] + 1.0

            def press() -> None:  # a switch is pressed while its foot is down (at most 1 mm above nominal)
                down = robot.pose.feet_in_neutral(robot.integrator.feet_for(robot.integrator.q))[:, 2] <= nominal
                for pin, pressed in zip(leg_pins, down.tolist(), strict=True):
                    pin.drive_low() if pressed else pin.drive_high()

            self.press = press
            for pin in leg_pins:
                pin.drive_low()
                self.clock.wrap(pin, "_get_state")
        stand_up(robot, after_tick=self.press)
        for _ in range(2 * round(config.timing.gait_period / config.timing.dt)):
            robot.step(ARC)
            self.press()
        for name in BUS_METHODS:
            self.clock.wrap(bus, name)
        self.net_ns: list[int] = []

    def run(self, n: int) -> None:
        step, press, emulators, cpu = self.robot.step, self.press, self.clock, time.thread_time_ns
        out = self.net_ns
        for _ in range(n):
            emulators.take()
            c0 = cpu()
            step(ARC)
            c1 = cpu()
            out.append(c1 - c0 - emulators.take())
            press()

    def result(self) -> dict[str, Any]:
        r = self.robot
        return {"net_cpu_us": percentiles(self.net_ns, 1e-3), "ticks": len(self.net_ns), "state": str(r.state),
                "faults": r.faults, "executed": r.limited.command.describe()}


def run(ticks: int, chunk: int = 250) -> dict[str, Any]:
    """`ticks` timed ticks per case in turns of `chunk`: {"gaits": {name: …}, "sensors": {name: …}} with each
    case's net CPU µs per tick ("net_cpu_us" percentiles) and "growth_us" (its median less the tripod's)."""
    cases = {("gait", g): Case(g, ()) for g in GAITS}
    for name, sensors in SENSORS.items():
        cases["sensor", name] = Case("tripod", sensors)
    done = 0
    while done < ticks:
        n = min(chunk, ticks - done)
        for case in cases.values():
            case.run(n)
        done += n
    results = {key: case.result() for key, case in cases.items()}
    base = results["gait", "tripod"]["net_cpu_us"]["median"]
    for r in results.values():
        r["growth_us"] = r["net_cpu_us"]["median"] - base
    return {"chunk": chunk, "gaits": {g: results["gait", g] for g in GAITS},
            "sensors": {s: results["sensor", s] for s in SENSORS}}
