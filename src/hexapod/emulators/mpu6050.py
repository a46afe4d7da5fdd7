"""A register-level MPU6050 emulator, to sit on a `FakeBus` beside the PCA9685 boards.

It has the chip's register file and its rules as far as a driver can see them:
power-on PWR_MGMT_1 = 0x40 (asleep), WHO_AM_I = 0x68, a register pointer that
auto-increments on reads and writes, DEVICE_RESET, the data registers
0x3B–0x48 refreshed from the physical state (`set_motion`) at the configured
full-scale ranges while awake (frozen while asleep), and the temperature
formula raw = (°C − 36.53)·340. Values saturate at the int16 range as the
chip's do. `freeze()` models a chip whose data stop updating while it still
ACKs; the bus's own fault injection covers a chip that stops answering.

The physical state is given in the chip's own axes: acceleration in g
(the specific force: +1 g on z when level and still), rates in °/s. A real
chip adds its zero-rate offset and noise: `gyro_bias_dps` and, with a
`noise_seed`, Gaussian noise of the datasheet's densities over the 44 Hz
filter (about 0.05 °/s and 3 mg rms), so no two bursts of a live chip are equal.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.drivers.mpu6050 import (
    ACCEL_CONFIG,
    ACCEL_XOUT_H,
    DEVICE_RESET,
    GYRO_CONFIG,
    MPU6050_ADDRESS,
    PWR_MGMT_1,
    PWR_MGMT_1_POWER_ON,
    SLEEP,
    WHO_AM_I,
    WHO_AM_I_VALUE,
)

__all__ = ["FakeMPU6050"]

_DATA_END = ACCEL_XOUT_H + 14
_GYRO_LSB_PER_DPS = (131.0, 65.5, 32.8, 16.4)  # FS_SEL 0…3
_ACCEL_LSB_PER_G = (16384.0, 8192.0, 4096.0, 2048.0)  # AFS_SEL 0…3
GYRO_NOISE_DPS = 0.05
"""°/s rms: 0.005 °/s/√Hz over the 44 Hz filter."""
ACCEL_NOISE_G = 0.003
"""g rms: 400 µg/√Hz over the 44 Hz filter."""


def _int16(value: float) -> int:
    return int(max(-32768, min(32767, round(value))))


class FakeMPU6050:
    """An MPU6050 at `address` (0x68 with AD0 low). Same bus-side interface as the emulated PCA9685."""

    def __init__(self, address: int = MPU6050_ADDRESS, *, who_am_i: int = WHO_AM_I_VALUE,
                 gyro_bias_dps: ArrayLike = (0.0, 0.0, 0.0), noise_seed: int | None = None) -> None:
        self.address = address
        self.who_am_i = who_am_i
        self.gyro_bias_dps: NDArray = np.asarray(gyro_bias_dps, dtype=float).reshape(3)
        self._rng = np.random.default_rng(noise_seed) if noise_seed is not None else None
        self.accel_g = np.array([0.0, 0.0, 1.0])
        self.gyro_dps = np.zeros(3)
        self.temperature_c = 25.0
        self.frozen = False
        self.reads = 0
        self._tilt = (0.0, 0.0)  # rad: where `tilt_to` left the body
        self.reset()

    def reset(self) -> None:
        """Power-on state: asleep, every configuration register zero, data registers zero."""
        self.regs = bytearray(256)
        self.regs[PWR_MGMT_1] = PWR_MGMT_1_POWER_ON
        self.regs[WHO_AM_I] = self.who_am_i
        self.pointer = 0

    @property
    def sleeping(self) -> bool:
        return bool(self.regs[PWR_MGMT_1] & SLEEP)

    def set_motion(self, accel_g: ArrayLike, gyro_dps: ArrayLike, temperature_c: float | None = None) -> None:
        """The physical state the sensor sees now, in chip axes: specific force (g) and angular rate (°/s)."""
        self.accel_g = np.asarray(accel_g, dtype=float).reshape(3)
        self.gyro_dps = np.asarray(gyro_dps, dtype=float).reshape(3)
        if temperature_c is not None:
            self.temperature_c = float(temperature_c)

    def tilt_to(self, roll: float, pitch: float, dt: float) -> None:
        """The body the chip is on (its axes the body's, as the default [imu] axes) tilts from where this last left
        it (level at first) to `roll`, `pitch` (rad; + roll right side down, + pitch nose up) in `dt` s: the chip
        feels gravity at the new tilt, (−sin r, sin p·cos r, cos r·cos p) g, and the rates of the change (°/s, the
        pitch's about x, the roll's about y)."""
        last_roll, last_pitch = self._tilt
        self._tilt = (roll, pitch)
        self.set_motion((-math.sin(roll), math.sin(pitch) * math.cos(roll), math.cos(roll) * math.cos(pitch)),
                        (math.degrees(pitch - last_pitch) / dt, math.degrees(roll - last_roll) / dt, 0.0))

    def freeze(self, frozen: bool = True) -> None:
        """Stop (or resume) refreshing the data registers; the chip keeps answering."""
        self.frozen = frozen

    def _refresh(self) -> None:
        if self.sleeping or self.frozen:
            return
        accel_lsb = _ACCEL_LSB_PER_G[self.regs[ACCEL_CONFIG] >> 3 & 3]
        gyro_lsb = _GYRO_LSB_PER_DPS[self.regs[GYRO_CONFIG] >> 3 & 3]
        accel, gyro = self.accel_g, self.gyro_dps + self.gyro_bias_dps
        if self._rng is not None:
            accel = accel + self._rng.normal(0.0, ACCEL_NOISE_G, 3)
            gyro = gyro + self._rng.normal(0.0, GYRO_NOISE_DPS, 3)
        words = [*(a * accel_lsb for a in accel), (self.temperature_c - 36.53) * 340.0,
                 *(g * gyro_lsb for g in gyro)]
        self.regs[ACCEL_XOUT_H:_DATA_END] = b"".join(_int16(w).to_bytes(2, "big", signed=True) for w in words)

    # -- bus side ---------------------------------------------------------------------------

    def write(self, data: bytes) -> None:
        """One write message: the register pointer, then data bytes (auto-incrementing)."""
        if not data:
            return
        pointer = data[0]
        for value in data[1:]:
            if pointer == PWR_MGMT_1 and value & DEVICE_RESET:
                self.reset()
            elif pointer != WHO_AM_I and not ACCEL_XOUT_H <= pointer < _DATA_END:
                self.regs[pointer] = value
            pointer = (pointer + 1) & 0xFF
        self.pointer = data[0] if len(data) == 1 else pointer

    def read(self, length: int) -> bytes:
        """`length` bytes from the register pointer; a read starting at the data registers samples them first."""
        if ACCEL_XOUT_H <= self.pointer < _DATA_END:
            self._refresh()
            self.reads += 1
        out = bytes(self.regs[(self.pointer + i) & 0xFF] for i in range(length))
        self.pointer = (self.pointer + length) & 0xFF
        return out

    def stop(self) -> bool:
        """The STOP condition; an IMU has no outputs to latch."""
        return False
