"""What watching the battery costs a tick: Robot.step with an emulated INA226 on the bus, against none.

Both robots walk the benchmark arc in the same run, on FakeBus(record=False);
the baseline has [power] sensor = "none" (the packaged description). With the
sensor, every 5th tick (10 Hz at Δt = 20 ms) reads it — two SMBus word reads
— so its ticks are timed apart from the others. The sensor's traffic per
sample (messages, wire bytes, time on the wire at 100 and 400 kHz) comes from
a recording bus. Times in µs.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from common import ARC, default_config, percentiles, stand_up
from hexapod.emulators import FakeBus, FakeINA226
from hexapod.robot import Robot
from i2c_traffic import summarize
from tick_cost import time_ticks

ADDRESS = 0x44


def _robot(with_sensor: bool, record: bool = False) -> tuple[Robot, FakeBus]:
    config = default_config()
    if with_sensor:
        config = config.replace(power=dataclasses.replace(config.power, sensor="ina226", address=ADDRESS,
                                                          shunt_ohms=0.002, throttled_path=""))
    bus = FakeBus(record=record)
    if with_sensor:
        bus.attach(FakeINA226(ADDRESS, shunt_ohms=0.002)).set_pack(11.4, 6.0)
    robot = Robot(config, bus)
    stand_up(robot)
    for _ in range(2 * round(config.timing.gait_period / config.timing.dt)):
        robot.step(ARC)
    return robot, bus


def _split(robot: Robot, ticks: int) -> dict[str, Any]:
    """Time `ticks` ticks; the sampling ticks (robot.ticks a multiple of the sample period) apart."""
    every = robot.power.every
    first = robot.ticks + 1
    timed = time_ticks(robot, ARC, ticks, raw=True)
    wall = timed.pop("wall_ns")
    sampled = [w for k, w in enumerate(wall, start=first) if k % every == 0]
    other = [w for k, w in enumerate(wall, start=first) if k % every]
    return {"all": timed["wall_us"], "sampling_ticks": percentiles(sampled, 1e-3),
            "other_ticks": percentiles(other, 1e-3), "every": every}


def run(ticks: int) -> dict[str, Any]:
    baseline, _ = _robot(False)
    base = time_ticks(baseline, ARC, ticks)
    watched, _ = _robot(True)
    result = {"baseline_wall_us": base["wall_us"], "sensor": _split(watched, ticks)}
    recorded, bus = _robot(True, record=True)
    mark = bus.mark()
    samples = 50
    for _ in range(samples * recorded.power.every):
        recorded.step(ARC)
    sensor = [t for t in bus.transactions_since(mark) if t.address == ADDRESS]
    per = summarize(sensor)
    result["traffic_per_sample"] = {k: v / samples for k, v in per.items()}
    return result
