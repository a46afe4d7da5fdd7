"""The battery sensors' drivers against their register-level emulators, on the bus the PCA9685 boards share.

Every expected number is worked by hand from the datasheets (TI SBOS448G
INA219, SBOS547B INA226, SBAS444D ADS1115) and written out as a literal, so
a wrong constant in a driver (which its emulator shares) still fails here.
"""

from __future__ import annotations

import math

import pytest
import smbus2

from hexapod.drivers.ads1115 import ADS1115, NotReady, pga_for
from hexapod.drivers.ina219 import INA219
from hexapod.drivers.ina226 import INA226
from hexapod.drivers.registers import swap16
from hexapod.emulators import FakeADS1115, FakeBus, FakeINA219, FakeINA226
from hexapod.pca9685 import HardwareError
from tests.kernel_i2c import FUNC_I2C, FUNC_SMBUS_EMUL, I2C_M_RD, install_kernel


def _writes(bus: FakeBus, address: int) -> list[bytes]:
    """Every register write to `address` (register byte + data, as on the wire; not a read's pointer byte)."""
    return [bytes((t.register, *t.data)) for t in bus.transactions
            if t.address == address and not t.read and t.ok and t.data]


def _reads(bus: FakeBus, address: int) -> list[tuple[int, bytes]]:
    return [(t.register, t.data) for t in bus.transactions if t.address == address and t.read]


# -- INA219 -------------------------------------------------------------------------------------------


def test_ina219_begin_resets_then_writes_its_configuration_msb_first():
    bus = FakeBus()
    chip = bus.attach(FakeINA219(0x44, shunt_ohms=0.1))
    INA219(bus, 0x44, 0.1).begin()
    # RST = bit 15; then BRNG (bit 13) | PG = 11 (bits 12:11) | BADC = SADC = 1011 (8 × 12-bit) | MODE = 111:
    # 0x2000 + 0x1800 + 0x0580 + 0x0058 + 0x0007 = 0x3DDF.
    assert _writes(bus, 0x44)[-2:] == [b"\x00\x80\x00", b"\x00\x3d\xdf"]
    assert chip.regs[0x00] == 0x3DDF
    # The boards at 0x40/0x41 saw nothing.
    assert all(t.address == 0x44 for t in bus.transactions)


def test_ina219_decodes_shunt_and_bus_voltage_by_hand():
    bus = FakeBus()
    chip = bus.attach(FakeINA219(0x44, shunt_ohms=0.1))
    sensor = INA219(bus, 0x44, 0.1)
    sensor.begin()
    chip.set_pack(12.0, 2.0)  # 2 A through 0.1 Ω: 0.2 V across the shunt, 11.8 V at IN−
    bus.clear_log()
    reading = sensor.read()
    # Shunt: 0.2 V / 10 µV = 20000 = 0x4E20. Bus: 11.8 V / 4 mV = 2950, << 3 = 23600, | CNVR (bit 1) = 0x5C32.
    assert _reads(bus, 0x44) == [(0x01, b"\x4e\x20"), (0x02, b"\x5c\x32")]
    assert reading.volts == pytest.approx(2950 * 0.004 + 20000 * 10e-6)  # 12.0 V at IN+: the pack
    assert reading.amps == pytest.approx(2.0)
    assert not reading.saturated


def test_ina219_charging_current_is_negative_and_beyond_320_mv_saturates():
    bus = FakeBus()
    chip = bus.attach(FakeINA219(0x45, shunt_ohms=0.1))
    sensor = INA219(bus, 0x45, 0.1)
    sensor.begin()
    chip.set_pack(12.0, -0.5)  # −0.05 V = −5000 counts = 0xEC78 in two's complement
    bus.clear_log()
    reading = sensor.read()
    assert _reads(bus, 0x45)[0] == (0x01, b"\xec\x78")
    assert reading.amps == pytest.approx(-0.5)
    # 5 A through the stock 0.1 Ω module would be 0.5 V: the ADC stops at 320 mV = 32000 counts = 3.2 A.
    assert sensor.max_amps == pytest.approx(3.2)
    chip.set_pack(12.0, 5.0)
    reading = sensor.read()
    assert reading.saturated and reading.amps == pytest.approx(3.2)


def test_ina219_that_is_not_an_ina219_is_named():
    bus = FakeBus()  # the PCA9685 at 0x40 answers, but not like an INA219 (CONFIG after RST ≠ 0x399F)
    with pytest.raises(HardwareError, match=r"INA219 battery sensor at 0x40 .*CONFIG reads 0x"):
        INA219(bus, 0x40, 0.1, bus_number=1).begin()


# -- INA226 -------------------------------------------------------------------------------------------


def test_ina226_checks_its_ids_and_writes_16_averages():
    bus = FakeBus()
    bus.attach(FakeINA226(0x4A, shunt_ohms=0.01))
    INA226(bus, 0x4A, 0.01).begin()
    reads = _reads(bus, 0x4A)
    assert reads[:2] == [(0xFE, b"\x54\x49"), (0xFF, b"\x22\x60")]  # "TI", die 0x2260
    # Bits 14:12 = 100, AVG = 010 (16), VBUSCT = VSHCT = 100 (1.1 ms), MODE = 111: 0x4000 + 0x0400 + 0x0100
    # + 0x0020 + 0x0007 = 0x4527.
    assert _writes(bus, 0x4A)[-1] == b"\x00\x45\x27"


def test_ina226_decodes_by_hand():
    bus = FakeBus()
    chip = bus.attach(FakeINA226(0x4A, shunt_ohms=0.01))
    sensor = INA226(bus, 0x4A, 0.01)
    sensor.begin()
    chip.set_pack(12.0, 5.0)  # 5 A × 10 mΩ = 50 mV; IN− at 11.95 V
    bus.clear_log()
    reading = sensor.read()
    # Shunt: 0.05 V / 2.5 µV = 20000 = 0x4E20. Bus: 11.95 V / 1.25 mV = 9560 = 0x2558.
    assert _reads(bus, 0x4A) == [(0x01, b"\x4e\x20"), (0x02, b"\x25\x58")]
    assert reading.volts == pytest.approx(9560 * 1.25e-3 + 20000 * 2.5e-6)
    assert reading.amps == pytest.approx(5.0)
    # 10 A would be 100 mV, beyond +81.92 mV (32767 counts): saturated, at 8.19 A.
    chip.set_pack(12.0, 10.0)
    reading = sensor.read()
    assert reading.saturated and reading.amps == pytest.approx(32767 * 2.5e-6 / 0.01)


def test_ina226_with_a_wrong_manufacturer_id_is_refused():
    bus = FakeBus()
    chip = bus.attach(FakeINA226(0x4A))
    chip.regs[0xFE] = 0x1234
    with pytest.raises(HardwareError, match=r"INA226 battery sensor at 0x4A .*0x1234"):
        INA226(bus, 0x4A).begin()


# -- ADS1115 ------------------------------------------------------------------------------------------


def test_ads1115_picks_the_range_and_decodes_through_the_divider():
    # A full 3S pack (3 × 4.35 = 13.05 V) over a ratio of 4 is 3.2625 V at the pin: the ±4.096 V range (PGA 001).
    assert pga_for(13.05 / 4) == 1
    assert pga_for(2.0) == 2 and pga_for(6.0) == 0
    bus = FakeBus()
    chip = bus.attach(FakeADS1115(0x48, channel=1, ratio=4.0))
    sensor = ADS1115(bus, 0x48, channel=1, ratio=4.0, max_volts=13.05)
    sensor.begin()
    # OS (0x8000) | MUX 101 = AIN1 vs GND (0x5000) | PGA 001 (0x0200) | single-shot (0x0100) | 128 SPS (0x0080)
    # | comparator off (0x0003) = 0xD383.
    assert _writes(bus, 0x48)[-1] == b"\x01\xd3\x83"
    chip.set_pack(11.1)  # 2.775 V at AIN1: 2.775 / 4.096 × 32768 = 22200 = 0x56B8
    sensor.read()  # takes begin()'s conversion (made at 0 V) and starts one at 11.1 V
    bus.clear_log()
    reading = sensor.read()
    assert (0x00, b"\x56\xb8") in _reads(bus, 0x48)
    assert reading.volts == pytest.approx(22200 * 4.096 / 32768 * 4.0)
    assert reading.amps is None


def test_ads1115_reset_by_a_general_call_gives_no_reading_once_then_recovers():
    bus = FakeBus()
    chip = bus.attach(FakeADS1115(0x49, channel=0, ratio=4.0))
    chip.set_pack(11.1)
    sensor = ADS1115(bus, 0x49, channel=0, ratio=4.0, max_volts=13.05)
    sensor.begin()
    assert sensor.read().volts == pytest.approx(11.1, abs=0.001)
    bus.write_byte(0x00, 0x06)  # general-call reset: CONFIG back to 0x8583, the PCA9685s reset too
    assert chip.regs[0x01] == 0x8583
    with pytest.raises(NotReady, match="0x8583"):
        sensor.read()
    sensor.read()  # the conversion restarted by the previous read
    assert sensor.read().volts == pytest.approx(11.1, abs=0.001)


def test_absent_sensor_is_a_hardware_error_naming_the_address():
    bus = FakeBus()
    for sensor in (INA219(bus, 0x44, bus_number=1), INA226(bus, 0x45, bus_number=1),
                   ADS1115(bus, 0x48, ratio=4.0, bus_number=1)):
        with pytest.raises(HardwareError, match=rf"(?s){sensor.CHIP} battery sensor at 0x{sensor.address:02X} on I2C "
                                                r"bus 1 .*does not answer.*i2cdetect -y 1") as info:
            sensor.begin()
        assert info.value.address == sensor.address


def test_word_byte_order_is_swapped_both_ways():
    assert swap16(0x3DDF) == 0xDF3D
    bus = FakeBus()
    chip = bus.attach(FakeINA219(0x44))
    # SMBus word reads are little-endian: the chip's MSB (sent first) is the low byte of read_word_data.
    assert bus.read_word_data(0x44, 0x00) == 0x9F39  # CONFIG 0x399F after power-on
    assert not math.isnan(chip.volts)


def test_ina219_emulator_computes_current_and_power_from_its_calibration():
    # Datasheet programming example, by hand: 0.1 Ω, Current_LSB = 100 µA → CAL = trunc(0.04096 / (100e-6 · 0.1))
    # = 4096; Power_LSB = 20 · Current_LSB = 2 mW.
    bus = FakeBus()
    chip = bus.attach(FakeINA219(0x44, shunt_ohms=0.1))
    chip.set_pack(12.0, 2.0)
    assert bus.read_word_data(0x44, 0x04) == 0  # CURRENT reads 0 until calibrated
    bus.write_word_data(0x44, 0x05, swap16(4096))
    current = swap16(bus.read_word_data(0x44, 0x04))
    power = swap16(bus.read_word_data(0x44, 0x03))
    assert current == 20000  # 20000 shunt counts · 4096 / 4096 → 20000 · 100 µA = 2 A
    assert power == 11800  # 20000 · 2950 / 5000 → 11800 · 2 mW = 23.6 W = 11.8 V at IN− · 2 A


@pytest.mark.parametrize("funcs", ["i2c", "smbus-only"])
def test_ina226_through_real_smbus2(monkeypatch, funcs):
    # smbus2's own read_word_data/write_word_data over the kernel model: the byte order is proven, not assumed.
    fake = FakeBus()
    chip = fake.attach(FakeINA226(0x4A, shunt_ohms=0.01))
    chip.set_pack(12.0, 5.0)
    kernel = install_kernel(monkeypatch, fake, FUNC_SMBUS_EMUL | (FUNC_I2C if funcs == "i2c" else 0))
    with smbus2.SMBus(1) as smbus:
        sensor = INA226(smbus, 0x4A, 0.01, bus_number=1)
        sensor.begin()
        assert kernel.transfers[-2] == [(0x4A, 0, b"\x00\x45\x27")]  # CONFIG = 0x4527, MSB first on the wire
        kernel.transfers.clear()
        reading = sensor.read()
    assert kernel.transfers == [[(0x4A, 0, b"\x01"), (0x4A, I2C_M_RD, 2)], [(0x4A, 0, b"\x02"), (0x4A, I2C_M_RD, 2)]]
    assert reading.volts == pytest.approx(12.0) and reading.amps == pytest.approx(5.0)
