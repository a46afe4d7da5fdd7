"""The body's attitude from the MPU6050: the gyro bias, the AHRS filter and the IMU's health, tick by tick.

`Attitude.update()` runs once per control tick: one burst from the IMU (the
driver's `read`), then

- while calibrating (the robot sits still before standing up): the gyro
  bias (`MPU6050.calibrate_gyro`) is the mean rate over the first
  `calibration_ticks` ticks in a row that were still (no axis varying by more
  than STILL_SPREAD_DPS) — a robot settling onto a slope after power-on is not
  still; after CALIBRATION_PATIENCE × that many ticks the latest ones are
  taken, with a warning;
- afterwards: the sample goes into x-io's Fusion AHRS (the `imufusion`
  package; gyro in °/s, accelerometer in g, a fixed sample period Δt) and the
  body's roll and pitch come from its quaternion. The filter starts from the
  tilt the accelerometer measured over the still window (its start-up phase,
  which would trust the accelerometer during the stand-up, is skipped).

An IMU that stops answering, returns a non-finite value or the very same
14 bytes for `FROZEN_TICKS` ticks in a row (a live chip's noise never does)
has FAILED: one warning names why, and no tilt is reported from then on — the
robot walks on without levelling.

Angles: rad, in the body pose's convention — roll about the body's forward
axis (+ = right side down), pitch about its right axis (+ = nose up).
"""

from __future__ import annotations

import logging
import math
from collections import deque
from enum import StrEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from hexapod.drivers.mpu6050 import GYRO_LSB_PER_DPS, MPU6050
from hexapod.pca9685 import HardwareError

__all__ = ["FROZEN_TICKS", "GRAVITY", "LEVEL", "Attitude", "ImuReading", "ImuStatus", "Tilt"]

log = logging.getLogger(__name__)

FROZEN_TICKS = 10
"""Identical bursts in a row that mean the chip's data stopped updating."""
AHRS_GAIN = 0.5
ACCELERATION_REJECTION_DEG = 10.0
REJECTION_TIMEOUT_S = 5.0
STILL_SPREAD_DPS = 0.5
"""°/s: a gyro axis varying more than this (standard deviation) while calibrating means the robot moved."""
CALIBRATION_PATIENCE = 5
"""The gyro calibration waits at most this many calibration times for the robot to be still."""
GYRO_RANGE_DPS = 32768 / GYRO_LSB_PER_DPS


class ImuStatus(StrEnum):
    """What the IMU is doing."""

    CALIBRATING = "calibrating"
    """Measuring the gyro bias: the robot must sit still."""
    READY = "ready"
    """The attitude is being estimated."""
    FAILED = "failed"
    """Stopped answering, NaN or frozen data: no attitude any more (`Attitude.failure` says why)."""


class Tilt(NamedTuple):
    """Body roll and pitch in rad (+ roll = right side down, + pitch = nose up)."""

    roll: float
    pitch: float


LEVEL = Tilt(0.0, 0.0)
"""No tilt."""

GRAVITY = 9.80665
"""m/s² per g (the standard gravity)."""


class ImuReading(NamedTuple):
    """This tick's IMU sample and the filter's attitude, body axes (x right, y forward, z up), for the outside world.

    orientation: (w, x, y, z), the unit quaternion taking body axes to the
    filter's earth frame (z up; x, y: the body's at the end of the gyro
    calibration — yaw is integrated gyro, no magnetometer: it drifts).
    angular_velocity: rad/s about the body axes (bias removed).
    linear_acceleration: m/s², the accelerometer's (gravity included: +9.8 up when still).
    """

    orientation: tuple[float, float, float, float]
    angular_velocity: tuple[float, float, float]
    linear_acceleration: tuple[float, float, float]


def _level_quaternion(up: NDArray) -> NDArray:
    """(w, x, y, z): the body's attitude (yaw 0) for a still accelerometer reading `up` (g, body axes).

    The body pose's rotation Rx(pitch)·Ry(roll) takes `up` to the earth's z: pitch = asin(u_y), roll = atan2(−u_x, u_z).
    """
    u = up / np.linalg.norm(up)
    pitch = math.asin(max(-1.0, min(1.0, float(u[1]))))
    roll = math.atan2(-float(u[0]), float(u[2]))
    cp, sp, cr, sr = math.cos(pitch / 2), math.sin(pitch / 2), math.cos(roll / 2), math.sin(roll / 2)
    return np.array([cp * cr, sp * cr, cp * sr, sp * sr])  # (cp, sp, 0, 0) ⊗ (cr, 0, sr, 0)


class Attitude:
    """Roll and pitch of the body from `imu` (an `MPU6050`, already begun), one `update` per tick of `dt` s.

    calibration_ticks: ticks of standing still over which the gyro bias is measured.
    """

    def __init__(self, imu: MPU6050, dt: float, *, calibration_ticks: int) -> None:
        import imufusion  # the robot's AHRS; imported where it is needed (only robots with an IMU)

        if calibration_ticks < 1:
            raise ValueError("the gyro calibration needs at least one tick")
        self.imu = imu
        self.dt = float(dt)
        self.calibration_ticks = int(calibration_ticks)
        self.status = ImuStatus.CALIBRATING
        self.failure: str | None = None
        self.tilt: Tilt | None = None
        """The latest estimate (None while calibrating or after a failure)."""
        self.accel: tuple[float, float, float] | None = None
        """The latest acceleration (g, body axes) as floats; `accel_g` as an array."""
        self.reading: ImuReading | None = None
        """This tick's sample and attitude (None while calibrating or after a failure)."""
        self._fusion = imufusion
        self._samples: deque[tuple[NDArray, NDArray]] = deque(maxlen=self.calibration_ticks)
        self._waited = 0
        self._last_raw: tuple | None = None
        self._repeats = 0
        self._ahrs = self._new_ahrs()

    def _new_ahrs(self):
        fusion = self._fusion
        settings = fusion.AhrsSettings()
        settings.convention = fusion.CONVENTION_NWU  # earth z up, like the body frame's
        settings.gain = AHRS_GAIN
        settings.gyroscope_range = GYRO_RANGE_DPS
        settings.acceleration_rejection = ACCELERATION_REJECTION_DEG
        settings.magnetic_rejection = 0.0
        settings.rejection_timeout = REJECTION_TIMEOUT_S
        settings.sample_rate = 1.0 / self.dt
        ahrs = fusion.Ahrs()
        ahrs.set_settings(settings)
        ahrs.set_sample_period(self.dt)
        return ahrs

    @property
    def ok(self) -> bool:
        return self.status is not ImuStatus.FAILED

    def recalibrate(self) -> None:
        """Measure the gyro bias again from the next `calibration_ticks` updates (the robot sits still)."""
        if self.ok:
            self.status = ImuStatus.CALIBRATING
            self._samples.clear()
            self._waited = 0
            self.tilt = None

    def update(self) -> Tilt | None:
        """Read the IMU once (this tick) and return the body's tilt (None while calibrating or failed)."""
        if not self.ok:
            return None
        try:
            accel, gyro, temperature = self.imu.read_floats()
        except HardwareError as exc:
            return self._fail(f"stopped answering ({exc})")
        raw = (*accel, *gyro, temperature)
        if not all(map(math.isfinite, raw)):
            return self._fail(f"returned a non-finite value {raw}")
        self._repeats = self._repeats + 1 if raw == self._last_raw else 0
        self._last_raw = raw
        if self._repeats >= FROZEN_TICKS - 1:
            return self._fail(f"returned the same data {FROZEN_TICKS} ticks in a row (frozen)")
        self.accel = accel
        self.reading = None
        if self.status is ImuStatus.CALIBRATING:
            self._calibrate(np.array(gyro), np.array(accel))
            return None
        self._ahrs.update_no_magnetometer(gyro, accel)
        quaternion = self._ahrs.get_quaternion()
        # The earth's up in body axes, (−cos p·sin r, sin p, cos p·cos r): the last row of the quaternion's rotation
        # matrix (body axes to the earth's), which the filter hands out as its gravity, the same float32 terms.
        up_x, up_y, up_z = self._ahrs.get_gravity().tolist()
        roll = math.atan2(-up_x, up_z)
        pitch = math.asin(1.0 if up_y > 1.0 else -1.0 if up_y < -1.0 else up_y)  # float32 rounding can pass ±1
        if not (math.isfinite(roll) and math.isfinite(pitch)):
            return self._fail("the attitude filter produced a non-finite angle")
        self.tilt = Tilt(roll, pitch)
        radians = math.radians
        self.reading = ImuReading(tuple(quaternion.tolist()), (radians(gyro[0]), radians(gyro[1]), radians(gyro[2])),
                                  (accel[0] * GRAVITY, accel[1] * GRAVITY, accel[2] * GRAVITY))
        return self.tilt

    @property
    def accel_g(self) -> NDArray | None:
        """The latest acceleration (g, body axes): the specific force, (0, 0, 1) standing level and still."""
        return None if self.accel is None else np.array(self.accel)

    def _calibrate(self, rate: NDArray, accel: NDArray) -> None:
        self._samples.append((rate, accel))
        self._waited += 1
        if len(self._samples) < self.calibration_ticks:
            return
        rates = np.array([r for r, _ in self._samples])
        spread = rates.std(axis=0)
        if np.any(spread > STILL_SPREAD_DPS):
            if self._waited < CALIBRATION_PATIENCE * self.calibration_ticks:
                return  # not still yet: slide on
            log.warning("the robot did not sit still while the gyro bias was measured (spread %s °/s): "
                        "the bias may be off", np.round(spread, 2).tolist())
        bias = self.imu.calibrate_gyro(rates)
        log.info("gyro bias %s °/s over %d ticks", np.round(bias, 3).tolist(), len(rates))
        up = np.mean([a for _, a in self._samples], axis=0)
        self._samples.clear()
        self._ahrs = self._new_ahrs()
        self._ahrs.set_quaternion(_level_quaternion(up))
        self._ahrs.skip_startup()
        self.status = ImuStatus.READY

    def _fail(self, why: str) -> None:
        self.status = ImuStatus.FAILED
        self.failure = f"{self.imu.label} {why}"
        self.tilt = None
        self.reading = None
        log.warning("IMU: %s: levelling is off from now on, the robot walks on", self.failure)
        return None
