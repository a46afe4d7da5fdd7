"""The attitude from the MPU6050 (hexapod.control.attitude) through the real driver on the register-level
emulator: the gyro bias from a still window, the tilt from imufusion, and an IMU that fails."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from hexapod.control.attitude import FROZEN_TICKS, Attitude, ImuStatus
from hexapod.drivers.mpu6050 import MPU6050
from hexapod.emulators import FakeBus, FakeMPU6050

DT = 0.02


def tilted_gravity(roll: float, pitch: float) -> np.ndarray:
    """The specific force (g) a still accelerometer in body axes reads with the body at roll, pitch (rad)."""
    return np.array([-math.cos(pitch) * math.sin(roll), math.sin(pitch), math.cos(pitch) * math.cos(roll)])


def imu_on_bus(bias=(1.5, -2.0, 0.7), **kw):
    bus = FakeBus()
    chip = bus.attach(FakeMPU6050(gyro_bias_dps=bias, noise_seed=1, **kw))
    imu = MPU6050(bus, bus_number=1)
    imu.begin()
    return bus, chip, imu


def test_the_gyro_bias_comes_from_the_first_still_window_and_the_tilt_from_the_accelerometer():
    _, chip, imu = imu_on_bus()
    att = Attitude(imu, DT, calibration_ticks=100)
    chip.set_motion(tilted_gravity(0.0, 0.0), [0.0, 30.0, 0.0])  # settling: rolling at 30 °/s, not still
    for _ in range(20):
        assert att.update() is None
    chip.set_motion(tilted_gravity(math.radians(8), math.radians(-3)), [0.0, 0.0, 0.0])
    for _ in range(99):
        att.update()
    assert att.status is ImuStatus.CALIBRATING  # the moving samples are not in the window
    att.update()
    assert att.status is ImuStatus.READY
    assert imu.gyro_bias_dps == pytest.approx([1.5, -2.0, 0.7], abs=0.03)
    tilt = att.update()
    assert math.degrees(tilt.roll) == pytest.approx(8.0, abs=0.3)
    assert math.degrees(tilt.pitch) == pytest.approx(-3.0, abs=0.3)


def test_a_tilt_is_followed_by_gyro_and_accelerometer_together():
    _, chip, imu = imu_on_bus(bias=(0.0, 0.0, 0.0))
    att = Attitude(imu, DT, calibration_ticks=10)
    for _ in range(10):
        att.update()
    rate = 20.0  # °/s: roll right side down for 0.5 s, to 10°
    roll = 0.0
    for _ in range(25):
        roll += rate * DT
        chip.set_motion(tilted_gravity(math.radians(roll), 0.0), [0.0, rate, 0.0])
        att.update()
    chip.set_motion(tilted_gravity(math.radians(roll), 0.0), [0.0, 0.0, 0.0])
    for _ in range(10):
        tilt = att.update()
    assert math.degrees(tilt.roll) == pytest.approx(10.0, abs=0.5)


@pytest.mark.parametrize("fault", ["frozen", "silent", "nan"])
def test_an_imu_that_freezes_goes_silent_or_returns_nan_fails_with_one_warning(fault, caplog):
    bus, chip, imu = imu_on_bus()
    att = Attitude(imu, DT, calibration_ticks=10)
    for _ in range(20):
        att.update()
    assert att.status is ImuStatus.READY and att.tilt is not None
    if fault == "frozen":
        chip.freeze()  # still answering, the data registers no longer change
    elif fault == "silent":
        bus.remove_device(imu.address)
    else:
        imu.gyro_bias_dps = np.array([math.nan, 0.0, 0.0])  # a corrupted estimate: the sample is not finite
    with caplog.at_level(logging.WARNING):
        for _ in range(FROZEN_TICKS + 5):
            att.update()
    assert att.status is ImuStatus.FAILED and att.tilt is None and att.update() is None
    assert "0x68" in att.failure
    warnings = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "levelling is off" in warnings[0].getMessage()
    assert {"frozen": "frozen", "silent": "stopped answering", "nan": "non-finite"}[fault] in att.failure


def test_a_live_chip_with_noise_is_never_taken_for_frozen():
    _, _, imu = imu_on_bus()
    att = Attitude(imu, DT, calibration_ticks=10)
    for _ in range(500):
        att.update()
    assert att.status is ImuStatus.READY
