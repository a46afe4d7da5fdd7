"""INA219 high-side current and voltage monitor (TI datasheet SBOS448G) as the battery sensor.

Registers (16 bits, MSB first): CONFIG 0x00, SHUNT_VOLTAGE 0x01 (signed,
10 µV LSB), BUS_VOLTAGE 0x02 (bits 15:3, 4 mV LSB; bit 1 CNVR, bit 0 OVF),
POWER 0x03, CURRENT 0x04, CALIBRATION 0x05. Addresses 0x40–0x4F by the
A0/A1 straps; 0x40 (both at GND) is the left PCA9685's, so the robot
description refuses it.
"""

from __future__ import annotations

from hexapod.drivers.registers import ShuntMonitor

__all__ = [
    "BUS_VOLTAGE",
    "BUS_VOLTAGE_LSB",
    "CALIBRATION",
    "CONFIG",
    "CONFIG_RESET_VALUE",
    "CONFIG_VALUE",
    "CURRENT",
    "INA219",
    "POWER",
    "SHUNT_FULL_SCALE",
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

# CONFIG bits.
RST = 0x8000
BRNG_32V = 0x2000  # bus voltage range 32 V (0: 16 V)
PG_SHIFT = 11  # shunt PGA: 0 ±40 mV, 1 ±80 mV, 2 ±160 mV, 3 ±320 mV
PG_MASK = 0x1800
PG_320MV = 0x1800
BADC_SHIFT = 7  # bus ADC resolution / averaging
SADC_SHIFT = 3  # shunt ADC resolution / averaging
ADC_MASK = 0xF
ADC_12BIT_8_SAMPLES = 0b1011  # 8 × 12-bit averaged, 4.26 ms
MODE_MASK = 0x7
MODE_SHUNT_BUS_CONTINUOUS = 0b111

CONFIG_RESET_VALUE = 0x399F
"""CONFIG after power-on or RST: 32 V, ±320 mV, 12-bit, shunt and bus continuous."""

CONFIG_VALUE = BRNG_32V | PG_320MV | ADC_12BIT_8_SAMPLES << BADC_SHIFT | ADC_12BIT_8_SAMPLES << SADC_SHIFT \
    | MODE_SHUNT_BUS_CONTINUOUS
"""What `begin` writes: 0x3DDF — 32 V range, ±320 mV, 8 samples averaged on both ADCs, continuous."""

# BUS_VOLTAGE bits.
BUS_VOLTAGE_SHIFT = 3
CNVR = 0x0002  # conversion ready
OVF = 0x0001  # math overflow: current or power out of range

SHUNT_VOLTAGE_LSB = 10e-6
"""V per count of SHUNT_VOLTAGE."""
BUS_VOLTAGE_LSB = 4e-3
"""V per count of BUS_VOLTAGE bits 15:3."""
SHUNT_FULL_SCALE = {0: 4000, 1: 8000, 2: 16000, 3: 32000}
"""SHUNT_VOLTAGE counts at each PGA setting's full scale (±40, 80, 160, 320 mV)."""


class INA219(ShuntMonitor):
    """The INA219 on the pack's positive lead; `shunt_ohms` the module's shunt (0.1 Ω on most breakouts:
    ±3.2 A at ±320 mV). Constructing touches nothing on the bus; `begin()` resets and configures the chip;
    `read()` returns the pack's volts and amps.
    """

    CHIP = "INA219"
    SHUNT_VOLTAGE = SHUNT_VOLTAGE
    BUS_VOLTAGE = BUS_VOLTAGE
    SHUNT_LSB = SHUNT_VOLTAGE_LSB
    BUS_LSB = BUS_VOLTAGE_LSB
    BUS_SHIFT = BUS_VOLTAGE_SHIFT
    SHUNT_FULL_SCALE = SHUNT_FULL_SCALE[3]  # ±320 mV, the range CONFIG_VALUE selects
    OVERFLOW_BIT = OVF

    def __init__(self, bus, address: int = 0x40, shunt_ohms: float = 0.1, **kwargs) -> None:
        super().__init__(bus, address, shunt_ohms, **kwargs)

    def begin(self) -> None:
        """Reset (CONFIG reads back its reset value 0x399F: an INA219), then write CONFIG_VALUE and verify it."""
        self.first_contact(CONFIG)
        self.write_register(CONFIG, RST)
        after_reset = self.read_register(CONFIG)
        if after_reset != CONFIG_RESET_VALUE:
            raise self.not_this_chip(f"CONFIG reads 0x{after_reset:04X} after a reset, expected 0x{CONFIG_RESET_VALUE:04X}")
        self.configure(CONFIG_VALUE)
