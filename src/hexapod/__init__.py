"""hexapod: tripod gait controller for six-legged robots on hobby servos.

Units at every public boundary: mm, rad, mm/s, rad/s, µs, PCA9685 counts.
Body frame: x to the robot's right, y forward, z up. Positive radius turns left.
"""

from hexapod.model.body_pose import BodyPose

__all__ = ["BodyPose", "__version__"]

__version__ = "0.1.0"
