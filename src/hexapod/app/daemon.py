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
from collections.abc import Callable, Sequence
from contextlib import ExitStack, closing
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexapod.app.backend import Backend, BusKind, open_backend, open_bridges, open_input
from hexapod.app.exitcode import ExitCode
from hexapod.app.systemd import Notifier
from hexapod.bridges import Bridge, BridgeError
from hexapod.config import ConfigError, RobotConfig
from hexapod.control.loop import LoopStats, run_loop
from hexapod.control.power import PowerLevel
from hexapod.control.state import Action, RobotState
from hexapod.control.telemetry import TelemetryHub
from hexapod.emulators import VoltageProfile, load_voltage_profile
from hexapod.gait import Command
from hexapod.inputs import InputError, InputSource
from hexapod.inputs.remote import PriorityInput, RemoteTeleop
from hexapod.pca9685 import HardwareError
from hexapod.robot import Robot
from hexapod.sim import Simulation, Terrain

__all__ = ["RunOptions", "run"]

log = logging.getLogger(__name__)


@dataclass
class RunOptions:
    """How to run: the bus backend, the input (`open_input` spec), when to stop (s), where to record.

    realtime: with a simulation, pace it at wall-clock speed (else it runs as
    fast as the CPU allows, in lockstep). status_line: None = when `out` is a terminal.
    record: FILE.jsonl (one JSON line per tick) or FILE.mcap (the Foxglove channels).
    foxglove: `[HOST:]PORT` of the Foxglove WebSocket server, None = off.
    ros: the Zenoh endpoint of a ROS 2 router (`tcp/HOST:PORT`), None = off.
    battery: a voltage profile (TOML) for the emulated battery sensor (fake and sim buses).
    web: `[HOST:]PORT` of the phone page (`hexapod.bridges.web`), None = off.
    """

    bus: BusKind = BusKind.I2C
    input: str = "gamepad"
    duration: float | None = None
    record: Path | None = None
    realtime: bool = True
    status_line: bool | None = None
    integration: str | None = None
    responsiveness: str | None = None
    foxglove: str | None = None
    ros: str | None = None
    web: str | None = None
    record_max_bytes: int = 64 * 1024 * 1024
    """A JSON-lines --record rotates to FILE.1 at this size (≈ 35 min at 1.8 MB/min), so it takes ≤ 2 × this."""
    restore_signals: bool = True
    """False (the command line): the signals stay handled, then ignored, until the process exits (see _Signals)."""
    battery: Path | None = None
    terrain: str = "flat"
    """With a simulation: the ground (`hexapod.sim.Terrain.parse`: flat, slope:DEG, step:MM, rough:MM)."""


class _Signals:
    """SIGTERM, SIGINT and SIGHUP set a flag; the loop notices it at the next tick.

    The first signal starts the stop; later ones are only counted and logged (the
    stop already under way is final and bounded by [safety] stop_timeout). With
    `restore=False` (the command line) the signals are ignored from the end of
    the context until the process exits, so a signal storm that outlasts the
    stop cannot kill it between the robot being off and the exit status (the
    interpreter resets Python-level handlers to the default while it shuts
    down, but leaves an ignored signal ignored); a library caller gets its
    own handlers back.
    """

    NAMES = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)

    def __init__(self, *, restore: bool = True) -> None:
        self.received: int | None = None
        self.count = 0
        self.restore = restore
        self._previous = {}

    def __enter__(self) -> _Signals:
        for sig in self.NAMES:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.received is None:
            self.received = signum

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler if self.restore else signal.SIG_IGN)


class _Record:
    """The --record file: one JSON line per tick, written through at once (a SIGKILL loses at most the line
    being written), rotated to FILE.1 when it reaches `max_bytes` (so it never takes more than 2 × max_bytes).

    A write that fails (disk full, file system gone) is logged once and ends the recording; the robot goes on.
    """

    def __init__(self, path: Path, max_bytes: int) -> None:
        self.path = Path(path)
        self.max_bytes = max_bytes
        self.rotations = 0
        self._file = None
        self._size = 0
        try:
            self._file = open(self.path, "w", encoding="utf-8", buffering=1)  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise RecordError(f"--record {self.path}: cannot open: {exc.strerror or exc}") from exc

    @property
    def active(self) -> bool:
        return self._file is not None

    def write(self, line: str) -> None:
        if self._file is None:
            return
        try:
            if self._size + len(line) + 1 > self.max_bytes and self._size > 0:
                self._rotate()
            self._file.write(line + "\n")
            self._size += len(line) + 1
        except OSError as exc:
            log.error("--record %s: %s; recording stopped, the robot carries on", self.path, exc.strerror or exc)
            self.close(failed=True)

    def _rotate(self) -> None:
        self._file.close()
        self.path.replace(self.path.with_name(self.path.name + ".1"))
        self._file = open(self.path, "w", encoding="utf-8", buffering=1)  # noqa: SIM115 - closed in close()
        self._size = 0
        self.rotations += 1

    def close(self, *, failed: bool = False) -> None:
        if self._file is not None:
            file, self._file = self._file, None
            try:
                file.close()
            except OSError as exc:
                if not failed:  # else it was said already
                    log.error("--record %s: %s", self.path, exc.strerror or exc)


class RecordError(OSError):
    """The --record file cannot be opened (exit status 2: nothing was sent to the servos)."""


def _finite(value: float | None, digits: int) -> float | None:
    return round(value, digits) if value is not None and math.isfinite(value) else None


def _battery_record(report) -> dict | None:
    """The record's "battery": V, the 1 s average (V), A, the level and a sensor fault, or None without a sensor."""
    b = report.battery
    if b is None:
        return None
    return {"volts": _finite(b.volts, 3), "average": _finite(b.average, 3), "amps": _finite(b.amps, 3),
            "level": b.level.value, "fault": b.fault}


def _record_line(t: float, report, stats: LoopStats) -> str:
    line = {
        "t": round(t, 6), "state": report.state, "command": report.command.describe(),
        "executed": report.executed.describe(), "scale": round(report.scale, 4), "phase": round(report.phase, 4),
        "gait": report.gait, "stance_count": report.stance_count,
        "stability_margin": round(report.stability_margin, 2) if math.isfinite(report.stability_margin) else None,
        "pose": np.round(report.pose.as_array(), 6).tolist(), "pose_scale": round(report.pose_scale, 4),
        "q": np.round(report.q, 6).tolist(), "feet": np.round(report.feet, 3).tolist(),
        "counts": None if report.counts is None else np.asarray(report.counts).astype(int).tolist(),
        "odometry": [round(report.odometry.x, 3), round(report.odometry.y, 3), round(report.odometry.heading, 6)],
        "period_error_ms": round(stats.last_error * 1e3, 4) if stats.ticks else None,
        "battery": _battery_record(report),
        "pi_throttled": None if report.pi_supply is None else report.pi_supply.value,
    }
    line.update(_sensor_fields(report))
    return json.dumps(line)


def _sensor_fields(report) -> dict:
    """The sensors' part of a record line, only for the sensors the robot has (rad for angles)."""
    fields: dict = {}
    if report.contacts is not None:
        fields["contacts"] = [bool(c) for c in report.contacts]
        fields["ground"] = [str(s) for s in report.ground]
    if report.imu is not None:
        fields["imu"] = str(report.imu)
        fields["tilt"] = None if report.tilt is None else [round(a, 6) for a in report.tilt]
    if report.levelling is not None:
        fields["levelling"] = [round(a, 6) for a in report.levelling]
    return fields


def run(config: RobotConfig, options: RunOptions, *, out=sys.stdout, backend: Backend | None = None,
        bridges: Sequence[Bridge] | None = None) -> ExitCode:
    """Run the robot until a signal, a quit, or the duration; returns the exit status.

    `backend` is an opened backend (tests, users' scripts); None opens options.bus.
    `bridges` replaces the network bridges the options ask for (see `hexapod.bridges.Bridge`).

    The last line of defence: an exception that is not a hardware error (a bug,
    a failing input) is logged once, the robot stops and sits down if it still
    can, then holds or releases its servos per [safety] on_exit, and the run
    ends with exit status 1 and the cause on one line.
    """
    notifier = Notifier()
    try:
        profile = _battery_profile(config, options, backend)
    except ConfigError as exc:
        print(f"hexapod: {exc}", file=sys.stderr)
        return ExitCode.CONFIG
    with ExitStack() as stack:
        try:
            backend = backend if backend is not None else open_backend(options.bus, config, stack, battery=profile,
                                                                       terrain=Terrain.parse(options.terrain))
        except HardwareError as exc:
            print(f"hexapod: {exc}", file=sys.stderr)
            return ExitCode.HARDWARE
        sim = backend.simulation
        clock = backend.clock
        try:
            source = open_input(options.input, config, clock=clock)
        except InputError as exc:  # nothing has been sent to the boards yet
            print(f"hexapod: {exc}", file=sys.stderr)
            return ExitCode.CONFIG
        stack.callback(source.close)
        try:
            bridges = open_bridges(config, foxglove=options.foxglove, record=options.record,
                                   ros=options.ros, web=options.web) if bridges is None else bridges
            hub, source = _start_bridges(bridges, source, stack)
        except BridgeError as exc:  # nothing has been sent to the boards yet
            print(f"hexapod: {exc}", file=sys.stderr)
            return ExitCode.CONFIG
        try:
            robot = Robot(config, backend.bus, pin_factory=backend.pin_factory, integration=options.integration,
                          responsiveness=options.responsiveness)
        except HardwareError as exc:  # a contact switch's pin: nothing has been sent to the boards yet
            print(f"hexapod: {exc}", file=sys.stderr)
            return ExitCode.HARDWARE
        if sim is not None:
            sim.attach(robot)  # the summary compares the walk with the commanded twist
        jsonl = options.record is not None and options.record.suffix != ".mcap"  # .mcap: the Foxglove bridge records
        try:
            record = stack.enter_context(closing(_Record(options.record, options.record_max_bytes))) if jsonl else None
        except RecordError as exc:  # nothing has been sent to the boards yet
            print(f"hexapod: {exc}", file=sys.stderr)
            return ExitCode.CONFIG
        signals = stack.enter_context(_Signals(restore=options.restore_signals))
        status = options.status_line if options.status_line is not None else out.isatty()
        stats = LoopStats(config.timing.dt)
        t_start = clock()
        stop_deadline = math.inf
        last_status = 0.0
        battery_level = PowerLevel.OK
        failure: BaseException | None = None
        exit_code = ExitCode.OK
        try:
            robot.start()
        except HardwareError as exc:
            print(f"hexapod: {exc}", file=sys.stderr)
            _safe_release(robot)
            return ExitCode.HARDWARE
        except Exception as exc:  # the last line of defence (see the docstring)
            _report_failure(exc, "while starting")
            _end_per_on_exit(robot, config)
            print(f"hexapod: stopped after an unexpected error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return ExitCode.HARDWARE
        truth0 = sim.planar_pose() if sim is not None else None  # where the odometry starts, for the bridges
        notifier.ready(status="standing up")
        noted_signals = False

        def begin_stop(now: float) -> None:
            nonlocal stop_deadline, noted_signals
            if math.isinf(stop_deadline):
                stop_deadline = now + config.safety.stop_timeout
                notifier.stopping(status="stopping: sitting down")
                robot.shutdown()
            elif signals.count > 1 and not noted_signals:
                noted_signals = True
                log.info("signal received while stopping: the stop goes on (%.1f s left before the servos are "
                         "released); further signals are ignored", max(0.0, stop_deadline - now))

        def operator(now: float) -> Command:
            """The input's requests and command; once a stop has begun it is final and the input is not read."""
            if signals.received is None and failure is None:
                for request in source.pop_events():
                    if request.action is Action.QUIT:
                        signals.received = -1
                        break
                    robot.request(request)
            if options.duration is not None and now - t_start >= options.duration and signals.received is None:
                signals.received = -2
            if signals.received is not None or failure is not None:
                begin_stop(now)
                return Command.stop()
            return source.poll()

        def tick(k: int) -> bool:
            nonlocal last_status, failure, battery_level
            now = clock()
            try:
                report = robot.step(operator(now))
            except HardwareError:
                raise
            except Exception as exc:  # the last line of defence (see the docstring)
                if failure is not None:  # it failed again while stopping: it cannot sit down
                    log.error("stopping failed too (%s: %s)", type(exc).__name__, exc)
                    _end_per_on_exit(robot, config)
                    return False
                failure = exc
                _report_failure(exc, f"at t = {now - t_start:.2f} s in state {robot.state}")
                try:
                    begin_stop(now)
                except Exception as exc2:
                    log.error("could not begin the stop (%s: %s)", type(exc2).__name__, exc2)
                    _end_per_on_exit(robot, config)
                    return False
                return True
            notifier.watchdog()
            if report.battery is not None and report.battery.level is not battery_level:
                battery_level = report.battery.level  # `systemctl status hexapod` shows it
                notifier.status(f"battery {battery_level.name}: {report.battery.describe()}")
            if record is not None:
                record.write(_record_line(now - t_start, report, stats))
            if status and now - last_status >= 0.2:
                last_status = now
                out.write("\r" + _status_text(robot, report, source, stats) + "\x1b[K")
                out.flush()
            if hub is not None:  # last: the bridges' threads wake to a tick that is done, and work while it sleeps
                hub.publish(report, now - t_start, **_telemetry_extra(robot, source, stats, sim, truth0))
            if robot.is_off:
                return False
            if now >= stop_deadline:
                log.warning("stop took longer than safety.stop_timeout = %.1f s: releasing the servos",
                            config.safety.stop_timeout)
                _safe_release(robot)
                return False
            return True

        try:
            if sim is not None and options.realtime:
                run_loop(tick, config.timing.dt, sleep=_paced(sim), stats=stats)
            else:
                run_loop(tick, config.timing.dt, clock=backend.clock, sleep=backend.sleep, stats=stats)
        except HardwareError as exc:
            print(f"\nhexapod: fatal hardware error: {exc}", file=sys.stderr)
            notifier.stopping(status=f"hardware error: {exc}")
            _safe_release(robot)
            exit_code = ExitCode.HARDWARE
        except Exception as exc:  # outside the tick (the loop itself): nothing more to try than on_exit
            failure = failure or exc
            _report_failure(exc, "in the control loop")
            _end_per_on_exit(robot, config)
        if failure is not None:
            exit_code = ExitCode.HARDWARE
            print(f"hexapod: stopped after an unexpected error: {type(failure).__name__}: {failure}", file=sys.stderr)
        if status:
            out.write("\n")
        print(stats.format(), file=out)
        if robot.fault is not None:
            print(f"safety stop: {robot.fault}", file=out)
        if sim is not None:
            print(sim.summary_text(), file=out)
        if signals.received not in (None, -1, -2):
            print(f"stopped on {signal.Signals(signals.received).name}", file=out)
        out.flush()
        return exit_code


def _report_failure(exc: BaseException, where: str) -> None:
    """Log an unexpected exception once: the cause on one line, the traceback at debug level (-v)."""
    log.error("unexpected error %s: %s: %s; stopping safely", where, type(exc).__name__, exc)
    log.debug("traceback of the unexpected error", exc_info=exc)


def _end_per_on_exit(robot: Robot, config: RobotConfig) -> None:
    """The robot cannot sit down: release its servos, or keep them holding, as [safety] on_exit says."""
    if config.safety.on_exit == "release":
        _safe_release(robot)
    else:
        log.warning("[safety] on_exit = \"hold\": the servos keep their last pulses")


def _start_bridges(bridges: Sequence[Bridge], source: InputSource,
                   stack: ExitStack) -> tuple[TelemetryHub | None, InputSource]:
    """Start the network bridges; returns (the hub or None, the input the loop polls).

    Each teleop-capable bridge gets its own `RemoteTeleop` channel, ranked
    behind the local input by `PriorityInput`. Every bridge is closed on every
    way out of `run` (the hub first, so waiting readers wake up).
    """
    if not bridges:
        return None, source
    hub = TelemetryHub()
    remotes = []
    closing = stack.enter_context(ExitStack())
    try:
        for bridge in bridges:
            teleop = RemoteTeleop(bridge.name) if bridge.teleop else None
            closing.callback(bridge.close)  # also after a failed start
            bridge.start(hub, teleop)
            if teleop is not None:
                remotes.append(teleop)
    finally:
        closing.callback(hub.close)  # registered last, so it runs first
    return hub, PriorityInput(source, remotes) if remotes else source


def _telemetry_extra(robot: Robot, source: InputSource, stats: LoopStats, sim: Simulation | None,
                     truth0: tuple[float, float, float] | None) -> dict:
    """What the bridges get per tick beside the TickReport: who drives, the swing legs, loop health, and in the
    simulation the foot contacts and the body's true pose in the odom frame (`ground_truth`, an Odometry)."""
    extra = {
        "driver": getattr(source, "driver", "local"),
        "input_connected": bool(source.connected),
        "swing": robot.swing if robot.state in (RobotState.WALKING, RobotState.STOPPING) else np.zeros(6, dtype=bool),
        "period_error": stats.last_error if stats.ticks else 0.0,
        "overruns": stats.overruns,
    }
    if sim is not None:
        extra["contacts"] = sim.contacts
        extra["ground_truth"] = sim.ground_truth(truth0)
    return extra


def _battery_profile(config: RobotConfig, options: RunOptions, backend: Backend | None) -> VoltageProfile | None:
    """The --battery profile, read and checked before anything is opened; ConfigError saying what is wrong."""
    if options.battery is None:
        return None
    if backend is not None or BusKind(options.bus) is BusKind.I2C:
        raise ConfigError(f"--battery {options.battery}: a voltage profile drives the emulated battery sensor; "
                          "use it with --bus fake or --sim")
    if not config.power.enabled:
        raise ConfigError(f"--battery {options.battery}: {config.path} has [power] sensor = \"none\": there is no "
                          "battery sensor to read the profile (set sensor and address in [power])")
    return load_voltage_profile(options.battery)


def _paced(sim: Simulation) -> Callable[[float], None]:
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


def _status_text(robot: Robot, report, source: InputSource, stats: LoopStats) -> str:
    forward, yaw = robot.twist
    radius = forward / yaw if yaw else math.inf
    err = stats.recent_errors or [0.0]
    r = "straight" if math.isinf(radius) else f"R {radius:+.0f} mm"
    pad = "" if source.connected else " [input lost]"
    power = f"  bat {report.battery.describe()}" if report.battery is not None else ""
    if report.pi_supply is not None and report.pi_supply.short():
        power += f"  [{report.pi_supply.short()}]"
    pose = "" if report.pose.is_neutral else f"pose {report.pose.describe()}  "
    tilt = "" if report.tilt is None else (f"  roll {math.degrees(report.tilt.roll):+.1f}° "
                                           f"pitch {math.degrees(report.tilt.pitch):+.1f}°")
    return (f"{robot.state:<12} {report.gait:<9} v {forward:+6.1f} mm/s  ω {yaw:+.2f} rad/s  {r:<12} "
            f"phase {robot.phase:.2f}  margin {report.stability_margin:5.0f} mm  {pose}"
            f"loop err p99 {np.percentile(np.asarray(err) * 1e3, 99):.2f} ms  overruns {stats.overruns}{tilt}{power}{pad}")
