"""hexapod: tripod gait controller for six-legged robots on hobby servos.

Units at every public boundary: mm, rad, mm/s, rad/s, µs, PCA9685 counts.
Body frame: x to the robot's right, y forward, z up. Positive radius turns left.
The model is docs/model.md.

What a script needs is importable from here::

    from hexapod import Command, FakeBus, Robot, RobotState, load_config

    config = load_config()                  # the packaged robot description
    robot = Robot(config, FakeBus())        # or an smbus2.SMBus(1) on the Pi
    robot.start()
    while robot.state is not RobotState.STANDING:
        robot.step()
    for _ in range(250):                    # 5 s at Δt = 20 ms
        robot.step(Command(80.0, 500.0))    # 80 mm/s on a 500 mm arc to the left

The subpackages are the layers (README, "Layout"). Importing this package
loads numpy and the controller, never MuJoCo, matplotlib or pygame: the
simulation and the gamepad import those when they are built.
"""

from hexapod.config import ConfigError, RobotConfig, default_config_path, load_config
from hexapod.control.loop import LoopStats, run_loop
from hexapod.control.state import Action, Request, RobotState
from hexapod.drivers.servo import ServoArray
from hexapod.emulators import FakeBus
from hexapod.gait import Command, Twist
from hexapod.gamepad import Gamepad
from hexapod.inputs import InputSource, KeyboardInput, NullInput, ScriptInput
from hexapod.kinematics import LegGeometry, SingularPoseError, UnreachableError
from hexapod.model.body_pose import BodyPose
from hexapod.model.poses import POSE_NAMES
from hexapod.pca9685 import PCA9685, HardwareError
from hexapod.robot import Robot, TickReport, pose_joint_angles
from hexapod.sim import Simulation

__version__ = "0.1.0"

__all__ = [
    "PCA9685",
    "POSE_NAMES",
    "Action",
    "BodyPose",
    "Command",
    "ConfigError",
    "FakeBus",
    "Gamepad",
    "HardwareError",
    "InputSource",
    "KeyboardInput",
    "LegGeometry",
    "LoopStats",
    "NullInput",
    "Request",
    "Robot",
    "RobotConfig",
    "RobotState",
    "ScriptInput",
    "ServoArray",
    "Simulation",
    "SingularPoseError",
    "TickReport",
    "Twist",
    "UnreachableError",
    "__version__",
    "default_config_path",
    "load_config",
    "pose_joint_angles",
    "run_loop",
]
