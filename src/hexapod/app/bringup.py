"""Bring-up commands: `hexapod pose NAME`, `hexapod servo LEG JOINT DEGREES`, `hexapod off`.

Each works on the real bus (`--bus i2c`), the register-level emulator
(`--bus fake`: prints what the boards would output, decoded from the
emulated registers) and the MuJoCo model (`--sim`, lockstep with the physics).

Where the move starts. The PCA9685 keeps driving its last pulses after a
program exits, so the boards are read back first (`read_back`): a board that
is awake, auto-incrementing, at the prescale this description gives it, is
holding its servos at the angles its channel registers say, and those are
known exactly. Only servos whose position cannot be known (channel full OFF,
board asleep or just powered on) are assumed to be in the [safety]
power_on_pose ("sit"), as `hexapod run` assumes at start-up. So
`pose stand --hold` followed by `pose sit` moves smoothly from stand to sit
instead of first snapping to the power-on pose.

Units: servo angles in degrees, joint angles rad (printed in degrees), pulse
widths µs, counts of the PCA9685's 4096-count frame, times s.
Exit status: 0 done, 1 hardware error, 2 bad usage or description.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from typing import IO

import numpy as np
from numpy.typing import NDArray

from hexapod.app.backend import Backend, BusKind, open_backend
from hexapod.app.exitcode import ExitCode
from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.control.loop import run_loop
from hexapod.drivers.servo import known_joint_angles
from hexapod.emulators import FakeBus
from hexapod.model.numeric import smoothstep, wrap_angle
from hexapod.model.servo_mapping import (
    counts_to_pulse_us,
    pulse_us_to_counts,
    pulse_us_to_servo_degrees,
    servo_degrees_to_pulse_us,
)
from hexapod.pca9685 import PCA9685, HardwareError, Readback, SMBusLike
from hexapod.robot import POSE_NAMES, Robot, pose_joint_angles

__all__ = [
    "PoseResult",
    "UsageError",
    "check_servo_angle",
    "format_outputs",
    "known_joint_angles",
    "off",
    "parse_joint",
    "parse_leg",
    "pose",
    "read_back",
    "run_off",
    "run_pose",
    "run_servo",
    "servo",
]


class UsageError(ValueError):
    """A command-line argument that cannot be used (exit status 2); the message says which and why."""


# -- arguments --------------------------------------------------------------------------------------------


def parse_leg(text: str, config: RobotConfig) -> int:
    """Leg index 0…5 from a name ("left_front", also "left-front") or the thesis number 1–6."""
    value = str(text).strip().lower().replace("-", "_")
    names = [leg.name for leg in config.legs]
    if value.isdigit() and 1 <= int(value) <= len(names):
        return int(value) - 1
    if value in names:
        return names.index(value)
    listed = ", ".join(f"{i + 1} {n}" for i, n in enumerate(names))
    raise UsageError(f"unknown leg {text!r}: use a name or number ({listed})")


def parse_joint(text: str) -> int:
    """Joint index 0…2 from "coxa", "femur", "tibia", "q1"…"q3" or 1–3."""
    value = str(text).strip().lower()
    if value in JOINT_NAMES:
        return JOINT_NAMES.index(value)
    if value.removeprefix("q") in ("1", "2", "3"):
        return int(value.removeprefix("q")) - 1
    raise UsageError(f"unknown joint {text!r}: use coxa, femur, tibia (or 1, 2, 3)")


def _servo_label(config: RobotConfig, leg: int, joint: int) -> str:
    lc = config.legs[leg]
    board = config.boards[lc.board]
    return (f"leg {leg + 1} {lc.name} {JOINT_NAMES[joint]} (board {lc.board} 0x{board.address:02X} "
            f"channel {lc.joints[joint].channel})")


# -- reading the boards back ----------------------------------------------------------------------------------


def _board(config: RobotConfig, bus: SMBusLike, name: str) -> PCA9685:
    b = config.boards[name]
    return PCA9685(bus, b.address, b.oscillator_hz, config.pwm.frequency, name=name, bus_number=config.i2c_bus)


def read_back(config: RobotConfig, bus: SMBusLike) -> dict[str, Readback]:
    """Every board's registers by board name (`PCA9685.read_back`: reads only, nothing is written).

    A board that does not answer raises HardwareError naming it.
    """
    return {name: _board(config, bus, name).read_back() for name in config.boards}


# -- output --------------------------------------------------------------------------------------------------


def format_outputs(config: RobotConfig, emulator: FakeBus, *, only: tuple[int, int] | None = None) -> str:
    """The servos' outputs as decoded from the emulator's registers: counts, µs, servo and joint angle."""
    counts = emulator.decode_counts(config)
    pulses = emulator.decode_pulses_us(config)
    alpha = emulator.decode_servo_degrees(config)
    q = np.degrees(emulator.decode_joint_angles(config))
    lines = [f"{'leg':<15}{'joint':<7}{'board':>7}{'ch':>4}{'counts':>8}{'pulse µs':>10}{'servo °':>9}{'joint °':>9}"]
    for leg in config.legs:
        for j, joint in enumerate(leg.joints):
            if only is not None and (leg.index, j) != only:
                continue
            i = leg.index
            if counts[i, j] < 0 or math.isnan(pulses[i, j]):
                values = f"{'OFF':>8}{'—':>10}{'—':>9}{'—':>9}"
            else:
                values = f"{counts[i, j]:8d}{pulses[i, j]:10.1f}{alpha[i, j]:9.1f}{q[i, j]:9.1f}"
            lines.append(f"{leg.index + 1} {leg.name:<13}{JOINT_NAMES[j]:<7}{leg.board:>7}{joint.channel:>4}{values}")
    return "\n".join(lines)


# -- pose ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseResult:
    """A finished pose move: ticks taken, duration (s), fastest joint speed reached (rad/s), the final joints (rad)."""

    name: str
    ticks: int
    duration: float
    peak_joint_speed: float
    q: NDArray
    known: NDArray
    released: bool


def run_pose(config: RobotConfig, backend: Backend, name: str, *, release: bool = False,
             out: IO[str] = sys.stdout) -> PoseResult:
    """Move to a named pose at [safety] joint_speed, then hold (default) or release the servos.

    The move starts from the read-back joint angles where the boards hold them,
    from the power-on pose elsewhere (module docstring). Steps run on
    `run_loop` on the backend's clock: real time on real boards, lockstep with
    the physics in a simulation, the emulator's (virtual) clock.
    """
    if name not in POSE_NAMES:
        raise UsageError(f"unknown pose {name!r}; poses: {', '.join(POSE_NAMES)}")
    target = pose_joint_angles(config, name)
    known = known_joint_angles(config, read_back(config, backend.bus))
    power_on = config.safety.power_on_pose
    q0 = np.where(np.isfinite(known), known, pose_joint_angles(config, power_on))
    n_known = int(np.isfinite(known).sum())
    if n_known == known.size:
        print("start: every servo's position read back from the boards", file=out)
    else:
        assumed = [f"{config.legs[i].name} {JOINT_NAMES[j]}" for i, j in np.argwhere(~np.isfinite(known))]
        what = "every servo" if n_known == 0 else f"{len(assumed)} servos ({', '.join(assumed)})"
        print(f"start: {what} released or unknown, assumed in the power-on pose '{power_on}' "
              f"([safety] power_on_pose); {n_known} read back from the boards", file=out)
    robot = Robot(config, backend.bus, pin_factory=backend.pin_factory)
    robot.start(q0)
    robot.move_to_pose(name)
    dt = config.timing.dt
    limit_ticks = 10 + math.ceil(1.5 * 2 * math.pi / config.safety.joint_speed / dt)
    last = robot.joint_angles
    peak = 0.0
    ticks = 0

    def tick(k: int) -> bool:
        nonlocal last, peak, ticks
        robot.step()
        ticks += 1
        q = robot.joint_angles
        peak = max(peak, float(np.max(np.abs(wrap_angle(q - last)))) / dt)
        last = q
        if np.max(np.abs(wrap_angle(q - target))) < 1e-9:
            return False
        if ticks >= limit_ticks:
            raise RuntimeError(f"pose '{name}' not reached after {ticks} ticks (state {robot.state})")
        return True

    try:
        run_loop(tick, dt, clock=backend.clock, sleep=backend.sleep)
    except KeyboardInterrupt:
        print(f"\ninterrupted after {ticks} ticks: the servos hold where they are (`hexapod off` releases them)",
              file=out)
        raise
    if release:
        robot.release()
    duration = ticks * dt
    print(f"pose '{name}' reached in {ticks} ticks ({duration:.2f} s); fastest joint {peak:.2f} rad/s "
          f"(limit [safety] joint_speed {config.safety.joint_speed:g} rad/s)", file=out)
    print("servos released (every channel full OFF)" if release else
          "servos holding the pose (the boards keep the pulses; `hexapod off` releases them)", file=out)
    return PoseResult(name, ticks, duration, peak, robot.joint_angles, known, release)


def _open_and_run(config: RobotConfig, bus: BusKind, what: str, run: Callable[[Backend], ExitCode], *,
                  only: tuple[int, int] | None = None) -> ExitCode:
    """Open the backend (an emulator on its virtual clock), run, then show what the emulated boards output."""
    with ExitStack() as stack:
        try:
            backend = open_backend(bus, config, stack, virtual_time=True)
            code = run(backend)
            if backend.emulator is not None:
                print(format_outputs(config, backend.emulator, only=only))
            sim = backend.simulation
            if sim is not None:
                sim.advance(0.5)
                z = sim.body_position[2]
                print(f"simulation: t = {sim.clock():.2f} s, body centre {z:.1f} mm above the floor, "
                      f"{int(sim.limp.sum())} servos limp", file=sys.stdout)
            return code
        except HardwareError as exc:
            print(f"hexapod {what}: {exc}", file=sys.stderr)
            return ExitCode.HARDWARE
        except UsageError as exc:
            print(f"hexapod {what}: {exc}", file=sys.stderr)
            return ExitCode.CONFIG


def pose(config: RobotConfig, bus: BusKind, name: str, *, release: bool = False) -> ExitCode:
    """`hexapod pose NAME [--hold | --release]`: exit status OK, HARDWARE or CONFIG (bad usage)."""

    def run(backend: Backend) -> ExitCode:
        run_pose(config, backend, name, release=release)
        return ExitCode.OK

    return _open_and_run(config, bus, "pose", run)


# -- one servo ----------------------------------------------------------------------------------------------------


def check_servo_angle(config: RobotConfig, leg: int, joint: int, degrees: float) -> None:
    """UsageError unless `degrees` lies within the servo's [min, max]."""
    jc = config.legs[leg].joints[joint]
    if not math.isfinite(degrees) or not jc.min <= degrees <= jc.max:
        raise UsageError(f"{_servo_label(config, leg, joint)}: {degrees:g}° is outside its range "
                         f"[{jc.min:g}, {jc.max:g}]° (legs.{config.legs[leg].name}.joints[{joint}] min/max)")


def run_servo(config: RobotConfig, backend: Backend, leg: int, joint: int, degrees: float, *,
              out: IO[str] = sys.stdout) -> int:
    """Move one servo to a servo angle (deg); returns the counts sent.

    A board that is running (see `read_back`) keeps every other channel as it
    is — it is not re-initialised, so a standing robot stays standing — and a
    servo whose position is known moves there at [safety] joint_speed. A board
    that is not running is initialised with only this channel on.
    """
    check_servo_angle(config, leg, joint, degrees)
    lc = config.legs[leg]
    channel = lc.joints[joint].channel
    label = _servo_label(config, leg, joint)
    board = _board(config, backend.bus, lc.board)
    rb = read_back(config, backend.bus)[lc.board]
    frequency = board.actual_frequency

    def counts_for(alpha: float) -> int:
        return int(pulse_us_to_counts(servo_degrees_to_pulse_us(alpha, config.pwm), frequency))

    target = counts_for(degrees)
    start_counts = rb.counts[channel] if rb.running else None
    if start_counts is None:
        why = "released" if rb.running else f"board not running: {rb.reason}"
        if rb.running:
            board.transfer([board.stage({**dict(enumerate(rb.counts)), channel: target})])
            board.confirm()
        else:
            board.begin({channel: target})
        print(f"{label}: {degrees:g}° sent at once ({why}; position unknown)", file=out)
    else:
        board.stage(dict(enumerate(rb.counts)))  # the chip holds these: re-sending them changes nothing
        alpha0 = float(pulse_us_to_servo_degrees(counts_to_pulse_us(start_counts, frequency), config.pwm))
        speed = math.degrees(config.safety.joint_speed)
        ticks = max(1, math.ceil(1.5 * abs(degrees - alpha0) / speed / config.timing.dt))

        def tick(k: int) -> bool:
            u = smoothstep((k + 1) / ticks)
            msg = board.stage({channel: counts_for(alpha0 + u * (degrees - alpha0))})
            if msg is not None:
                board.transfer([msg])
                board.confirm()
            return k + 1 < ticks

        run_loop(tick, config.timing.dt, clock=backend.clock, sleep=backend.sleep, max_ticks=ticks)
        print(f"{label}: {alpha0:.1f}° → {degrees:g}° in {ticks * config.timing.dt:.2f} s "
              f"(≤ {speed:.0f}°/s, [safety] joint_speed)", file=out)
    pulse = float(counts_to_pulse_us(target, frequency))
    print(f"{label}: {target} counts = {pulse:.1f} µs at {frequency:.2f} Hz; the other servos unchanged", file=out)
    return target


def servo(config: RobotConfig, bus: BusKind, leg: str, joint: str, degrees: float) -> ExitCode:
    """`hexapod servo LEG JOINT DEGREES`: exit status OK, HARDWARE, or CONFIG (bad leg, joint or angle)."""
    try:
        i, j = parse_leg(leg, config), parse_joint(joint)
        check_servo_angle(config, i, j, degrees)
    except UsageError as exc:
        print(f"hexapod servo: {exc}", file=sys.stderr)
        return ExitCode.CONFIG

    def run(backend: Backend) -> ExitCode:
        run_servo(config, backend, i, j, degrees)
        return ExitCode.OK

    return _open_and_run(config, bus, "servo", run, only=(i, j))


# -- off ---------------------------------------------------------------------------------------------------------


def run_off(config: RobotConfig, bus: SMBusLike, *, out: IO[str] = sys.stdout) -> list[HardwareError]:
    """ALL_LED_OFF full OFF on every board (servos limp), each board tried even if another fails.

    Reads each board back afterwards and reports how many channels are off.
    Returns the errors (each names its board); empty when every board is off.
    """
    errors: list[HardwareError] = []
    for name in config.boards:
        board = _board(config, bus, name)
        try:
            board.transfer([board.off_message()], "switching all outputs off")
            rb = board.read_back()
        except HardwareError as exc:
            errors.append(exc)
            print(f"board {name} (0x{board.address:02X}): FAILED: {exc}", file=out)
            continue
        legs = ", ".join(leg.name for leg in config.legs if leg.board == name)
        if rb.running:
            on = [ch for ch, c in enumerate(rb.counts) if c is not None]
            state = "all 16 channels full OFF" if not on else f"channels {on} still on?"
        else:
            state = f"no pulses ({rb.reason}); ALL_LED_OFF set"
        print(f"board {name} (0x{board.address:02X}, {legs}): {state}", file=out)
    return errors


def off(config: RobotConfig, bus: BusKind) -> ExitCode:
    """`hexapod off`: every servo released; exit status OK, or HARDWARE naming each board that failed."""

    def run(backend: Backend) -> ExitCode:
        errors = run_off(config, backend.bus)
        if errors:
            print(f"hexapod off: {len(errors)} board(s) could not be switched off: "
                  + "; ".join(e.board for e in errors), file=sys.stderr)
            return ExitCode.HARDWARE
        return ExitCode.OK

    return _open_and_run(config, bus, "off", run)
