"""The pack the emulated battery sensors watch: a scripted voltage profile and a battery with internal resistance.

`VoltageProfile` reads a `--battery FILE`: the pack's open-circuit voltage
over time, straight lines between the points (two points at the same time
make a step)::

    description = "a 300 ms sag to 9.5 V"
    [[voltage]]
    at = 0.0          # s since the run started (simulated time with --sim)
    volts = 10.6      # V, the whole pack
    [[voltage]]
    at = 8.0
    volts = 10.6
    [[voltage]]
    at = 8.0
    volts = 9.5
    ...

`Battery` is that voltage (or a constant) minus the sag of its internal
resistance under the current drawn: V = E(t) − R·I. The simulation sets the
current from the servos' torque; `attach_power_sensor` puts the chip
[power] describes on a FakeBus with the battery as its analog side.
"""

from __future__ import annotations

import bisect
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hexapod.config import ConfigError, PowerConfig, read_toml
from hexapod.emulators.ads1115 import FakeADS1115
from hexapod.emulators.ina219 import FakeINA219
from hexapod.emulators.ina226 import FakeINA226

__all__ = ["Battery", "VoltageProfile", "attach_power_sensor", "load_voltage_profile"]

_POINT_KEYS = ("at", "volts", "amps")


@dataclass(frozen=True)
class VoltageProfile:
    """Pack volts (and optionally amps) over time: points (s, V, A), linear in between, held before and after."""

    times: tuple[float, ...]
    volts: tuple[float, ...]
    amps: tuple[float, ...]
    path: str = ""

    @classmethod
    def constant(cls, volts: float, amps: float = 0.0) -> VoltageProfile:
        return cls((0.0,), (float(volts),), (float(amps),))

    def _at(self, values: tuple[float, ...], t: float) -> float:
        times = self.times
        if t <= times[0]:
            return values[0]
        if t >= times[-1]:
            return values[-1]
        k = bisect.bisect_right(times, t)  # times[k-1] ≤ t < times[k]; a step's later point wins at its time
        t0, t1 = times[k - 1], times[k]
        u = (t - t0) / (t1 - t0)
        return values[k - 1] + u * (values[k] - values[k - 1])

    def volts_at(self, t: float) -> float:
        """V at `t` s."""
        return self._at(self.volts, t)

    def amps_at(self, t: float) -> float:
        """A at `t` s (0 unless the file gives amps)."""
        return self._at(self.amps, t)


def load_voltage_profile(path: str | os.PathLike) -> VoltageProfile:
    """Read a `--battery FILE` (see the module docstring); ConfigError naming the file and the key."""
    path = Path(path)
    file = str(path)
    _, data = read_toml(path, "the battery profile")

    def error(key: str, what: str) -> ConfigError:
        return ConfigError(f"{file}: {key}: {what}")

    for key in data:
        if key not in ("voltage", "description"):
            raise error(key, "unknown key; a battery profile has [[voltage]] points (at = s, volts = V) and an "
                        "optional description")
    raw = data.get("voltage")
    if not isinstance(raw, list) or not raw or not all(isinstance(p, dict) for p in raw):
        raise error("voltage", "missing or not an array of tables: add [[voltage]] points with at = s and volts = V")
    times: list[float] = []
    volts: list[float] = []
    amps: list[float] = []
    for index, point in enumerate(raw):
        name = f"voltage[{index}]"
        for key in point:
            if key not in _POINT_KEYS:
                raise error(f"{name}.{key}", f"unknown key; known keys: {', '.join(_POINT_KEYS)}")
        values = {}
        for key in _POINT_KEYS:
            if key not in point:
                if key == "amps":
                    values[key] = 0.0
                    continue
                raise error(f"{name}.{key}", "missing key")
            value = point[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise error(f"{name}.{key}", f"must be a finite number, got {value!r}")
            values[key] = float(value)
        if values["at"] < 0:
            raise error(f"{name}.at", f"must not be negative, got {values['at']}")
        if times and values["at"] < times[-1]:
            raise error(f"{name}.at", f"{values['at']} s is before the previous point's {times[-1]} s")
        if values["volts"] < 0:
            raise error(f"{name}.volts", f"a pack cannot have {values['volts']} V")
        times.append(values["at"])
        volts.append(values["volts"])
        amps.append(values["amps"])
    return VoltageProfile(tuple(times), tuple(volts), tuple(amps), file)


class Battery:
    """A pack: open-circuit volts E(t) from `profile`, internal resistance `resistance` Ω, the current it delivers.

    `clock()` (s) is the time the profile runs on; it starts where the clock is
    when the battery is made. `load_amps` (A) is what the robot draws now (set by
    the simulation from the servo torque); the profile's own amps add to it.
    """

    def __init__(self, profile: VoltageProfile, clock: Callable[[], float], *, resistance: float = 0.0) -> None:
        self.profile = profile
        self.clock = clock
        self.resistance = float(resistance)
        self.load_amps = 0.0
        self.t0 = clock()

    @property
    def elapsed(self) -> float:
        """s since the battery was made, on its clock."""
        return self.clock() - self.t0

    def reading(self) -> tuple[float, float]:
        """(V at the terminals, A drawn) now: V = E(t) − R·I."""
        t = self.elapsed
        amps = self.load_amps + self.profile.amps_at(t)
        return self.profile.volts_at(t) - self.resistance * amps, amps


def attach_power_sensor(bus: Any, power: PowerConfig, source: Callable[[], tuple[float, float]]) -> Any:
    """Put an emulator of the [power] sensor at its address on `bus`, reading the pack from `source`.

    Returns the emulated chip, or None for sensor = "none". The INA's shunt and
    the ADS1115's divider are the ones the description gives.
    """
    if power.sensor == "ina219":
        chip = FakeINA219(power.address, shunt_ohms=power.shunt_ohms)
    elif power.sensor == "ina226":
        chip = FakeINA226(power.address, shunt_ohms=power.shunt_ohms)
    elif power.sensor == "ads1115":
        chip = FakeADS1115(power.address, channel=power.divider.channel, ratio=power.divider.ratio)
    else:
        return None
    chip.source = source
    return bus.attach(chip)
