"""The daemon's bridge hookup: telemetry out to a bridge's thread, its operators' commands in, closed on every way out."""

from __future__ import annotations

import threading
import time

import pytest

from hexapod.app.backend import Backend
from hexapod.app.daemon import RunOptions, run
from hexapod.app.exitcode import ExitCode
from hexapod.bridges import BridgeError, Endpoint, is_loopback, parse_endpoint
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command


class ProbeBridge:
    """A bridge on its own thread that reads every sample it can and drives once the robot stands."""

    def __init__(self, name="probe", *, teleop=True, fail=False, drive=None) -> None:
        self.name, self.teleop, self.fail = name, teleop, fail
        self.drive = drive or Command(80.0)
        self.samples = []
        self.closed = 0
        self.started_with = None
        self._thread = None

    def start(self, hub, teleop):
        self.started_with = (hub, teleop)
        if self.fail:
            raise BridgeError("probe: port 1 is in use")
        self._thread = threading.Thread(target=self._run, args=(hub, teleop), daemon=True)
        self._thread.start()

    def _run(self, hub, teleop):
        last = -1
        while True:
            sample = hub.wait_newer(last, 1.0)
            if sample is None:
                if hub.closed:
                    return
                continue
            last = sample.tick
            self.samples.append(sample)
            if teleop is not None and sample.report.state in ("standing", "walking"):
                teleop.submit("client-1", self.drive)

    def close(self):
        self.closed += 1
        if self._thread is not None:
            self._thread.join(timeout=5)
            assert not self._thread.is_alive(), "the hub's close must wake the bridge's reader"


def _bus(config):
    return FakeBus(addresses=[b.address for b in config.boards.values()])


def _backend(bus):
    return Backend.emulated(bus, virtual_time=False)  # the wall clock: the bridges' threads see real time pass


def test_a_remote_operator_drives_through_the_hub_and_the_bridge_is_closed(config, capsys):
    probe, watcher = ProbeBridge(), ProbeBridge("watcher", teleop=False)
    code = run(config, RunOptions(input="none", duration=4.0, status_line=False), backend=_backend(_bus(config)),
               bridges=[probe, watcher])
    assert code == 0
    assert probe.closed == watcher.closed == 1
    assert probe.started_with[1].name == "probe" and watcher.started_with[1] is None
    assert probe.started_with[0] is watcher.started_with[0]  # one hub for all
    samples = probe.samples
    assert len(samples) > 100 and [s.tick for s in samples] == sorted({s.tick for s in samples})
    walking = [s for s in samples if s.report.state == "walking"]
    assert walking and {s.extra["driver"] for s in walking} == {"probe"}
    assert walking[-1].report.odometry.x > 50.0  # mm forward, REP 103
    assert samples[-1].report.state == "off"  # the bridges outlive the sit-down
    assert all(len(s.extra["swing"]) == 6 for s in samples)
    ts = [s.t for s in samples]
    assert ts == sorted(ts) and ts[0] >= 0.0


def test_the_local_input_keeps_precedence_over_a_remote(config, tmp_path):
    script = tmp_path / "walk.toml"
    script.write_text('[[commands]]\nat = 0.0\naction = "stand"\n\n[[commands]]\nat = 2.5\nspeed = -60.0\n',
                      encoding="utf-8")
    probe = ProbeBridge()
    assert run(config, RunOptions(input=f"script:{script}", duration=5.0, status_line=False), backend=_backend(_bus(config)),
               bridges=[probe]) == 0
    drivers = [s.extra["driver"] for s in probe.samples if s.report.state == "walking"]
    assert "probe" in drivers and drivers[-1] == "local"  # the script's command takes over from the remote
    assert probe.samples[-1].report.odometry.x < [s for s in probe.samples if s.extra["driver"] == "probe"][-1].report.odometry.x


def test_a_bridge_that_cannot_start_exits_2_before_any_byte_and_is_closed(config, capsys):
    bus = _bus(config)
    first, broken = ProbeBridge("first"), ProbeBridge("broken", fail=True)
    assert run(config, RunOptions(input="none", duration=1.0), backend=_backend(bus), bridges=[first, broken]) == ExitCode.CONFIG
    assert "probe: port 1 is in use" in capsys.readouterr().err
    assert first.closed == broken.closed == 1
    assert bus.message_count == 0, "nothing may reach the boards before the bridges run"


def test_bridges_are_closed_after_a_fatal_hardware_error(config, capsys):
    bus = _bus(config)
    probe = ProbeBridge()
    threading.Timer(1.5, lambda: setattr(bus, "nack_probability", 1.0)).start()  # the bus dies for good
    code = run(config, RunOptions(input="none", duration=10.0, status_line=False), backend=_backend(bus), bridges=[probe])
    assert code == ExitCode.HARDWARE and probe.closed == 1
    assert probe.samples


@pytest.mark.parametrize(("text", "expected"), [
    ("8765", Endpoint("127.0.0.1", 8765)),
    ("0", Endpoint("127.0.0.1", 0)),
    ("0.0.0.0:9000", Endpoint("0.0.0.0", 9000)),
    ("localhost:", Endpoint("localhost", 8765)),
    ("[::1]:8766", Endpoint("::1", 8766)),
])
def test_endpoints_default_to_localhost(text, expected):
    assert parse_endpoint(text, default_port=8765, option="--foxglove") == expected


@pytest.mark.parametrize("text", ["http", "1.2.3.4:70000", ":8765", "[::1]8765", "host:port"])
def test_bad_endpoints_are_named(text):
    with pytest.raises(BridgeError, match="--foxglove"):
        parse_endpoint(text, default_port=8765, option="--foxglove")


def test_loopback_addresses():
    assert is_loopback("127.0.0.1") and is_loopback("127.1.2.3") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.0.2.1") and not is_loopback("robot.local")


def test_hub_readers_wake_when_it_closes():
    from hexapod.control.telemetry import TelemetryHub

    hub = TelemetryHub()
    t0 = time.monotonic()
    threading.Timer(0.1, hub.close).start()
    assert hub.wait_newer(-1, 5.0) is None and time.monotonic() - t0 < 2.0
