"""A register-level INA219 emulator (TI SBOS448G) on the FakeBus, beside the PCA9685 boards.

CONFIG resets to 0x399F (and on a write with RST); the mode bits choose
what converts (see FakeShuntMonitor). SHUNT_VOLTAGE = the shunt drop in
10 µV counts, clipped at the PGA's full scale (±40…320 mV) as the ADC
saturates; BUS_VOLTAGE = IN− to GND in 4 mV counts in bits 15:3 (clipped at
16 or 32 V by BRNG), bit 1 CNVR (set by a conversion, cleared by reading
POWER or writing CONFIG), bit 0 OVF. CURRENT = SHUNT_VOLTAGE · CALIBRATION /
4096 and POWER = CURRENT · bus / 5000 (the datasheet's programming section),
both 0 while CALIBRATION is 0 (its power-on value); CALIBRATION bit 0 is void.
"""

from __future__ import annotations

from hexapod.drivers.ina219 import (
    BRNG_32V,
    BUS_VOLTAGE,
    BUS_VOLTAGE_LSB,
    BUS_VOLTAGE_SHIFT,
    CALIBRATION,
    CNVR,
    CONFIG,
    CONFIG_RESET_VALUE,
    CURRENT,
    OVF,
    PG_MASK,
    PG_SHIFT,
    POWER,
    SHUNT_FULL_SCALE,
    SHUNT_VOLTAGE,
    SHUNT_VOLTAGE_LSB,
)
from hexapod.drivers.registers import signed16
from hexapod.emulators.registers import FakeShuntMonitor, to_register

__all__ = ["FakeINA219"]


class FakeINA219(FakeShuntMonitor):
    """One INA219 with IN+ at the pack and a `shunt_ohms` shunt (the module's resistor) to the load."""

    REGISTERS = (CONFIG, SHUNT_VOLTAGE, BUS_VOLTAGE, POWER, CURRENT, CALIBRATION)
    READ_ONLY = frozenset((SHUNT_VOLTAGE, BUS_VOLTAGE, POWER, CURRENT))

    def __init__(self, address: int = 0x40, shunt_ohms: float = 0.1) -> None:
        super().__init__(address, shunt_ohms)

    def reset(self) -> None:
        self.regs = dict.fromkeys(self.REGISTERS, 0)
        self.regs[CONFIG] = CONFIG_RESET_VALUE
        super().reset()

    def _convert(self, which: int) -> None:
        volts, amps = self.pack()
        config = self.regs[CONFIG]
        if which & 0b001:
            full = SHUNT_FULL_SCALE[(config & PG_MASK) >> PG_SHIFT]
            self.regs[SHUNT_VOLTAGE] = to_register(amps * self.shunt_ohms / SHUNT_VOLTAGE_LSB, -full, full)
        if which & 0b010:
            top = round((32.0 if config & BRNG_32V else 16.0) / BUS_VOLTAGE_LSB)
            counts = to_register((volts - amps * self.shunt_ohms) / BUS_VOLTAGE_LSB, 0, top)
            self.regs[BUS_VOLTAGE] = counts << BUS_VOLTAGE_SHIFT | CNVR
        self._calculate()

    def _calculate(self) -> None:
        cal = self.regs[CALIBRATION]
        current = signed16(self.regs[SHUNT_VOLTAGE]) * cal // 4096 if cal else 0
        power = abs(current) * (self.regs[BUS_VOLTAGE] >> BUS_VOLTAGE_SHIFT) // 5000
        overflow = not -32768 <= current <= 32767 or power > 0xFFFF
        self.regs[CURRENT] = max(-32768, min(32767, current)) & 0xFFFF
        self.regs[POWER] = min(power, 0xFFFF)
        self.regs[BUS_VOLTAGE] = self.regs[BUS_VOLTAGE] & ~OVF | (OVF if overflow else 0)

    def read_register(self, register: int) -> int:
        value = super().read_register(register)
        if register == POWER:
            self.regs[BUS_VOLTAGE] &= ~CNVR
        return value

    def _config_written(self, value: int) -> None:
        super()._config_written(value)
        self.regs[BUS_VOLTAGE] &= ~CNVR

    def write_register(self, register: int, value: int) -> None:
        if register == CALIBRATION:
            self.regs[CALIBRATION] = value & 0xFFFE
            self._calculate()
        else:
            super().write_register(register, value)
