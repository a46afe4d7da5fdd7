"""The driver through the REAL smbus2.SMBus, with only the kernel boundary replaced.

smbus2 opens /dev/i2c-N with `os.open` and talks to it only with `fcntl.ioctl`
(imported into its module as `ioctl`): I2C_FUNCS, I2C_SLAVE, I2C_SMBUS and
I2C_RDWR. Here `os.open`/`os.close` (for that one path) and `smbus2.smbus2.ioctl`
are replaced by a small model of the kernel's i2c-dev: it decodes the C
structures smbus2 really builds, straight from memory —

    struct i2c_rdwr_ioctl_data { struct i2c_msg *msgs; __u32 nmsgs; };
    struct i2c_msg { __u16 addr; __u16 flags; __u16 len; __u8 *buf; };
    struct i2c_smbus_ioctl_data { __u8 read_write; __u8 command; __u32 size; union i2c_smbus_data *data; };

— turns every request into raw I2C messages the way the kernel's SMBus
emulation does on a plain-I2C adapter such as the Raspberry Pi's, and feeds
them to a FakeBus. So the bytes the driver hands smbus2 are proven, not assumed.
"""

from __future__ import annotations

import ctypes
import struct

import numpy as np
import pytest
import smbus2
import smbus2.smbus2 as smbus2_module

from hexapod.config import load_config
from hexapod.drivers.servo import ServoArray
from hexapod.emulators.pca9685 import FakeBus
from hexapod.kinematics import body_to_leg, leg_inverse
from hexapod.pca9685 import AI, LED0_ON_L, MODE1, OUTDRV, PCA9685, HardwareError, channel_bytes
from tests.kernel_i2c import (
    FUNC_I2C,
    FUNC_SMBUS_EMUL,
    I2C_FUNCS,
    I2C_M_RD,
    I2C_MSG,
    RDWR_DATA,
    SMBUS_DATA,
    install_kernel,
)

CONFIG = load_config()


@pytest.fixture(params=["i2c", "smbus-only"])
def kernel(request, monkeypatch):
    funcs = FUNC_SMBUS_EMUL | (FUNC_I2C if request.param == "i2c" else 0)
    return install_kernel(monkeypatch, FakeBus(), funcs)


def test_struct_layouts_match_what_smbus2_builds():
    # The decoder reads raw memory; these are the kernel's layouts, checked against the ctypes sizes.
    assert struct.calcsize(I2C_MSG + "0P") == ctypes.sizeof(smbus2.i2c_msg)
    assert struct.calcsize(SMBUS_DATA) == ctypes.sizeof(smbus2_module.i2c_smbus_ioctl_data)
    assert struct.calcsize(RDWR_DATA) <= ctypes.sizeof(smbus2_module.i2c_rdwr_ioctl_data)


def test_servo_array_through_real_smbus2(kernel):
    q = leg_inverse(body_to_leg(CONFIG.start_positions, CONFIG.origins), CONFIG.geometry)
    with smbus2.SMBus(1) as smbus:
        assert I2C_FUNCS in kernel.requests  # smbus2 asked the adapter what it can do
        array = ServoArray(CONFIG, smbus, sleep=lambda _s: None)
        array.begin()
        fake = kernel.bus
        for address in (0x40, 0x41):
            dev = fake.device(address)
            assert dev.mode1 == AI and dev.mode2 == OUTDRV and dev.prescale == 121

        kernel.transfers.clear()
        counts = array.write(q)
        if kernel.funcs & FUNC_I2C:
            # One I2C_RDWR with both boards' blocks: one STOP, 2 messages, 2 × (1 + 37) = 76 bytes on the wire.
            assert len(kernel.transfers) == 1
            (transfer,) = kernel.transfers
            assert [(addr, flags, len(buf)) for addr, flags, buf in transfer] == [(0x40, 0, 37), (0x41, 0, 37)]
            for (_, _, buf), legs in zip(transfer, (counts[:3], counts[3:]), strict=True):
                assert buf == bytes((LED0_ON_L,)) + b"".join(channel_bytes(int(c)) for c in legs.ravel())
            assert sum(1 + len(buf) for _, _, buf in transfer) == 76
        else:
            # SMBus-only adapter: I2C block writes of at most 32 data bytes, whole channels: 8 + 1 per board.
            lengths = [(m[0][0], m[0][2][0], len(m[0][2]) - 1) for m in kernel.transfers]
            assert lengths == [(0x40, 0x06, 32), (0x40, 0x26, 4), (0x41, 0x06, 32), (0x41, 0x26, 4)]
        assert (fake.decode_counts(CONFIG) == counts).all()
        error = np.angle(np.exp(1j * (fake.decode_joint_angles(CONFIG) - q)))
        assert np.abs(error).max() < np.radians(0.34)

        # The health check's MODE1 read goes through I2C_SMBUS (byte data): register write + repeated-START read.
        kernel.transfers.clear()
        fake.brownout(0x41)
        assert not array.health_check(now=1e9)
        assert kernel.transfers[0] == [(0x40, 0, bytes((MODE1,))), (0x40, I2C_M_RD, 1)]
        assert (fake.decode_counts(CONFIG) == counts).all()
    assert kernel.closed


def test_missing_board_through_real_smbus2(kernel):
    kernel.bus.remove_device(0x41)
    with smbus2.SMBus(1) as smbus:
        chip = PCA9685(smbus, 0x41, name="right", bus_number=1, sleep=lambda _s: None)
        with pytest.raises(HardwareError) as info:
            chip.begin()
    assert "'right' at 0x41 on I2C bus 1" in str(info.value) and "i2cdetect -y 1" in str(info.value)
