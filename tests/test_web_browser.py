"""The phone page in a real headless Chromium (Debian's, driven by Playwright) against `hexapod run --sim --web`.

One simulated robot (MuJoCo, paced at wall-clock speed, `--input none`) serves
the page for the whole module; the tests drive it as a builder would: the
token, the joystick held up, a release, a STOP pressed with the other thumb
still on the stick, a second phone, no token. What the robot did is read from
its `--record` file (one JSON line per control tick, line k = telemetry tick k)
and its log. A second robot on the bus emulator, walked by a script, checks
that the local input takes precedence.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hexapod.config import default_config_path, load_config

from .conftest import edit_config

sync_api = pytest.importorskip("playwright.sync_api", reason="the browser tests need playwright: pip install playwright")
pytest.importorskip("aiohttp", reason="the phone page needs aiohttp: pip install 'hexapod[web]'")
pytest.importorskip("mujoco", reason="the browser tests drive the MuJoCo simulation: pip install mujoco")

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    pytest.skip("no Chromium: install Debian's (apt-get install chromium), as .ci/run does", allow_module_level=True)

pytestmark = pytest.mark.slow
expect = sync_api.expect

# The flags a root, network-less machine needs (no sandbox, no background calls home), and no throttling of
# the timers of a page that is not in front: two phones are two contexts side by side.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-background-timer-throttling",
                 "--disable-renderer-backgrounding", "--disable-backgrounding-occluded-windows"]
DT = load_config(default_config_path()).timing.dt
"""s, a tick of the packaged robot: the record has a row per tick."""
PHONE = {"viewport": {"width": 390, "height": 844}, "device_scale_factor": 2, "has_touch": True, "is_mobile": True}


class Daemon:
    """`hexapod run … --web 127.0.0.1:0` in a subprocess: its page address, log and record."""

    def __init__(self, args: list[str], record: Path) -> None:
        self.record = record
        self.proc = subprocess.Popen([sys.executable, "-m", "hexapod", "run", *args, "--web", "127.0.0.1:0",
                                      "--record", str(record)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.log: list[str] = []
        self.out: list[str] = []
        self._readers = [threading.Thread(target=self._read, args=(s, lines), daemon=True)
                         for s, lines in ((self.proc.stdout, self.out), (self.proc.stderr, self.log))]
        for reader in self._readers:
            reader.start()
        deadline = time.monotonic() + 90
        self.url = ""
        while not self.url and time.monotonic() < deadline and self.proc.poll() is None:
            found = [re.search(r"http://\S+", line) for line in self.out if "phone page" in line]
            self.url = found[0].group(0) if found and found[0] else ""
            time.sleep(0.05)
        if not self.url:
            self.stop()
            pytest.fail("hexapod run --web printed no address:\n" + "".join(self.out + self.log))
        self.base = self.url.split("/?")[0]

    @staticmethod
    def _read(stream, lines: list[str]) -> None:
        for line in stream:
            lines.append(line)

    def rows(self) -> list[dict]:
        """The record so far, one dict per tick (the line being written is left out)."""
        rows = []
        for line in self.record.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
        return rows

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    folder = tmp_path_factory.mktemp("web")
    description = folder / "robot.toml"  # the packaged robot with the simulated MPU6050 read: the page shows the tilt
    text = default_config_path().read_text(encoding="utf-8")
    description.write_text(edit_config(text, r"^(\[imu\].*\n)enabled = false", r"\1enabled = true"), encoding="utf-8")
    daemon = Daemon(["--sim", "--realtime", "--input", "none", "--config", str(description)], folder / "run.jsonl")
    yield daemon
    daemon.stop()
    assert daemon.proc.returncode == 0, "".join(daemon.log[-30:])


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as playwright:
        try:
            chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        except sync_api.Error as exc:
            pytest.skip(f"Chromium at {CHROMIUM} does not start headless here: {exc}")
        yield chromium
        chromium.close()


@pytest.fixture()
def phone(browser):
    """A new phone: a fresh browser context (no cookie), its page, and the page's script errors."""
    contexts = []

    def open_phone():
        context = browser.new_context(**PHONE)
        contexts.append(context)
        page = context.new_page()
        page.errors = []
        page.on("pageerror", lambda error: page.errors.append(str(error)))
        return page

    yield open_phone
    for context in contexts:
        context.close()


def loaded(page, robot) -> None:
    page.goto(robot.url)
    expect(page.get_by_test_id("link")).to_have_text("connected", timeout=10_000)
    expect(page.get_by_test_id("state")).to_have_text("standing", timeout=60_000)  # standing up after the start


def centre(page, testid: str) -> tuple[float, float]:
    box = page.get_by_test_id(testid).bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def hold_joystick(page, dx: float, dy: float) -> None:
    """Press the joystick's centre with the mouse and move dx, dy px (y down), holding it there."""
    x, y = centre(page, "joystick")
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx, y + dy, steps=6)


def forward_mm(page) -> float:
    return float(page.get_by_test_id("odometry").get_attribute("data-forward") or 0.0)


def wait_rows(robot, predicate, timeout: float) -> list[dict]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rows = robot.rows()
        if predicate(rows):
            return rows
        time.sleep(0.05)
    pytest.fail(f"the robot's record never showed it within {timeout} s")


def test_a_request_without_the_token_gets_401_and_drives_nothing(robot, phone):
    page = phone()
    for path in ("/", "/ws", "/static/app.js"):
        response = page.goto(robot.base + path)
        assert response.status == 401, path
    expect(page.locator("h1")).to_contain_text("401")
    response = page.goto(robot.base + "/?token=not-the-token-at-all")
    assert response.status == 401
    assert not any("web: page" in line and "connected" in line for line in robot.log)


def test_the_page_loads_with_the_token(robot, phone):
    page = phone()
    loaded(page, robot)
    expect(page.get_by_test_id("control")).to_have_text("nobody drives")
    expect(page.get_by_test_id("loop")).to_have_text(re.compile(r"^\d+ Hz$"))
    assert page.url == robot.base + "/"  # the token left the address bar; the cookie carries it
    page.reload()
    expect(page.get_by_test_id("link")).to_have_text("connected")
    assert page.errors == []


def test_the_joystick_held_up_for_2_s_walks_forward_and_a_release_stops(robot, phone):
    page = phone()
    loaded(page, robot)
    before = forward_mm(page)
    hold_joystick(page, 0, -120)  # beyond the rim: full speed ahead
    expect(page.get_by_test_id("state")).to_have_text("walking", timeout=1_000)
    expect(page.get_by_test_id("control")).to_have_text("you drive")
    page.wait_for_timeout(2_000)
    walked = forward_mm(page) - before
    assert walked > 150  # 2 s at up to 120 mm/s, after the 0.5 s acceleration ramp
    left = float(page.get_by_test_id("odometry").get_attribute("data-left"))
    assert abs(left) < 0.05 * walked
    page.mouse.up()
    # The robot's part: the stop command at the next tick, then the steps home to a full stance.
    expect(page.get_by_test_id("state")).to_have_text(re.compile("stopping|standing"), timeout=1_000)
    expect(page.get_by_test_id("state")).to_have_text("standing", timeout=3_000)
    rows = wait_rows(robot, lambda rows: rows[-1]["state"] == "standing", 2)  # the record is written in blocks
    walking = [i for i, r in enumerate(rows) if r["command"] != "stop"]
    assert all(r["command"] == "stop" for r in rows[walking[-1] + 1:])
    # Standing within 1 s of robot time (a record row per tick) of the release: the body ramps down at
    # max_acceleration, then the feet step home at up to 3 schedule ticks per Δt.
    standing = next(i for i in range(walking[-1] + 1, len(rows)) if rows[i]["state"] == "standing")
    assert (standing - walking[-1]) * DT <= 1.0, standing - walking[-1]
    assert page.errors == []


def test_stop_with_the_other_thumb_stops_at_the_next_tick_and_holds_until_the_stick_is_let_go(robot, phone):
    page = phone()
    loaded(page, robot)
    touch = page.context.new_cdp_session(page)

    def fingers(kind: str, *points: tuple[float, float]) -> None:
        touch.send("Input.dispatchTouchEvent",
                   {"type": kind, "touchPoints": [{"x": x, "y": y, "id": i} for i, (x, y) in enumerate(points)]})

    x, y = centre(page, "joystick")
    fingers("touchStart", (x, y))
    for step in range(1, 7):
        fingers("touchMove", (x, y - 20 * step))
    expect(page.get_by_test_id("state")).to_have_text("walking", timeout=1_000)
    page.wait_for_timeout(1_000)
    stop = centre(page, "stop")
    fingers("touchStart", (x, y - 120), stop)  # the left thumb still pushes the stick forward
    expect(page.get_by_test_id("banner")).to_contain_text("Let go of the stick")
    line = next(line for line in _wait_log(robot, "pressed STOP"))
    tick = int(re.search(r"after tick (\d+)", line).group(1))
    rows = wait_rows(robot, lambda rows: len(rows) > tick + 40, 5)
    assert rows[tick]["command"] != "stop"
    # The next tick, or the one after when the STOP arrived while a tick was already under way.
    first_stop = next(i for i in range(tick + 1, len(rows)) if rows[i]["command"] == "stop")
    assert first_stop <= tick + 2
    assert all(r["command"] == "stop" for r in rows[first_stop:tick + 40])  # the held stick does not restart it
    fingers("touchEnd")
    expect(page.get_by_test_id("banner")).to_be_hidden()
    expect(page.get_by_test_id("state")).to_have_text("standing", timeout=3_000)
    assert page.errors == []


def _wait_log(robot, text: str, timeout: float = 3.0) -> list[str]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = [line for line in robot.log if text in line]
        if found:
            return found[-1:]
        time.sleep(0.02)
    pytest.fail(f"{text!r} never appeared in the log:\n" + "".join(robot.log[-20:]))


def test_a_second_phone_watches_until_it_takes_control_and_the_robot_stops_on_the_hand_over(robot, phone):
    first, second = phone(), phone()
    loaded(first, robot)
    loaded(second, robot)
    hold_joystick(first, 0, -120)
    expect(first.get_by_test_id("state")).to_have_text("walking", timeout=1_000)
    expect(second.get_by_test_id("control")).to_have_text("watching")
    expect(second.get_by_test_id("banner")).to_contain_text("Another page drives")
    hold_joystick(second, 0, 120)  # the watcher pulls back: nothing happens
    second.wait_for_timeout(700)
    second.mouse.up()
    second.get_by_test_id("sit").click()
    expect(second.get_by_test_id("toast")).to_contain_text("take control first")
    expect(first.get_by_test_id("state")).to_have_text("walking")
    assert float(first.get_by_test_id("speed").text_content().split()[0].replace("−", "-")) > 0
    second.get_by_test_id("take-control").click()
    expect(second.get_by_test_id("control")).to_have_text("you drive", timeout=1_000)
    expect(first.get_by_test_id("control")).to_have_text("watching", timeout=1_000)
    # The first phone's thumb is still on its stick; the robot stops all the same.
    expect(second.get_by_test_id("state")).to_have_text("standing", timeout=3_000)
    rows = wait_rows(robot, lambda rows: rows[-1]["state"] == "standing", 2)
    assert all(r["command"] == "stop" for r in rows[-20:])
    assert not any(r["state"] in ("sitting", "sitting-down") for r in rows)
    first.mouse.up()
    assert first.errors == [] and second.errors == []


def test_closing_the_page_while_walking_stops_the_robot(robot, phone):
    page = phone()
    loaded(page, robot)
    hold_joystick(page, 0, -120)
    expect(page.get_by_test_id("state")).to_have_text("walking", timeout=1_000)
    page.wait_for_timeout(500)
    count = len(robot.rows())
    page.context.close()  # the phone's browser is gone, mid-stride
    rows = wait_rows(robot, lambda rows: len(rows) > count + 60, 5)
    stops = [i for i in range(count, len(rows)) if rows[i]["command"] == "stop"]
    assert stops and stops[0] - count <= 20  # closing included, before the 0.5 s watchdog (25 ticks) could act
    assert _wait_log(robot, "it had control: stopping")
    wait_rows(robot, lambda rows: rows[-1]["state"] == "standing", 3)


def test_the_gait_selector_switches_the_gait(robot, phone, config):
    page = phone()
    loaded(page, robot)
    buttons = page.get_by_test_id("gait").locator("button")
    expect(buttons).to_have_text(list(config.gaits))
    expect(page.get_by_test_id("gait-value")).to_have_text("tripod")
    page.get_by_test_id("gait").get_by_text("wave", exact=True).click()
    expect(page.get_by_test_id("gait-value")).to_have_text("wave", timeout=5_000)
    expect(page.get_by_test_id("gait").locator("button.on")).to_have_text("wave")
    start = len(robot.rows())
    hold_joystick(page, 0, -120)
    expect(page.get_by_test_id("state")).to_have_text("walking", timeout=1_000)
    page.wait_for_timeout(1_000)
    page.mouse.up()
    rows = wait_rows(robot, lambda rows: rows[-1]["state"] == "standing", 10)  # wave walks out a 3.6 s cycle
    walked = [r for r in rows[start:] if r["state"] == "walking"]
    assert walked and all(r["gait"] == "wave" for r in walked)
    page.get_by_test_id("gait").get_by_text("tripod", exact=True).click()
    expect(page.get_by_test_id("gait-value")).to_have_text("tripod", timeout=5_000)
    expect(page.get_by_test_id("state")).to_have_text("standing", timeout=10_000)


def test_the_body_pose_sliders_raise_the_body_and_the_page_holds_it(robot, phone, config):
    page = phone()
    loaded(page, robot)
    expect(page.get_by_test_id("pose-value")).to_have_text("level")
    height = page.get_by_test_id("pose-z")
    assert float(height.get_attribute("max")) == config.pose.max_height
    height.fill("20")
    expect(page.get_by_test_id("pose-value")).to_have_text("z +20", timeout=3_000)  # 40 mm/s: 0.5 s to get there
    page.wait_for_timeout(1_500)  # untouched for three times the watchdog: the page holds the pose
    rows = wait_rows(robot, lambda rows: abs(rows[-1]["pose"][2] - 20.0) < 1e-6, 2)
    assert all(abs(r["pose"][2] - 20.0) < 1e-6 for r in rows[-60:])
    page.get_by_test_id("pose-reset").click()
    expect(page.get_by_test_id("pose-value")).to_have_text("level", timeout=3_000)
    page.get_by_test_id("pose-pitch").fill("-5")
    expect(page.get_by_test_id("pose-value")).to_have_text("p −5°", timeout=3_000)
    # The simulated IMU sees the nose go down (+ pitch = nose up), within the physics' degree.
    expect(page.get_by_test_id("tilt")).to_have_text(re.compile(r"^−[4-6]\.\d°$"), timeout=3_000)
    expect(page.locator("#tilt-note")).to_contain_text("pitch")
    page.context.close()  # the page goes away with the body pitched: the robot levels out
    wait_rows(robot, lambda rows: not any(rows[-1]["pose"]), 3)


def test_the_phone_layout_fits_and_the_screenshot(robot, phone, tmp_path):
    page = phone()
    loaded(page, robot)
    hold_joystick(page, 40, -110)
    expect(page.get_by_test_id("state")).to_have_text("walking", timeout=1_000)
    page.wait_for_timeout(1_500)
    # Everything a builder needs is on the first screen of a 390×844 phone, without scrolling.
    for testid in ("state", "speed", "turn", "gait-value", "odometry", "loop", "joystick", "spin", "stand", "sit", "gait",
                   "stop"):
        box = page.get_by_test_id(testid).bounding_box()
        assert box["x"] >= 0 and box["y"] >= 0 and box["x"] + box["width"] <= 390 and box["y"] + box["height"] <= 844, testid
    stop = page.get_by_test_id("stop").bounding_box()
    assert stop["width"] >= 300 and stop["height"] >= 72  # large: hit without looking
    gait = page.get_by_test_id("gait").bounding_box()
    assert gait["y"] + gait["height"] <= stop["y"]  # nothing the builder needs hides behind it
    shot = tmp_path / "web_phone.png"
    page.screenshot(path=str(shot))
    assert shot.stat().st_size > 20_000
    if os.environ.get("HEXAPOD_SCREENSHOTS"):  # docs/img refreshes the README's picture, one pixel per CSS pixel
        page.screenshot(path=str(Path(os.environ["HEXAPOD_SCREENSHOTS"]) / shot.name), scale="css")
    page.mouse.up()
    expect(page.get_by_test_id("state")).to_have_text("standing", timeout=3_000)


SCRIPT = """
[[commands]]
at = 0.0
action = "stand"

[[commands]]
at = 1.5
speed = 60.0

[[commands]]
at = 5.0
speed = 0.0
"""


def test_the_local_input_takes_precedence_over_the_page_and_the_battery_shows(tmp_path, phone, config_text):
    script = tmp_path / "walk.toml"
    script.write_text(SCRIPT, encoding="utf-8")
    description = tmp_path / "robot.toml"  # an INA226 on the bus emulator, reading a steady 3S pack
    sensor = 'sensor = "ina226"\naddress = 0x44\nshunt_ohms = 0.002'
    description.write_text(edit_config(config_text, r'^sensor = "none".*$', sensor), encoding="utf-8")
    pack = tmp_path / "pack.toml"
    pack.write_text("[[voltage]]\nat = 0.0\nvolts = 11.4\n", encoding="utf-8")
    local = Daemon(["--bus", "fake", "--config", str(description), "--battery", str(pack),
                    "--input", f"script:{script}"], tmp_path / "local.jsonl")
    try:
        page = phone()
        page.goto(local.url)
        expect(page.get_by_test_id("battery")).to_have_text(re.compile(r"^11\.\d\d V$"), timeout=10_000)
        assert abs(float(page.get_by_test_id("battery").text_content().split()[0]) - 11.4) < 0.05
        expect(page.locator("#battery-note")).to_contain_text("V/cell")
        expect(page.get_by_test_id("state")).to_have_text("walking", timeout=10_000)
        hold_joystick(page, 0, 120)  # the page asks to walk backwards while the script walks forwards
        expect(page.get_by_test_id("banner")).to_contain_text("gamepad drives")
        page.wait_for_timeout(500)
        assert float(page.get_by_test_id("speed").text_content().split()[0].replace("−", "-").replace("+", "")) > 0
        # The script stops at 5 s: the page, still held back, drives from then on.
        expect(page.get_by_test_id("speed")).to_have_text(re.compile("^−"), timeout=6_000)
        page.mouse.up()
        rows = local.rows()
        assert any(r["command"].startswith("+60") for r in rows) and any(r["command"].startswith("-") for r in rows)
    finally:
        local.stop()
