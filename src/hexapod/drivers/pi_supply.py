"""The Raspberry Pi firmware's throttled flags: is the Pi's own 5 V supply sagging?

The firmware keeps a word of flags (`vcgencmd get_throttled` prints it as
``throttled=0x50005``; the kernel's ``/sys/devices/platform/soc/soc:firmware/get_throttled``
holds the same word in hex without the 0x). Bits: 0 under-voltage now, 1 ARM
frequency capped now, 2 throttled now, 3 soft temperature limit now; 16–19
the same "has occurred since boot". Newer kernels mark the sysfs file
deprecated (one kernel warning on first read) and their hwmon driver may clear
the "since boot" bits it has already reported, so treat bit 16 as "recently".
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass

__all__ = [
    "FREQUENCY_CAPPED",
    "SOFT_TEMPERATURE_LIMIT",
    "THROTTLED",
    "THROTTLED_OCCURRED",
    "THROTTLED_SYSFS",
    "UNDER_VOLTAGE",
    "UNDER_VOLTAGE_OCCURRED",
    "ThrottledFlags",
    "read_throttled_file",
    "read_throttled_vcgencmd",
]

THROTTLED_SYSFS = "/sys/devices/platform/soc/soc:firmware/get_throttled"

UNDER_VOLTAGE = 1 << 0
FREQUENCY_CAPPED = 1 << 1
THROTTLED = 1 << 2
SOFT_TEMPERATURE_LIMIT = 1 << 3
UNDER_VOLTAGE_OCCURRED = 1 << 16
FREQUENCY_CAPPED_OCCURRED = 1 << 17
THROTTLED_OCCURRED = 1 << 18
SOFT_TEMPERATURE_LIMIT_OCCURRED = 1 << 19

_TEXT = (
    (UNDER_VOLTAGE, "UNDER-VOLTAGE now"),
    (THROTTLED, "throttled now"),
    (FREQUENCY_CAPPED, "ARM frequency capped now"),
    (SOFT_TEMPERATURE_LIMIT, "soft temperature limit now"),
    (UNDER_VOLTAGE_OCCURRED, "under-voltage since boot"),
    (THROTTLED_OCCURRED, "throttled since boot"),
    (FREQUENCY_CAPPED_OCCURRED, "frequency capped since boot"),
    (SOFT_TEMPERATURE_LIMIT_OCCURRED, "soft temperature limit since boot"),
)


@dataclass(frozen=True)
class ThrottledFlags:
    """The firmware's throttled word, decoded."""

    value: int

    @property
    def under_voltage(self) -> bool:
        """Bit 0: the 5 V supply is below about 4.63 V now."""
        return bool(self.value & UNDER_VOLTAGE)

    @property
    def under_voltage_occurred(self) -> bool:
        """Bit 16."""
        return bool(self.value & UNDER_VOLTAGE_OCCURRED)

    @property
    def throttled(self) -> bool:
        """Bit 2."""
        return bool(self.value & THROTTLED)

    @property
    def throttled_occurred(self) -> bool:
        """Bit 18."""
        return bool(self.value & THROTTLED_OCCURRED)

    @property
    def ok(self) -> bool:
        return self.value == 0

    def describe(self) -> str:
        """'ok', or the flags in words, e.g. 'UNDER-VOLTAGE now, throttled now, under-voltage since boot'."""
        words = [text for bit, text in _TEXT if self.value & bit]
        return ", ".join(words) if words else "ok"

    def short(self) -> str:
        """For the status line: '' when nothing is set now, else 'Pi UNDER-VOLTAGE' / 'Pi throttled'."""
        if self.under_voltage:
            return "Pi UNDER-VOLTAGE"
        if self.throttled:
            return "Pi throttled"
        return ""


def _parse(text: str, where: str) -> ThrottledFlags:
    value = text.strip().removeprefix("throttled=")
    try:
        return ThrottledFlags(int(value, 16))
    except ValueError:
        raise ValueError(f"{where}: expected the throttled flags in hex, got {text.strip()[:40]!r}") from None


def read_throttled_file(path: str) -> ThrottledFlags | None:
    """The flags from the kernel's file (hex), None when there is no such file (not a Raspberry Pi).

    ValueError when the file holds something else; OSError when it cannot be read.
    """
    try:
        with open(path, encoding="ascii") as f:
            text = f.read(64)
    except FileNotFoundError:
        return None
    return _parse(text, path)


def read_throttled_vcgencmd(timeout: float = 2.0) -> ThrottledFlags | None:
    """The flags from `vcgencmd get_throttled`, None when vcgencmd is not installed or fails.

    A subprocess (tens of ms): for `hexapod check`, never for the control loop.
    """
    exe = shutil.which("vcgencmd")
    if exe is None:
        return None
    try:
        result = subprocess.run([exe, "get_throttled"], capture_output=True, text=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if result.returncode != 0 or "throttled=" not in result.stdout:
        return None
    try:
        return _parse(result.stdout, "vcgencmd get_throttled")
    except ValueError:
        return None
