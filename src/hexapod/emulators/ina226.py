"""A register-level INA226 emulator (TI SBOS547B) on the FakeBus.

CONFIG resets to 0x4127 (and on a write with RST; bits 14:12 always read
100); MANUFACTURER_ID reads 0x5449, DIE_ID 0x2260; the mode bits choose what
converts (see FakeShuntMonitor). SHUNT_VOLTAGE: the shunt drop in 2.5 µV
counts, clipped at ±81.92 mV; BUS_VOLTAGE: IN− (VBUS) in 1.25 mV counts,
clipped at 40.96 V. CURRENT = SHUNT_VOLTAGE · CALIBRATION / 2048, POWER =
CURRENT · BUS_VOLTAGE / 20000, 0 while CALIBRATION is 0.
"""

from __future__ import annotations

from hexapod.drivers.ina226 import (
    ALERT_LIMIT,
    BUS_VOLTAGE,
    BUS_VOLTAGE_LSB,
    CALIBRATION,
    CONFIG,
    CONFIG_FIXED,
    CONFIG_RESET_VALUE,
    CURRENT,
    DIE_ID,
    DIE_ID_VALUE,
    MANUFACTURER_ID,
    MANUFACTURER_ID_VALUE,
    MASK_ENABLE,
    POWER,
    SHUNT_FULL_SCALE,
    SHUNT_VOLTAGE,
    SHUNT_VOLTAGE_LSB,
)
from hexapod.drivers.registers import signed16
from hexapod.emulators.registers import FakeShuntMonitor, to_register

__all__ = ["FakeINA226"]


class FakeINA226(FakeShuntMonitor):
    """One INA226 with IN+ at the pack and a `shunt_ohms` shunt to the load."""

    REGISTERS = (CONFIG, SHUNT_VOLTAGE, BUS_VOLTAGE, POWER, CURRENT, CALIBRATION, MASK_ENABLE, ALERT_LIMIT,
                 MANUFACTURER_ID, DIE_ID)
    READ_ONLY = frozenset((SHUNT_VOLTAGE, BUS_VOLTAGE, POWER, CURRENT, MANUFACTURER_ID, DIE_ID))

    def __init__(self, address: int = 0x40, shunt_ohms: float = 0.01) -> None:
        super().__init__(address, shunt_ohms)

    def reset(self) -> None:
        self.regs = dict.fromkeys(self.REGISTERS, 0)
        self.regs.update({CONFIG: CONFIG_RESET_VALUE, MANUFACTURER_ID: MANUFACTURER_ID_VALUE, DIE_ID: DIE_ID_VALUE})
        super().reset()

    def _convert(self, which: int) -> None:
        volts, amps = self.pack()
        if which & 0b001:
            self.regs[SHUNT_VOLTAGE] = to_register(amps * self.shunt_ohms / SHUNT_VOLTAGE_LSB, -SHUNT_FULL_SCALE - 1,
                                                   SHUNT_FULL_SCALE)
        if which & 0b010:
            self.regs[BUS_VOLTAGE] = to_register((volts - amps * self.shunt_ohms) / BUS_VOLTAGE_LSB, 0, 0x7FFF)
        cal = self.regs[CALIBRATION]
        current = signed16(self.regs[SHUNT_VOLTAGE]) * cal // 2048 if cal else 0
        self.regs[CURRENT] = max(-32768, min(32767, current)) & 0xFFFF
        self.regs[POWER] = min(abs(current) * self.regs[BUS_VOLTAGE] // 20000, 0xFFFF)

    def _config_written(self, value: int) -> None:
        super()._config_written(value & 0x0FFF | CONFIG_FIXED)
