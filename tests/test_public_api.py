"""The names a user's script needs come from the top-level package, which stays light to import."""

from __future__ import annotations

import subprocess
import sys

from hexapod import Command, FakeBus, Request, Robot, RobotState, load_config


def test_the_package_docstring_example_walks(config):
    robot = Robot(load_config(), FakeBus())
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    for _ in range(100):
        report = robot.step(Command(80.0, 500.0))
    assert report.state is RobotState.WALKING and robot.twist.forward > 70.0
    robot.request(Request.QUIT)
    while not robot.is_off:
        robot.step()


def test_the_old_paths_are_the_same_objects():
    import hexapod.config
    import hexapod.emulators.pca9685
    import hexapod.gait
    import hexapod.kinematics
    import hexapod.robot

    assert hexapod.load_config is hexapod.config.load_config
    assert hexapod.Robot is hexapod.robot.Robot
    assert hexapod.Command is hexapod.gait.Command
    assert hexapod.FakeBus is hexapod.emulators.pca9685.FakeBus
    assert hexapod.UnreachableError is hexapod.kinematics.UnreachableError
    assert all(getattr(hexapod, name) is not None for name in hexapod.__all__)


def test_importing_hexapod_loads_no_heavy_optional_library():
    code = ("import sys, hexapod; heavy = [m for m in ('mujoco', 'matplotlib', 'pygame', 'aiohttp', 'foxglove', "
            "'zenoh') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
