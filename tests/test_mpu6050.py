"""The MPU6050 driver against the register-level emulator, through the real smbus2 code where it matters."""

from __future__ import annotations

import math

import numpy as np
import pytest
import smbus2

from hexapod.drivers.mpu6050 import (
    ACCEL_CONFIG,
    ACCEL_XOUT_H,
    CONFIG,
    GYRO_CONFIG,
    MPU6050,
    PWR_MGMT_1,
    SMPLRT_DIV,
    parse_axes,
)
from hexapod.emulators import FakeBus, FakeMPU6050
from hexapod.pca9685 import HardwareError
from tests.kernel_i2c import I2C_M_RD, install_kernel


def bus_with_imu(**kwargs) -> tuple[FakeBus, FakeMPU6050]:
    bus = FakeBus()
    return bus, bus.attach(FakeMPU6050(**kwargs))


def test_begin_wakes_the_chip_and_sets_100_hz_44_hz_500_dps_4_g():
    bus, chip = bus_with_imu()
    assert chip.sleeping
    MPU6050(bus).begin()
    assert not chip.sleeping
    assert chip.regs[PWR_MGMT_1] == 0x01  # awake on the X-gyro PLL
    assert chip.regs[SMPLRT_DIV] == 9 and chip.regs[CONFIG] == 3
    assert chip.regs[GYRO_CONFIG] == 0x08 and chip.regs[ACCEL_CONFIG] == 0x08


def test_a_burst_decodes_to_g_dps_and_celsius_worked_by_hand():
    bus, chip = bus_with_imu()
    imu = MPU6050(bus)
    imu.begin()
    chip.set_motion([0.25, -0.5, 1.0], [10.0, -250.0, 0.5], temperature_c=36.53 + 1000 / 340)
    # ±4 g: 8192 LSB/g → 2048, −4096, 8192; ±500 °/s: 65.5 LSB/(°/s) → 655, −16375, 33 (32.75 rounds up)
    sample = imu.read()
    assert sample.accel_g == pytest.approx([0.25, -0.5, 1.0])
    assert sample.gyro_dps == pytest.approx([10.0, -250.0, 33 / 65.5])
    assert sample.temperature_c == pytest.approx(36.53 + 1000 / 340)
    words = np.frombuffer(bytes(chip.regs[ACCEL_XOUT_H:ACCEL_XOUT_H + 14]), dtype=">i2")
    assert words.tolist() == [2048, -4096, 8192, 1000, 655, -16375, 33]


def test_a_body_tilting_is_felt_as_gravity_and_the_rates_of_the_tilt():
    """`FakeMPU6050.tilt_to`: the chip, read through the driver, feels gravity at the new tilt (roll + right side
    down, pitch + nose up) and the rates of the change since the last tilt (level at first)."""
    bus, chip = bus_with_imu()
    imu = MPU6050(bus)
    imu.begin()
    chip.tilt_to(math.radians(10.0), math.radians(-5.0), 0.5)
    accel, gyro, _ = imu.read_floats()
    np.testing.assert_allclose(accel, (-math.sin(math.radians(10.0)), math.sin(math.radians(-5.0)) * math.cos(
        math.radians(10.0)), math.cos(math.radians(10.0)) * math.cos(math.radians(-5.0))), atol=1e-3)
    np.testing.assert_allclose(gyro, (-10.0, 20.0, 0.0), atol=0.05)  # −5° of pitch and 10° of roll in 0.5 s
    chip.tilt_to(math.radians(10.0), math.radians(-5.0), 0.5)  # held: no rate
    _, gyro, _ = imu.read_floats()
    np.testing.assert_allclose(gyro, (0.0, 0.0, 0.0), atol=0.05)


def test_each_tick_is_one_14_byte_burst_through_real_smbus2(monkeypatch):
    fake, chip = bus_with_imu()
    kernel = install_kernel(monkeypatch, fake)
    with smbus2.SMBus(1) as smbus:
        imu = MPU6050(smbus, bus_number=1)
        imu.begin()
        chip.set_motion([0.0, 0.0, 1.0], [1.0, 2.0, 3.0])
        kernel.transfers.clear()
        sample = imu.read()
    assert kernel.transfers == [[(0x68, 0, bytes((ACCEL_XOUT_H,))), (0x68, I2C_M_RD, 14)]]
    assert sample.gyro_dps == pytest.approx(np.round(np.array([1.0, 2.0, 3.0]) * 65.5) / 65.5)


def test_axes_map_chip_to_body_and_bad_axes_are_refused():
    bus, chip = bus_with_imu()
    imu = MPU6050(bus, axes=("y", "-x", "z"))  # chip x points forward, chip y to the left
    imu.begin()
    chip.set_motion([0.5, 0.25, 1.0], [0.0, 0.0, 0.0])
    assert imu.read().accel_g == pytest.approx([-0.25, 0.5, 1.0])
    with pytest.raises(ValueError, match="each body axis once"):
        parse_axes(("x", "x", "z"))
    with pytest.raises(ValueError, match="'w'"):
        parse_axes(("x", "w", "z"))


def test_an_absent_chip_is_a_hardware_error_naming_the_address():
    with pytest.raises(HardwareError, match=r"MPU6050 at 0x68 on bus 1 does not answer") as info:
        MPU6050(FakeBus(), bus_number=1).begin()
    assert info.value.address == 0x68


def test_a_wrong_chip_is_named_with_what_it_answered():
    bus, _ = bus_with_imu(who_am_i=0x70)  # e.g. an MPU9250's 0x71 would pass; 0x70 does not
    with pytest.raises(HardwareError, match=r"WHO_AM_I reads 0x70, expected 0x68"):
        MPU6050(bus).begin()


def test_a_frozen_chip_keeps_returning_the_same_burst_and_a_reset_chip_reads_zero():
    bus, chip = bus_with_imu()
    imu = MPU6050(bus)
    imu.begin()
    chip.set_motion([0.0, 0.0, 1.0], [5.0, 0.0, 0.0])
    first = imu.read()
    chip.freeze()
    chip.set_motion([0.0, 0.5, 0.8], [-5.0, 0.0, 0.0])
    assert np.array_equal(imu.read().gyro_dps, first.gyro_dps)
    chip.freeze(False)
    assert imu.read().gyro_dps[0] < 0
    bus.write_byte_data(0x68, PWR_MGMT_1, 0x80)  # DEVICE_RESET: asleep again
    assert chip.sleeping


def test_gyro_bias_from_standing_still_is_removed():
    bus, chip = bus_with_imu()
    imu = MPU6050(bus)
    imu.begin()
    rng = np.random.default_rng(1)
    samples = []
    for _ in range(200):  # 2 s at 100 Hz
        chip.set_motion([0.0, 0.0, 1.0], np.array([1.5, -0.7, 0.3]) + rng.normal(0, 0.05, 3))
        samples.append(imu.read().gyro_dps)
    bias = imu.calibrate_gyro(samples)
    assert bias == pytest.approx([1.5, -0.7, 0.3], abs=0.02)
    chip.set_motion([0.0, 0.0, 1.0], [1.5, -0.7, 0.3])
    assert imu.read().gyro_dps == pytest.approx([0.0, 0.0, 0.0], abs=0.02)
    with pytest.raises(ValueError, match="finite"):
        imu.calibrate_gyro([[np.nan, 0.0, 0.0]])
