"""The bus side that the INA219, INA226 and ADS1115 emulators share: an 8-bit pointer, 16-bit registers MSB first.

A write message sets the pointer with its first byte; two more bytes write
that register (MSB, then LSB). A read returns the register the pointer
selects, MSB first (the pointer does not advance; further bytes repeat it).
A pointer to no register, or a write to a read-only one, is not acknowledged.

Each chip's analog side is the pack it watches: `set_pack(volts, amps)`,
or a `source` callable returning (volts, amps) at every conversion — a
battery model or a scripted profile (see `hexapod.emulators.battery`).
"""

from __future__ import annotations

import errno as errno_codes
import os
from collections.abc import Callable

__all__ = ["FakeShuntMonitor", "FakeWordChip", "to_register"]


def to_register(value: float, lo: int, hi: int) -> int:
    """A conversion result: rounded, clipped to [lo, hi] as an ADC saturates, as an unsigned 16-bit word."""
    counts = max(lo, min(hi, round(value)))
    return counts & 0xFFFF


class FakeWordChip:
    """One emulated chip with 16-bit registers (subclasses define REGISTERS, READ_ONLY, reset and conversions)."""

    REGISTERS: tuple[int, ...] = ()
    READ_ONLY: frozenset[int] = frozenset()
    GENERAL_CALL_RESET = False
    """Whether a general-call reset (0x06 to address 0x00) resets this chip."""

    def __init__(self, address: int) -> None:
        self.address = address
        self.regs: dict[int, int] = {}
        self.pointer = 0
        self.writes: list[tuple[int, int]] = []
        """(register, value) of every register write, in order."""
        self.volts = 0.0
        self.amps = 0.0
        self.source: Callable[[], tuple[float, float]] | None = None
        self.resets = 0
        self.reset()
        self.resets = 0

    def __repr__(self) -> str:
        return f"{type(self).__name__}(0x{self.address:02X})"

    def reset(self) -> None:
        """Power-on state."""
        self.pointer = 0
        self.resets += 1

    def set_pack(self, volts: float, amps: float = 0.0) -> None:
        """The pack this chip watches: `volts` V at its terminals, `amps` A drawn (+ = discharging)."""
        self.volts = float(volts)
        self.amps = float(amps)

    def pack(self) -> tuple[float, float]:
        """(V, A) the chip converts now."""
        return self.source() if self.source is not None else (self.volts, self.amps)

    # -- bus side -------------------------------------------------------------------------------------
    def write(self, data: bytes) -> None:
        if not data:
            return
        register = data[0]
        if register not in self.REGISTERS:
            raise OSError(errno_codes.EREMOTEIO, os.strerror(errno_codes.EREMOTEIO))
        self.pointer = register
        if len(data) >= 3:
            if register in self.READ_ONLY:
                raise OSError(errno_codes.EREMOTEIO, os.strerror(errno_codes.EREMOTEIO))
            value = data[1] << 8 | data[2]
            self.writes.append((register, value))
            self.write_register(register, value)

    def read(self, length: int) -> bytes:
        value = self.read_register(self.pointer)
        word = bytes((value >> 8 & 0xFF, value & 0xFF))
        return (word * (length // 2 + 1))[:length]

    def stop(self) -> bool:
        """The end of a transfer; the outputs of a sensor never change."""
        return False

    # -- registers ------------------------------------------------------------------------------------
    def read_register(self, register: int) -> int:
        return self.regs.get(register, 0)

    def write_register(self, register: int, value: int) -> None:
        self.regs[register] = value


class FakeShuntMonitor(FakeWordChip):
    """What the INA219 and INA226 emulators share: CONFIG with RST and the mode bits, conversions on demand.

    MODE (CONFIG bits 2:0): bit 0 shunt, bit 1 bus, bit 2 continuous. Continuous
    modes convert at every read of a result register; triggered modes once when
    CONFIG is written; power-down and ADC-off hold the last results. Subclasses
    give `_convert(which)` (which = the mode's shunt/bus bits) and the reset values.
    """

    CONFIG = 0x00
    RST = 0x8000
    RESULTS = (0x01, 0x02, 0x03, 0x04)
    """Shunt voltage, bus voltage, power, current."""

    def __init__(self, address: int, shunt_ohms: float) -> None:
        self.shunt_ohms = float(shunt_ohms)
        """Ω, the module's real shunt resistor."""
        super().__init__(address)

    @property
    def mode(self) -> int:
        return self.regs[self.CONFIG] & 0b111

    def _convert(self, which: int) -> None:
        raise NotImplementedError

    def _config_written(self, value: int) -> None:
        self.regs[self.CONFIG] = value

    def read_register(self, register: int) -> int:
        if register in self.RESULTS and self.mode & 0b100:
            self._convert(self.mode)
        return self.regs[register]

    def write_register(self, register: int, value: int) -> None:
        if register != self.CONFIG:
            self.regs[register] = value
            return
        if value & self.RST:
            self.reset()
            return
        self._config_written(value)
        if self.mode and not self.mode & 0b100:  # triggered: one conversion now
            self._convert(self.mode)
