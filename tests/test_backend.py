"""The hardware seam: `SMBusLike`, the backends `open_backend` returns, and the exit codes."""

from __future__ import annotations

import configparser
import inspect
import os
from contextlib import ExitStack

import pytest
import smbus2

from hexapod.app.backend import Backend, BusKind, open_backend
from hexapod.app.exitcode import ExitCode
from hexapod.emulators import FakeBus
from hexapod.pca9685 import HardwareError, SMBusLike

from .conftest import ROOT

PROTOCOL_METHODS = ("read_byte_data", "write_byte_data", "read_i2c_block_data", "write_i2c_block_data",
                    "i2c_rdwr", "close")


@pytest.mark.parametrize("bus_type", [smbus2.SMBus, FakeBus], ids=["smbus2.SMBus", "FakeBus"])
def test_every_bus_takes_the_calls_the_driver_makes(bus_type):
    # The driver calls these positionally with the protocol's parameters; each bus must accept them.
    for name in PROTOCOL_METHODS:
        protocol = inspect.signature(getattr(SMBusLike, name))
        actual = inspect.signature(getattr(bus_type, name))
        args = [p.name for p in protocol.parameters.values() if p.kind is p.POSITIONAL_OR_KEYWORD]
        actual.bind(*args)  # TypeError if a parameter is missing or one more is required
    assert isinstance(bus_type(), SMBusLike) and isinstance(bus_type().funcs, int)


def test_the_fake_backend_is_its_own_emulator_and_runs_on_virtual_time(config):
    with ExitStack() as stack:
        backend = open_backend("fake", config, stack, virtual_time=True)
        assert backend.kind is BusKind.FAKE and backend.emulator is backend.bus and backend.simulation is None
        assert sorted(backend.emulator.devices) == [0x40, 0x41]
        t0 = backend.clock()
        backend.sleep(2.5)
        assert backend.clock() - t0 == 2.5  # at once, no wall-clock time
        wall = open_backend(BusKind.FAKE, config, stack)
        assert wall.clock is not backend.clock and wall.emulator is not None


@pytest.mark.skipif(os.path.exists("/dev/i2c-1"), reason="this machine has a real I2C bus 1")
def test_the_i2c_backend_without_a_bus_says_what_to_fix(config):
    with ExitStack() as stack, pytest.raises(HardwareError, match=r"/dev/i2c-1(.|\n)*raspi-config"):
        open_backend(BusKind.I2C, config, stack)
    with ExitStack() as stack, pytest.raises(ValueError, match="unknown bus 'can'"):
        open_backend("can", config, stack)


def test_the_sim_backend_runs_in_lockstep_with_the_physics(config):
    pytest.importorskip("mujoco")
    with ExitStack() as stack:
        backend = open_backend(BusKind.SIM, config, stack)
        sim = backend.simulation
        assert sim is not None and backend.bus is sim.bus and backend.emulator is sim.bus
        backend.sleep(0.1)
        assert backend.clock() == sim.clock() == pytest.approx(0.1)
    assert Backend.simulated(sim).kind is BusKind.SIM


def test_the_service_does_not_restart_on_the_config_exit_code():
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.read(ROOT / "systemd" / "hexapod.service", encoding="utf-8")
    assert [int(v) for v in unit["Service"]["RestartPreventExitStatus"].split()] == [ExitCode.CONFIG]
    assert (ExitCode.OK, ExitCode.HARDWARE, ExitCode.CONFIG) == (0, 1, 2)
