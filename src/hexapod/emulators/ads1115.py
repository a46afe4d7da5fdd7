"""A register-level ADS1115 emulator (TI SBAS444D) on the FakeBus.

CONFIG resets to 0x8583, LO_THRESH to 0x8000, HI_THRESH to 0x7FFF,
CONVERSION to 0. Writing CONFIG with OS = 1 in single-shot mode converts
the selected input at once (the emulator takes no time: OS reads 1 again
straight away); in continuous mode (MODE = 0) every read of CONVERSION
converts and OS reads 0 (always busy). A conversion is round(V / FS · 32768),
clipped to −32768…32767, with V the MUX's input difference and FS the PGA's
full scale. A general-call reset (0x06 to address 0x00) resets the chip,
as the datasheet's I2C section says. The pins: `inputs[0..3]` (V); the pack, set
with `set_pack` or a `source`, reaches the divider's pin as V / ratio.
"""

from __future__ import annotations

from hexapod.drivers.ads1115 import (
    CONFIG,
    CONFIG_RESET_VALUE,
    CONVERSION,
    FULL_SCALE_VOLTS,
    HI_THRESH,
    LO_THRESH,
    MODE_SINGLE_SHOT,
    MUX_SHIFT,
    OS,
    PGA_SHIFT,
)
from hexapod.emulators.registers import FakeWordChip, to_register

__all__ = ["FakeADS1115"]

_MUX_PAIRS = ((0, 1), (0, 3), (1, 3), (2, 3), (0, None), (1, None), (2, None), (3, None))


class FakeADS1115(FakeWordChip):
    """One ADS1115; the pack reaches input `channel` through a divider of `ratio` (pack V per pin V)."""

    REGISTERS = (CONVERSION, CONFIG, LO_THRESH, HI_THRESH)
    READ_ONLY = frozenset((CONVERSION,))
    GENERAL_CALL_RESET = True

    def __init__(self, address: int = 0x48, *, channel: int = 0, ratio: float = 4.0) -> None:
        self.channel = channel
        self.ratio = float(ratio)
        self.inputs = [0.0, 0.0, 0.0, 0.0]
        """V at AIN0–AIN3 besides the divider's pin."""
        super().__init__(address)

    def reset(self) -> None:
        self.regs = {CONVERSION: 0, CONFIG: CONFIG_RESET_VALUE, LO_THRESH: 0x8000, HI_THRESH: 0x7FFF}
        super().reset()

    def pin_volts(self, pin: int) -> float:
        """V at AINpin now."""
        if pin == self.channel:
            return self.pack()[0] / self.ratio
        return self.inputs[pin]

    def _convert(self) -> None:
        config = self.regs[CONFIG]
        positive, negative = _MUX_PAIRS[config >> MUX_SHIFT & 0b111]
        volts = self.pin_volts(positive) - (self.pin_volts(negative) if negative is not None else 0.0)
        full = FULL_SCALE_VOLTS[min(config >> PGA_SHIFT & 0b111, 5)]
        self.regs[CONVERSION] = to_register(volts / full * 32768, -32768, 32767)

    def read_register(self, register: int) -> int:
        config = self.regs[CONFIG]
        continuous = not config & MODE_SINGLE_SHOT
        if register == CONVERSION and continuous:
            self._convert()
        if register == CONFIG:
            return config & ~OS if continuous else config | OS
        return self.regs[register]

    def write_register(self, register: int, value: int) -> None:
        if register == CONFIG:
            self.regs[CONFIG] = value
            if value & MODE_SINGLE_SHOT and value & OS:
                self._convert()
        else:
            self.regs[register] = value
