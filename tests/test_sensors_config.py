"""The sensor sections of the robot description: [contacts], legs.NAME.contact_pin, [imu], [levelling]."""

from __future__ import annotations

import pytest

from hexapod.config import ConfigError, load_config

from .conftest import edit_config

ON = {
    "contacts": (r"^\[contacts\](.*)\nenabled = false", "[contacts]\\1\nenabled = true"),
    "imu": (r"^\[imu\](.*)\nenabled = false", "[imu]\\1\nenabled = true"),
    "levelling": (r"^\[levelling\](.*)\nenabled = false", "[levelling]\\1\nenabled = true"),
}


def enabled(text: str, *sections: str) -> str:
    for name in sections:
        text = edit_config(text, *ON[name])
    return text


def test_every_sensor_is_off_by_default_with_the_documented_values(config):
    assert not (config.contacts.enabled or config.imu.enabled or config.levelling.enabled)
    assert (config.contacts.pull, config.contacts.pressed, config.contacts.step_depth) == ("up", "low", 30.0)
    assert config.contacts.height_rate == 20.0
    assert (config.imu.address, config.imu.axes, config.imu.calibration_time) == (0x68, ("x", "y", "z"), 2.0)
    lv = config.levelling
    assert (lv.kp, lv.ki, lv.deadband_deg, lv.max_correction_deg, lv.max_rate_deg) == (0.3, 2.0, 0.5, 12.0, 20.0)
    assert [leg.contact_pin for leg in config.legs] == [17, 27, 22, 5, 6, 13]


def test_all_three_turned_on(config_text, write_config):
    config = load_config(write_config(enabled(config_text, "contacts", "imu", "levelling")))
    assert config.contacts.enabled and config.imu.enabled and config.levelling.enabled


BAD = [
    # (sections enabled, pattern, replacement, key named, reason)
    ((), r'^pull = "up"', 'pull = "sideways"', "contacts.pull", "must be one of"),
    ((), r'^pressed = "low"', "pressed = 0", "contacts.pressed", "must be a string"),
    ((), r"^step_depth = 30.0", "step_depth = 45.0", "contacts.step_depth", "at most 40"),
    ((), r"^step_depth = 30.0", "step_depht = 30.0", "contacts.step_depht", "did you mean 'step_depth'"),
    ((), r"^contact_pin = 17", "contact_pin = 40", "legs.left_front.contact_pin", "at most 27"),
    ((), r"^contact_pin = 27", "contact_pin = 17", "legs.left_middle.contact_pin", "already the switch of left_front"),
    ((), r"^contact_pin = 17", "contact_pin = 2", "legs.left_front.contact_pin", "SDA of the I2C bus 1"),
    (("contacts",), r"^contact_pin = 22 .*$", "", "legs.left_rear.contact_pin", "every leg needs"),
    ((), r'^axes = \["x", "y", "z"\]', 'axes = ["x", "x", "z"]', "imu.axes", "each body axis once"),
    ((), r'^axes = \["x", "y", "z"\]', 'axes = ["x", "y"]', "imu.axes", "list of 3 strings"),
    ((), r'^axes = \["x", "y", "z"\]', 'axes = ["right", "y", "z"]', "imu.axes", "not one of x, y, z"),
    (("imu",), r"^address = 0x68", "address = 0x41", "imu.address", "PCA9685 board 'right'"),
    ((), r"^address = 0x68", "address = 0x80", "imu.address", "at most 119"),
    (("imu",), r'^sensor = "none"(.*)\n# address = 0x44', 'sensor = "ina226"\\1\naddress = 0x68', "imu.address",
     "also the [power] sensor's address"),
    ((), r"^calibration_time = 2.0", "calibration_time = 0", "imu.calibration_time", "must be positive"),
    (("levelling",), r"^kp = 0.3", "kp = 0.3", "levelling.enabled", "needs the IMU"),
    ((), r"^ki = 2.0", "ki = -1", "levelling.ki", "must not be negative"),
    ((), r"^max_correction_deg = 12.0", "max_correction_deg = 60", "levelling.max_correction_deg", "at most 45"),
]


@pytest.mark.parametrize(("sections", "pattern", "replacement", "key", "reason"), BAD, ids=[b[3] + ":" + b[4] for b in BAD])
def test_a_bad_sensor_key_is_named(config_text, write_config, sections, pattern, replacement, key, reason):
    path = write_config(edit_config(enabled(config_text, *sections), pattern, replacement))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message and key in message and reason in message
