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
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from hexapod.app.backend import open_bus
from hexapod.config import JOINT_NAMES, RobotConfig, find_config, load_config
from hexapod.control.loop import run_loop
from hexapod.model.servo_mapping import (
    counts_to_pulse_us,
    pulse_us_to_counts,
    pulse_us_to_servo_degrees,
    servo_degrees_to_joint,
    servo_degrees_to_pulse_us,
)
from hexapod.pca9685 import (
    AI,
    CHANNELS,
    COUNTS_PER_PERIOD,
    EXTCLK,
    FULL_BIT,
    LED0_ON_L,
    MODE1,
    MODE2,
    OUTDRV,
    PCA9685,
    PRE_SCALE,
    HardwareError,
    call_with_retries,
    prescale_for,
)
from hexapod.robot import POSE_NAMES, Robot, pose_joint_angles

__all__ = [
    "EXIT_HARDWARE",
    "EXIT_USAGE",
    "BoardReadback",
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

EXIT_OK = 0
EXIT_HARDWARE = 1
EXIT_USAGE = 2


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


@dataclass(frozen=True)
class BoardReadback:
    """What one board holds now.

    running: awake, auto-increment on, no RESTART pending and PRE_SCALE as this
    description gives it — the channel registers are then the pulses the
    servos get. counts: per channel 0…15 the high counts, None for full OFF
    (or anything that is not a servo pulse). reason: why it is not running.
    """

    name: str
    address: int
    running: bool
    counts: tuple[int | None, ...]
    mode1: int
    prescale: int
    reason: str = ""


def _board(config: RobotConfig, bus: Any, name: str) -> PCA9685:
    b = config.boards[name]
    return PCA9685(bus, b.address, b.oscillator_hz, config.pwm.frequency, name=name, bus_number=config.i2c_bus)


def _read(board: PCA9685, what: str, fn: Callable[..., Any], *args: Any) -> Any:
    try:
        return call_with_retries(fn, args, board.retries, time.sleep, board.retry_delay)[0]
    except OSError as exc:
        raise HardwareError(f"{board.label}: {what}: [Errno {exc.errno}] {exc.strerror or exc}. Check the wiring "
                            f"and `i2cdetect -y {board.bus_number if board.bus_number is not None else 1}`",
                            board=board.name, address=board.address, bus_number=board.bus_number,
                            errno=exc.errno) from exc


def read_back(config: RobotConfig, bus: Any) -> dict[str, BoardReadback]:
    """Read every board's MODE1, MODE2, PRE_SCALE and its 16 channels (reads only; nothing is written).

    A board that does not answer raises HardwareError naming it.
    """
    out = {}
    for name in config.boards:
        board = _board(config, bus, name)
        mode1 = _read(board, "reading MODE1", bus.read_byte_data, board.address, MODE1)
        mode2 = _read(board, "reading MODE2", bus.read_byte_data, board.address, MODE2)
        prescale = _read(board, "reading PRE_SCALE", bus.read_byte_data, board.address, PRE_SCALE)
        expected = prescale_for(board.oscillator_hz, config.pwm.frequency)
        reason = ""
        if mode1 & ~EXTCLK != AI:
            reason = (f"MODE1 0x{mode1:02X}: " + ("asleep (just powered on?)" if mode1 & 0x10 else
                                                  "not initialised by this program"))
        elif mode2 != OUTDRV:
            reason = f"MODE2 0x{mode2:02X}, not 0x{OUTDRV:02X}"
        elif prescale != expected:
            reason = f"PRE_SCALE {prescale}, this description gives {expected}"
        counts: list[int | None] = [None] * CHANNELS
        if not reason:
            regs: list[int] = []
            for first in (LED0_ON_L, LED0_ON_L + 32):  # 2 × 8 channels: SMBus blocks hold 32 bytes
                regs += _read(board, "reading the channels", bus.read_i2c_block_data, board.address, first, 32)
            for ch in range(CHANNELS):
                on_l, on_h, off_l, off_h = regs[4 * ch:4 * ch + 4]
                if off_h & FULL_BIT or on_h & FULL_BIT:
                    continue
                high = ((off_l | (off_h & 0x0F) << 8) - (on_l | (on_h & 0x0F) << 8)) % COUNTS_PER_PERIOD
                counts[ch] = high if high > 0 else None
        out[name] = BoardReadback(name, board.address, not reason, tuple(counts), mode1, prescale, reason)
    return out


def known_joint_angles(config: RobotConfig, readback: dict[str, BoardReadback]) -> NDArray:
    """(6, 3) joint angles (rad) the servos are held at per the boards' registers; NaN where not known."""
    q = np.full((len(config.legs), 3), np.nan)
    for leg in config.legs:
        rb = readback[leg.board]
        if not rb.running:
            continue
        b = config.boards[leg.board]
        frequency = b.oscillator_hz / (COUNTS_PER_PERIOD * (rb.prescale + 1))
        for j, joint in enumerate(leg.joints):
            counts = rb.counts[joint.channel]
            if counts is None:
                continue
            alpha = float(pulse_us_to_servo_degrees(counts_to_pulse_us(counts, frequency), config.pwm))
            if -1.0 <= alpha <= config.pwm.travel_deg + 1.0:  # anything else is not one of our servo pulses
                q[leg.index, j] = float(servo_degrees_to_joint(np.full(3, alpha), leg)[j])
    return q


# -- output --------------------------------------------------------------------------------------------------


def format_outputs(config: RobotConfig, bus: Any, *, only: tuple[int, int] | None = None) -> str:
    """The servos' outputs as decoded from an emulated bus (FakeBus / SimBus): counts, µs, servo and joint angle."""
    counts = bus.decode_counts(config)
    pulses = bus.decode_pulses_us(config)
    alpha = bus.decode_servo_degrees(config)
    q = np.degrees(bus.decode_joint_angles(config))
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


def _emulated(bus: Any) -> bool:
    return hasattr(bus, "decode_counts")


def _clock_for(bus: Any) -> tuple[Callable[[], float] | None, Callable[[float], None] | None]:
    """(clock, sleep) for run_loop: the physics for a SimBus, a virtual clock for the emulator, else real time."""
    sim = getattr(bus, "simulation", None)
    if sim is not None:
        return sim.clock, sim.advance
    if _emulated(bus):
        t = [0.0]

        def clock() -> float:
            return t[0]

        def sleep(seconds: float) -> None:
            t[0] += seconds

        return clock, sleep
    return None, None


def _loop(tick: Callable[[int], bool], dt: float, bus: Any, clock=None, sleep=None, max_ticks: int | None = None):
    default_clock, default_sleep = _clock_for(bus)
    kwargs = {}
    if (clock or default_clock) is not None:
        kwargs["clock"] = clock or default_clock
    if (sleep or default_sleep) is not None:
        kwargs["sleep"] = sleep or default_sleep
    return run_loop(tick, dt, max_ticks=max_ticks, **kwargs)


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


def _wrapped(q: NDArray) -> NDArray:
    return (q + math.pi) % (2 * math.pi) - math.pi


def run_pose(config: RobotConfig, bus: Any, name: str, *, release: bool = False, out: IO[str] = sys.stdout,
             clock: Callable[[], float] | None = None, sleep: Callable[[float], None] | None = None) -> PoseResult:
    """Move to a named pose at [safety] joint_speed, then hold (default) or release the servos.

    The move starts from the read-back joint angles where the boards hold them,
    from the power-on pose elsewhere (module docstring). Steps run on
    `run_loop`: real time on a real bus, lockstep with the physics on a SimBus,
    a virtual clock on the emulator (or the given clock/sleep).
    """
    if name not in POSE_NAMES:
        raise UsageError(f"unknown pose {name!r}; poses: {', '.join(POSE_NAMES)}")
    target = pose_joint_angles(config, name)
    known = known_joint_angles(config, read_back(config, bus))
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
    robot = Robot(config, bus)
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
        peak = max(peak, float(np.max(np.abs(_wrapped(q - last)))) / dt)
        last = q
        if np.max(np.abs(_wrapped(q - target))) < 1e-9:
            return False
        if ticks >= limit_ticks:
            raise RuntimeError(f"pose '{name}' not reached after {ticks} ticks (state {robot.state})")
        return True

    try:
        _loop(tick, dt, bus, clock, sleep)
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


def _open_and_run(args: Any, what: str, run: Callable[[RobotConfig, Any], int]) -> int:
    config = load_config(find_config(getattr(args, "config", None)))
    kind = "sim" if getattr(args, "sim", False) else getattr(args, "bus", "i2c")
    with ExitStack() as stack:
        try:
            bus = open_bus(kind, config, stack)
            code = run(config, bus)
            sim = getattr(bus, "simulation", None)
            if sim is not None:
                sim.advance(0.5)
                z = sim.body_position[2]
                print(f"simulation: t = {sim.clock():.2f} s, body centre {z:.1f} mm above the floor, "
                      f"{int(sim.limp.sum())} servos limp", file=sys.stdout)
            return code
        except HardwareError as exc:
            print(f"hexapod {what}: {exc}", file=sys.stderr)
            return EXIT_HARDWARE
        except UsageError as exc:
            print(f"hexapod {what}: {exc}", file=sys.stderr)
            return EXIT_USAGE


def pose(args: Any) -> int:
    """`hexapod pose NAME [--hold | --release]`: exit status 0, 1 (hardware), 2 (usage)."""
    if getattr(args, "hold", False) and getattr(args, "release", False):
        print("hexapod pose: --hold and --release exclude each other", file=sys.stderr)
        return EXIT_USAGE

    def run(config: RobotConfig, bus: Any) -> int:
        run_pose(config, bus, args.name, release=bool(getattr(args, "release", False)))
        if _emulated(bus):
            print(format_outputs(config, bus))
        return EXIT_OK

    return _open_and_run(args, "pose", run)


# -- one servo ----------------------------------------------------------------------------------------------------


def check_servo_angle(config: RobotConfig, leg: int, joint: int, degrees: float) -> None:
    """UsageError unless `degrees` lies within the servo's [min, max]."""
    jc = config.legs[leg].joints[joint]
    if not math.isfinite(degrees) or not jc.min <= degrees <= jc.max:
        raise UsageError(f"{_servo_label(config, leg, joint)}: {degrees:g}° is outside its range "
                         f"[{jc.min:g}, {jc.max:g}]° (legs.{config.legs[leg].name}.joints[{joint}] min/max)")


def run_servo(config: RobotConfig, bus: Any, leg: int, joint: int, degrees: float, *, out: IO[str] = sys.stdout,
              clock: Callable[[], float] | None = None, sleep: Callable[[float], None] | None = None) -> int:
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
    board = _board(config, bus, lc.board)
    rb = read_back(config, bus)[lc.board]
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
            x = (k + 1) / ticks
            u = x * x * (3.0 - 2.0 * x)
            msg = board.stage({channel: counts_for(alpha0 + u * (degrees - alpha0))})
            if msg is not None:
                board.transfer([msg])
                board.confirm()
            return k + 1 < ticks

        _loop(tick, config.timing.dt, bus, clock, sleep, max_ticks=ticks)
        print(f"{label}: {alpha0:.1f}° → {degrees:g}° in {ticks * config.timing.dt:.2f} s "
              f"(≤ {speed:.0f}°/s, [safety] joint_speed)", file=out)
    pulse = float(counts_to_pulse_us(target, frequency))
    print(f"{label}: {target} counts = {pulse:.1f} µs at {frequency:.2f} Hz; the other servos unchanged", file=out)
    return target


def servo(args: Any) -> int:
    """`hexapod servo LEG JOINT DEGREES`: exit status 0, 1 (hardware), 2 (usage: bad leg, joint or angle)."""
    config = load_config(find_config(getattr(args, "config", None)))
    try:
        leg, joint = parse_leg(args.leg, config), parse_joint(args.joint)
        check_servo_angle(config, leg, joint, float(args.degrees))
    except UsageError as exc:
        print(f"hexapod servo: {exc}", file=sys.stderr)
        return EXIT_USAGE

    def run(config: RobotConfig, bus: Any) -> int:
        run_servo(config, bus, leg, joint, float(args.degrees))
        if _emulated(bus):
            print(format_outputs(config, bus, only=(leg, joint)))
        return EXIT_OK

    return _open_and_run(args, "servo", run)


# -- off ---------------------------------------------------------------------------------------------------------


def run_off(config: RobotConfig, bus: Any, *, out: IO[str] = sys.stdout) -> list[HardwareError]:
    """ALL_LED_OFF full OFF on every board (servos limp), each board tried even if another fails.

    Reads each board back afterwards and reports how many channels are off.
    Returns the errors (each names its board); empty when every board is off.
    """
    errors: list[HardwareError] = []
    for name in config.boards:
        board = _board(config, bus, name)
        try:
            board.transfer([board.off_message()], "switching all outputs off")
            rb = _read_one(config, bus, name)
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


def _read_one(config: RobotConfig, bus: Any, name: str) -> BoardReadback:
    only = config.replace(boards={name: config.boards[name]})
    return read_back(only, bus)[name]


def off(args: Any) -> int:
    """`hexapod off`: every servo released; exit status 0, or 1 naming each board that failed."""

    def run(config: RobotConfig, bus: Any) -> int:
        errors = run_off(config, bus)
        if _emulated(bus):
            print(format_outputs(config, bus))
        if errors:
            print(f"hexapod off: {len(errors)} board(s) could not be switched off: "
                  + "; ".join(e.board for e in errors), file=sys.stderr)
            return EXIT_HARDWARE
        return EXIT_OK

    return _open_and_run(args, "off", run)

