"""ADS1115 16-bit ADC (TI datasheet SBAS444D) reading the pack through a resistor divider.

Registers (16 bits, MSB first): CONVERSION 0x00 (int16), CONFIG 0x01 (OS,
MUX, PGA, MODE, DR, comparator), LO_THRESH 0x02, HI_THRESH 0x03. Address
0x48–0x4B by the ADDR pin. The ADC runs single-shot: each `read()` checks
that the conversion it started last time is done and that CONFIG still
holds what was written (a chip that was reset — by a general-call reset or
a brown-out — reads its power-on 0x8583 and gives no reading this once),
takes the result, then starts the next one. At 10 Hz sampling every
conversion (7.8 ms at 128 SPS) is long done when it is read.
"""

from __future__ import annotations

from hexapod.drivers.registers import PowerReading, RegisterChip, signed16

__all__ = [
    "ADS1115",
    "CONFIG",
    "CONFIG_RESET_VALUE",
    "CONVERSION",
    "FULL_SCALE_VOLTS",
    "HI_THRESH",
    "LO_THRESH",
    "NotReady",
    "config_value",
    "pga_for",
]

# Registers.
CONVERSION = 0x00
CONFIG = 0x01
LO_THRESH = 0x02
HI_THRESH = 0x03

# CONFIG bits.
OS = 0x8000  # write 1: start a single conversion; reads 0 while converting, 1 when idle
MUX_SHIFT = 12  # 100–111: AIN0–AIN3 against GND
MUX_SINGLE_ENDED = 0b100
PGA_SHIFT = 9
MODE_SINGLE_SHOT = 0x0100
DR_SHIFT = 5
DR_128_SPS = 0b100
COMP_QUE_DISABLE = 0b11

CONFIG_RESET_VALUE = 0x8583
"""CONFIG at power-on: idle, AIN0−AIN1, ±2.048 V, single-shot, 128 SPS, comparator off."""

FULL_SCALE_VOLTS = (6.144, 4.096, 2.048, 1.024, 0.512, 0.256)
"""± full scale (V) of PGA settings 0–5 (6 and 7 are ±0.256 V too)."""


def pga_for(max_volts: float) -> int:
    """The PGA setting with the finest resolution whose full scale still covers `max_volts` at the pin."""
    fitting = [pga for pga, fs in enumerate(FULL_SCALE_VOLTS) if fs >= max_volts]
    if not fitting:
        raise ValueError(f"{max_volts:.3f} V at the pin is beyond the ADS1115's widest range (±6.144 V)")
    return fitting[-1]


def config_value(channel: int, pga: int, *, start: bool = True) -> int:
    """CONFIG for a single-shot conversion of AIN`channel` against GND at 128 SPS, comparator off."""
    if not 0 <= channel <= 3:
        raise ValueError(f"ADS1115 channel must be 0–3 (AIN0–AIN3), got {channel!r}")
    return ((OS if start else 0) | (MUX_SINGLE_ENDED | channel) << MUX_SHIFT | pga << PGA_SHIFT | MODE_SINGLE_SHOT
            | DR_128_SPS << DR_SHIFT | COMP_QUE_DISABLE)


class NotReady(RuntimeError):
    """The ADS1115 had no finished conversion of ours (still converting, or it was reset): no reading this time."""


class ADS1115(RegisterChip):
    """The ADS1115 with the pack on input `channel` through a divider of `ratio` (pack V per pin V).

    `max_volts` (V) is the highest pack voltage to be measured; it picks the PGA
    range (a full 3S pack, 13.05 V, over a ratio of 4 is 3.26 V at the pin: ±4.096 V).
    """

    CHIP = "ADS1115"

    def __init__(self, bus, address: int = 0x48, *, channel: int = 0, ratio: float = 1.0, max_volts: float = 13.05,
                 **kwargs) -> None:
        super().__init__(bus, address, **kwargs)
        if not ratio >= 1.0:
            raise ValueError(f"{self.label}: divider ratio must be ≥ 1, got {ratio!r}")
        self.channel = channel
        self.ratio = float(ratio)
        self.pga = pga_for(max_volts / self.ratio)
        self.config = config_value(channel, self.pga)

    @property
    def volts_per_count(self) -> float:
        """Pack V per CONVERSION count: full scale / 32768 × ratio."""
        return FULL_SCALE_VOLTS[self.pga] / 32768 * self.ratio

    def begin(self) -> None:
        """Start the first conversion and check that CONFIG reads back what was written."""
        self.first_contact(CONFIG)
        self.write_register(CONFIG, self.config)
        value = self.read_register(CONFIG)
        if value & ~OS != self.config & ~OS:
            raise self.not_this_chip(f"CONFIG reads back 0x{value:04X}, expected 0x{self.config:04X} (OS aside)")

    def read(self) -> PowerReading:
        """The pack as the last conversion saw it; starts the next. NotReady when there is none of ours."""
        status = self.read_register(CONFIG)
        if status & ~OS != self.config & ~OS or not status & OS:
            self.write_register(CONFIG, self.config)
            what = "still converting" if status & ~OS == self.config & ~OS else \
                f"CONFIG reads 0x{status:04X} instead of 0x{self.config:04X}: the chip was reset; started again"
            raise NotReady(f"{self.label}: {what}")
        raw = signed16(self.read_register(CONVERSION))
        self.write_register(CONFIG, self.config)
        return PowerReading(raw * self.volts_per_count)
