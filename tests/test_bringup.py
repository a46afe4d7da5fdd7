"""`hexapod pose`, `hexapod servo`, `hexapod off` against the bus emulator (in-process and as commands)."""

from __future__ import annotations

import io
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from hexapod.app.backend import Backend
from hexapod.app.bringup import (
    UsageError,
    check_servo_angle,
    known_joint_angles,
    parse_joint,
    parse_leg,
    read_back,
    run_off,
    run_pose,
    run_servo,
)
from hexapod.emulators.pca9685 import FakeBus
from hexapod.pca9685 import MODE1, PRE_SCALE
from hexapod.robot import POSE_NAMES, pose_joint_angles

from .conftest import ROOT
from .test_calibrate import expected_counts


class RecordingBus(FakeBus):
    """The emulator, keeping the decoded joint angles every time the outputs latch (NaN: no pulse)."""

    def __init__(self, config, **kwargs) -> None:
        super().__init__([b.address for b in config.boards.values()], **kwargs)
        self.config = config
        self.frames: list[np.ndarray] = []

    def outputs_latched(self, addresses) -> None:
        self.frames.append(self.decode_joint_angles(self.config))


def expected_alpha(q: float, joint) -> float:
    """α = offset + direction·degrees(q), q taken by whole turns into the servo's range (left q1 near ±180°)."""
    for turn in (0.0, 360.0, -360.0):
        alpha = joint.offset + joint.direction * (math.degrees(q) + turn)
        if joint.min <= alpha <= joint.max:
            return alpha
    raise AssertionError(f"q = {q} is outside the servo's range")


def wrapped(q):
    return (np.asarray(q) + np.pi) % (2 * np.pi) - np.pi


QUANTUM = math.radians(270 / 410)  # one count ≈ 0.66° on a 0.5–2.5 ms / 270° servo


# -- arguments ----------------------------------------------------------------------------------------------------


def test_parse_leg_and_joint(config):
    assert parse_leg("1", config) == 0 and parse_leg("6", config) == 5
    assert parse_leg("right_middle", config) == 4 and parse_leg("Left-Rear", config) == 2
    assert [parse_joint(j) for j in ("coxa", "femur", "tibia", "1", "q3")] == [0, 1, 2, 0, 2]
    with pytest.raises(UsageError, match=r"unknown leg '0'.*1 left_front"):
        parse_leg("0", config)
    with pytest.raises(UsageError, match="unknown joint 'knee'"):
        parse_joint("knee")


def test_servo_angle_outside_its_range_names_leg_board_and_key(config):
    with pytest.raises(UsageError) as err:
        check_servo_angle(config, 3, 1, 271.0)
    message = str(err.value)
    assert "right_front femur" in message and "board right 0x41 channel 1" in message
    assert "[0, 270]" in message and "legs.right_front.joints[1]" in message
    check_servo_angle(config, 3, 1, 270.0)


# -- pose ------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", POSE_NAMES)
def test_pose_outputs_are_the_pose_through_the_calibration(config, name):
    bus = RecordingBus(config)
    out = io.StringIO()
    result = run_pose(config, Backend.emulated(bus), name, out=out)
    target = pose_joint_angles(config, name)
    counts = bus.decode_counts(config)
    for leg in config.legs:
        for j, joint in enumerate(leg.joints):
            assert counts[leg.index, j] == expected_counts(expected_alpha(target[leg.index, j], joint)), \
                (leg.name, j)
    assert np.max(np.abs(wrapped(bus.decode_joint_angles(config) - target))) <= QUANTUM / 2 + 1e-9
    assert "assumed in the power-on pose 'sit'" in out.getvalue() and "holding" in out.getvalue()
    assert not result.released


def test_pose_moves_at_the_limited_joint_speed(config):
    bus = RecordingBus(config)
    result = run_pose(config, Backend.emulated(bus), "transport", out=io.StringIO())
    dt, speed = config.timing.dt, config.safety.joint_speed
    frames = [f for f in bus.frames if np.all(np.isfinite(f))]
    steps = np.max(np.abs(wrapped(np.diff(frames, axis=0))), axis=(1, 2))
    assert steps.max() <= speed * dt + QUANTUM
    assert steps.max() >= 0.8 * speed * dt  # it does use the allowed speed
    largest = np.max(np.abs(wrapped(pose_joint_angles(config, "transport") - pose_joint_angles(config, "sit"))))
    assert result.ticks == math.ceil(1.5 * largest / speed / dt)
    assert result.peak_joint_speed <= speed + 1e-9


def test_a_second_pose_starts_where_the_boards_hold_the_first(config):
    bus = RecordingBus(config)
    run_pose(config, Backend.emulated(bus), "stand", out=io.StringIO())
    stand_frame = bus.frames[-1]
    n = len(bus.frames)
    out = io.StringIO()
    # A new process would do the same: a new Robot on the same boards.
    result = run_pose(config, Backend.emulated(bus), "sit", out=out)
    assert "every servo's position read back" in out.getvalue()
    assert np.all(np.isfinite(result.known))
    assert np.max(np.abs(wrapped(result.known - pose_joint_angles(config, "stand")))) <= QUANTUM / 2 + 1e-9
    later = [f for f in bus.frames[n:] if np.all(np.isfinite(f))]
    # No snap to the power-on (sit) pose: the first pulses of the second run are the standing ones.
    assert np.max(np.abs(wrapped(later[0] - stand_frame))) <= 1e-9
    steps = np.max(np.abs(wrapped(np.diff([stand_frame, *later], axis=0))), axis=(1, 2))
    assert steps.max() <= config.safety.joint_speed * config.timing.dt + QUANTUM


def test_pose_release(config):
    bus = FakeBus([b.address for b in config.boards.values()])
    out = io.StringIO()
    assert run_pose(config, Backend.emulated(bus), "stand", release=True, out=out).released
    assert (bus.decode_counts(config) == -1).all() and "released" in out.getvalue()


def test_pose_lockstep_with_the_simulation(config):
    pytest.importorskip("mujoco")
    from hexapod.sim import Simulation

    sim = Simulation(config)
    try:
        result = run_pose(config, Backend.simulated(sim), "stand", out=io.StringIO())
        assert sim.clock() == pytest.approx(result.ticks * config.timing.dt, abs=2 * config.timing.dt)
        sim.advance(0.5)
        assert sim.body_position[2] == pytest.approx(sim.standing_height, rel=0.15)
        assert not sim.limp.any()
    finally:
        sim.close()


# -- read-back -------------------------------------------------------------------------------------------------------


def test_read_back_trusts_only_boards_set_up_as_described(config):
    bus = FakeBus([b.address for b in config.boards.values()])
    rb = read_back(config, bus)
    assert not rb["left"].running and "asleep" in rb["left"].reason
    run_servo(config, Backend.emulated(bus), 0, 1, 120.0, out=io.StringIO())
    rb = read_back(config, bus)
    assert rb["left"].running and rb["left"].counts[1] == expected_counts(120.0)
    assert [c for ch, c in enumerate(rb["left"].counts) if ch != 1] == [None] * 15
    q = known_joint_angles(config, rb)
    assert math.degrees(q[0, 1]) == pytest.approx(120.0 - 135.0, abs=0.4) and np.isnan(q[0, 0])
    # A board whose prescale is another oscillator's is not trusted.
    device = bus.device(0x40)
    device.regs[PRE_SCALE] = 130
    assert "PRE_SCALE 130" in read_back(config, bus)["left"].reason
    assert np.isnan(known_joint_angles(config, read_back(config, bus))).all()


# -- one servo ---------------------------------------------------------------------------------------------------------


def test_servo_on_a_standing_robot_moves_only_that_servo_smoothly(config):
    bus = RecordingBus(config)
    run_pose(config, Backend.emulated(bus), "stand", out=io.StringIO())
    before = bus.decode_counts(config)
    alpha0 = expected_alpha(pose_joint_angles(config, "stand")[4, 2], config.legs[4].joints[2])
    mark = bus.mark()
    n = len(bus.frames)
    out = io.StringIO()
    counts = run_servo(config, Backend.emulated(bus), 4, 2, 170.0, out=out)
    after = bus.decode_counts(config)
    assert counts == after[4, 2] == expected_counts(170.0)
    others = np.ones_like(after, dtype=bool)
    others[4, 2] = False
    assert (after[others] == before[others]).all()
    # The board was not re-initialised: no MODE1 write, never a frame without pulses.
    assert not [t for t in bus.transactions_since(mark) if not t.read and t.register == MODE1 and t.data]
    frames = bus.frames[n:]
    assert all(np.all(np.isfinite(f)) for f in frames)
    steps = np.abs(np.diff([f[4, 2] for f in frames]))
    assert steps.max() <= config.safety.joint_speed * config.timing.dt + QUANTUM
    assert len(frames) > 20  # many small steps, not one jump
    duration = float(re.search(r"→ 170° in (\S+) s", out.getvalue()).group(1))
    assert duration >= 1.5 * abs(170.0 - alpha0) / math.degrees(config.safety.joint_speed) - config.timing.dt
    assert "right_middle tibia" in out.getvalue()


def test_servo_on_fresh_boards_drives_only_that_channel(config):
    bus = FakeBus([b.address for b in config.boards.values()])
    out = io.StringIO()
    run_servo(config, Backend.emulated(bus), 3, 1, 100.0, out=out)
    counts = bus.decode_counts(config)
    assert counts[3, 1] == expected_counts(100.0)
    assert (np.delete(counts.ravel(), 3 * 3 + 1) == -1).all()
    assert bus.device(0x40).sleeping  # the other board is left alone
    assert "sent at once" in out.getvalue() and "board right 0x41 channel 1" in out.getvalue()


# -- off ----------------------------------------------------------------------------------------------------------------


def test_off_releases_every_servo(config):
    bus = FakeBus([b.address for b in config.boards.values()])
    run_pose(config, Backend.emulated(bus), "stand", out=io.StringIO())
    assert (bus.decode_counts(config) >= 0).all()
    out = io.StringIO()
    assert run_off(config, bus, out=out) == []
    assert (bus.decode_counts(config) == -1).all()
    for device in bus.devices.values():
        assert all(device.full_off(ch) for ch in range(16))
    assert out.getvalue().count("all 16 channels full OFF") == 2


def test_off_tries_every_board_and_names_the_one_that_fails(config):
    bus = FakeBus([b.address for b in config.boards.values()])
    run_pose(config, Backend.emulated(bus), "stand", out=io.StringIO())
    bus.remove_device(0x40)
    out = io.StringIO()
    errors = run_off(config, bus, out=out)
    assert [e.board for e in errors] == ["left"]
    assert "board left (0x40): FAILED" in out.getvalue() and "0x40" in str(errors[0])
    assert (bus.decode_counts(config)[3:] == -1).all()  # the right board is off all the same


# -- the commands --------------------------------------------------------------------------------------------------------


def hexapod(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    env.pop("HEXAPOD_CONFIG", None)
    return subprocess.run([sys.executable, "-m", "hexapod", *args], capture_output=True, text=True, env=env,
                          timeout=60, stdin=subprocess.DEVNULL)


def test_servo_command_prints_what_the_emulator_outputs():
    run = hexapod("servo", "right_front", "femur", "100", "--bus", "fake")
    assert run.returncode == 0, run.stderr
    counts = expected_counts(100.0)
    assert f"{counts} counts" in run.stdout
    line = next(x for x in run.stdout.splitlines() if x.startswith("4 right_front"))
    assert re.split(r"\s+", line)[2:6] == ["femur", "right", "1", str(counts)]


@pytest.mark.parametrize(("args", "message"), [
    (("servo", "1", "femur", "300"), r"left_front femur \(board left 0x40 channel 1\): 300° is outside its range"),
    (("servo", "7", "femur", "100"), r"unknown leg '7'"),
    (("servo", "1", "knee", "100"), r"unknown joint 'knee'"),
    (("pose", "stand", "--hold", "--release"), r"--hold and --release"),
])
def test_bad_arguments_exit_2_before_touching_the_bus(args, message):
    run = hexapod(*args, "--bus", "fake")
    assert run.returncode == 2
    assert re.search(message, run.stderr), run.stderr
    assert run.stdout == ""


def test_pose_and_off_commands():
    run = hexapod("pose", "zero", "--bus", "fake")
    assert run.returncode == 0, run.stderr
    rows = [x for x in run.stdout.splitlines() if re.match(r"[1-6] \w+ ", x)]
    assert len(rows) == 18
    # The reference pose through the default calibration: every servo at 135° (1500 µs).
    assert all(re.split(r"\s+", r)[5] == str(expected_counts(135.0)) for r in rows)
    run = hexapod("off", "--bus", "fake")
    assert run.returncode == 0, run.stderr
    assert "board left (0x40" in run.stdout and "board right (0x41" in run.stdout
    assert all("OFF" in x for x in run.stdout.splitlines() if re.match(r"[1-6] \w+ ", x))


def test_pose_with_a_bad_description_exits_2(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(config_text.replace("dt = 0.02 ", "dt = 0.035 "), encoding="utf-8")
    run = hexapod("pose", "stand", "--bus", "fake", "--config", str(path))
    assert run.returncode == 2 and "timing.dt" in run.stderr
