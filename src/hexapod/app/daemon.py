"""`hexapod run`: the robot's control program.

Load and validate the robot description (exit 2 on a bad one, before any
byte reaches the bus), open the bus and the input, stand up, then run the
control loop until a signal, a "quit" from the input or --duration; then sit
down and release (or hold) the servos. A fatal hardware error does what the
hardware still allows (release the servos) and exits 1 so systemd restarts
the service.

Stop time on SIGTERM/SIGINT/SIGHUP: walking out the current steps (≤ one
gait period plus the deceleration ramp) and sitting down at [safety]
joint_speed; whatever is left after [safety] stop_timeout (8 s by default)
is cut short by releasing the servos. The unit's TimeoutStopSec (15 s) is
longer than that.

A critical battery ([power]) sits the robot down and releases (or holds) the
servos, but the program keeps running: the status line and the record go on
showing the pack, and standing up works again once it is restored.
`--battery FILE` scripts the pack the emulated sensor reads (--bus fake, --sim).
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexapod.app.backend import open_bus, open_input
from hexapod.app.systemd import Notifier
from hexapod.config import ConfigError, RobotConfig
from hexapod.control.loop import LoopStats, run_loop
from hexapod.emulators import load_voltage_profile
from hexapod.gait import Command
from hexapod.inputs import InputError
from hexapod.pca9685 import HardwareError
from hexapod.robot import Robot

__all__ = ["EXIT_CONFIG", "EXIT_HARDWARE", "RunOptions", "open_bus", "run"]

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_HARDWARE = 1
EXIT_CONFIG = 2


@dataclass
class RunOptions:
    bus: str = "i2c"
    input: str = "gamepad"
    duration: float | None = None
    record: Path | None = None
    realtime: bool = True
    status_line: bool | None = None
    integration: str | None = None
    responsiveness: str | None = None
    battery: Path | None = None
    """A voltage profile for the emulated battery sensor (--bus fake, --sim)."""


class _Signals:
    """SIGTERM, SIGINT and SIGHUP set a flag; the loop notices it at the next tick."""

    NAMES = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)

    def __init__(self) -> None:
        self.received: int | None = None
        self._previous = {}

    def __enter__(self) -> _Signals:
        for sig in self.NAMES:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.received = signum

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def _finite(value: float | None, digits: int) -> float | None:
    return round(value, digits) if value is not None and math.isfinite(value) else None


def _battery_record(report) -> dict | None:
    b = report.battery
    if b is None:
        return None
    return {"volts": _finite(b.volts, 3), "average": _finite(b.average, 3), "amps": _finite(b.amps, 3),
            "level": b.level.value, "fault": b.fault}


def _record_line(t: float, report, stats: LoopStats) -> str:
    return json.dumps({
        "t": round(t, 6), "state": report.state, "command": report.command.describe(),
        "executed": report.executed.describe(), "scale": round(report.scale, 4), "phase": round(report.phase, 4),
        "q": np.round(report.q, 6).tolist(), "feet": np.round(report.feet, 3).tolist(),
        "counts": None if report.counts is None else np.asarray(report.counts).astype(int).tolist(),
        "period_error_ms": round(stats.errors[-1] * 1e3, 4) if stats.errors else None,
        "battery": _battery_record(report),
        "pi_throttled": None if report.pi_supply is None else report.pi_supply.value,
    })


def run(config: RobotConfig, options: RunOptions, *, out=sys.stdout, bus=None) -> int:
    """Run the robot until a signal, a quit, or the duration; returns the exit status.

    `bus` overrides options.bus with a ready smbus2.SMBus-like object (tests, users' scripts).
    """
    notifier = Notifier()
    try:
        profile = _battery_profile(config, options, bus)
    except ConfigError as exc:
        print(f"hexapod: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    with ExitStack() as stack:
        try:
            bus = bus if bus is not None else open_bus(options.bus, config, stack, battery=profile)
        except HardwareError as exc:
            print(f"hexapod: {exc}", file=sys.stderr)
            return EXIT_HARDWARE
        sim = getattr(bus, "simulation", None)
        clock = sim.clock if sim is not None else time.monotonic
        try:
            source = open_input(options.input, config, clock=clock)
        except InputError as exc:  # nothing has been sent to the boards yet
            print(f"hexapod: {exc}", file=sys.stderr)
            return EXIT_CONFIG
        stack.callback(source.close)
        robot = Robot(config, bus, integration=options.integration, responsiveness=options.responsiveness)
        if sim is not None:
            sim.attach(robot)  # the summary compares the walk with the commanded twist
        signals = stack.enter_context(_Signals())
        record = stack.enter_context(open(options.record, "w", encoding="utf-8")) if options.record else None
        status = options.status_line if options.status_line is not None else out.isatty()
        stats = LoopStats(config.timing.dt)
        t_start = clock()
        stop_deadline = math.inf
        last_status = 0.0
        exit_code = EXIT_OK
        try:
            robot.start()
        except HardwareError as exc:
            print(f"hexapod: {exc}", file=sys.stderr)
            _safe_release(robot)
            return EXIT_HARDWARE
        notifier.ready(status="standing up")

        def tick(k: int) -> bool:
            nonlocal stop_deadline, last_status
            now = clock()
            for event in source.pop_events():
                if event == "quit":
                    signals.received = signals.received or -1
                elif event in ("stand", "sit", "toggle-stand"):
                    if event == "sit" or (event == "toggle-stand" and robot.state not in ("sitting", "sitting-down")):
                        robot.sit()
                    else:
                        robot.stand()
            if options.duration is not None and now - t_start >= options.duration and signals.received is None:
                signals.received = -2
            if signals.received is not None and math.isinf(stop_deadline):
                stop_deadline = now + config.safety.stop_timeout
                notifier.stopping(status="stopping: sitting down")
                robot.shutdown()
            command = source.poll() if signals.received is None else Command.stop()
            report = robot.step(command)
            notifier.watchdog()
            if record is not None:
                record.write(_record_line(now - t_start, report, stats) + "\n")
            if status and now - last_status >= 0.2:
                last_status = now
                out.write("\r" + _status_text(robot, report, source, stats) + "\x1b[K")
                out.flush()
            if robot.is_off:
                return False
            if now >= stop_deadline:
                log.warning("stop took longer than safety.stop_timeout = %.1f s: releasing the servos",
                            config.safety.stop_timeout)
                _safe_release(robot)
                return False
            return True

        try:
            if sim is not None and not options.realtime:
                run_loop(tick, config.timing.dt, clock=sim.clock, sleep=sim.advance, stats=stats)
            elif sim is not None:
                run_loop(tick, config.timing.dt, sleep=_paced(sim), stats=stats)
            else:
                run_loop(tick, config.timing.dt, stats=stats)
        except HardwareError as exc:
            print(f"\nhexapod: fatal hardware error: {exc}", file=sys.stderr)
            notifier.stopping(status=f"hardware error: {exc}")
            _safe_release(robot)
            exit_code = EXIT_HARDWARE
        if status:
            out.write("\n")
        print(stats.format(), file=out)
        if sim is not None:
            print(sim.summary_text(), file=out)
        if signals.received not in (None, -1, -2):
            print(f"stopped on {signal.Signals(signals.received).name}", file=out)
        out.flush()
        return exit_code


def _battery_profile(config: RobotConfig, options: RunOptions, bus):
    """The --battery profile, read and checked before anything is opened; ConfigError saying what is wrong."""
    if options.battery is None:
        return None
    if bus is not None or options.bus not in ("fake", "sim"):
        raise ConfigError(f"--battery {options.battery}: a voltage profile drives the emulated battery sensor; "
                          "use it with --bus fake or --sim")
    if not config.power.enabled:
        raise ConfigError(f"--battery {options.battery}: {config.path} has [power] sensor = \"none\": there is no "
                          "battery sensor to read the profile (set sensor and address in [power])")
    return load_voltage_profile(options.battery)


def _paced(sim):
    """Sleep for real, then advance the physics to the wall-clock time elapsed (--realtime).

    Advancing by the time slept alone would lose each tick's own run time, and
    the simulation would fall behind the wall clock.
    """
    offset = time.monotonic() - sim.clock()

    def sleep(seconds: float) -> None:
        time.sleep(seconds)
        sim.advance(max(0.0, time.monotonic() - offset - sim.clock()))
    return sleep


def _safe_release(robot: Robot) -> None:
    try:
        robot.release()
    except Exception as exc:  # the bus may be gone entirely: say so, nothing more can be done
        log.error("could not release the servos: %s", exc)


def _status_text(robot: Robot, report, source, stats: LoopStats) -> str:
    forward, yaw = robot.twist
    radius = forward / yaw if yaw else math.inf
    err = stats.errors[-50:] if stats.errors else [0.0]
    r = "straight" if math.isinf(radius) else f"R {radius:+.0f} mm"
    pad = "" if getattr(source, "connected", True) else " [input lost]"
    power = f"  bat {report.battery.describe()}" if report.battery is not None else ""
    if report.pi_supply is not None and report.pi_supply.short():
        power += f"  [{report.pi_supply.short()}]"
    return (f"{robot.state:<12} v {forward:+6.1f} mm/s  ω {yaw:+.2f} rad/s  {r:<12} phase {robot.phase:.2f}  "
            f"loop err p99 {np.percentile(np.asarray(err) * 1e3, 99):.2f} ms  overruns {stats.overruns}{power}{pad}")
