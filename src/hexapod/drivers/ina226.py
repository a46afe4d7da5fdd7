"""INA226 current and voltage monitor (TI datasheet SBOS547B) as the battery sensor.

Registers (16 bits, MSB first): CONFIG 0x00, SHUNT_VOLTAGE 0x01 (signed,
2.5 µV LSB, ±81.92 mV), BUS_VOLTAGE 0x02 (1.25 mV LSB, up to 36 V),
POWER 0x03, CURRENT 0x04, CALIBRATION 0x05, MASK_ENABLE 0x06, ALERT_LIMIT
0x07, MANUFACTURER_ID 0xFE (reads 0x5449, "TI"), DIE_ID 0xFF (0x2260).
Addresses 0x40–0x4F by the A0/A1 straps.
"""

from __future__ import annotations

from hexapod.drivers.registers import ShuntMonitor

__all__ = [
    "BUS_VOLTAGE",
    "BUS_VOLTAGE_LSB",
    "CONFIG",
    "CONFIG_RESET_VALUE",
    "CONFIG_VALUE",
    "DIE_ID",
    "DIE_ID_VALUE",
    "INA226",
    "MANUFACTURER_ID",
    "MANUFACTURER_ID_VALUE",
    "SHUNT_VOLTAGE",
    "SHUNT_VOLTAGE_LSB",
]

# Registers.
CONFIG = 0x00
SHUNT_VOLTAGE = 0x01
BUS_VOLTAGE = 0x02
POWER = 0x03
CURRENT = 0x04
CALIBRATION = 0x05
MASK_ENABLE = 0x06
ALERT_LIMIT = 0x07
MANUFACTURER_ID = 0xFE
DIE_ID = 0xFF

MANUFACTURER_ID_VALUE = 0x5449  # "TI"
DIE_ID_VALUE = 0x2260

# CONFIG bits.
RST = 0x8000
CONFIG_FIXED = 0x4000  # bits 14:12 read 100
AVG_SHIFT = 9  # averages: 000 1, 001 4, 010 16, 011 64, 100 128, 101 256, 110 512, 111 1024
AVG_16 = 0b010
VBUSCT_SHIFT = 6  # bus conversion time: 100 = 1.1 ms
VSHCT_SHIFT = 3  # shunt conversion time
CT_1100US = 0b100
MODE_SHUNT_BUS_CONTINUOUS = 0b111
AVERAGES = (1, 4, 16, 64, 128, 256, 512, 1024)

CONFIG_RESET_VALUE = 0x4127
"""CONFIG after power-on or RST: 1 average, 1.1 ms conversions, shunt and bus continuous."""

CONFIG_VALUE = CONFIG_FIXED | AVG_16 << AVG_SHIFT | CT_1100US << VBUSCT_SHIFT | CT_1100US << VSHCT_SHIFT \
    | MODE_SHUNT_BUS_CONTINUOUS
"""What `begin` writes: 0x4527 — 16 averages of 1.1 ms conversions (a fresh value every 35 ms), continuous."""

SHUNT_VOLTAGE_LSB = 2.5e-6
"""V per count of SHUNT_VOLTAGE."""
BUS_VOLTAGE_LSB = 1.25e-3
"""V per count of BUS_VOLTAGE."""
SHUNT_FULL_SCALE = 32767
"""SHUNT_VOLTAGE counts at +81.92 mV (−32768 at −81.92 mV)."""


class INA226(ShuntMonitor):
    """The INA226 on the pack's positive lead; `shunt_ohms` its shunt (±8.2 A with 10 mΩ)."""

    CHIP = "INA226"
    SHUNT_VOLTAGE = SHUNT_VOLTAGE
    BUS_VOLTAGE = BUS_VOLTAGE
    SHUNT_LSB = SHUNT_VOLTAGE_LSB
    BUS_LSB = BUS_VOLTAGE_LSB
    SHUNT_FULL_SCALE = SHUNT_FULL_SCALE

    def __init__(self, bus, address: int = 0x40, shunt_ohms: float = 0.01, **kwargs) -> None:
        super().__init__(bus, address, shunt_ohms, **kwargs)

    def begin(self) -> None:
        """Check the IDs (0x5449, 0x2260), reset, write CONFIG_VALUE and verify it."""
        manufacturer = self.first_contact(MANUFACTURER_ID)
        die = self.read_register(DIE_ID)
        if (manufacturer, die) != (MANUFACTURER_ID_VALUE, DIE_ID_VALUE):
            raise self.not_this_chip(f"manufacturer/die ID read 0x{manufacturer:04X}/0x{die:04X}, expected "
                                     f"0x{MANUFACTURER_ID_VALUE:04X}/0x{DIE_ID_VALUE:04X}")
        self.write_register(CONFIG, RST)
        self.configure(CONFIG_VALUE)
