"""A 1200-tick walk with every sensor on, for the golden trace of the full tick (tests/data/sensing_trace.npz).

The robot of issue #20's tick: the foot switches (gpiozero MockFactory pins),
the MPU6050 (its emulator, seeded noise) and the levelling on, walking posed
(held poses, a pose moving while walking), arcs both ways, a spin, gait switches
(ripple, wave, back to tripod), a stop mid-step and a sit-down. The ground is
flat but for a 12 mm hole under the left middle foot and a 10 mm step under the
right middle foot for a while, and a 4° slope for a while: a switch closes when its foot (level frame, by
forward kinematics of the joints) is at most 1 mm above the ground under it.
The ground finder's search, its follow-the-ground plane and the levelling all
act: the IMU emulator sees the body tilt its pose and the slope give it.
`python -m tests.sensing_trace` rewrites the file (only when the behaviour is
meant to change, and say so in the commit).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from hexapod.config import default_config_path, load_config
from hexapod.emulators import FakeMPU6050
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.model.body_pose import BodyPose
from hexapod.robot import Robot
from tests.walk_trace import written

TRACE = Path(__file__).parent / "data" / "sensing_trace.npz"
TICKS = 1200

_POSED = BodyPose(z=-20.0, pitch=math.radians(5.0))
_LEANING = BodyPose(x=10.0, z=10.0, roll=math.radians(-5.0))
SCHEDULE = (  # (first tick, command); a sit-down at SIT_AT
    (0, None),
    (100, Command(80.0, 500.0, pose=_POSED)),
    (300, Command(80.0, 500.0, pose=_LEANING)),
    (400, Command(60.0, -300.0, pose=_LEANING)),
    (520, Command.spin(0.4)),
    (600, Command(70.0, math.inf, gait="ripple", pose=_POSED)),
    (760, Command(60.0, 400.0, gait="wave")),
    (920, Command(-60.0, math.inf, gait="tripod")),
    (1040, Command.stop(_POSED)),
    (1100, Command.stop()),
)
SIT_AT = 1140
HOLE = (1, 250, 450, -12.0)
"""(leg, from tick, to tick, mm): the ground under the left middle foot this much lower meanwhile."""
STEP = (4, 650, 850, 10.0)
"""(leg, from tick, to tick, mm): the ground under the right middle foot this much higher meanwhile."""

SLOPE = (300, 700)
"""Ticks during which the floor slopes, right side down."""
SLOPE_ROLL = math.radians(4.0)


def record(integration: str) -> dict[str, np.ndarray]:
    """q (TICKS, 6, 3) rad, the debounced switches, the pose and the levelling after each tick; the written bytes."""
    from gpiozero.pins.mock import MockFactory

    config = load_config(default_config_path())
    config = config.replace(contacts=dataclasses.replace(config.contacts, enabled=True),
                            imu=dataclasses.replace(config.imu, enabled=True),
                            levelling=dataclasses.replace(config.levelling, enabled=True))
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    imu = FakeMPU6050(noise_seed=0)
    bus.attach(imu)
    pins = MockFactory()
    robot = Robot(config, bus, pin_factory=pins, integration=integration)
    leg_pins = [pins.pin(leg.contact_pin) for leg in config.legs]
    nominal = config.start_positions[:, 2]

    def press(k: int) -> None:
        ground = nominal.copy()
        for leg, first, last, dz in (HOLE, STEP):
            if first <= k < last:
                ground[leg] += dz
        down = robot.pose.feet_in_neutral(robot.foot_positions)[:, 2] <= ground + 1.0
        for pin, pressed in zip(leg_pins, down.tolist(), strict=True):
            pin.drive_low() if pressed else pin.drive_high()

    for pin in leg_pins:
        pin.drive_low()
    robot.start()
    commands = dict(SCHEDULE)
    command = None
    out = {key: [] for key in ("q", "contacts", "ground", "pose", "levelling", "state")}
    for k in range(TICKS):
        command = commands.get(k, command)
        if k == SIT_AT:
            robot.sit()
        report = robot.step(command)
        press(k)
        # The IMU feels the body's tilt (its pose's and the slope's) and the rates of it.
        imu.tilt_to(report.pose.roll + (SLOPE_ROLL if SLOPE[0] <= k < SLOPE[1] else 0.0), report.pose.pitch, robot.dt)
        out["q"].append(robot.joint_angles)
        out["contacts"].append(report.contacts if report.contacts is not None else np.zeros(6, bool))
        out["ground"].append([state.value for state in report.ground])
        out["pose"].append(dataclasses.astuple(report.pose))
        out["levelling"].append(tuple(report.levelling) if report.levelling is not None else (math.nan, math.nan))
        out["state"].append(report.state.value)
    return {**{key: np.array(value) for key, value in out.items()}, **written(bus, skip=(imu.address,))}


def main() -> None:
    arrays = {}
    for mode in ("jacobian", "exact"):
        for key, value in record(mode).items():
            arrays[f"{mode}_{key}"] = value
    np.savez_compressed(TRACE, **arrays)
    print(f"wrote {TRACE} ({TRACE.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
