"""The robot description: the packaged default loads, and every kind of mistake names its key."""

from __future__ import annotations

import pytest

from hexapod.config import ConfigError, default_config_path, find_config, load_config
from hexapod.kinematics import body_to_leg, leg_inverse

from .conftest import ROOT, edit_config


def test_packaged_default_is_the_repository_file(config):
    assert default_config_path().read_bytes() == (ROOT / "config" / "robot.toml").read_bytes()
    assert config.timing.dt == 0.02 and config.timing.gait_period == 1.2
    assert config.legs[0].name == "left_front"
    assert config.boards["left"].address == 0x40 and config.boards["right"].address == 0x41


def test_start_positions_follow_spec_and_are_reachable(config):
    xy = [(-220, 200), (-250, -50), (-220, -200), (220, 200), (250, 50), (220, -200)]
    assert [tuple(p[:2]) for p in config.start_positions] == xy
    leg_inverse(body_to_leg(config.start_positions, config.origins), config.geometry)


def test_search_order(tmp_path, monkeypatch):
    explicit = tmp_path / "a.toml"
    monkeypatch.setenv("HEXAPOD_CONFIG", str(tmp_path / "env.toml"))
    assert find_config(explicit) == explicit
    assert find_config(None) == tmp_path / "env.toml"
    monkeypatch.delenv("HEXAPOD_CONFIG")
    assert find_config(None) in (default_config_path(), __import__("pathlib").Path("/etc/hexapod/robot.toml"))


BAD = [
    # (pattern, replacement, expected key in the message, expected reason)
    (r"^dt = 0.02 ", "dt = 0.035 ", "timing.dt", "divide"),
    (r"^dt = 0.02 ", 'dt = "fast" ', "timing.dt", "must be a number"),
    (r"^dt = 0.02 ", "dtt = 0.02 ", "timing.dtt", "did you mean 'dt'"),
    (r"^femur = 90.0", "femur = -90.0", "geometry.femur", "positive"),
    (r"^tibia = 150.0.*$", "", "geometry.tibia", "missing key"),
    (r"^step_height = 30.0", "step_height = -1.0", "gait.step_height", "must not be negative"),
    (r'^responsiveness = "tick"', 'responsiveness = "sometimes"', "timing.responsiveness", "must be one of"),
    (r"^start = \[-220.0, 200.0, -100.0\]", "start = [-520.0, 200.0, -100.0]", "legs.left_front.start", "unreachable"),
    (r"^start = \[-220.0, 200.0, -100.0\]", "start = [-220.0, 200.0]", "legs.left_front.start", "list of 3"),
    (r"\{ channel = 1, offset = 135.0", "{ channel = 0, offset = 135.0", "legs.left_front.joints[1].channel",
     "already used"),
    (r"\{ channel = 1, offset = 135.0", "{ channel = 16, offset = 135.0", "legs.left_front.joints[1].channel",
     "at most 15"),
    (r"\{ channel = 1, offset = 135.0, direction = 1", "{ channel = 1, offset = 135.0, direction = 2",
     "legs.left_front.joints[1].direction", "must be one of"),
    (r"\{ channel = 1, offset = 135.0, direction = 1, min = 0.0", "{ channel = 1, offset = 135.0, direction = 1, min = 280.0",
     "legs.left_front.joints[1].min", "below max"),
    (r"\{ channel = 2, offset = 45.0, direction = 1, min = 0.0, max = 270.0",
     "{ channel = 2, offset = 45.0, direction = 1, min = 0.0, max = 100.0", "legs.left_front.joints[2]",
     "outside [min, max]"),
    (r'^board = "left"', 'board = "middle"', "legs.left_front.board", "unknown board"),
    (r"^address = 0x41", "address = 0x40", "boards.right.address", "already used"),
    (r"^\[legs.right_rear\]", "[legs.right_back]", "legs.right_back", "unknown key"),
    (r"^retries = 3", "retries = -1", "i2c.retries", "at least 0"),
    (r"^bus = 1 ", "bus = true ", "i2c.bus", "must be an integer"),
    (r"^max_tilt = 0.2618", "max_tilt = 2.0", "pose.max_tilt", "at most"),
    (r"^max_linear_rate = ", "max_rate = ", "pose.max_rate", "did you mean 'max_linear_rate'"),
    (r"^walking_fraction = 0.5", "walking_fraction = 1.5", "pose.walking_fraction", "at most 1"),
    (r"^max_angular_rate = 0.5236", "max_angular_rate = 0", "pose.max_angular_rate", "positive"),
    (r"^pose_button = 5", "pose_button = 64", "gamepad.pose_button", "at most 63"),
    (r"^height_step = 10.0", "height_step = -10.0", "gamepad.height_step", "positive"),
]


@pytest.mark.parametrize(("pattern", "replacement", "key", "reason"), BAD, ids=[b[2] + ":" + b[3] for b in BAD])
def test_bad_files_name_the_key(config_text, write_config, pattern, replacement, key, reason):
    path = write_config(edit_config(config_text, pattern, replacement))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message
    assert key in message
    assert reason in message


def test_not_toml_and_missing_file(write_config, tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write_config("[timing\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.toml")


def test_i2c_fault_handling_reaches_the_servo_layer(config_text, write_config):
    from hexapod.emulators.pca9685 import FakeBus
    from hexapod.robot import Robot

    text = edit_config(config_text, r"^retries = 3", "retries = 7")
    text = edit_config(text, r"^health_interval = 0.5", "health_interval = 0.2")
    config = load_config(write_config(text))
    robot = Robot(config, FakeBus())
    assert robot.servos.retries == 7 and robot.servos.health_interval == 0.2
