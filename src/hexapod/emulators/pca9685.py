"""A register-level PCA9685 emulator behind smbus2.SMBus's interface (like gpiozero's mock pins).

`FakeBus` answers the SMBus methods and `i2c_rdwr` (with real `smbus2.i2c_msg`
objects) over emulated PCA9685 chips with the datasheet's semantics:

- auto-increment (MODE1.AI) on or off; past LED15_OFF_H (0x45) and past
  PRE_SCALE (0xFE) the register pointer wraps to MODE1 (0x00); reserved
  registers (0x46–0xF9) are not acknowledged;
- PRE_SCALE is written only while SLEEP = 1 (silently ignored otherwise; the
  chip forces values below 3 up to 3); the PWM frequency follows the chip's
  own oscillator and the written prescale: osc / (4096·(prescale + 1));
- ALL_LED_* load every channel's register (and read back zero); bit 4 of
  LEDn_ON_H is full ON, bit 4 of LEDn_OFF_H full OFF, and full OFF wins;
- outputs latch at the STOP (every register of a transfer takes effect
  together when it ends; `i2c_rdwr` is one transfer with one STOP) when
  MODE2.OCH = 0, or per channel once all four of its registers were written
  when OCH = 1;
- RESTART: setting SLEEP while channels run sets MODE1 bit 7 and holds the
  outputs; writing 1 to it once awake resumes them; writing PWM registers
  (then STOP) or a software reset also clears it;
- software reset: a general call (address 0x00) with byte 0x06 puts every
  chip back to its power-on state (MODE1 0x11, MODE2 0x04, PRE_SCALE 0x1E,
  every output full OFF); chips answer the ALLCALL address 0x70 while their
  MODE1.ALLCALL bit is set.

Absent addresses raise OSError(121), as a real adapter does on a NACK. Fault
injection: random NACKs (`nack_probability`, seeded), `fail_next()`, and
`brownout()` (a chip back in its power-on state that still ACKs). Every
message is recorded with its bytes (`transactions`), and `decode_*` turn the
latched outputs of a whole robot back into pulse widths, servo angles and
joint angles. Subclasses (the simulator) override `outputs_latched()`.
"""

from __future__ import annotations

import ctypes
import errno as errno_codes
import os
import random
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import DTypeLike, NDArray
from smbus2 import i2c_msg

from hexapod.config import RobotConfig
from hexapod.model.servo_mapping import pulse_us_to_servo_degrees, servo_degrees_to_joint
from hexapod.pca9685 import (
    AI,
    ALL_LED_OFF_H,
    ALL_LED_ON_L,
    ALLCALL,
    ALLCALL_ADDRESS,
    ALLCALLADR,
    CHANNELS,
    COUNTS_PER_PERIOD,
    EXTCLK,
    FULL_BIT,
    GENERAL_CALL_ADDRESS,
    LAST_LED_REGISTER,
    LED0_ON_L,
    MODE1,
    MODE1_POWER_ON,
    MODE2,
    MODE2_POWER_ON,
    OCH,
    PRE_SCALE,
    PRESCALE_MIN,
    PRESCALE_POWER_ON,
    RESTART,
    SLEEP,
    SUBADR1,
    SUBADR2,
    SUBADR3,
    SWRST_BYTE,
    TESTMODE,
)

__all__ = ["EmulatedDevice", "FakeBus", "FakePCA9685", "Transaction"]

_I2C_M_RD = 0x0001
_SMBUS_BLOCK_MAX = 32
_FUNCS_I2C = 0x00000001
_FUNCS_SMBUS_EMUL = 0x0EFF0008  # what an I2C adapter with the kernel's SMBus emulation reports
_LED_END = LAST_LED_REGISTER + 1
_PWM_BYTES = _LED_END - LED0_ON_L  # 64


class EmulatedDevice(Protocol):
    """What `FakeBus` needs of a chip on it: the bus side of a register-pointer I2C device."""

    address: int
    pointer: int

    def write(self, data: bytes) -> None:
        """One write message (register pointer, then data); OSError to NACK."""

    def read(self, length: int) -> bytes:
        """`length` bytes from the register pointer."""

    def stop(self) -> bool:
        """The STOP ending a transfer; True when the chip's outputs may have changed."""

    def reset(self) -> None:
        """The power-on state (a general-call software reset)."""


def _nack(code: int = errno_codes.EREMOTEIO) -> OSError:
    return OSError(code, os.strerror(code))


@dataclass(frozen=True, slots=True)
class Transaction:
    """One I2C message as it went over the wire.

    seq numbers the transfers: messages with the same seq shared one STOP (an
    `i2c_rdwr` call, or an SMBus read's register write + repeated-START read).
    register is the first byte of a write (the PCA9685's control register) or,
    for a read, the register pointer it started from; data are the bytes after
    it (written) or the bytes returned (read). wire_bytes counts the address
    byte plus every byte after it. error is the errno of a message that was not
    acknowledged (then only the address byte counts).
    """

    seq: int
    kind: str
    address: int
    read: bool
    register: int | None
    data: bytes
    wire_bytes: int
    error: int | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


class FakePCA9685:
    """One emulated chip: its 256-byte register file and its latched outputs."""

    def __init__(self, address: int, oscillator_hz: float = 25e6) -> None:
        self.address = address
        self.oscillator_hz = float(oscillator_hz)
        self.regs = bytearray(256)
        self.latched = bytearray(_PWM_BYTES)
        """LED0_ON_L…LED15_OFF_H as the outputs currently use them."""
        self.pointer = 0
        self.resets = 0
        self._pwm_written = False
        self._och_masks = [0] * CHANNELS
        self._changed = False
        self.reset()
        self.resets = 0

    def __repr__(self) -> str:
        return f"FakePCA9685(0x{self.address:02X}, MODE1=0x{self.mode1:02X}, PRE_SCALE={self.prescale})"

    def reset(self) -> None:
        """Power-on state (also a software reset or a brown-out)."""
        regs = self.regs
        regs[:] = bytes(256)
        regs[MODE1] = MODE1_POWER_ON
        regs[MODE2] = MODE2_POWER_ON
        regs[SUBADR1], regs[SUBADR2], regs[SUBADR3], regs[ALLCALLADR] = 0xE2, 0xE4, 0xE8, 0xE0
        for channel in range(CHANNELS):
            regs[LED0_ON_L + 4 * channel + 3] = FULL_BIT
        regs[PRE_SCALE] = PRESCALE_POWER_ON
        self.latched[:] = regs[LED0_ON_L:_LED_END]
        self.pointer = 0
        self._pwm_written = False
        self._och_masks = [0] * CHANNELS
        self._changed = True
        self.resets += 1

    # -- state, decoded ---------------------------------------------------------------------

    @property
    def mode1(self) -> int:
        return self.regs[MODE1]

    @property
    def mode2(self) -> int:
        return self.regs[MODE2]

    @property
    def prescale(self) -> int:
        return self.regs[PRE_SCALE]

    @property
    def sleeping(self) -> bool:
        return bool(self.regs[MODE1] & SLEEP)

    @property
    def restart_pending(self) -> bool:
        return bool(self.regs[MODE1] & RESTART)

    @property
    def auto_increment(self) -> bool:
        return bool(self.regs[MODE1] & AI)

    @property
    def frequency(self) -> float:
        """Hz: this chip's real PWM frame rate, from its own oscillator and its PRE_SCALE register."""
        return self.oscillator_hz / (COUNTS_PER_PERIOD * (self.regs[PRE_SCALE] + 1))

    @property
    def output_enabled(self) -> bool:
        """Whether the PWM runs: awake and not held for a RESTART."""
        return not self.regs[MODE1] & (SLEEP | RESTART)

    def register(self, register: int) -> int:
        """What reading `register` returns (no side effects; ALL_LED_* read zero)."""
        return 0 if ALL_LED_ON_L <= register <= ALL_LED_OFF_H else self.regs[register]

    def channel_counts(self, channel: int) -> tuple[int, int]:
        """(ON, OFF) 12-bit counts the output of `channel` uses now (latched)."""
        b = 4 * channel
        lat = self.latched
        return lat[b] | (lat[b + 1] & 0x0F) << 8, lat[b + 2] | (lat[b + 3] & 0x0F) << 8

    def full_on(self, channel: int) -> bool:
        return bool(self.latched[4 * channel + 1] & FULL_BIT) and not self.full_off(channel)

    def full_off(self, channel: int) -> bool:
        return bool(self.latched[4 * channel + 3] & FULL_BIT)

    def high_counts(self, channel: int) -> int | None:
        """Counts per frame the output is high: None when full OFF, 4096 when full ON."""
        if self.full_off(channel):
            return None
        if self.full_on(channel):
            return COUNTS_PER_PERIOD
        on, off = self.channel_counts(channel)
        return (off - on) % COUNTS_PER_PERIOD

    def pulse_us(self, channel: int) -> float | None:
        """µs the output is high per frame; None when full OFF, asleep or held for RESTART."""
        if not self.output_enabled:
            return None
        counts = self.high_counts(channel)
        if counts is None:
            return None
        return counts * 1e6 / (self.frequency * COUNTS_PER_PERIOD)

    # -- bus side ---------------------------------------------------------------------------

    def write(self, data: bytes) -> None:
        """One write message: control register, then data bytes. Raises OSError(121) on a reserved register."""
        if not data:
            return
        start = data[0]
        if _LED_END <= start < ALL_LED_ON_L:
            raise _nack()
        regs = self.regs
        n = len(data) - 1
        if (n and start >= LED0_ON_L and start + n <= _LED_END and regs[MODE1] & AI
                and not regs[MODE2] & OCH):
            # The common case, a channel block with auto-increment: no side effects but the latch at STOP.
            regs[start:start + n] = data[1:]
            self.pointer = 0 if start + n == _LED_END else start + n
            self._pwm_written = True
            return
        pointer = start
        for value in data[1:]:
            self._write_register(pointer, value)
            if regs[MODE1] & AI:
                pointer = 0 if pointer == LAST_LED_REGISTER or pointer >= PRE_SCALE else pointer + 1
        self.pointer = pointer

    def read(self, length: int) -> bytes:
        """Read `length` bytes from the register pointer (auto-incrementing when AI is set)."""
        out = bytearray(length)
        pointer = self.pointer
        ai = self.regs[MODE1] & AI
        for i in range(length):
            out[i] = self.register(pointer)
            if ai:
                pointer = 0 if pointer == LAST_LED_REGISTER or pointer >= PRE_SCALE else pointer + 1
        self.pointer = pointer
        return bytes(out)

    def _any_channel_running(self) -> bool:
        return any(not self.latched[4 * ch + 3] & FULL_BIT for ch in range(CHANNELS))

    def _write_register(self, register: int, value: int) -> None:
        regs = self.regs
        if register == MODE1:
            old = regs[MODE1]
            new = (value & ~(RESTART | EXTCLK)) | ((old | value) & EXTCLK)  # EXTCLK is sticky
            restart = old & RESTART
            if restart and value & RESTART and not new & SLEEP:
                restart = 0  # "write logic 1 to bit 7": the held channels resume
            if not old & SLEEP and new & SLEEP:
                restart = RESTART if self._any_channel_running() else 0
            regs[MODE1] = new | restart
            self._changed = True
        elif register == MODE2:
            regs[MODE2] = value & 0x1F
        elif register == PRE_SCALE:
            if regs[MODE1] & SLEEP:
                regs[PRE_SCALE] = max(value, PRESCALE_MIN)
        elif LED0_ON_L <= register <= LAST_LED_REGISTER:
            regs[register] = value
            self._pwm_register_written((register - LED0_ON_L) // 4, (register - LED0_ON_L) % 4)
        elif ALL_LED_ON_L <= register <= ALL_LED_OFF_H:
            k = register - ALL_LED_ON_L
            for channel in range(CHANNELS):
                regs[LED0_ON_L + 4 * channel + k] = value
            for channel in range(CHANNELS):
                self._pwm_register_written(channel, k)
        elif register in (SUBADR1, SUBADR2, SUBADR3, ALLCALLADR, TESTMODE):
            regs[register] = value

    def _pwm_register_written(self, channel: int, k: int) -> None:
        self._pwm_written = True
        if self.regs[MODE2] & OCH:
            mask = self._och_masks[channel] | (1 << k)
            if mask == 0xF:  # outputs change on the ACK of the fourth register
                b = 4 * channel
                self.latched[b:b + 4] = self.regs[LED0_ON_L + b:LED0_ON_L + b + 4]
                self.regs[MODE1] &= ~RESTART
                self._changed = True
                mask = 0
            self._och_masks[channel] = mask

    def stop(self) -> bool:
        """The STOP condition ends a transfer; returns whether the outputs may have changed."""
        if self._pwm_written:
            self._pwm_written = False
            if not self.regs[MODE2] & OCH:
                self.latched[:] = self.regs[LED0_ON_L:_LED_END]
                self.regs[MODE1] &= ~RESTART
                self._changed = True
        changed, self._changed = self._changed, False
        return changed


class FakeBus:
    """smbus2.SMBus look-alike over emulated PCA9685 chips: an `SMBusLike` (and the rest of SMBus's methods).

    `oscillator_hz` is one value for every chip or {address: Hz}. NACKs are
    injected with `nack_probability` per message (from `random.Random(seed)`),
    restricted to `nack_addresses` when that is set. `plain_i2c=False` emulates
    an SMBus-only adapter (no I2C_RDWR). With `record=False` only the running
    totals `message_count` / `wire_byte_count` are kept; otherwise the log keeps
    at most about `log_limit` messages (the oldest half is dropped when it is
    exceeded; marks stay valid and see what is left).
    """

    def __init__(self, addresses: Iterable[int] = (0x40, 0x41),
                 oscillator_hz: float | Mapping[int, float] = 25e6, *, bus_number: int = 1,
                 nack_probability: float = 0.0, nack_addresses: Iterable[int] | None = None, seed: int = 0,
                 plain_i2c: bool = True, record: bool = True, log_limit: int | None = 200_000) -> None:
        self.bus_number = bus_number
        self.devices: dict[int, FakePCA9685] = {}
        self.sensors: dict[int, EmulatedDevice] = {}
        for address in addresses:
            osc = oscillator_hz.get(address, 25e6) if isinstance(oscillator_hz, Mapping) else oscillator_hz
            self.add_device(address, osc)
        self.nack_probability = float(nack_probability)
        self.nack_addresses = set(nack_addresses) if nack_addresses is not None else None
        self.rng = random.Random(seed)
        self.plain_i2c = plain_i2c
        self.funcs = _FUNCS_SMBUS_EMUL | (_FUNCS_I2C if plain_i2c else 0)
        self.record = record
        self.log_limit = log_limit
        self.transactions: list[Transaction] = []
        self.message_count = 0
        self.wire_byte_count = 0
        self.nacks = 0
        self.closed = False
        self._dropped = 0
        self._seq = 0
        self._failures: list[list[Any]] = []

    # -- devices and faults -------------------------------------------------------------------

    def add_device(self, address: int, oscillator_hz: float = 25e6) -> FakePCA9685:
        """Connect a chip at `address` (power-on state)."""
        if not 0x03 <= address <= 0x77 or address == ALLCALL_ADDRESS:
            raise ValueError(f"cannot place a PCA9685 at 0x{address:02X}")
        self.devices[address] = device = FakePCA9685(address, oscillator_hz)
        return device

    def attach(self, device: EmulatedDevice) -> EmulatedDevice:
        """Connect another emulated chip (an IMU, a battery monitor) at its own address."""
        if device.address in self.devices or device.address in self.sensors:
            raise ValueError(f"address 0x{device.address:02X} is already taken on the emulated bus")
        self.sensors[device.address] = device
        return device

    def remove_device(self, address: int) -> None:
        """Disconnect a chip: its address NACKs from now on."""
        self.devices.pop(address, None)
        self.sensors.pop(address, None)

    def device(self, address: int) -> FakePCA9685:
        try:
            return self.devices[address]
        except KeyError:
            known = ", ".join(f"0x{a:02X}" for a in self.devices) or "none"
            raise ValueError(f"no emulated PCA9685 at 0x{address:02X} (present: {known})") from None

    def brownout(self, address: int) -> None:
        """The chip at `address` resets itself (power-on state: asleep, outputs off) but keeps ACKing."""
        self.device(address).reset()
        self.outputs_latched({address})

    def fail_next(self, count: int = 1, errno: int = errno_codes.EREMOTEIO, address: int | None = None) -> None:
        """The next `count` messages (to `address`, or to any address) fail with OSError(errno)."""
        self._failures.append([count, errno, address])

    def outputs_latched(self, addresses: set[int]) -> None:
        """Hook: the outputs of these chips may have changed (at a STOP, a reset or a mode change)."""

    # -- the log ---------------------------------------------------------------------------

    def mark(self) -> int:
        """A position in the log, for the *_since helpers."""
        return self._dropped + len(self.transactions)

    def transactions_since(self, mark: int) -> list[Transaction]:
        return self.transactions[max(0, mark - self._dropped):]

    def write_messages_since(self, mark: int) -> int:
        """Write messages put on the wire since `mark` (NACKed ones included)."""
        return sum(not t.read for t in self.transactions_since(mark))

    def wire_bytes_since(self, mark: int) -> int:
        """Bytes on the wire since `mark`: address bytes + register + data bytes."""
        return sum(t.wire_bytes for t in self.transactions_since(mark))

    def transfers_since(self, mark: int) -> int:
        """STOP-terminated transfers since `mark`."""
        return len({t.seq for t in self.transactions_since(mark)})

    def clear_log(self) -> None:
        self._dropped += len(self.transactions)
        self.transactions.clear()

    # -- the wire ---------------------------------------------------------------------------

    def _log(self, seq: int, kind: str, address: int, read: bool, register: int | None, data: bytes,
             wire: int, error: int | None = None) -> None:
        self.message_count += 1
        self.wire_byte_count += wire
        if self.record:
            log = self.transactions
            log.append(Transaction(seq, kind, address, read, register, data, wire, error))
            if self.log_limit is not None and len(log) > self.log_limit:
                drop = len(log) - self.log_limit // 2
                del log[:drop]
                self._dropped += drop

    def _targets(self, address: int, read: bool) -> list[EmulatedDevice] | None:
        for failure in self._failures:
            if failure[2] is None or failure[2] == address:
                failure[0] -= 1
                if failure[0] <= 0:
                    self._failures.remove(failure)
                raise _nack(failure[1])
        if self.nack_probability and (self.nack_addresses is None or address in self.nack_addresses) \
                and self.rng.random() < self.nack_probability:
            raise _nack()
        if address == GENERAL_CALL_ADDRESS:  # the PCA9685s obey the software reset, and sensors that say so
            return None if read else [*self.devices.values(),
                                      *(s for s in self.sensors.values() if getattr(s, "GENERAL_CALL_RESET", False))]
        device = self.devices.get(address) or self.sensors.get(address)
        if device is not None:
            return [device]
        # The ALLCALL address (0x70 at power-on) reaches every chip whose MODE1.ALLCALL bit is set (writes only).
        listening = [d for d in self.devices.values() if d.regs[MODE1] & ALLCALL and d.regs[ALLCALLADR] >> 1 == address]
        return listening if listening and not read else None

    def transfer(self, messages: Sequence[tuple[int, bool, bytes | int]], kind: str = "transfer") -> list[bytes]:
        """One transfer: messages (address, read?, bytes to write | length to read) then one STOP.

        Returns the bytes of the read messages, in order. A message that is not
        acknowledged aborts the transfer with OSError (the messages before it
        have reached their chips, and the STOP still latches them).
        """
        if self.closed:
            raise OSError(errno_codes.EBADF, "I2C bus is closed")
        seq = self._seq
        self._seq += 1
        touched: dict[int, EmulatedDevice] = {}
        results: list[bytes] = []
        try:
            for address, read, payload in messages:
                try:
                    targets = self._targets(address, read)
                    if targets is None:
                        raise _nack()
                except OSError as exc:
                    self.nacks += 1
                    self._log(seq, kind, address, read, None, b"", 1, exc.errno)
                    raise
                if read:
                    device = targets[0]
                    register = device.pointer
                    data = device.read(int(payload))
                    self._log(seq, kind, address, True, register, data, 1 + len(data))
                    results.append(data)
                    continue
                payload = bytes(payload)
                register = payload[0] if payload else None
                if address == GENERAL_CALL_ADDRESS:
                    if payload[:1] == bytes((SWRST_BYTE,)):
                        for device in targets:
                            device.reset()
                            touched[device.address] = device
                    self._log(seq, kind, address, False, register, payload[1:], 1 + len(payload))
                    continue
                try:
                    for device in targets:
                        device.write(payload)
                        touched[device.address] = device
                except OSError as exc:
                    self.nacks += 1
                    self._log(seq, kind, address, False, register, b"", 2, exc.errno)
                    raise
                self._log(seq, kind, address, False, register, payload[1:], 1 + len(payload))
        finally:
            changed = {address for address, device in touched.items() if device.stop()}
            if changed:
                self.outputs_latched(changed)
        return results

    # -- smbus2.SMBus's methods --------------------------------------------------------------

    def write_quick(self, i2c_addr: int, force: bool | None = None) -> None:
        self.transfer([(i2c_addr, False, b"")], "write_quick")

    def read_byte(self, i2c_addr: int, force: bool | None = None) -> int:
        return self.transfer([(i2c_addr, True, 1)], "read_byte")[0][0]

    def write_byte(self, i2c_addr: int, value: int, force: bool | None = None) -> None:
        self.transfer([(i2c_addr, False, bytes((value,)))], "write_byte")

    def read_byte_data(self, i2c_addr: int, register: int, force: bool | None = None) -> int:
        return self.transfer([(i2c_addr, False, bytes((register,))), (i2c_addr, True, 1)], "read_byte_data")[0][0]

    def write_byte_data(self, i2c_addr: int, register: int, value: int, force: bool | None = None) -> None:
        self.transfer([(i2c_addr, False, bytes((register, value)))], "write_byte_data")

    def read_word_data(self, i2c_addr: int, register: int, force: bool | None = None) -> int:
        data = self.transfer([(i2c_addr, False, bytes((register,))), (i2c_addr, True, 2)], "read_word_data")[0]
        return data[0] | data[1] << 8

    def write_word_data(self, i2c_addr: int, register: int, value: int, force: bool | None = None) -> None:
        self.transfer([(i2c_addr, False, bytes((register, value & 0xFF, value >> 8 & 0xFF)))], "write_word_data")

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int, force: bool | None = None) -> list[int]:
        if length > _SMBUS_BLOCK_MAX:
            raise ValueError(f"Desired block length over {_SMBUS_BLOCK_MAX} bytes")
        data = self.transfer([(i2c_addr, False, bytes((register,))), (i2c_addr, True, length)],
                             "read_i2c_block_data")[0]
        return list(data)

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int],
                             force: bool | None = None) -> None:
        if len(data) > _SMBUS_BLOCK_MAX:
            raise ValueError(f"Data length cannot exceed {_SMBUS_BLOCK_MAX} bytes")
        self.transfer([(i2c_addr, False, bytes((register, *data)))], "write_i2c_block_data")

    def i2c_rdwr(self, *i2c_msgs: i2c_msg) -> None:
        """Messages (smbus2.i2c_msg: .addr, .flags, .len, .buf) in one transfer; read buffers are filled in."""
        if not self.plain_i2c:
            raise OSError(errno_codes.EOPNOTSUPP, "I2C_RDWR is not supported by this adapter")
        messages = []
        for msg in i2c_msgs:
            if msg.flags & _I2C_M_RD:
                messages.append((msg.addr, True, msg.len))
            else:
                messages.append((msg.addr, False, bytes(msg) if isinstance(msg, ctypes.Structure) else bytes(list(msg))))
        results = iter(self.transfer(messages, "i2c_rdwr"))
        for msg in i2c_msgs:
            if msg.flags & _I2C_M_RD:
                data = next(results)
                if isinstance(msg.buf, (bytearray, memoryview)):
                    msg.buf[:len(data)] = data
                else:
                    ctypes.memmove(msg.buf, data, len(data))

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> FakeBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- decoding a robot ------------------------------------------------------------------

    def decode_pulses_us(self, config: RobotConfig) -> NDArray[np.float64]:
        """(6, 3) µs each servo receives now (NaN when its channel is off or its board asleep/absent).

        Uses each emulated chip's own oscillator and PRE_SCALE register, so a
        mis-set prescale or an uncalibrated oscillator shows as a wrong width.
        """
        return self._per_servo(config, lambda chip, channel: chip.pulse_us(channel), np.nan, float)

    def _per_servo(self, config: RobotConfig, read: Callable[[FakePCA9685, int], float | int | None], missing: float,
                   dtype: DTypeLike) -> NDArray:
        """(6, 3) of read(chip, channel) for every servo; `missing` where it gives None or the board is absent."""
        out = np.full((len(config.legs), 3), missing, dtype=dtype)
        for leg in config.legs:
            device = self.devices.get(config.boards[leg.board].address)
            if device is None:
                continue
            for j, joint in enumerate(leg.joints):
                value = read(device, joint.channel)
                if value is not None:
                    out[leg.index, j] = value
        return out

    def decode_counts(self, config: RobotConfig) -> NDArray[np.int64]:
        """(6, 3) high counts per frame of each servo's channel, latched (−1 when full OFF)."""
        return self._per_servo(config, lambda chip, channel: chip.high_counts(channel), -1, np.int64)

    def decode_servo_degrees(self, config: RobotConfig) -> NDArray[np.float64]:
        """(6, 3) servo angles α (deg) the pulses stand for (docs/model.md, "Servo mapping"), NaN where there is no pulse."""
        return pulse_us_to_servo_degrees(self.decode_pulses_us(config), config.pwm)

    def decode_joint_angles(self, config: RobotConfig) -> NDArray[np.float64]:
        """(6, 3) joint angles q (rad) the servos are driven to, NaN where there is no pulse.

        q comes from `servo_degrees_to_joint`, i.e. in each servo's window
        (a left leg's q1 near π may come out as 3.3 rather than −2.98).
        """
        alpha = self.decode_servo_degrees(config)
        return np.stack([servo_degrees_to_joint(alpha[leg.index], leg) for leg in config.legs])
