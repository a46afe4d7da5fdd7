"""Register-level emulators of the robot's chips, shipped with the library as gpiozero ships its mock pins.

`FakeBus` is an smbus2-compatible bus with emulated PCA9685 boards on it; tests,
`--bus fake` and the simulation's `SimBus` all use it. Other chips attach to
the same bus (`FakeBus.attach`): the MPU6050, and the battery sensors
(`FakeINA219`, `FakeINA226`, `FakeADS1115`; `attach_power_sensor` from a
[power] description) reading the pack from a `Battery`.
"""

from hexapod.emulators.ads1115 import FakeADS1115
from hexapod.emulators.battery import Battery, VoltageProfile, attach_power_sensor, load_voltage_profile
from hexapod.emulators.ina219 import FakeINA219
from hexapod.emulators.ina226 import FakeINA226
from hexapod.emulators.mpu6050 import FakeMPU6050
from hexapod.emulators.pca9685 import FakeBus

__all__ = ["Battery", "FakeADS1115", "FakeBus", "FakeINA219", "FakeINA226", "FakeMPU6050", "VoltageProfile",
           "attach_power_sensor", "load_voltage_profile"]
