"""The phone page's server on loopback, through a WebSocket client this project did not write (`websockets`)."""

from __future__ import annotations

import hashlib
import io
import json
import logging
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from importlib import resources

import pytest

pytest.importorskip("aiohttp", reason="the phone page needs aiohttp (pip install 'hexapod[web]')")
websockets = pytest.importorskip("websockets.sync.client", reason="the tests' WebSocket client: pip install websockets")
from websockets.exceptions import ConnectionClosed, InvalidStatus  # noqa: E402

from hexapod.bridges import BridgeError  # noqa: E402
from hexapod.bridges.web import WebBridge  # noqa: E402
from hexapod.control.telemetry import TelemetryHub  # noqa: E402
from hexapod.emulators import FakeBus  # noqa: E402
from hexapod.gait import Command  # noqa: E402
from hexapod.inputs.remote import RemoteTeleop  # noqa: E402
from hexapod.robot import Robot  # noqa: E402


class Loop:
    """A 50 Hz control thread: the teleop's command into a real robot on the bus emulator, each tick into the hub."""

    def __init__(self, config, teleop, hub) -> None:
        self.robot = Robot(config, FakeBus(addresses=[b.address for b in config.boards.values()]))
        self.teleop, self.hub, self.dt = teleop, hub, config.timing.dt
        self.commands: list[Command] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        self.robot.start()
        k = 0
        while not self._stop.wait(self.dt):
            for request in self.teleop.pop_events():
                self.robot.request(request)
            command = self.teleop.poll()
            self.commands.append(command)
            self.hub.publish(self.robot.step(command), k * self.dt, driver="web")
            k += 1

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self.thread.join(2)


@pytest.fixture()
def served(config):
    teleop, hub = RemoteTeleop("web"), TelemetryHub()
    out = io.StringIO()
    bridge = WebBridge(config, "127.0.0.1:0", out=out)
    bridge.start(hub, teleop)
    with Loop(config, teleop, hub) as loop:
        yield bridge, teleop, loop, out.getvalue()
    bridge.close()


def base(bridge) -> str:
    return f"127.0.0.1:{bridge.port}"


def connect(bridge, token=True, **kw):
    suffix = f"?token={bridge.token}" if token is True else (f"?token={token}" if token else "")
    return websockets.connect(f"ws://{base(bridge)}/ws{suffix}", **kw)


def receive(ws, kind: str, timeout: float = 2.0) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        message = json.loads(ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        if message["type"] == kind:
            return message


def get(url: str, headers: dict | None = None):
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=5) as r:
            return r.status, r.read(), r.headers
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), exc.headers


def test_the_address_printed_carries_the_token_and_the_page_needs_it(served):
    bridge, teleop, _, printed = served
    url = re.search(r"http://\S+", printed).group(0)
    assert url == f"http://{base(bridge)}/?token={bridge.token}" and len(bridge.token) >= 16
    assert "this machine only" in printed
    status, body, headers = get(url)
    assert status == 200 and b'data-testid="joystick"' in body and b'data-testid="stop"' in body
    cookie = headers["Set-Cookie"]
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    for path in ("/", "/?token=wrong", "/static/app.js", "/static/vendor/nipplejs.js", "/ws"):
        status, body, _ = get(f"http://{base(bridge)}{path}")
        assert status == 401 and b"token" in body, path
    status, _, _ = get(f"http://{base(bridge)}/static/app.js", {"Cookie": f"hexapod_token={bridge.token}"})
    assert status == 200
    status, _, _ = get(f"http://{base(bridge)}/static/style.css", {"Authorization": f"Bearer {bridge.token}"})
    assert status == 200
    status, _, _ = get(f"http://{base(bridge)}/static/..%2F__init__.py?token={bridge.token}")
    assert status == 404
    assert teleop.controller is None and teleop.pop_events() == []


def test_the_vendored_joystick_is_the_npm_file_named_in_its_readme(served):
    bridge = served[0]
    status, body, headers = get(f"http://{base(bridge)}/static/vendor/nipplejs.js?token={bridge.token}")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    vendor = resources.files("hexapod.bridges.web") / "static" / "vendor"
    readme = (vendor / "README.txt").read_text(encoding="utf-8")
    assert hashlib.sha256(body).hexdigest() in readme
    assert "MIT" in (vendor / "nipplejs.LICENSE.txt").read_text(encoding="utf-8")


def test_a_websocket_without_the_token_or_from_another_site_is_refused(served):
    bridge, teleop, _, _ = served
    for token in (None, "wrong-token-12345"):
        with pytest.raises(InvalidStatus) as info, connect(bridge, token=token):
            pass
        assert info.value.response.status_code == 401
    with pytest.raises(InvalidStatus) as info, connect(bridge, origin="http://evil.example"):
        pass
    assert info.value.response.status_code == 403
    assert teleop.controller is None


def test_sticks_drive_the_robot_status_comes_at_10_hz_and_a_dropped_connection_stops(served, config):
    bridge, teleop, _, _ = served
    with connect(bridge) as ws:
        hello = receive(ws, "hello")
        assert hello["max_speed"] == config.gait.max_speed and hello["deadzone"] == config.gamepad.deadzone
        ws.send(json.dumps({"type": "sticks", "speed": 1.0, "turn": 0.0, "spin": 0.0}))
        receive(ws, "status")
        started = time.monotonic()
        frames = []
        while time.monotonic() - started < 1.5:
            frames.append(receive(ws, "status"))
            ws.send(json.dumps({"type": "sticks", "speed": 1.0, "turn": 0.0, "spin": 0.0}))
        assert 12 <= len(frames) <= 17  # 10 Hz over 1.5 s
        assert frames[-1]["control"] == "you" and frames[-1]["state"] == "walking" and frames[-1]["speed"] > 0
        assert teleop.poll() == Command(speed=config.gait.max_speed)
    deadline = time.monotonic() + 0.3
    while teleop.controller is not None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert teleop.controller is None and teleop.poll() == Command.stop()  # well before the 0.5 s watchdog


def test_a_silent_page_stops_the_robot_after_half_a_second(served):
    bridge, teleop, _, _ = served
    with connect(bridge) as ws:
        ws.send(json.dumps({"type": "sticks", "speed": 0.8, "turn": 0.0, "spin": 0.0}))
        receive(ws, "status")
        assert not teleop.poll().is_stop
        time.sleep(0.6)
        assert teleop.poll().is_stop and teleop.controller is not None  # still connected, but silent


def test_abuse_from_one_page_at_1000_messages_a_second_is_dropped_logged_once_and_crashes_nothing(served, caplog):
    bridge, teleop, loop, _ = served
    caplog.set_level(logging.WARNING, logger="hexapod.bridges.web.protocol")
    garbage = ["{", "[]", "null", '{"type": "sticks", "speed": NaN, "turn": 0, "spin": 0}',
               '{"type": "sticks", "speed": 1e308, "turn": 0, "spin": 0}',
               '{"type": "sticks", "speed": ' + "9" * 500 + ', "turn": 0, "spin": 0}',
               '{"type": "sticks", "speed": -Infinity, "turn": 0, "spin": 0}', '{"type": "sticks"}',
               '{"type": "take", "x": 1}', "x" * 5000]
    good = json.dumps({"type": "sticks", "speed": 0.5, "turn": 0.0, "spin": 0.0})
    # max_queue=None: status frames unread while flooding must not stall the client's closing handshake.
    with connect(bridge, max_queue=None) as ws, connect(bridge, max_queue=None) as watcher:
        receive(ws, "hello")
        ws.send(good)
        sent = 0
        started = time.monotonic()
        while time.monotonic() - started < 2.0:  # 1 000 messages a second, 9 of 10 malformed
            for i in range(10):
                ws.send(garbage[i] if i < 9 else good)
                sent += 1
            time.sleep(max(0.0, started + sent / 1000 - time.monotonic()))
        assert sent >= 1900
        # Over the 100 messages/s budget, which of them get read is luck: a flooding page may well stop the robot.
        time.sleep(0.25)  # the budget refills
        ws.send(good)
        time.sleep(0.05)
        assert teleop.poll().speed == pytest.approx((0.5 - 0.12) / 0.88 * 120.0)
        # The server is still there: it answers, and the page's good commands drive again.
        deadline = time.monotonic() + 5.0
        status = receive(ws, "status")
        while status["dropped"] < sent * 0.9 and time.monotonic() < deadline:
            status = receive(ws, "status")
        # The malformed nine in ten, and what went over the 100 messages/s budget unread.
        assert sent * 0.9 <= status["dropped"] <= sent - 100 and status["control"] == "you"
        assert receive(watcher, "status")["control"] == "other"
    lines = [r.getMessage() for r in caplog.records]
    assert sum("malformed" in m for m in lines) == 1 and sum("more than 100 messages a second" in m for m in lines) == 1
    # Every command the loop acted on was a valid one: the page's, or the stop.
    assert {c.describe() for c in loop.commands} <= {"stop", Command(speed=(0.5 - 0.12) / 0.88 * 120.0).describe()}


def test_an_oversized_frame_closes_that_connection_only(served):
    bridge, teleop, _, _ = served
    with connect(bridge) as ws:
        receive(ws, "hello")
        ws.send(json.dumps({"type": "sticks", "speed": 1.0, "turn": 0.0, "spin": 0.0}))
        ws.send("x" * (100 * 1024))
        with pytest.raises(ConnectionClosed):
            for _ in range(50):
                ws.recv(timeout=2)
    assert teleop.poll() == Command.stop()
    with connect(bridge) as again:
        assert receive(again, "hello")["client"] == 2


def test_an_address_in_use_is_a_clear_error(served, config):
    bridge = served[0]
    other = WebBridge(config, f"127.0.0.1:{bridge.port}", out=io.StringIO())
    with pytest.raises(BridgeError, match=rf"cannot listen on 127.0.0.1:{bridge.port}: .*in use"):
        other.start(TelemetryHub(), RemoteTeleop("web"))


def test_the_token_from_the_robot_description_is_used_and_checked(config, write_config, config_text):
    from hexapod.config import ConfigError, load_config

    from .conftest import edit_config

    good = load_config(write_config(edit_config(config_text, r'^token = ""( +# empty)', r'token = "garden-robot-2024"\1')))
    assert WebBridge(good).token == "garden-robot-2024"
    assert WebBridge(config).token != WebBridge(config).token  # a new random one each time
    with pytest.raises(ConfigError, match=r"web\.token: must be at least 12"):
        load_config(write_config(edit_config(config_text, r'^token = ""( +# empty)', r'token = "short"\1')))
    with pytest.raises(ConfigError, match=r"web\.token"):
        load_config(write_config(edit_config(config_text, r'^token = ""( +# empty)', r'token = "has spaces in it ok"\1')))


def test_aiohttp_is_imported_only_when_the_page_is_served():
    code = "import sys, hexapod.bridges.web, hexapod.app.cli; print('aiohttp' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
