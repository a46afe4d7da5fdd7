"""NACK storms and lost boards, in robot time, on the register-level emulator (issue 12, "Also").

A transfer that fails even after its retries is a suspicion: servo writes are
idempotent, so the board is re-sent and re-checked on the next tick. Only a board
without a single successful transfer for [i2c] lost_after (3 s of robot time) is
gone: the daemon releases what still answers and exits 1.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hexapod.app.backend import Backend, BusKind
from hexapod.app.daemon import RunOptions, run
from hexapod.drivers.servo import ServoArray
from hexapod.emulators.pca9685 import FakeBus
from hexapod.gait import Command
from hexapod.robot import Robot, RobotState

LEFT, RIGHT = 0x40, 0x41
WALK = """
[[commands]]
at = 0.0
action = "stand"

[[commands]]
at = 3.0
speed = 100.0
radius = 400.0
"""


def robot_on(config, bus):
    """The robot as the daemon builds it, with the retry pauses (0.5 ms of wall time each) skipped."""
    servos = ServoArray(config, bus, retries=config.i2c.retries, health_interval=config.i2c.health_interval,
                        lost_after=config.i2c.lost_after, sleep=lambda seconds: None)
    return Robot(config, bus, servos=servos)


def servo_range_counts(robot):
    """(6, 3) lowest and highest counts any servo may receive ([min, max] of its joint)."""
    lo = robot.servos.counts_for_degrees(robot.servos._lo)
    hi = robot.servos.counts_for_degrees(robot.servos._hi)
    return np.minimum(lo, hi), np.maximum(lo, hi)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_sixty_seconds_of_walking_through_a_20_percent_nack_storm(config, seed, caplog):
    bus = FakeBus(nack_probability=0.2, seed=seed, record=False)
    robot = robot_on(config, bus)
    robot.start()
    lo, hi = servo_range_counts(robot)
    behind = 0
    with caplog.at_level(logging.WARNING):
        for k in range(round(60.0 / robot.dt)):
            robot.step(Command(100.0, 400.0) if k > 150 else None)
            outputs = bus.decode_counts(config)
            driven = outputs >= 0
            assert np.all((outputs[driven] >= lo[driven]) & (outputs[driven] <= hi[driven]))  # never a wild pulse
            behind += not np.array_equal(outputs, robot.servos.counts)
    assert robot.state is RobotState.WALKING
    assert bus.nacks > 2_000 and robot.servos.failed_transfers > 10
    assert behind < 0.05 * k  # a failed tick is caught up on the next one
    assert len(caplog.records) < 200  # the journal gets a summary, not a line per retried transfer
    bus.nack_probability = 0.0
    robot.step(Command(100.0, 400.0))
    robot.step(Command(100.0, 400.0))
    assert np.array_equal(bus.decode_counts(config), robot.servos.counts)


def _virtual_backend(bus, at, fault):
    """A virtual clock (the loop runs as fast as it can) that calls fault() once when it passes `at` s."""
    t = [0.0]
    done = [False]

    def sleep(seconds):
        t[0] += seconds
        if not done[0] and t[0] >= at:
            done[0] = True
            fault()

    return Backend(BusKind.FAKE, bus, lambda: t[0], sleep, emulator=bus)


def test_the_daemon_walks_a_minute_through_a_20_percent_storm_and_sits_down(tmp_path, config):
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    bus = FakeBus(nack_probability=0.2, seed=7, record=False)
    status = run(config, RunOptions(input=f"script:{script}", duration=60.0), backend=Backend.emulated(bus))
    assert status == 0
    assert bus.nacks > 2_000
    assert np.all(np.isnan(bus.decode_pulses_us(config)))  # sat down and released at the end


def test_a_board_gone_for_good_is_given_up_after_lost_after_of_robot_time(tmp_path, config, capsys):
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    record = tmp_path / "rec.jsonl"
    bus = FakeBus()
    backend = _virtual_backend(bus, 6.0, lambda: bus.remove_device(RIGHT))
    status = run(config, RunOptions(input=f"script:{script}", duration=60.0, record=record), backend=backend)
    assert status == 1
    err = capsys.readouterr().err
    assert "'right' at 0x41" in err and "gone" in err
    last = float(record.read_text(encoding="utf-8").splitlines()[-1].split('"t": ')[1].split(",")[0])
    assert 6.0 + config.i2c.lost_after - 0.05 <= last <= 6.0 + config.i2c.lost_after + 0.1  # robot time, not wall time
    pulses = bus.decode_pulses_us(config)
    assert np.all(np.isnan(pulses[:3]))  # the left board, still there, was released


def test_an_outage_shorter_than_lost_after_is_ridden_out(tmp_path, config):
    script = tmp_path / "walk.toml"
    script.write_text(WALK, encoding="utf-8")
    bus = FakeBus()

    def outage():
        bus.nack_addresses = {RIGHT}
        bus.nack_probability = 1.0

    backend = _virtual_backend(bus, 6.0, outage)
    robot_ticks = []
    original_sleep = backend.sleep

    def sleep(seconds):
        original_sleep(seconds)
        robot_ticks.append(backend.clock())
        if backend.clock() >= 8.0:  # a 2 s outage of the right board
            bus.nack_probability = 0.0

    backend = Backend(BusKind.FAKE, bus, backend.clock, sleep, emulator=bus)
    status = run(config, RunOptions(input=f"script:{script}", duration=12.0), backend=backend)
    assert status == 0
    assert np.all(np.isnan(bus.decode_pulses_us(config)))


@pytest.mark.parametrize("nacks", [0.0, 0.2])
def test_a_brownout_is_restored_within_the_health_interval_of_robot_time(config, nacks):
    bus = FakeBus(nack_probability=nacks, seed=5, record=False)
    robot = robot_on(config, bus)
    robot.start()
    for k in range(300):
        robot.step(Command(100.0, 400.0) if k > 150 else None)
    bus.brownout(RIGHT)
    browned = robot.time
    for _ in range(100):
        robot.step(Command(100.0, 400.0))
        if np.array_equal(bus.decode_counts(config), robot.servos.counts):
            break
    restored = robot.time - browned
    assert restored <= config.i2c.health_interval + 2 * robot.dt
    assert robot.servos.recoveries >= 1
