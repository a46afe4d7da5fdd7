"""What the battery sensors share: 16-bit registers sent MSB first, one reading type, errors naming the address.

The INA219, INA226 and ADS1115 each have an 8-bit register pointer and 16-bit
registers that go over the wire most significant byte first. SMBus words
are little-endian (the first byte on the wire is the low byte of
`read_word_data`'s result), so every word is byte-swapped both ways here —
the one place that knows it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from hexapod.pca9685 import RETRY_ERRNOS, HardwareError, bus_text, call_with_retries

__all__ = ["PowerReading", "RegisterChip", "ShuntMonitor", "WordBus", "signed16", "swap16"]


class WordBus(Protocol):
    """The SMBus word transfers these chips need (smbus2.SMBus, FakeBus and SimBus have them)."""

    def read_word_data(self, i2c_addr: int, register: int) -> int: ...

    def write_word_data(self, i2c_addr: int, register: int, value: int) -> None: ...


def swap16(word: int) -> int:
    """The other byte order of a 16-bit word (SMBus little-endian ⇄ the chip's MSB first)."""
    return (word & 0xFF) << 8 | (word >> 8) & 0xFF


def signed16(value: int) -> int:
    """A 16-bit register as two's complement (the shunt-voltage and conversion registers)."""
    return value - 0x10000 if value & 0x8000 else value


@dataclass(frozen=True)
class PowerReading:
    """One battery reading.

    volts: V, the pack (for an INA on the high side: the bus voltage at IN− plus the
    shunt's drop, i.e. at IN+). amps: A through the shunt, + = discharging; None
    for a sensor that measures no current. saturated: the current was beyond the
    sensor's range, so `amps` is only a lower bound.
    """

    volts: float
    amps: float | None = None
    saturated: bool = False


class RegisterChip:
    """A chip with 8-bit register pointers and 16-bit MSB-first registers on an smbus2.SMBus-like bus.

    Bus errors of RETRY_ERRNOS are retried `retries` times within the call; a
    persistent one raises HardwareError naming the chip, the address and the bus.
    """

    CHIP = "?"
    ROLE = "battery sensor"

    def __init__(self, bus: WordBus, address: int, *, bus_number: int | None = None, retries: int = 3,
                 retry_delay: float = 0.0005, sleep: Callable[[float], Any] = time.sleep) -> None:
        if isinstance(address, bool) or not isinstance(address, int) or not 0x03 <= address <= 0x77:
            raise ValueError(f"{self.CHIP}: I2C address must be a 7-bit address 0x03…0x77, got {address!r}")
        self.bus = bus
        self.address = address
        self.bus_number = bus_number
        self.retries = retries
        self.retry_delay = retry_delay
        self._sleep = sleep

    def __repr__(self) -> str:
        return f"{type(self).__name__}(address=0x{self.address:02X})"

    @property
    def label(self) -> str:
        """'INA219 battery sensor at 0x44 on I2C bus 1 (/dev/i2c-1)' — for messages."""
        return f"{self.CHIP} {self.ROLE} at 0x{self.address:02X} on {bus_text(self.bus_number)}"

    def error(self, what: str, exc: OSError | None = None, extra: str = "") -> HardwareError:
        detail = f": [Errno {exc.errno}] {exc.strerror or exc}" if exc is not None else ""
        return HardwareError(f"{self.label}: {what}{detail}{extra}", board=self.CHIP, address=self.address,
                             bus_number=self.bus_number, errno=exc.errno if exc is not None else None)

    def _call(self, what: str, fn: Callable[..., Any], args: Sequence[Any]) -> Any:
        try:
            return call_with_retries(fn, args, self.retries, self._sleep, self.retry_delay)[0]
        except OSError as exc:
            raise self.error(what, exc) from exc

    def read_register(self, register: int) -> int:
        """The 16-bit register (unsigned), one SMBus word read."""
        word = self._call(f"reading register 0x{register:02X}", self.bus.read_word_data, (self.address, register))
        return swap16(word)

    def write_register(self, register: int, value: int) -> None:
        """Write a 16-bit register, one SMBus word write (MSB first on the wire)."""
        self._call(f"writing register 0x{register:02X}", self.bus.write_word_data,
                   (self.address, register, swap16(value & 0xFFFF)))

    def first_contact(self, register: int) -> int:
        """Read `register` as the first access: nobody answering is a HardwareError saying what to check."""
        try:
            word = call_with_retries(self.bus.read_word_data, (self.address, register), self.retries, self._sleep,
                                     self.retry_delay)[0]
        except OSError as exc:
            if exc.errno not in RETRY_ERRNOS:
                raise self.error("cannot be reached", exc) from exc
            n = 1 if self.bus_number is None else self.bus_number
            raise self.error("does not answer", exc, (
                "\nLikely causes:\n"
                f"  - wrong address: its address pins (A0/A1 or ADDR) set it; `i2cdetect -y {n}` lists what answers "
                f"(expected 0x{self.address:02X}); set [power] address\n"
                "  - no power to the module's VCC pin (3.3 V from the Pi), or SDA/SCL loose or swapped\n"
                "  - no sensor fitted: set [power] sensor = \"none\"")) from exc
        return swap16(word)

    def not_this_chip(self, what: str) -> HardwareError:
        return self.error(f"{what} — is this really an {self.CHIP}, or does another chip answer at this address?")


class ShuntMonitor(RegisterChip):
    """An INA2xx on the pack's positive lead (IN+ at the pack, IN− at the load), with a `shunt_ohms` shunt.

    Subclasses give the shunt and bus registers' scale: V per count, the bus
    register's shift, the shunt's full-scale counts. The pack is read from
    those two registers alone: they are right even after the chip lost its
    calibration (a brown-out), where CURRENT and POWER read 0.
    """

    SHUNT_VOLTAGE = 0x01
    BUS_VOLTAGE = 0x02
    SHUNT_LSB = 0.0
    BUS_LSB = 0.0
    BUS_SHIFT = 0
    SHUNT_FULL_SCALE = 0x7FFF
    OVERFLOW_BIT = 0  # a bit of the bus register saying the chip's own current/power maths overflowed

    def __init__(self, bus: WordBus, address: int, shunt_ohms: float, **kwargs: Any) -> None:
        super().__init__(bus, address, **kwargs)
        if not shunt_ohms > 0:
            raise ValueError(f"{self.label}: shunt_ohms must be positive, got {shunt_ohms!r}")
        self.shunt_ohms = float(shunt_ohms)

    def configure(self, value: int) -> None:
        """Write CONFIG (register 0x00) and check that it reads back."""
        self.write_register(0x00, value)
        back = self.read_register(0x00)
        if back != value:
            raise self.not_this_chip(f"CONFIG reads back 0x{back:04X}, expected 0x{value:04X}")

    @property
    def max_amps(self) -> float:
        """A at which the shunt voltage reaches the ADC's full scale."""
        return self.SHUNT_FULL_SCALE * self.SHUNT_LSB / self.shunt_ohms

    def read(self) -> PowerReading:
        """The pack now: two word reads (shunt, then bus voltage)."""
        shunt = signed16(self.read_register(self.SHUNT_VOLTAGE))
        bus = self.read_register(self.BUS_VOLTAGE)
        shunt_volts = shunt * self.SHUNT_LSB
        volts = (bus >> self.BUS_SHIFT) * self.BUS_LSB + shunt_volts
        saturated = abs(shunt) >= self.SHUNT_FULL_SCALE or bool(bus & self.OVERFLOW_BIT)
        return PowerReading(volts, shunt_volts / self.shunt_ohms, saturated)
