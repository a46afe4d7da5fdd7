"""CPU cost of one control tick: `Robot.step` against the PCA9685 emulator while walking an arc.

Every tick is timed on its own twice: wall time (time.perf_counter_ns, what
the real-time loop sees, preemption by other processes included) and the
thread's CPU time (time.thread_time_ns, the work itself). The emulator keeps
only its counters (`FakeBus(record=False)`), so its cost stands in for the
kernel's I2C driver; the time the real bus needs to clock the bytes out is
in the I2C section, not here. Garbage collection stays on, as in the daemon.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from common import ARC, default_config, percentiles, stand_up
from emulator_clock import BUS_METHODS, EmulatorClock
from hexapod.app.demo import with_sensors
from hexapod.emulators import FakeMPU6050
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.model.body_pose import BodyPose
from hexapod.robot import Robot

CASES = (
    ("jacobian", "tick"),
    ("exact", "tick"),
    ("jacobian", "period"),
    ("exact", "period"),
)
"""(integration, responsiveness) pairs timed while walking; the first two are the issue's two integration modes."""


POSES = (BodyPose(z=-20.0, pitch=math.radians(5.0)), BodyPose(x=10.0, z=10.0, roll=math.radians(-5.0)))
"""The body poses of the posed cases: walking with the first held, and walking while it moves between the two."""
POSE_SWITCH = 50
"""Ticks between pose changes in the "pose moving" case: each change takes 0.5–0.8 s at the rate limits."""


def time_ticks(robot: Robot, command: Command | None, ticks: int, *, commands: tuple[Command, ...] = (),
               switch: int = POSE_SWITCH, raw: bool = False) -> dict[str, Any]:
    """Step `robot` `ticks` times with `command` (or `commands` in turn, `switch` ticks each); wall and CPU µs.

    raw: also return every tick's wall time (ns) as "wall_ns".
    """
    wall = [0] * ticks
    cpu = [0] * ticks
    clock, cpu_clock, step = time.perf_counter_ns, time.thread_time_ns, robot.step
    for i in range(ticks):
        if commands:
            command = commands[i // switch % len(commands)]
        c0 = cpu_clock()
        t0 = clock()
        step(command)
        t1 = clock()
        c1 = cpu_clock()
        wall[i] = t1 - t0
        cpu[i] = c1 - c0
    out = {"ticks": ticks, "wall_us": percentiles(wall, 1e-3), "cpu_us": percentiles(cpu, 1e-3)}
    if raw:
        out["wall_ns"] = wall
    return out


def measure_case(integration: str, responsiveness: str, ticks: int, command: Command | None = ARC, *,
                 commands: tuple[Command, ...] = ()) -> dict[str, Any]:
    """Stand up, walk one gait period to settle, then time `ticks` ticks of `command` (None = standing still),
    or of `commands` taking turns every POSE_SWITCH ticks."""
    config = default_config()
    robot = Robot(config, FakeBus(record=False), integration=integration, responsiveness=responsiveness)
    stand_up(robot)
    warmup = 2 * round(config.timing.gait_period / config.timing.dt)
    for _ in range(warmup):
        robot.step(commands[0] if commands else command)
    result = time_ticks(robot, command, ticks, commands=commands)
    if commands:
        command = commands[0]
    result.update({
        "integration": integration,
        "responsiveness": responsiveness,
        "command": command.describe() if command is not None else "stop",
        "executed": robot.limited.command.describe(),
        "state": robot.state,
        "faults": robot.faults,
        "dt_ms": config.timing.dt * 1e3,
    })
    return result


SLOPE_ROLL_DEG, SLOPE_TICKS = 4.0, 200
"""The rolling ground of `sensing_robot(tilting=True)`: ± this roll (°) over this many ticks (4 s)."""


def sensing_robot(command: Command = ARC, *, tilting: bool = False) -> tuple[Robot, Callable[[], None],
                                                                             EmulatorClock]:
    """A robot with the foot switches (gpiozero MockFactory pins), the MPU6050 (the emulator, with its noise) and
    the levelling on, stood up and walking `command` for two periods; (robot, press, clock). `press()` (call it
    between ticks) presses each switch while its foot is down (at most 1 mm above nominal, under the body pose); `clock` times
    the emulators' own code in the ticks (the FakeBus with its FakePCA9685s and FakeMPU6050, the pins' reads).
    tilting: `press()` also has the IMU feel the body's tilt — its executed pose's and a ground rolling by
    ±SLOPE_ROLL_DEG — and the rates of it, so the levelling works (its correction, and so the pose, changes every
    tick); without it the IMU reads level, and the levelling, against the pose's pitch, settles at its limit."""
    from gpiozero.pins.mock import MockFactory

    config = with_sensors(default_config())
    bus = FakeBus(addresses=[b.address for b in config.boards.values()], record=False)
    imu = FakeMPU6050(noise_seed=0)
    bus.attach(imu)
    pins = MockFactory()
    robot = Robot(config, bus, pin_factory=pins)
    leg_pins = [pins.pin(leg.contact_pin) for leg in config.legs]
    nominal = config.start_positions[:, 2] + 1.0

    def press() -> None:  # the feet in the level frame the pose is taken over, so a posed body presses them too
        # (`feet_for` caches nothing: `robot.foot_positions` would work out, between the ticks and uncounted,
        # forward kinematics the next tick then finds done)
        down = robot.pose.feet_in_neutral(robot.integrator.feet_for(robot.integrator.q))[:, 2] <= nominal
        for pin, pressed in zip(leg_pins, down.tolist(), strict=True):
            pin.drive_low() if pressed else pin.drive_high()
        if tilting and walking:  # (the gyro's calibration, while standing up, wants the robot still)
            slope = math.radians(SLOPE_ROLL_DEG) * math.sin(2 * math.pi * robot.ticks / SLOPE_TICKS)
            imu.tilt_to(robot.pose.roll + slope, robot.pose.pitch, robot.dt)

    walking = False

    for pin in leg_pins:
        pin.drive_low()
    stand_up(robot, after_tick=press)
    walking = True
    for _ in range(2 * round(config.timing.gait_period / config.timing.dt)):
        robot.step(command)
        press()
    clock = EmulatorClock()
    for name in BUS_METHODS:
        clock.wrap(bus, name)
    for pin in leg_pins:
        clock.wrap(pin, "_get_state")
    return robot, press, clock


def measure_sensing(ticks: int, command: Command = ARC) -> dict[str, Any]:
    """`command` walked with the foot switches, the MPU6050 and the levelling on (see `sensing_robot`); the tick
    itself reads the pins and the IMU, runs the AHRS, the ground finder and the PI. "cpu_us" is the whole
    tick's thread CPU time, "net_cpu_us" the same less the time spent in the emulators (tick by tick), and
    "emulator_us" that time alone."""
    robot, press, emulators = sensing_robot(command)
    wall = [0] * ticks
    cpu = [0] * ticks
    emulated = [0] * ticks
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for i in range(ticks):
        emulators.take()
        c0, t0 = cpu_clock(), clock()
        robot.step(command)
        t1, c1 = clock(), cpu_clock()
        wall[i], cpu[i], emulated[i] = t1 - t0, c1 - c0, emulators.take()
        press()
    net = [c - e for c, e in zip(cpu, emulated, strict=True)]
    return {"ticks": ticks, "wall_us": percentiles(wall, 1e-3), "cpu_us": percentiles(cpu, 1e-3),
            "net_cpu_us": percentiles(net, 1e-3), "emulator_us": percentiles(emulated, 1e-3),
            "command": command.describe() + " with the switches, the IMU and the levelling", "state": robot.state,
            "faults": robot.faults, "imu": robot.attitude.status,
            "ground_faults": len(robot.ground.faults), "misses": int(robot.ground.misses.sum())}


GAPS_MS = (1.0, 5.0, 20.0)
"""Busy-wait gaps before each tick for `cold_ticks` (ms)."""


def cold_ticks(ticks: int, gaps_ms: tuple[float, ...] = GAPS_MS) -> dict[str, Any]:
    """The tick's cost when it does not run back to back: a busy-wait of each gap (no sleep, so the
    scheduler plays no part) before each of `ticks` timed ticks (default jacobian/tick, walking the arc).
    Whatever else the machine runs in the gap (other processes, other guests of the host) evicts
    the tick's code and data from the caches."""
    config = default_config()
    robot = Robot(config, FakeBus(record=False))
    stand_up(robot)
    for _ in range(2 * round(config.timing.gait_period / config.timing.dt)):
        robot.step(ARC)
    out: dict[str, Any] = {}
    clock = time.perf_counter_ns
    for gap in gaps_ms:
        wall = [0] * ticks
        gap_ns = round(gap * 1e6)
        for i in range(ticks):
            end = clock() + gap_ns
            while clock() < end:
                pass
            t0 = clock()
            robot.step(ARC)
            wall[i] = clock() - t0
        out[f"{gap:g} ms"] = {"ticks": ticks, "wall_us": percentiles(wall, 1e-3)}
    return out


def run(ticks: int, cold: int = 500) -> dict[str, Any]:
    """All cases, plus standing still; keys '<integration>/<responsiveness>', 'standing', 'posed' (the arc with the
    body lowered and nose up), 'pose moving' (the arc while the pose moves between POSES), 'sensing' (the arc with
    the switches, the IMU and the levelling on), 'full' (the same with the body posed as in 'posed': the issue's
    tick, #20); 'cold'."""
    out: dict[str, Any] = {}
    for integration, responsiveness in CASES:
        out[f"{integration}/{responsiveness}"] = measure_case(integration, responsiveness, ticks)
    out["standing"] = measure_case("jacobian", "tick", ticks, command=None)
    out["posed"] = measure_case("jacobian", "tick", ticks, command=ARC.with_pose(POSES[0]))
    moving = measure_case("jacobian", "tick", ticks, commands=tuple(ARC.with_pose(p) for p in POSES))
    moving["command"] += f" ⇄ {POSES[1].describe()}"
    out["pose moving"] = moving
    out["sensing"] = measure_sensing(ticks)
    out["full"] = measure_sensing(ticks, ARC.with_pose(POSES[0]))
    out["cold"] = cold_ticks(cold)
    return out
