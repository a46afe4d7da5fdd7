"""A model of the kernel's i2c-dev under the REAL smbus2.SMBus, over a FakeBus (test helper).

smbus2 opens /dev/i2c-N with `os.open` and talks to it only with `fcntl.ioctl`
(imported into its module as `ioctl`): I2C_FUNCS, I2C_SLAVE, I2C_SMBUS and
I2C_RDWR. `install_kernel` replaces `os.open`/`os.close` (for /dev/i2c-1
only) and `smbus2.smbus2.ioctl` with `KernelI2cDev`, which decodes the C
structures smbus2 really builds, straight from memory —

    struct i2c_rdwr_ioctl_data { struct i2c_msg *msgs; __u32 nmsgs; };
    struct i2c_msg { __u16 addr; __u16 flags; __u16 len; __u8 *buf; };
    struct i2c_smbus_ioctl_data { __u8 read_write; __u8 command; __u32 size; union i2c_smbus_data *data; };

— and turns every request into raw I2C messages the way the kernel's SMBus
emulation does on a plain-I2C adapter such as the Raspberry Pi's. Any driver
of this project can so be tested through smbus2's own code.
"""

from __future__ import annotations

import ctypes
import errno
import os
import struct

import smbus2.smbus2 as smbus2_module

from hexapod.emulators.pca9685 import FakeBus

FAKE_FD = 987
I2C_SLAVE, I2C_SLAVE_FORCE, I2C_FUNCS, I2C_RDWR, I2C_SMBUS = 0x0703, 0x0706, 0x0705, 0x0707, 0x0720
I2C_M_RD = 0x0001
SMBUS_READ, SMBUS_WRITE = 1, 0
SMBUS_QUICK, SMBUS_BYTE, SMBUS_BYTE_DATA, SMBUS_WORD_DATA, SMBUS_I2C_BLOCK_DATA = 0, 1, 2, 3, 8
FUNC_I2C, FUNC_SMBUS_EMUL = 0x00000001, 0x0EFF0008

RDWR_DATA = "@PI"  # msgs pointer, nmsgs
I2C_MSG = "@HHHP"  # addr, flags, len, buf pointer (native alignment pads before the pointer)
SMBUS_DATA = "@BBIP"  # read_write, command, size, data pointer
SMBUS_UNION_SIZE = 34  # union i2c_smbus_data: __u8 block[I2C_SMBUS_BLOCK_MAX + 2]


class KernelI2cDev:
    """What /dev/i2c-1 does with smbus2's ioctls, over a FakeBus. Records every raw transfer."""

    def __init__(self, bus: FakeBus, funcs: int) -> None:
        self.bus = bus
        self.funcs = funcs
        self.address: int | None = None
        self.transfers: list[list[tuple[int, int, bytes | int]]] = []
        self.requests: list[int] = []
        self.closed = False

    def ioctl(self, fd, request, arg=0, *rest):
        assert fd == FAKE_FD
        self.requests.append(request)
        if request == I2C_FUNCS:
            size = ctypes.sizeof(arg)  # unsigned long *
            ctypes.memmove(ctypes.addressof(arg), struct.pack("@L", self.funcs)[:size], size)
            return 0
        if request in (I2C_SLAVE, I2C_SLAVE_FORCE):
            self.address = int(arg)
            return 0
        if request == I2C_RDWR:
            return self._rdwr(ctypes.addressof(arg))
        if request == I2C_SMBUS:
            return self._smbus(ctypes.addressof(arg))
        raise OSError(errno.ENOTTY, os.strerror(errno.ENOTTY))

    def _transfer(self, messages):
        self.transfers.append(list(messages))
        return self.bus.transfer([(addr, bool(flags & I2C_M_RD), payload) for addr, flags, payload in messages],
                                 kind="ioctl")

    def _rdwr(self, base: int) -> int:
        if not self.funcs & FUNC_I2C:
            raise OSError(errno.EOPNOTSUPP, os.strerror(errno.EOPNOTSUPP))
        msgs_ptr, nmsgs = struct.unpack(RDWR_DATA, ctypes.string_at(base, struct.calcsize(RDWR_DATA)))
        stride = struct.calcsize(I2C_MSG + "0P")  # array element size, with trailing padding
        decoded = []
        for i in range(nmsgs):
            addr, flags, length, buf = struct.unpack(I2C_MSG, ctypes.string_at(msgs_ptr + i * stride,
                                                                               struct.calcsize(I2C_MSG)))
            decoded.append((addr, flags, length, buf))
        messages = [(addr, flags, length if flags & I2C_M_RD else ctypes.string_at(buf, length))
                    for addr, flags, length, buf in decoded]
        results = iter(self._transfer(messages))
        for _addr, flags, length, buf in decoded:
            if flags & I2C_M_RD:
                ctypes.memmove(buf, next(results), length)
        return nmsgs

    def _smbus(self, base: int) -> int:
        read_write, command, size, data_ptr = struct.unpack(SMBUS_DATA,
                                                            ctypes.string_at(base, struct.calcsize(SMBUS_DATA)))
        data = bytearray(ctypes.string_at(data_ptr, SMBUS_UNION_SIZE)) if data_ptr else bytearray(SMBUS_UNION_SIZE)
        a = self.address
        write = read_write == SMBUS_WRITE
        if size == SMBUS_QUICK:
            self._transfer([(a, 0 if write else I2C_M_RD, b"" if write else 0)])
        elif size == SMBUS_BYTE:
            if write:
                self._transfer([(a, 0, bytes((command,)))])
            else:
                data[0] = self._transfer([(a, I2C_M_RD, 1)])[0][0]
        elif size in (SMBUS_BYTE_DATA, SMBUS_WORD_DATA):
            n = 1 if size == SMBUS_BYTE_DATA else 2
            if write:
                self._transfer([(a, 0, bytes((command, *data[:n])))])
            else:
                data[:n] = self._transfer([(a, 0, bytes((command,))), (a, I2C_M_RD, n)])[0]
        elif size == SMBUS_I2C_BLOCK_DATA:
            n = data[0]
            if write:
                self._transfer([(a, 0, bytes((command, *data[1:1 + n])))])
            else:
                data[1:1 + n] = self._transfer([(a, 0, bytes((command,))), (a, I2C_M_RD, n)])[0]
        else:
            raise OSError(errno.EOPNOTSUPP, os.strerror(errno.EOPNOTSUPP))
        if not write:
            ctypes.memmove(data_ptr, bytes(data), SMBUS_UNION_SIZE)
        return 0


def install_kernel(monkeypatch, bus: FakeBus, funcs: int = FUNC_SMBUS_EMUL | FUNC_I2C) -> KernelI2cDev:
    """Route smbus2.SMBus(1) to `bus` through a KernelI2cDev (undone by monkeypatch at the test's end)."""
    dev = KernelI2cDev(bus, funcs)
    real_open, real_close = os.open, os.close

    def fake_open(path, flags, *args, **kwargs):
        if path == "/dev/i2c-1":
            assert flags & os.O_RDWR
            return FAKE_FD
        return real_open(path, flags, *args, **kwargs)

    def fake_close(fd):
        if fd == FAKE_FD:
            dev.closed = True
            return None
        return real_close(fd)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(os, "close", fake_close)
    monkeypatch.setattr(smbus2_module, "ioctl", dev.ioctl)
    return dev
