"""The phone page's protocol without a socket: validation, the gamepad's mapping, control hand-over, status."""

from __future__ import annotations

import json
import logging
import math

import pytest

from hexapod.bridges.web import Capabilities, ProtocolError, WebOperators, parse_message
from hexapod.bridges.web.protocol import MAX_MESSAGE, MessageType
from hexapod.control.state import Request
from hexapod.control.telemetry import TelemetryHub
from hexapod.emulators import FakeBus
from hexapod.gait import Command
from hexapod.inputs.remote import RemoteTeleop
from hexapod.model.body_pose import BodyPose
from hexapod.robot import Robot


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture()
def clock():
    return Clock()


@pytest.fixture()
def teleop(clock):
    return RemoteTeleop("web", clock=clock)


@pytest.fixture()
def operators(teleop, config, clock):
    return WebOperators(teleop, config, Capabilities(), clock=clock)


def sticks(speed=0.0, turn=0.0, spin=0.0) -> str:
    return json.dumps({"type": "sticks", "speed": speed, "turn": turn, "spin": spin})


def shaped(value: float, deadzone: float) -> float:
    return math.copysign((abs(value) - deadzone) / (1 - deadzone), value)


def test_the_sticks_drive_with_the_gamepads_deadzone_and_curvature(operators, teleop, config):
    pad, limits = config.gamepad, config.gait
    page = operators.connect("phone")
    operators.handle(page, sticks(speed=1.0))
    assert teleop.poll() == Command(speed=limits.max_speed)
    operators.handle(page, sticks(speed=0.5, turn=0.5, spin=0.5))
    v = shaped(0.5, pad.deadzone) * limits.max_speed
    radius = -pad.min_radius / shaped(0.5, pad.deadzone)  # stick right → a right turn, negative radius
    command = teleop.poll()
    assert (command.speed, command.radius, command.turn_rate) == (pytest.approx(v), pytest.approx(radius), None)
    operators.handle(page, sticks(speed=pad.deadzone * 0.9, turn=0.3, spin=-1.0))  # speed inside the deadzone: spin
    assert teleop.poll() == Command.spin(limits.max_spin)  # spin stick left → counter-clockwise
    operators.handle(page, sticks(speed=-pad.deadzone, turn=pad.deadzone, spin=pad.deadzone))
    assert teleop.poll() == Command.stop()


BAD = [
    ("not json", "not JSON"),
    ("[1, 2]", "JSON object"),
    ('{"type": "fly"}', "unknown type"),
    ('{"speed": 1}', "unknown type"),
    ('{"type": "sticks", "speed": 1, "turn": 0}', "missing spin"),
    ('{"type": "sticks", "speed": 1, "turn": 0, "spin": 0, "boost": 9}', "unknown key"),
    ('{"type": "sticks", "speed": true, "turn": 0, "spin": 0}', "must be a number"),
    ('{"type": "sticks", "speed": "1", "turn": 0, "spin": 0}', "must be a number"),
    ('{"type": "sticks", "speed": NaN, "turn": 0, "spin": 0}', "NaN"),
    ('{"type": "sticks", "speed": Infinity, "turn": 0, "spin": 0}', "Infinity"),
    ('{"type": "sticks", "speed": 1e999, "turn": 0, "spin": 0}', "finite"),
    ('{"type": "sticks", "speed": 1.0000001, "turn": 0, "spin": 0}', "outside ±1"),
    ('{"type": "sticks", "speed": -7e300, "turn": 0, "spin": 0}', "outside ±1"),
    ('{"type": "sticks", "speed": ' + "9" * 400 + ', "turn": 0, "spin": 0}', "too large"),
    ('{"type": "sticks", "speed": ' + "9" * 1100 + "}", "longer than"),
    ('{"type": "stop", "now": 1}', "unknown key"),
    ('{"type": "gait", "name": "tripod"}', "no gait choice"),
    ('{"type": "pose", "z": 10}', "no body pose"),
    ("[" * 500 + "]" * 500, "JSON object"),
    (b'{"type": "stop"}', "text frames"),
    (None, "text frames"),
]


@pytest.mark.parametrize(("text", "why"), BAD)
def test_a_malformed_message_is_refused_with_a_reason(text, why):
    with pytest.raises(ProtocolError, match=why):
        parse_message(text)


def test_malformed_messages_never_reach_the_gait_and_are_logged_once_per_page(operators, teleop, caplog):
    page, other = operators.connect("phone"), operators.connect("laptop")
    operators.handle(page, sticks(speed=0.6))
    walking = teleop.poll()
    assert not walking.is_stop
    caplog.set_level(logging.WARNING, logger="hexapod.bridges.web.protocol")
    replies = [operators.handle(page, text) for text, _ in BAD]
    assert replies[0] and replies[0][0]["type"] == "dropped" and all(r == [] for r in replies[1:])
    assert teleop.poll() == walking  # nothing malformed replaced the last good command
    assert page.malformed == len(BAD)
    assert operators.handle(other, "{") != []  # the other page's first one is reported to it and logged
    lines = [r for r in caplog.records if "malformed" in r.getMessage()]
    assert len(lines) == 2 and "page 1" in lines[0].getMessage() and "page 2" in lines[1].getMessage()


def test_a_page_over_100_messages_a_second_has_the_excess_dropped_unread(operators, teleop, clock, caplog):
    page = operators.connect("phone")
    caplog.set_level(logging.WARNING, logger="hexapod.bridges.web.protocol")
    for _ in range(50):  # a burst of 50 passes
        operators.handle(page, sticks(speed=1.0))
    operators.handle(page, sticks())  # the 51st, at the same instant, is not even read: the robot still walks
    assert teleop.poll() == Command(speed=120.0) and page.throttled == 1
    clock.t = 0.02  # 20 ms: two more
    for _ in range(3):
        operators.handle(page, sticks())
    assert teleop.poll() == Command.stop() and page.throttled == 2
    assert operators.status(page, None)["dropped"] == 2
    assert sum("more than 100 messages" in r.getMessage() for r in caplog.records) == 1


def test_a_second_page_watches_until_it_takes_control_and_the_robot_stops_on_the_hand_over(operators, teleop, clock):
    first, second = operators.connect("phone"), operators.connect("tablet")
    operators.handle(first, sticks(speed=1.0))
    operators.handle(second, sticks(speed=-1.0))
    assert teleop.poll() == Command(speed=120.0) and teleop.controller is first
    operators.handle(first, sticks())
    clock.t = 5.0  # the first page idles far beyond the watchdog: it still has control, the watcher still watches
    operators.handle(second, sticks(speed=-1.0))
    assert teleop.poll() == Command.stop() and operators.controller is first
    operators.handle(first, sticks(speed=1.0))
    assert operators.handle(second, '{"type": "sit"}')[0]["type"] == "refused"
    operators.handle(second, '{"type": "take"}')
    assert teleop.controller is second and teleop.poll() == Command.stop()
    operators.handle(first, sticks(speed=1.0))  # the old controller's stick no longer drives
    assert teleop.poll() == Command.stop()
    operators.handle(second, sticks(speed=-1.0))
    assert teleop.poll() == Command(speed=-120.0)


def test_stop_from_any_page_stops_and_holds_until_the_stick_is_centred(operators, teleop):
    driver, watcher = operators.connect("phone"), operators.connect("tablet")
    operators.handle(driver, sticks(speed=1.0))
    operators.handle(watcher, '{"type": "stop"}')
    assert teleop.poll() == Command.stop() and teleop.controller is watcher
    operators.handle(driver, '{"type": "take"}')
    operators.handle(driver, sticks(speed=1.0))
    assert teleop.poll() == Command(speed=120.0)
    operators.handle(driver, '{"type": "stop"}')  # pressed while the thumb still holds the stick forward
    operators.handle(driver, sticks(speed=1.0))
    assert teleop.poll() == Command.stop() and driver.latched
    operators.handle(driver, sticks())
    operators.handle(driver, sticks(speed=1.0))
    assert teleop.poll() == Command(speed=120.0) and not driver.latched


def test_stand_and_sit_become_requests_and_a_dropped_page_stops_the_robot(operators, teleop):
    page = operators.connect("phone")
    operators.handle(page, '{"type": "sit"}')
    operators.handle(page, '{"type": "stand"}')
    assert teleop.pop_events() == [Request.SIT, Request.STAND]
    operators.handle(page, sticks(speed=1.0))
    operators.disconnect(page)
    assert teleop.poll() == Command.stop() and teleop.controller is None


def test_release_gives_control_up(operators, teleop):
    page = operators.connect("phone")
    operators.handle(page, sticks(speed=1.0))
    operators.handle(page, '{"type": "release"}')
    assert teleop.controller is None and teleop.poll() == Command.stop()


def test_a_gait_chosen_on_the_page_goes_with_the_commands_until_the_robot_walks_it(teleop, config, clock):
    hub = TelemetryHub()
    operators = WebOperators(teleop, config, hub=hub, clock=clock)
    assert operators.hello(operators.connect("x"))["gaits"] == list(config.gaits)
    assert {"tripod", "tetrapod", "ripple", "wave"} <= set(config.gaits)
    page = operators.connect("phone")
    operators.handle(page, '{"type": "gait", "name": "wave"}')
    assert teleop.poll() == Command(gait="wave")  # standing still, the choice goes at once
    operators.handle(page, sticks(speed=1.0))
    assert teleop.poll() == Command(speed=120.0, gait="wave")
    robot = Robot(config, FakeBus(addresses=[b.address for b in config.boards.values()]))
    robot.start()
    for _ in range(300):
        hub.publish(robot.step(teleop.poll()), 0.0)
        if hub.latest().report.gait == "wave":
            break
    assert hub.latest().report.gait == "wave"
    operators.handle(page, sticks(speed=1.0))
    assert teleop.poll() == Command(speed=120.0)  # walked: the page no longer pins the gait
    assert operators.status(page, hub.latest())["gait"] == "wave"
    with pytest.raises(ProtocolError, match="unknown gait 'gallop'"):
        parse_message('{"type": "gait", "name": "gallop"}', operators.capabilities)


def test_the_page_pose_goes_with_every_command_of_that_page(teleop, config, clock):
    operators = WebOperators(teleop, config, clock=clock)
    limits = operators.hello(operators.connect("x"))["pose_limits"]
    assert limits == {"x": config.pose.max_shift, "y": config.pose.max_shift, "z": config.pose.max_height,
                      "roll": config.pose.max_tilt, "pitch": config.pose.max_tilt, "yaw": config.pose.max_yaw}
    page, watcher = operators.connect("phone"), operators.connect("tablet")
    operators.handle(page, '{"type": "pose", "z": 20, "pitch": -0.1}')
    assert teleop.poll() == Command(pose=BodyPose(z=20.0, pitch=-0.1))
    operators.handle(page, sticks(speed=1.0))
    assert teleop.poll() == Command(speed=120.0, pose=BodyPose(z=20.0, pitch=-0.1))
    assert operators.handle(watcher, '{"type": "pose", "z": -20}')[0]["type"] == "refused"
    assert operators.handle(page, '{"type": "pose", "z": 40.5}')[0]["type"] == "dropped"
    operators.handle(page, '{"type": "stop"}')
    assert teleop.poll() == Command(pose=BodyPose(z=20.0, pitch=-0.1))  # STOP stops the walk, the pose holds
    operators.disconnect(page)
    assert teleop.poll() == Command.stop() and teleop.poll().pose == BodyPose()  # gone: level


def test_gaits_and_poses_are_checked_against_what_the_robot_offers():
    caps = Capabilities(gaits=("tripod", "wave"), pose_limits={"x": 40, "y": 40, "z": 40, "roll": 0.26, "pitch": 0.26,
                                                                "yaw": 0.35})
    assert parse_message('{"type": "gait", "name": "wave"}', caps).gait == "wave"
    with pytest.raises(ProtocolError, match="unknown gait 'gallop'"):
        parse_message('{"type": "gait", "name": "gallop"}', caps)
    with pytest.raises(ProtocolError, match="unknown gait 3"):
        parse_message('{"type": "gait", "name": 3}', caps)
    message = parse_message('{"type": "pose", "z": -20, "pitch": 0.1}', caps)
    assert message.type is MessageType.POSE
    assert message.pose == {"x": 0.0, "y": 0.0, "z": -20.0, "roll": 0.0, "pitch": 0.1, "yaw": 0.0}
    with pytest.raises(ProtocolError, match="z = 41 mm is outside ±40 mm"):
        parse_message('{"type": "pose", "z": 41}', caps)
    with pytest.raises(ProtocolError, match="roll must be finite"):
        parse_message('{"type": "pose", "roll": -1e999}', caps)
    with pytest.raises(ProtocolError, match="unknown key"):
        parse_message('{"type": "pose", "w": 0}', caps)


def test_the_longest_message_the_page_sends_fits():
    caps = Capabilities(pose_limits=dict.fromkeys(("x", "y", "z", "roll", "pitch", "yaw"), 1e6))
    text = json.dumps({"type": "pose", **dict.fromkeys(("x", "y", "z", "roll", "pitch", "yaw"), -123456.789)})
    assert len(text) < MAX_MESSAGE / 4
    assert parse_message(text, caps).pose["yaw"] == -123456.789


def test_status_shows_the_tick_the_control_loop_published(operators, teleop, config, clock):
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    robot = Robot(config, bus)
    robot.start()
    hub = TelemetryHub()
    page, other = operators.connect("phone"), operators.connect("tablet")
    assert operators.status(page, None)["state"] == "no data"
    operators.handle(page, sticks(speed=1.0, turn=1.0))
    for _ in range(200):
        report = robot.step(teleop.poll())
        hub.publish(report, 0.0, driver="web")
    clock.t = 0.1
    status = operators.status(page, hub.latest())
    assert status["state"] == "walking" and status["control"] == "you" and status["driver"] == "web"
    forward, yaw = report.executed.twist
    assert status["speed"] == pytest.approx(forward, abs=0.05) and forward > 0
    assert status["yaw_rate"] == pytest.approx(yaw, abs=5e-4) and yaw < 0
    assert status["radius"] == pytest.approx(-config.gamepad.min_radius, abs=1)
    assert status["stale"] is False
    assert operators.status(other, hub.latest())["control"] == "other"
    json.dumps(status, allow_nan=False)  # plain JSON, nothing numpy, no NaN
    clock.t = 0.7  # no new tick for 0.6 s of wall time: the page says the loop has stalled
    assert operators.status(page, hub.latest())["stale"] is True
