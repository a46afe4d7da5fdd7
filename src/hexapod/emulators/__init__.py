"""Register-level emulators of the robot's chips, shipped with the library as gpiozero ships its mock pins.

`FakeBus` is an smbus2-compatible bus with emulated PCA9685 boards on it; tests,
`--bus fake` and the simulation's `SimBus` all use it.
"""

from hexapod.emulators.mpu6050 import FakeMPU6050
from hexapod.emulators.pca9685 import FakeBus

__all__ = ["FakeBus", "FakeMPU6050"]
