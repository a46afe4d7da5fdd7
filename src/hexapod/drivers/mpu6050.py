"""MPU6050 accelerometer and gyroscope (the GY-87 board's IMU) over any smbus2-like bus.

Facts from the InvenSense register map (RM-MPU-6000A rev 4.2): WHO_AM_I (0x75)
reads 0x68; PWR_MGMT_1 (0x6B) powers up as 0x40 (SLEEP); CLKSEL = 1 runs the
chip on the X-gyro PLL; CONFIG.DLPF_CFG = 3 gives about 44 Hz of bandwidth and a
1 kHz gyro output rate, so SMPLRT_DIV = 9 samples at 100 Hz; GYRO_CONFIG.FS_SEL
= 1 is ±500 °/s (65.5 LSB per °/s); ACCEL_CONFIG.AFS_SEL = 1 is ±4 g (8192 LSB
per g). The 14 bytes from ACCEL_XOUT_H (0x3B) are accel x, y, z, temperature,
gyro x, y, z, each a big-endian int16; °C = raw / 340 + 36.53.

`MPU6050.read()` is one burst read per control tick, returned in the body's
axes (x right, y forward, z up) through the `axes` mapping: accelerations in
g, angular rates in °/s. The gyro bias is estimated by `calibrate_gyro` from
samples taken while the robot stands still.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hexapod.model.axes import AXES_DEFAULT, parse_axes
from hexapod.pca9685 import HardwareError, SMBusLike

__all__ = [
    "ACCEL_CONFIG",
    "ACCEL_XOUT_H",
    "AXES_DEFAULT",
    "CONFIG",
    "GYRO_CONFIG",
    "MPU6050",
    "MPU6050_ADDRESS",
    "PWR_MGMT_1",
    "SMPLRT_DIV",
    "WHO_AM_I",
    "WHO_AM_I_VALUE",
    "ImuSample",
    "parse_axes",
]

MPU6050_ADDRESS = 0x68  # AD0 low; 0x69 with AD0 high

# Registers.
SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
INT_PIN_CFG = 0x37
ACCEL_XOUT_H = 0x3B
TEMP_OUT_H = 0x41
GYRO_XOUT_H = 0x43
PWR_MGMT_1 = 0x6B
WHO_AM_I = 0x75

WHO_AM_I_VALUE = 0x68
BURST_LENGTH = 14
_BURST = struct.Struct(">7h")  # accel x y z, temperature, gyro x y z: big-endian int16

# PWR_MGMT_1 bits.
DEVICE_RESET = 0x80
SLEEP = 0x40
CLKSEL_PLL_XGYRO = 0x01
PWR_MGMT_1_POWER_ON = SLEEP

# The configuration this driver sets.
DLPF_CFG_44HZ = 3
SMPLRT_DIV_100HZ = 9
FS_SEL_500DPS = 1 << 3
AFS_SEL_4G = 1 << 3
GYRO_LSB_PER_DPS = 65.5
ACCEL_LSB_PER_G = 8192.0

@dataclass(frozen=True)
class ImuSample:
    """One burst: acceleration (g) and angular rate (°/s, bias removed) in body axes, temperature (°C)."""

    accel_g: NDArray
    gyro_dps: NDArray
    temperature_c: float

    @property
    def finite(self) -> bool:
        return bool(np.all(np.isfinite(self.accel_g)) and np.all(np.isfinite(self.gyro_dps))
                    and math.isfinite(self.temperature_c))


class MPU6050:
    """The IMU at `address` on `bus`. Nothing is sent before `begin()`.

    bus: an `SMBusLike` (the robot's, shared with the PCA9685 boards).
    axes: see `hexapod.model.axes.parse_axes`.
    """

    def __init__(self, bus: SMBusLike, address: int = MPU6050_ADDRESS, *, axes: Sequence[str] = AXES_DEFAULT,
                 bus_number: int | None = None) -> None:
        self.bus = bus
        self.address = address
        self.bus_number = bus_number
        self.to_body = parse_axes(axes)
        self.gyro_bias_dps = np.zeros(3)

    @property
    def label(self) -> str:
        """"MPU6050 at 0x68 on bus 1": the chip as messages name it."""
        bus = f" on bus {self.bus_number}" if self.bus_number is not None else ""
        return f"MPU6050 at 0x{self.address:02X}{bus}"

    def _where(self) -> str:
        return self.label

    def _error(self, what: str, exc: OSError | None = None) -> HardwareError:
        detail = f": {exc.strerror or exc}" if exc is not None else ""
        return HardwareError(f"{self._where()} {what}{detail}", address=self.address, bus_number=self.bus_number,
                             errno=exc.errno if exc is not None else None)

    def begin(self) -> None:
        """Check WHO_AM_I, wake the chip on the X-gyro PLL and set 100 Hz, ~44 Hz DLPF, ±500 °/s, ±4 g."""
        try:
            who = self.bus.read_byte_data(self.address, WHO_AM_I)
        except OSError as exc:
            raise self._error("does not answer (is the IMU wired, powered, and [imu] address right?)", exc) from None
        if who & 0x7E != WHO_AM_I_VALUE & 0x7E:
            raise self._error(f"is not an MPU6050: WHO_AM_I reads 0x{who:02X}, expected 0x{WHO_AM_I_VALUE:02X}")
        settings = ((PWR_MGMT_1, CLKSEL_PLL_XGYRO), (SMPLRT_DIV, SMPLRT_DIV_100HZ), (CONFIG, DLPF_CFG_44HZ),
                    (GYRO_CONFIG, FS_SEL_500DPS), (ACCEL_CONFIG, AFS_SEL_4G))
        try:
            for register, value in settings:
                self.bus.write_byte_data(self.address, register, value)
            for register, value in settings:
                got = self.bus.read_byte_data(self.address, register)
                if got != value:
                    raise self._error(f"register 0x{register:02X} reads back 0x{got:02X}, wrote 0x{value:02X}")
        except OSError as exc:
            raise self._error("stopped answering during set-up", exc) from None

    def read_raw(self) -> tuple[NDArray, NDArray, float]:
        """One 14-byte burst from ACCEL_XOUT_H: chip-axis accel (g), gyro (°/s, bias kept), temperature (°C)."""
        words = np.array(self._burst(), dtype=float)
        return words[0:3] / ACCEL_LSB_PER_G, words[4:7] / GYRO_LSB_PER_DPS, words[3] / 340.0 + 36.53

    def _burst(self) -> tuple[int, ...]:
        """The seven signed words of one 14-byte burst from ACCEL_XOUT_H (accel x y z, temperature, gyro x y z)."""
        try:
            data = bytes(self.bus.read_i2c_block_data(self.address, ACCEL_XOUT_H, BURST_LENGTH))
        except OSError as exc:
            raise self._error("read failed", exc) from None
        if len(data) != BURST_LENGTH:
            raise self._error(f"returned {len(data)} bytes, expected {BURST_LENGTH}")
        return _BURST.unpack(data)

    def read(self) -> ImuSample:
        """One burst in body axes, the gyro bias removed."""
        accel, gyro, temperature = self.read_floats()
        return ImuSample(np.array(accel), np.array(gyro), temperature)

    def read_floats(self) -> tuple[tuple[float, float, float], tuple[float, float, float], float]:
        """`read` as plain floats (the control tick's): accel (g) and gyro (°/s, bias removed) in body axes, °C.

        Unpacked with one struct call; the axes, a signed permutation (`parse_axes`), are applied by index.
        """
        words = self._burst()
        (i, si), (j, sj), (k, sk) = self._axes
        bx, by, bz = self._bias
        return ((si * (words[i] / ACCEL_LSB_PER_G), sj * (words[j] / ACCEL_LSB_PER_G),
                 sk * (words[k] / ACCEL_LSB_PER_G)),
                (si * (words[4 + i] / GYRO_LSB_PER_DPS) - bx, sj * (words[4 + j] / GYRO_LSB_PER_DPS) - by,
                 sk * (words[4 + k] / GYRO_LSB_PER_DPS) - bz),
                words[3] / 340.0 + 36.53)

    @property
    def to_body(self) -> NDArray:
        """The 3×3 matrix M with body = M · chip (`parse_axes`)."""
        return self._to_body

    @to_body.setter
    def to_body(self, matrix: NDArray) -> None:
        self._to_body = np.asarray(matrix, dtype=float)
        # Row by row: the chip axis each body axis reads, and its sign.
        self._axes = tuple((int(np.argmax(np.abs(row))), float(row[np.argmax(np.abs(row))]))
                           for row in self._to_body)

    @property
    def gyro_bias_dps(self) -> NDArray:
        """(3,) °/s the gyro reads when still, body axes: taken off every reading (`calibrate_gyro`)."""
        return np.array(self._bias)

    @gyro_bias_dps.setter
    def gyro_bias_dps(self, bias: NDArray) -> None:
        self._bias = tuple(np.asarray(bias, dtype=float).reshape(3).tolist())

    def calibrate_gyro(self, samples: Sequence[NDArray]) -> NDArray:
        """Fold the mean of `read().gyro_dps` samples taken while standing still into the bias (°/s, body axes).

        The samples are rates with the current bias already removed, so calling
        it again refines the estimate. Returns the new bias.
        """
        rates = np.asarray(samples, dtype=float)
        if rates.ndim != 2 or rates.shape[1] != 3 or len(rates) == 0 or not np.all(np.isfinite(rates)):
            raise ValueError("calibrate_gyro needs finite (N, 3) gyro samples in °/s")
        self.gyro_bias_dps = self.gyro_bias_dps + rates.mean(axis=0)
        return self.gyro_bias_dps
