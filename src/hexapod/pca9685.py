"""PCA9685 16-channel PWM controller over any bus with smbus2.SMBus's methods (`SMBusLike`).

Facts from the NXP datasheet (Rev. 4; summarised in HARDWARE.md): registers
MODE1 0x00, MODE2 0x01, LEDn_ON_L/H = 0x06+4n/0x07+4n, LEDn_OFF_L/H =
0x08+4n/0x09+4n, ALL_LED_* 0xFA–0xFD, PRE_SCALE 0xFE; PRE_SCALE is written
only while SLEEP = 1; auto-increment past 0x45 wraps into MODE1.

`PCA9685` keeps two copies of the 16 channels: what was last *commanded* and
what the chip is known to hold (*sent*). A write sends only the span of
channels that differ, as one auto-increment block (`i2c_msg` through
`SMBus.i2c_rdwr`), so with MODE2.OCH = 0 all of them change together at the
STOP. `stage()`/`confirm()` expose the two halves of a write so that a caller
(ServoArray) can put the blocks of several boards into one `i2c_rdwr` call.

Units: counts are PCA9685 ticks of a 4096-tick PWM period; frequencies in Hz;
times in s unless a name says µs.
"""

from __future__ import annotations

import ctypes
import errno
import logging
import numbers
import struct
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol, runtime_checkable

from smbus2 import i2c_msg

from hexapod.model.servo_mapping import COUNTS_PER_PERIOD  # the 12-bit PWM counter

__all__ = [
    "AI",
    "ALLCALL",
    "ALL_LED_OFF_H",
    "ALL_LED_OFF_L",
    "ALL_LED_ON_H",
    "ALL_LED_ON_L",
    "CHANNELS",
    "COUNTS_PER_PERIOD",
    "EXTCLK",
    "FULL_BIT",
    "LAST_LED_REGISTER",
    "LED0_OFF_H",
    "LED0_OFF_L",
    "LED0_ON_H",
    "LED0_ON_L",
    "MODE1",
    "MODE1_POWER_ON",
    "MODE2",
    "MODE2_POWER_ON",
    "OCH",
    "OUTDRV",
    "PCA9685",
    "PRESCALE_POWER_ON",
    "PRE_SCALE",
    "RESTART",
    "RETRY_ERRNOS",
    "SLEEP",
    "SWRST_BYTE",
    "HardwareError",
    "Readback",
    "SMBusLike",
    "actual_frequency",
    "bus_supports_i2c",
    "bus_text",
    "call_with_retries",
    "channel_bytes",
    "channel_counts",
    "led_register",
    "open_i2c_bus",
    "prescale_for",
    "retry_after",
]

log = logging.getLogger("hexapod.pca9685")

# Registers.
MODE1 = 0x00
MODE2 = 0x01
SUBADR1 = 0x02
SUBADR2 = 0x03
SUBADR3 = 0x04
ALLCALLADR = 0x05
LED0_ON_L = 0x06
LED0_ON_H = 0x07
LED0_OFF_L = 0x08
LED0_OFF_H = 0x09
LAST_LED_REGISTER = 0x45  # LED15_OFF_H: a block must never run past it (it would wrap into MODE1)
ALL_LED_ON_L = 0xFA
ALL_LED_ON_H = 0xFB
ALL_LED_OFF_L = 0xFC
ALL_LED_OFF_H = 0xFD
PRE_SCALE = 0xFE
TESTMODE = 0xFF

# MODE1 bits.
RESTART = 0x80
EXTCLK = 0x40
AI = 0x20
SLEEP = 0x10
SUB1 = 0x08
SUB2 = 0x04
SUB3 = 0x02
ALLCALL = 0x01

# MODE2 bits.
INVRT = 0x10
OCH = 0x08  # 0: outputs change at STOP, 1: on ACK
OUTDRV = 0x04  # totem-pole outputs
OUTNE_MASK = 0x03

FULL_BIT = 0x10  # bit 4 of LEDn_ON_H (full ON) and of LEDn_OFF_H (full OFF)

MODE1_POWER_ON = SLEEP | ALLCALL  # 0x11
MODE2_POWER_ON = OUTDRV  # 0x04
PRESCALE_POWER_ON = 0x1E  # 200 Hz at 25 MHz
PRESCALE_MIN = 3  # the chip forces smaller values up to 3
PRESCALE_MAX = 255

CHANNELS = 16
GENERAL_CALL_ADDRESS = 0x00
SWRST_BYTE = 0x06
ALLCALL_ADDRESS = 0x70

OSCILLATOR_SETTLE_S = 500e-6  # after clearing SLEEP, before RESTART / valid PWM

RETRY_ERRNOS = frozenset({errno.EREMOTEIO, errno.EIO, errno.ETIMEDOUT, errno.ENXIO})
"""Bus errors worth retrying: NACK (121), I/O error (5), clock-stretch timeout, no such device."""

_I2C_FUNC_I2C = 0x00000001  # smbus2.I2cFunc.I2C: the adapter can do plain I2C (I2C_RDWR)
_SMBUS_BLOCK_MAX = 32  # smbus2's write/read_i2c_block_data limit (data bytes)
_READING = tuple(f"reading register 0x{register:02X}" for register in range(256))  # what _call names
_FULL_OFF_WORD = FULL_BIT << 8  # OFF_L, OFF_H as one little-endian word: full OFF
_CHANNEL = struct.Struct("<xxH")
"""A channel's four registers: ON_L, ON_H = 0 (pad bytes), then the OFF word little endian."""
_IMAGE = struct.Struct("<" + "xxH" * CHANNELS)
"""The 16 channels' registers LED0_ON_L … LED15_OFF_H (64 bytes: a board's register image)."""
_IMAGE_BITS = 8 * _IMAGE.size
_CHANNEL_OF_BIT = tuple((_IMAGE_BITS - n) // 32 for n in range(_IMAGE_BITS + 1))
"""The channel whose registers hold bit n − 1 of an image read as a big-endian int (n: a bit_length)."""
_UNKNOWN = (1 << _IMAGE_BITS) - 1
"""The held image when the chip's channels are not known: all ones, unlike every channel's registers (ON_H is
always 0), so every channel differs from it."""


@runtime_checkable
class SMBusLike(Protocol):
    """The part of `smbus2.SMBus` this driver uses: what a bus backend must offer.

    `smbus2.SMBus` (the real /dev/i2c-N), `hexapod.emulators.FakeBus` and the
    simulation's `SimBus` all are one. Addresses are 7-bit, registers 8-bit;
    `funcs` is the adapter's I2C_FUNCS bit mask (bit 0: plain I2C messages,
    i.e. `i2c_rdwr`, are supported).
    """

    funcs: int

    def read_byte_data(self, i2c_addr: int, register: int) -> int: ...

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None: ...

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]: ...

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> None: ...

    def i2c_rdwr(self, *i2c_msgs: i2c_msg) -> None: ...

    def close(self) -> None: ...


def led_register(channel: int) -> int:
    """LEDn_ON_L of a channel (0–15): the first of its four registers."""
    return LED0_ON_L + 4 * channel


def channel_bytes(counts: int | None) -> bytes:
    """The four register bytes ON_L, ON_H, OFF_L, OFF_H for a pulse of `counts` ticks from ON = 0.

    None gives full OFF (the output stays low: a servo goes limp). Full ON is
    never produced: a servo needs a pulse, not a constant level.
    """
    if counts is None:
        return bytes((0, 0, 0, FULL_BIT))
    return bytes((0, 0, counts & 0xFF, counts >> 8))


def prescale_for(oscillator_hz: float, frequency: float) -> int:
    """PRE_SCALE = round(osc / (4096·f)) − 1 (datasheet eq. 1); ValueError outside 3…255."""
    if not oscillator_hz > 0 or not frequency > 0:
        raise ValueError(f"oscillator ({oscillator_hz!r} Hz) and frequency ({frequency!r} Hz) must be positive")
    value = round(oscillator_hz / (COUNTS_PER_PERIOD * frequency)) - 1
    if not PRESCALE_MIN <= value <= PRESCALE_MAX:
        raise ValueError(
            f"{frequency} Hz at a {oscillator_hz / 1e6:.3f} MHz oscillator needs PRE_SCALE {value}, outside "
            f"{PRESCALE_MIN}…{PRESCALE_MAX} (about {oscillator_hz / (4096 * 256):.0f}–"
            f"{oscillator_hz / (4096 * 4):.0f} Hz)")
    return value


def actual_frequency(oscillator_hz: float, prescale: int) -> float:
    """The PWM frequency (Hz) a chip with this oscillator really runs at with this PRE_SCALE."""
    return oscillator_hz / (COUNTS_PER_PERIOD * (max(prescale, PRESCALE_MIN) + 1))


class HardwareError(RuntimeError):
    """A PCA9685 that does not answer or misbehaves; the message names board, bus and address."""

    def __init__(self, message: str, *, board: str = "", address: int | None = None,
                 bus_number: int | None = None, errno: int | None = None) -> None:
        super().__init__(message)
        self.board = board
        self.address = address
        self.bus_number = bus_number
        self.errno = errno


def bus_text(bus_number: int | None) -> str:
    """'I2C bus 1 (/dev/i2c-1)', or 'the I2C bus' when the number is not known — for messages."""
    return f"I2C bus {bus_number} (/dev/i2c-{bus_number})" if bus_number is not None else "the I2C bus"


def _no_answer_causes(address: int, bus_number: int | None) -> str:
    n = 1 if bus_number is None else bus_number
    return (
        "Likely causes:\n"
        "  - I2C is not enabled: `sudo raspi-config` → Interface Options → I2C, or `dtparam=i2c_arm=on` in "
        "/boot/firmware/config.txt, then reboot\n"
        f"  - wrong address: the A0–A5 jumpers add 0…63 to 0x40; `i2cdetect -y {n}` lists what answers "
        f"(expected 0x{address:02X})\n"
        "  - no power to the board's VCC pin (the logic supply from the Pi; V+ only feeds the servos)\n"
        "  - SDA/SCL swapped or loose, or no common ground between the Pi and the board"
    )


def open_i2c_bus(bus_number: int) -> SMBusLike:
    """Open /dev/i2c-N as an `smbus2.SMBus`; a missing device or permission problem raises HardwareError."""
    import smbus2  # the real bus only where asked for

    path = f"/dev/i2c-{bus_number}"
    try:
        return smbus2.SMBus(bus_number)
    except FileNotFoundError as exc:
        raise HardwareError(
            f"{path} does not exist: I2C is not enabled or i2c-dev is not loaded. Run `sudo raspi-config` → "
            "Interface Options → I2C (or add `dtparam=i2c_arm=on` to /boot/firmware/config.txt) and reboot; "
            "`sudo modprobe i2c-dev` loads the device files; `ls /dev/i2c-*` shows the buses",
            bus_number=bus_number, errno=exc.errno) from exc
    except PermissionError as exc:
        raise HardwareError(
            f"{path}: permission denied. Add the user to the i2c group (`sudo usermod -aG i2c $USER`, then log "
            "in again) or run the service with SupplementaryGroups=i2c",
            bus_number=bus_number, errno=exc.errno) from exc


def call_with_retries(fn: Callable[..., Any], args: Sequence[Any], retries: int,
                      sleep: Callable[[float], Any], delay: float) -> tuple[Any, int]:
    """Call fn(*args), retrying OSErrors of RETRY_ERRNOS up to `retries` times.

    Returns (result, number of failed attempts). The last OSError propagates
    (any other OSError at once).
    """
    try:
        return fn(*args), 0
    except OSError as exc:
        return retry_after(exc, fn, args, retries, sleep, delay)


def retry_after(exc: OSError, fn: Callable[..., Any], args: Sequence[Any], retries: int,
                sleep: Callable[[float], Any], delay: float) -> tuple[Any, int]:
    """`call_with_retries` once its first attempt failed with `exc` (for a caller that makes that attempt itself)."""
    failures = 0
    while True:
        if exc.errno not in RETRY_ERRNOS or failures >= retries:
            exc.failed_attempts = failures + 1  # type: ignore[attr-defined]
            raise exc
        failures += 1
        if delay > 0:
            sleep(delay)
        try:
            return fn(*args), failures
        except OSError as again:
            exc = again


def _power_of_ten(n: int) -> bool:
    while n >= 10 and n % 10 == 0:
        n //= 10
    return n == 1


def bus_supports_i2c(bus: SMBusLike) -> bool:
    """Whether the bus can carry plain I2C messages (i2c_rdwr); an SMBus-only adapter cannot."""
    return bool(bus.funcs & _I2C_FUNC_I2C)


def channel_counts(registers: Sequence[int]) -> int | None:
    """The high time (counts) of the pulse a channel's four registers ON_L, ON_H, OFF_L, OFF_H give.

    None for full OFF, full ON or a zero-length pulse: nothing a servo reads as a position.
    """
    on_l, on_h, off_l, off_h = registers
    if off_h & FULL_BIT or on_h & FULL_BIT:
        return None
    high = ((off_l | (off_h & 0x0F) << 8) - (on_l | (on_h & 0x0F) << 8)) % COUNTS_PER_PERIOD
    return high if high > 0 else None


@dataclass(frozen=True)
class Readback:
    """What a board holds now, as `PCA9685.read_back()` found it in its registers.

    mode1, mode2, prescale: the registers. expected_prescale: the PRE_SCALE this
    driver's oscillator and frequency give. counts: per channel 0…15 the high
    counts of its pulse (None: full OFF, or not a pulse); the channels are read
    only when the board is `running`, else every entry is None.
    """

    mode1: int
    mode2: int
    prescale: int
    expected_prescale: int
    counts: tuple[int | None, ...] = (None,) * CHANNELS

    @property
    def awake(self) -> bool:
        """The oscillator runs (MODE1.SLEEP clear)."""
        return not self.mode1 & SLEEP

    @property
    def reason(self) -> str:
        """Why the board is not `running` ("" when it is)."""
        if self.mode1 & ~EXTCLK != AI:
            return f"MODE1 0x{self.mode1:02X}: " + ("asleep (just powered on?)" if not self.awake else
                                                     "not initialised by this program")
        if self.mode2 != OUTDRV:
            return f"MODE2 0x{self.mode2:02X}, not 0x{OUTDRV:02X}"
        if self.prescale != self.expected_prescale:
            return f"PRE_SCALE {self.prescale}, this description gives {self.expected_prescale}"
        return ""

    @property
    def running(self) -> bool:
        """Set up as `begin()` sets it (awake, auto-increment, no RESTART pending, totem-pole outputs, the
        expected PRE_SCALE): the channel registers are then the pulses the servos get."""
        return not self.reason


class PCA9685:
    """One PCA9685 board.

    Constructing it touches nothing on the bus; `begin()` initialises the chip
    and `read_back()` reads what it holds. `bus` is any `SMBusLike`. `name` and `bus_number`
    only label error messages. Bus errors of RETRY_ERRNOS are retried up to
    `retries` times within the call (`retry_delay` s apart, via `sleep`); a
    persistent failure raises HardwareError naming the board; `on_suspect` (if
    given) is called whenever a retried error makes the board `suspect`.
    """

    def __init__(self, bus: SMBusLike, address: int, oscillator_hz: float = 25_000_000, frequency: float = 50.0,
                 name: str = "", bus_number: int | None = None, *, retries: int = 3, retry_delay: float = 0.0005,
                 sleep: Callable[[float], Any] = time.sleep, on_suspect: Callable[[], Any] | None = None) -> None:
        if isinstance(address, bool) or not isinstance(address, int) or not 0x03 <= address <= 0x77:
            raise ValueError(f"PCA9685 {name or ''}: I2C address must be a 7-bit address 0x03…0x77, got {address!r}")
        if retries < 0:
            raise ValueError(f"retries must be ≥ 0, got {retries}")
        self.bus = bus
        self.address = address
        self.name = name or f"0x{address:02X}"
        self.bus_number = bus_number
        self.oscillator_hz = float(oscillator_hz)
        self.frequency = float(frequency)
        try:
            self._prescale = prescale_for(self.oscillator_hz, self.frequency)
        except ValueError as exc:
            raise ValueError(f"PCA9685 '{self.name}': {exc}") from None
        self.retries = retries
        self.retry_delay = retry_delay
        self._sleep = sleep
        self._plain_i2c = bus_supports_i2c(bus)
        self._registers = bytearray(_IMAGE.pack(*[_FULL_OFF_WORD] * CHANNELS))
        """The register image of the latest commanded counts (`_IMAGE`; never commanded: full OFF)."""
        self._held = _UNKNOWN
        """The image the chip is known to hold, as int.from_bytes(image) (big endian: LED0_ON_L highest)."""
        self._staged: int | None = None
        """The image of the block staged last (held once it is confirmed)."""
        self._kept_blocks: list[list[tuple[bytearray, i2c_msg, slice] | None]] = [[None] * CHANNELS
                                                                                 for _ in range(CHANNELS)]
        """stage_run's blocks (`_kept_block`) by first and last channel."""
        self._begun = False
        self._asleep = False
        self.suspect = False
        """Set when a bus error had to be retried: the chip may have reset (checked by the next health check)."""
        self.on_suspect = on_suspect
        """Called when this board sets `suspect` itself."""
        self.errors = 0
        """Bus errors that were retried successfully."""
        self.retried_calls = 0
        """Transfers that needed at least one retry."""
        self.recoveries = 0
        """Re-initialisations after the board was found reset."""

    # -- description -----------------------------------------------------------------

    def __repr__(self) -> str:
        return f"PCA9685({self.name!r}, address=0x{self.address:02X}, prescale={self._prescale})"

    @property
    def label(self) -> str:
        """'PCA9685 board 'left' at 0x40 on I2C bus 1 (/dev/i2c-1)' — for messages."""
        return f"PCA9685 board '{self.name}' at 0x{self.address:02X} on {bus_text(self.bus_number)}"

    @property
    def prescale(self) -> int:
        """PRE_SCALE written by begin(), from this board's calibrated oscillator."""
        return self._prescale

    @property
    def actual_frequency(self) -> float:
        """Hz: the frame rate the written prescale really gives with this oscillator (≈ 50.03 for 25 MHz)."""
        return actual_frequency(self.oscillator_hz, self._prescale)

    @property
    def counts_per_us(self) -> float:
        """PWM counts per µs of pulse width (≈ 0.2049 at 25 MHz / 50 Hz: one count ≈ 4.88 µs)."""
        return self.actual_frequency * COUNTS_PER_PERIOD / 1e6

    @property
    def period_us(self) -> float:
        """µs per PWM frame."""
        return 1e6 / self.actual_frequency

    @property
    def commanded(self) -> tuple[int | None, ...]:
        """The 16 channels' latest commanded counts (None = full OFF)."""
        return tuple(None if word == _FULL_OFF_WORD else word for word in _IMAGE.unpack(self._registers))

    @property
    def begun(self) -> bool:
        return self._begun

    @property
    def asleep(self) -> bool:
        return self._asleep

    # -- errors and low-level access ----------------------------------------------------

    def _error(self, what: str, exc: OSError | None = None, extra: str = "") -> HardwareError:
        detail = f": [Errno {exc.errno}] {exc.strerror or exc}" if exc is not None else ""
        attempts = getattr(exc, "failed_attempts", None)
        tries = f" ({attempts} attempt{'s' if attempts != 1 else ''})" if attempts else ""
        return HardwareError(f"{self.label}: {what}{detail}{tries}{extra}", board=self.name, address=self.address,
                             bus_number=self.bus_number, errno=exc.errno if exc is not None else None)

    def _call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        try:
            result, failures = call_with_retries(fn, args, self.retries, self._sleep, self.retry_delay)
        except OSError as exc:
            extra = ("\nUnder servo load errno 121/5 is nearly always power or ground: a servo supply (V+) that "
                     "sags, or no common ground between the Pi and the board."
                     if exc.errno in RETRY_ERRNOS else "")
            raise self._error(what, exc, extra) from exc
        if failures:
            self.errors += failures
            self.suspect = True
            if self.on_suspect is not None:
                self.on_suspect()
            self.retried_calls += 1
            if _power_of_ten(self.retried_calls):  # a NACK storm must not flood the journal: 1st, 10th, 100th …
                log.warning("%s: %s needed %d retr%s (%d retried transfers so far)", self.label, what, failures,
                            "y" if failures == 1 else "ies", self.retried_calls)
        return result

    def _write_register(self, register: int, value: int) -> None:
        self._call(f"writing register 0x{register:02X}", self.bus.write_byte_data, self.address, register, value)

    def _read_register(self, register: int) -> int:
        return self._call(_READING[register], self.bus.read_byte_data, self.address, register)

    def _block_message(self, first: int, last: int) -> i2c_msg:
        """One auto-increment block: the commanded registers of channels first … last, after LEDfirst_ON_L."""
        payload = self._registers[4 * first:4 * last + 4]
        payload.insert(0, led_register(first))
        # i2c_msg.write(address, payload), with one copy fewer
        return i2c_msg(self.address, 0, len(payload), (ctypes.c_char * len(payload)).from_buffer_copy(payload))

    def transfer(self, messages: Sequence[i2c_msg], what: str = "writing the channels") -> None:
        """Send block messages for this board (one i2c_rdwr, or ≤ 32-byte SMBus blocks on an SMBus-only bus)."""
        if self._plain_i2c:
            try:
                self._call(what, self.bus.i2c_rdwr, *messages)
                return
            except HardwareError as exc:
                if exc.errno != errno.EOPNOTSUPP:
                    raise
            log.warning("%s: the I2C adapter refuses I2C_RDWR; using SMBus block writes (32 bytes at most, so "
                        "a board's update takes more than one transaction)", self.label)
            self._plain_i2c = False
        for msg in messages:
            data = bytes(msg)
            register, body = data[0], data[1:]
            step = 4 * (_SMBUS_BLOCK_MAX // 4)  # whole channels only: never split a channel's registers
            for start in range(0, len(body), step):
                self._call(what, self.bus.write_i2c_block_data, self.address, register + start,
                           list(body[start:start + step]))

    # -- initialisation ---------------------------------------------------------------------

    def probe(self) -> int:
        """Check that the board answers, changing nothing: reads and returns MODE1.

        A board that does not answer raises HardwareError naming bus and
        address with the likely causes (as `begin()` does).
        """
        mode1, failures = self._first_contact(self.bus.read_byte_data, (self.address, MODE1))
        self.errors += failures
        return mode1

    def read_back(self) -> Readback:
        """Read MODE1, MODE2, PRE_SCALE and, when the board is running, its 16 channels; nothing is written.

        A board that does not answer raises HardwareError naming bus and
        address with the likely causes (as `probe()` does).
        """
        mode1, failures = self._first_contact(self.bus.read_byte_data, (self.address, MODE1))
        self.errors += failures
        state = Readback(mode1, self._read_register(MODE2), self._read_register(PRE_SCALE), self._prescale)
        if not state.running:
            return state
        registers: list[int] = []
        for first in (0, CHANNELS // 2):  # 2 × 8 channels: an SMBus block holds 32 bytes
            registers += self._call("reading the channels", self.bus.read_i2c_block_data, self.address,
                                    led_register(first), _SMBUS_BLOCK_MAX)
        counts = tuple(channel_counts(registers[4 * ch:4 * ch + 4]) for ch in range(CHANNELS))
        return replace(state, counts=counts)

    def _first_contact(self, fn: Callable[..., Any], args: Sequence[Any]) -> tuple[Any, int]:
        """The first access to a board: a NACK here means nobody is at the address, so say why that may be."""
        try:
            return call_with_retries(fn, args, self.retries, self._sleep, self.retry_delay)
        except OSError as exc:
            if exc.errno in RETRY_ERRNOS:
                raise self._error("does not answer", exc, "\n" + _no_answer_causes(self.address, self.bus_number)) \
                    from exc
            raise self._error("cannot be reached", exc) from exc

    def begin(self, counts: Mapping[int, int | None] | None = None) -> None:
        """Initialise the chip (HARDWARE.md sequence) and verify it by reading back.

        Sleep with auto-increment on and ALLCALL off (MODE1 = 0x30), MODE2 =
        0x04 (totem-pole, outputs change at STOP), PRE_SCALE from this board's
        oscillator, preload all 16 channels with the commanded counts (those in
        `counts`, else the latest commanded; never commanded = full OFF), wake
        (MODE1 = 0x20), wait 500 µs, RESTART if MODE1 says so; then MODE1,
        MODE2 and PRE_SCALE are read back. A board that does not answer raises
        HardwareError listing the likely causes.
        """
        if counts:
            self._merge(counts)
        self._init(wake=True)

    def _init(self, wake: bool) -> None:
        self._first_contact(self.bus.write_byte_data, (self.address, MODE1, SLEEP | AI))
        self._write_register(MODE2, OUTDRV)
        self._write_register(PRE_SCALE, self._prescale)
        self._held = _UNKNOWN
        self.transfer([self._block_message(0, CHANNELS - 1)], "preloading the channels")
        self._held = int.from_bytes(self._registers)
        self._staged = None
        self._begun = True
        self._asleep = True
        if wake:
            self.wake()
        self._verify()

    def _verify(self) -> None:
        mode1 = self._read_register(MODE1)
        expected = AI | (SLEEP if self._asleep else 0)
        if mode1 & ~(EXTCLK | RESTART) != expected or (not self._asleep and mode1 & RESTART):
            raise self._error(f"MODE1 reads back 0x{mode1:02X}, expected 0x{expected:02X}",
                              extra=" — is this really a PCA9685, or does another chip answer at this address?")
        mode2 = self._read_register(MODE2)
        if mode2 != OUTDRV:
            raise self._error(f"MODE2 reads back 0x{mode2:02X}, expected 0x{OUTDRV:02X}")
        prescale = self._read_register(PRE_SCALE)
        if prescale != self._prescale:
            raise self._error(f"PRE_SCALE reads back {prescale}, expected {self._prescale} "
                              f"(written in SLEEP for {self.frequency} Hz at {self.oscillator_hz / 1e6:.3f} MHz)")

    def wake(self) -> None:
        """Clear SLEEP, let the oscillator settle 500 µs, and RESTART the held PWM channels if needed."""
        self._require_begun()
        self._write_register(MODE1, AI)
        self._sleep(OSCILLATOR_SETTLE_S)
        if self._read_register(MODE1) & RESTART:
            self._write_register(MODE1, RESTART | AI)
        self._asleep = False

    def sleep(self) -> None:
        """Stop the oscillator (SLEEP): all outputs stop; the registers keep their values for `wake()`."""
        self._require_begun()
        self._write_register(MODE1, SLEEP | AI)
        self._asleep = True

    # -- channels ------------------------------------------------------------------------

    def _merge(self, counts: Mapping[int, int | None]) -> None:
        registers = self._registers
        for channel, value in counts.items():
            if type(channel) is not int or not 0 <= channel < CHANNELS:  # type(): rejects bool too
                channel = self._checked_channel(channel)
            if value is None:
                value = _FULL_OFF_WORD
            elif type(value) is not int or not 0 <= value < COUNTS_PER_PERIOD:
                value = self._checked_counts(channel, value)
            _CHANNEL.pack_into(registers, 4 * channel, value)

    def _checked_channel(self, channel: Any) -> int:
        if isinstance(channel, bool) or not isinstance(channel, numbers.Integral) or not 0 <= channel < CHANNELS:
            raise ValueError(f"{self.label}: channel must be 0…15, got {channel!r}")
        return int(channel)

    def _checked_counts(self, channel: int, value: Any) -> int:
        if (isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 <= value < COUNTS_PER_PERIOD
                or int(value) != value):
            raise ValueError(f"{self.label}: channel {channel}: counts must be an integer 0…4095 or None "
                             f"(full OFF), got {value!r}")
        return int(value)

    def command(self, counts: Mapping[int, int | None]) -> None:
        """Record new counts without sending them (the next write, or begin(), sends them)."""
        self._merge(counts)

    def stage(self, counts: Mapping[int, int | None]) -> i2c_msg | None:
        """Record new counts ({channel: counts or None = full OFF}) and build the block that sends them.

        Nothing is sent. The block covers the lowest to highest channel that
        differs from what the chip holds (channels in between re-sent with
        their current values), starts at a channel's ON_L and ends at its
        OFF_H, so never runs past 0x45. None when nothing changed. After the
        block went out, call `confirm()`.
        """
        self._merge(counts)
        return self._pending_message()

    def stage_checked(self, channels: Sequence[int], values: Sequence[int]) -> i2c_msg | None:
        """`stage` for counts the caller has already checked (ints 0…4095 on channels 0…15), in channel, value
        pairs: the servo array's per-tick path for servos not wired to consecutive channels."""
        registers = self._registers
        for channel, value in zip(channels, values, strict=True):
            _CHANNEL.pack_into(registers, 4 * channel, value)
        return self._pending_message()

    @staticmethod
    def run_registers(first: int, n: int) -> slice:
        """The registers of channels first … first + n − 1 as a slice of a board's register image (for
        `stage_run`)."""
        return slice(4 * first, 4 * (first + n))

    def stage_run(self, run: slice, registers: bytes | bytearray | memoryview) -> i2c_msg | None:
        """`stage_checked` for the consecutive channels `run` (`run_registers`) given as their register bytes
        (ON_L, ON_H = 0, OFF_L, OFF_H each, as `channel_bytes`; counts already checked): the servo array's tick.

        The block is packed into a buffer this board keeps for that span of channels,
        valid until the next `stage_run`.
        """
        image = self._registers
        image[run] = registers
        bits = int.from_bytes(image)
        changed = bits ^ self._held
        if not changed:
            self._staged = None
            return None
        self._staged = bits
        first = _CHANNEL_OF_BIT[changed.bit_length()]  # the highest bit that differs, and the lowest
        last = _CHANNEL_OF_BIT[(changed & -changed).bit_length()]
        kept = self._kept_blocks[first][last]
        if kept is None:
            kept = self.kept_block(first, last)
        buffer, msg, span = kept
        buffer[1:] = image[span]
        return msg

    def kept_block(self, first: int, last: int) -> tuple[bytearray, i2c_msg, slice]:
        """The block of channels first … last this board keeps (made on first use): a buffer with the register
        byte written (buffer[1:] takes the channels' registers), the message over it, and those registers as a
        slice of the image (`run_registers`)."""
        kept = self._kept_blocks[first][last]
        if kept is None:
            buffer = bytearray(1 + 4 * (last + 1 - first))
            buffer[0] = led_register(first)
            msg = i2c_msg(self.address, 0, len(buffer), (ctypes.c_char * len(buffer)).from_buffer(buffer))
            kept = self._kept_blocks[first][last] = buffer, msg, self.run_registers(first, last + 1 - first)
        return kept

    def sync_run(self, run: slice, registers: bytes | bytearray | memoryview, held: bytes) -> None:
        """The channels `run` (`run_registers`) were staged and sent by the caller (the servo array's tick): they
        are commanded `registers` and the chip holds `held` (register bytes, as `stage_run` takes them)."""
        self._registers[run] = registers
        image = bytearray(self._held.to_bytes(_IMAGE.size))
        image[run] = held
        self._held = int.from_bytes(image)
        self._staged = None

    @property
    def settled(self) -> bool:
        """Nothing staged, and the chip holds every commanded channel."""
        return self._staged is None and self._held == int.from_bytes(self._registers)

    def _pending_message(self) -> i2c_msg | None:
        span = self._pending_span()
        if span is None:
            return None
        return self._block_message(*span)

    def _pending_span(self) -> tuple[int, int] | None:
        """The lowest and highest channel whose commanded registers the chip does not hold (the block to send: it is
        staged); None when it holds them all."""
        bits = int.from_bytes(self._registers)
        changed = bits ^ self._held
        if not changed:
            self._staged = None
            return None
        self._staged = bits
        return _CHANNEL_OF_BIT[changed.bit_length()], _CHANNEL_OF_BIT[(changed & -changed).bit_length()]

    def confirm(self) -> None:
        """The staged block reached the chip: it now holds those counts."""
        if self._staged is not None:
            self._held, self._staged = self._staged, None

    def write_counts(self, counts: Mapping[int, int | None]) -> int:
        """Write {channel: counts (0…4095) or None (full OFF)}; returns the number of channels sent (0 = none)."""
        self._require_begun()
        msg = self.stage(counts)
        if msg is None:
            return 0
        self.transfer([msg])
        self.confirm()
        return (len(msg) - 1) // 4

    def off(self) -> None:
        """Every channel full OFF (ALL_LED_OFF_H bit 4): the servos go limp.

        The chip's PWM registers count as unknown afterwards, so the next
        write re-sends all 16 channels.
        """
        self._require_begun()
        self.transfer([self.off_message()], "switching all outputs off")
        self.confirm_off()

    def off_message(self) -> i2c_msg:
        """The two-byte message ALL_LED_OFF_H = full OFF (for sending several boards' together)."""
        return i2c_msg.write(self.address, bytes((ALL_LED_OFF_H, FULL_BIT)))

    def confirm_off(self) -> None:
        """The off message went out: forget what the channels hold."""
        self._registers[:] = _IMAGE.pack(*[_FULL_OFF_WORD] * CHANNELS)
        self._held = _UNKNOWN
        self._staged = None

    def _require_begun(self) -> None:
        if not self._begun:
            raise RuntimeError(f"{self.label}: call begin() first")

    def health_check(self, before_restore: Callable[[], Any] | None = None) -> bool:
        """Read MODE1 (one 4-byte transaction); True if the chip is as begin() left it.

        A chip that reset itself (brown-out: MODE1 back at its power-on 0x11,
        asleep, outputs off, yet it still ACKs every write) is re-initialised
        with the latest commanded counts (`before_restore` is called first), and
        False is returned.
        """
        if not self._begun:
            return True
        self.suspect = False
        mode1 = self._read_register(MODE1)
        expected = AI | (SLEEP if self._asleep else 0)
        ignore = EXTCLK | (RESTART if self._asleep else 0)
        if mode1 & ~ignore == expected:
            return True
        cause = " (its power-on state: it reset itself, a brown-out?)" if mode1 == MODE1_POWER_ON else ""
        if before_restore is not None:
            before_restore()
        live = sum(c is not None for c in self.commanded)
        log.warning("%s: MODE1 reads 0x%02X instead of 0x%02X%s; re-initialising and restoring %d channel%s",
                    self.label, mode1, expected, cause, live, "" if live == 1 else "s")
        self.recoveries += 1
        self._init(wake=not self._asleep)
        return False
