"""The battery sensor [power] describes, built on the bus the servo boards share."""

from __future__ import annotations

from typing import Any, Protocol

from hexapod.config import PowerConfig
from hexapod.drivers.ads1115 import ADS1115
from hexapod.drivers.ina219 import INA219
from hexapod.drivers.ina226 import INA226
from hexapod.drivers.registers import PowerReading

__all__ = ["PowerReading", "PowerSensor", "open_power_sensor"]


class PowerSensor(Protocol):
    """What the robot needs of a battery sensor."""

    address: int

    @property
    def label(self) -> str: ...

    def begin(self) -> None:
        """Configure the chip; HardwareError naming the address when it does not answer."""

    def read(self) -> PowerReading:
        """One reading; OSError/HardwareError on a bus error, ads1115.NotReady when there is none this time."""


def open_power_sensor(power: PowerConfig, bus: Any, *, bus_number: int | None = None,
                      retries: int = 3) -> PowerSensor | None:
    """The configured sensor's driver on `bus` (nothing is sent yet), or None for sensor = "none"."""
    if power.sensor == "ina219":
        return INA219(bus, power.address, power.shunt_ohms, bus_number=bus_number, retries=retries)
    if power.sensor == "ina226":
        return INA226(bus, power.address, power.shunt_ohms, bus_number=bus_number, retries=retries)
    if power.sensor == "ads1115":
        return ADS1115(bus, power.address, channel=power.divider.channel, ratio=power.divider.ratio,
                       max_volts=power.pack_max, bus_number=bus_number, retries=retries)
    return None
