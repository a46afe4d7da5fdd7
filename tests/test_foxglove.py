"""`hexapod run --foxglove` through a client this project did not write, and `--record FILE.mcap` read back.

The client is the official `@foxglove/ws-protocol` FoxgloveClient (npm) over the
`ws` package, speaking subprotocol foxglove.sdk.v1 (tests/foxglove_client;
`make test` installs it with npm ci). The MCAP files are read with the `mcap`
package's reader.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from hexapod.bridges.foxglove import OPTIONAL_TOPICS, TOPICS, twist_to_command
from hexapod.bridges.urdf import URDF_PACKAGE_URL, build_urdf
from hexapod.config import default_config_path
from hexapod.gait import Command

from .conftest import ROOT, edit_config

pytest.importorskip("foxglove")
pytestmark = pytest.mark.slow

CLIENT = ROOT / "tests" / "foxglove_client"
DT = 0.02


def _client_ready() -> None:
    if shutil.which("node") is None:
        pytest.skip("Node.js is not installed: the Foxglove client test needs it (apt-get install nodejs npm)")
    if not (CLIENT / "node_modules" / "@foxglove" / "ws-protocol").is_dir():
        pytest.skip("the npm Foxglove client is not installed: run `make test` (npm ci in tests/foxglove_client)")


class Daemon:
    """`hexapod run … --foxglove 127.0.0.1:0` in a subprocess; `port` is read from its log."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "hexapod", "run", *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.err: list[str] = []
        self._port = threading.Event()
        self.port: int | None = None
        self.token: str | None = None
        threading.Thread(target=self._read_err, daemon=True).start()

    def _read_err(self) -> None:
        for line in self.proc.stderr:
            self.err.append(line)
            found = re.search(r"Foxglove: ws://[0-9.]+:(\d+)(?:/\?token=([A-Za-z0-9_.~-]+))?", line)
            if found:
                self.port, self.token = int(found.group(1)), found.group(2)
                self._port.set()

    def wait_port(self, timeout: float = 60.0) -> int:
        if not self._port.wait(timeout):
            self.proc.kill()
            raise AssertionError("no Foxglove server came up:\n" + "".join(self.err))
        return self.port

    def finish(self, timeout: float = 60.0) -> str:
        out, _ = self.proc.communicate(timeout=timeout)
        assert self.proc.returncode == 0, (self.proc.returncode, out, "".join(self.err))
        return out


def _client(port: int, plan: dict, query: str = "") -> list[dict]:
    done = subprocess.run(["node", str(CLIENT / "client.mjs"), f"ws://127.0.0.1:{port}/{query}", json.dumps(plan)],
                          capture_output=True, text=True, timeout=plan["duration"] + 30)
    events = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
    assert done.returncode == 0, (done.returncode, done.stderr, events[-3:])
    return events


def _of(events, kind, topic=None):
    return [e for e in events if e["event"] == kind and (topic is None or e.get("topic") == topic)]


@pytest.fixture(scope="module")
def drive(config):
    """One real-time simulated run: the client waits for "standing", publishes 0.08 m/s for 3 s, then goes quiet."""
    _client_ready()
    daemon = Daemon("--sim", "--realtime", "--input", "none", "--duration", "11", "--foxglove", "127.0.0.1:0")
    port = daemon.wait_port()
    events = _client(port, {"duration": 8.5, "fetch": [URDF_PACKAGE_URL, "package://hexapod/nothing"],
                            "publish": {"wait_state": "standing", "linear_x": 0.08, "seconds": 3.0, "rate_hz": 10,
                                        "garbage_first": True}})
    return events, daemon.finish()


def test_the_channels_are_advertised_with_their_schemas(drive):
    events, _ = drive
    info = _of(events, "serverInfo")[0]
    assert {"clientPublish", "assets"} <= set(info["capabilities"]) and "json" in info["encodings"]
    advertised = {c["topic"]: c for e in _of(events, "advertise") for c in e["channels"]}
    assert set(TOPICS) <= set(advertised)
    assert advertised["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert advertised["/joint_states"]["schemaName"] == "foxglove.JointStates"
    assert advertised["/odom"]["schemaName"] == "foxglove.PoseInFrame"
    assert advertised["/robot_description"]["schemaName"] == "std_msgs/msg/String"
    assert advertised["/hexapod/state"]["encoding"] == "json"


def test_tf_arrives_at_30_hz_or_more(drive):
    events, _ = drive
    summary = _of(events, "summary")[0]
    times = summary["tf_recv_ms"]
    assert len(times) > 100
    steady = [t for t in times if t - times[0] > 1000]  # after the first second
    rate = (len(steady) - 1) / ((steady[-1] - steady[0]) / 1e3)
    assert rate >= 30.0, rate
    for topic in ("/joint_states", "/odom", "/hexapod/legs", "/hexapod/command", "/hexapod/executed"):
        assert summary["counts"][topic] >= 0.9 * len(times), topic


def test_the_urdf_asset_can_be_fetched(drive, config):
    events, _ = drive
    assets = {e["uri"]: e for e in _of(events, "asset")}
    assert assets[URDF_PACKAGE_URL]["ok"] and assets[URDF_PACKAGE_URL]["text"] == build_urdf(config)
    assert not assets["package://hexapod/nothing"]["ok"]


def test_a_twist_of_0_08_m_s_walks_the_simulated_robot_forward_and_odometry_agrees(drive):
    events, _ = drive
    published = _of(events, "published")[0]
    states = [e for e in _of(events, "msg", "/hexapod/state")]
    during = [s["data"] for s in states if published["first_ms"] < s["recv_ms"] <= published["last_ms"] + 100]
    drivers = [d["driver"] for d in during]
    assert "foxglove" in drivers
    took_over = drivers.index("foxglove")  # the first states may have left before the first twist arrived
    assert set(drivers[took_over:]) == {"foxglove"} and took_over < len(drivers) // 2  # and it kept the robot
    end = during[-1]
    assert end["odometry"]["x"] > 100.0  # mm in 3 s
    assert end["odometry"]["heading_source"] == "twist"  # no [imu]: dead reckoning
    assert end["gait"] == "tripod" and end["stability_margin"] > 0.0
    truth = end["ground_truth"]
    assert math.hypot(end["odometry"]["x"] - truth["x"], end["odometry"]["y"] - truth["y"]) <= 0.05 * truth["x"]
    assert abs(end["odometry"]["heading"] - truth["heading"]) < math.radians(2.0)
    assert any("ignored: not JSON" in e["message"] for e in _of(events, "status"))  # the garbage came back named


def test_stopping_the_publisher_stops_the_robot_within_half_a_second_and_a_tick(drive):
    events, _ = drive
    last = _of(events, "published")[0]["last_ms"] / 1e3
    commands = [(int(e["log_ns"]) / 1e9, e["data"]["forward"]) for e in _of(events, "msg", "/hexapod/command")]
    after = [(t, v) for t, v in commands if t > last]
    stopped = next(t for t, v in after if v == 0.0)
    assert all(v > 0 for t, v in after if t < stopped)
    assert stopped - last <= 0.5 + DT + 0.03, stopped - last  # 30 ms for delivery and the clocks' alignment
    executed = [(int(e["log_ns"]) / 1e9, e["data"]["forward"]) for e in _of(events, "msg", "/hexapod/executed")]
    assert executed[-1][1] == 0.0
    states = _of(events, "msg", "/hexapod/state")
    assert states[-1]["data"]["state"] == "standing" and states[-1]["data"]["driver"] == "local"


def test_teleop_off_serves_the_view_but_takes_no_commands(tmp_path, config_text):
    _client_ready()
    path = tmp_path / "robot.toml"
    path.write_text(edit_config(config_text, r"^teleop = true", "teleop = false"), encoding="utf-8")
    daemon = Daemon("--config", str(path), "--sim", "--realtime", "--input", "none", "--duration", "5",
                    "--foxglove", "127.0.0.1:0")
    events = _client(daemon.wait_port(), {"duration": 3.5, "publish": {"wait_state": "standing", "linear_x": 0.08,
                                                                       "seconds": 1.5, "rate_hz": 10}})
    daemon.finish()
    assert "clientPublish" not in _of(events, "serverInfo")[0]["capabilities"]
    states = [e["data"] for e in _of(events, "msg", "/hexapod/state")]
    assert states and all(s["state"] != "walking" and s["odometry"]["x"] == 0.0 for s in states)
    assert any("teleop off" in line for line in daemon.err)


def test_beyond_localhost_the_server_needs_its_token(tmp_path, config_text):
    """--foxglove 0.0.0.0:PORT: the SDK's server sits behind the token gate (bridges/gate.py). The official client
    with ?token=… sees the channels, /tf at 50 Hz and the URDF, and drives; without the token, or with another
    one, the upgrade gets HTTP 401 and the robot does not move."""
    _client_ready()
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    path = tmp_path / "robot.toml"
    path.write_text(edit_config(config_text, r'^token = ""( +# beyond localhost)', r'token = "gate-test-token-1"\1'),
                    encoding="utf-8")
    daemon = Daemon("--config", str(path), "--sim", "--realtime", "--input", "none", "--duration", "9",
                    "--foxglove", "0.0.0.0:0")
    port = daemon.wait_port()
    assert daemon.token == "gate-test-token-1"
    for query in ("", "?token=", "?token=gate-test-token-2"):
        with pytest.raises(InvalidStatus) as refused:
            connect(f"ws://127.0.0.1:{port}/{query}", subprotocols=["foxglove.sdk.v1"], open_timeout=10).close()
        assert refused.value.response.status_code == 401
    events = _client(port, {"duration": 6.0, "fetch": [URDF_PACKAGE_URL],
                            "publish": {"wait_state": "standing", "linear_x": 0.08, "seconds": 2.0, "rate_hz": 10}},
                     query=f"?token={daemon.token}")
    daemon.finish()
    assert "/tf" in {c["topic"] for e in _of(events, "advertise") for c in e["channels"]}
    assert _of(events, "asset")[0]["ok"] and "<robot" in _of(events, "asset")[0]["text"]
    tf = _of(events, "summary")[0]["tf_recv_ms"]
    assert len(tf) / ((tf[-1] - tf[0]) / 1000.0) >= 30.0
    states = [e["data"] for e in _of(events, "msg", "/hexapod/state")]
    assert any(s["state"] == "walking" for s in states) and max(s["odometry"]["x"] for s in states) > 50.0
    assert sum("refused: no valid token" in line for line in daemon.err) == 3


def test_a_foxglove_token_that_cannot_go_into_a_url_names_the_key(tmp_path, config_text):
    path = tmp_path / "robot.toml"
    path.write_text(edit_config(config_text, r'^token = ""( +# beyond localhost)', r'token = "short"\1'),
                    encoding="utf-8")
    done = subprocess.run([sys.executable, "-m", "hexapod", "run", "--config", str(path), "--bus", "fake",
                           "--duration", "0.1", "--input", "none"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "foxglove.token" in done.stderr


def test_a_port_in_use_exits_2_with_the_address(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = subprocess.run([sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input", "none",
                               "--duration", "1", "--foxglove", str(port)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert f"--foxglove 127.0.0.1:{port}: cannot listen there" in done.stderr


@pytest.mark.parametrize(("text", "expected"), [
    (b'{"linear": {"x": 0.08, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}', Command(80.0)),
    (b'{"linear": {"x": 0.1}, "angular": {"z": 0.2}}', Command(100.0, 500.0)),
    (b'{"linear": {"x": 0.0}, "angular": {"z": -0.5}}', Command.spin(-0.5)),
    (b'{"linear": {"x": -0.05}}', Command(-50.0)),
    (b"{}", Command.stop()),
])
def test_twist_units_and_signs(text, expected):
    """linear.x m/s → mm/s forward, angular.z rad/s counter-clockwise (a positive radius turns left)."""
    assert twist_to_command(text) == expected


@pytest.mark.parametrize(("text", "error"), [
    (b"{not json", "not JSON"),
    (b"[1, 2]", "JSON object"),
    (b'{"linear": {"x": NaN}}', "NaN is not a number"),
    (b'{"linear": {"x": "fast"}}', "linear.x must be a finite number"),
    (b'{"angular": {"z": true}}', "angular.z must be a finite number"),
    (b'{"linear": 3}', "linear must be an object"),
    (b'{"linear": {"x": 1e306}}', "out of range"),
    (b'{"linear": {"x": 6.0}}', "out of range"),  # the same bounds as ROS /cmd_vel (inputs.remote)
    (b'{"angular": {"z": -25}}', "out of range"),
    (b"\xff\xfe", "not JSON"),
])
def test_malformed_twists_are_refused_by_name(text, error):
    with pytest.raises(ValueError, match=error):
        twist_to_command(text)


# -- MCAP ----------------------------------------------------------------------------------------------

SCRIPT = """
[[commands]]
at = 0.0
action = "stand"
[[commands]]
at = 1.0
speed = 80.0
[[commands]]
at = 4.0
speed = 0.0
[[commands]]
at = 5.0
z = 30.0            # mm up
roll = 0.1          # rad, right side down
pitch = -0.08       # rad, nose down
"""
THROTTLED = 0x50005  # under-voltage now, throttled now, both since boot


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """8 s of a scripted walk, then a body pose, in the (faster than real time) simulation, recorded to MCAP.

    The robot has an INA226 on the bus (the simulation's emulator reads its pack)
    and a Pi whose firmware says "under-voltage, throttled" (the throttled file).
    """
    tmp = tmp_path_factory.mktemp("mcap")
    path = tmp / "walk.mcap"
    (tmp / "walk.toml").write_text(SCRIPT, encoding="utf-8")
    (tmp / "get_throttled").write_text(f"{THROTTLED:x}\n", encoding="utf-8")
    text = edit_config(default_config_path().read_text(encoding="utf-8"), r'^sensor = "none"',
                       'sensor = "ina226"\naddress = 0x44\nshunt_ohms = 0.01')
    text = edit_config(text, r"^throttled_path = .*$", f'throttled_path = "{tmp / "get_throttled"}"')
    for section in ("contacts", "imu", "levelling"):
        text = edit_config(text, rf"^(\[{section}\][^\n]*\n)enabled = false", r"\1enabled = true")
    (tmp / "robot.toml").write_text(text, encoding="utf-8")
    done = subprocess.run([sys.executable, "-m", "hexapod", "run", "--config", str(tmp / "robot.toml"), "--sim",
                           "--input", f"script:{tmp / 'walk.toml'}", "--duration", "8", "--record", str(path)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    ticks = int(re.search(r"loop: (\d+) ticks", done.stdout).group(1))
    return path, ticks


def test_an_mcap_recording_reads_back_with_every_channel_and_monotonic_timestamps(recording):
    from mcap.reader import make_reader

    path, ticks = recording
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(TOPICS) - {"/log"} <= set(channels)
        schemas = {topic: summary.schemas[c.schema_id] for topic, c in channels.items()}
        assert schemas["/tf"].name == "foxglove.FrameTransforms" and schemas["/tf"].encoding == "protobuf"
        assert schemas["/hexapod/state"].encoding == "jsonschema" and channels["/hexapod/state"].message_encoding == "json"
        counts = summary.statistics.channel_message_counts
        for topic in ("/tf", "/joint_states", "/odom", "/hexapod/body_pose", "/hexapod/state", "/hexapod/command",
                      "/sim/body"):
            assert counts[channels[topic].id] == ticks, topic  # every tick, none skipped
        assert schemas["/hexapod/body_pose"].name == "foxglove.PoseInFrame"
        assert schemas["/hexapod/power"].name == "hexapod.Power" and channels["/hexapod/power"].message_encoding == "json"
        times: dict[str, list[int]] = {}
        states = []
        for _, channel, message in reader.iter_messages():
            times.setdefault(channel.topic, []).append(message.log_time)
            if channel.topic == "/hexapod/state":
                states.append(json.loads(message.data, parse_constant=_strict))  # NaN is no JSON
    for topic, stamps in times.items():
        assert all(b >= a for a, b in itertools.pairwise(stamps)), topic
    tf = times["/tf"]
    assert (tf[-1] - tf[0]) / 1e9 == pytest.approx((ticks - 1) * DT, abs=1e-6)  # robot time, not the wall clock
    assert {"walking", "standing", "sitting-down"} <= {s["state"] for s in states}
    assert max(s["odometry"]["x"] for s in states) > 50.0
    off = [s for s in states if s["state"] == "off"]
    assert off and all(s["stability_margin"] is None for s in off)  # NaN when off: null in JSON


def _messages(path: Path, topic: str) -> list:
    """(log time ns, message) of one topic: JSON as dicts, foxglove protobufs decoded by mcap-protobuf-support."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    factory = DecoderFactory()
    out = []
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            if channel.message_encoding == "json":
                out.append((message.log_time, json.loads(message.data, parse_constant=_strict)))
            else:
                out.append((message.log_time, factory.decoder_for(channel.message_encoding, schema)(message.data)))
    return out


def test_the_recording_carries_the_battery_and_the_pi_supply_at_the_sample_rate(recording):
    path, ticks = recording
    power = _messages(path, "/hexapod/power")
    battery = [m["battery"] for _, m in power]
    read = [b for b in battery if b["samples"] > 0]
    assert read, "no battery reading"
    last = read[-1]
    assert last["cells"] == 3 and last["level"] == "ok" and last["fault"] is None
    assert 11.0 < last["volts"] < 12.8 and 11.0 < last["average"] < 12.8  # 3 × [sim] battery_cell_volts, less the sag
    assert last["cell_volts"] == pytest.approx(last["average"] / 3)
    assert last["amps"] > 0.0 and "V/cell" in last["text"]
    samples = [b["samples"] for b in read]
    assert samples == sorted(samples) and len(set(samples)) >= 0.9 * samples[-1]  # each new sample goes out
    assert len(power) <= samples[-1] + 10 < ticks / 2  # at the 10 Hz sample rate, not every tick
    pi = power[-1][1]["pi"]
    assert pi["value"] == THROTTLED and pi["hex"] == "0x50005" and pi["under_voltage"] and pi["throttled"]
    assert pi["under_voltage_occurred"] and pi["throttled_occurred"] and "UNDER-VOLTAGE" in pi["text"]


def test_the_recorded_odometry_turns_with_the_gyro_once_the_imu_is_ready(recording):
    """[imu] on: /hexapod/state names the heading's source (dead reckoning while the gyro bias is measured), and at
    the end of the walk the odometry agrees with the simulated body (the heading from the gyro)."""
    path, _ = recording
    states = [s for _, s in _messages(path, "/hexapod/state") if s["imu"] is not None]
    sources = {(s["imu"]["status"], s["odometry"]["heading_source"]) for s in states}
    assert sources == {("calibrating", "twist"), ("ready", "gyro")}
    end = [s for s in states if s["state"] == "walking"][-1]
    odo, truth = end["odometry"], end["ground_truth"]
    assert odo["x"] > 40.0  # a short walk (the bias is measured first): 5 % of 100 mm at least, as in test_sim
    assert math.hypot(odo["x"] - truth["x"], odo["y"] - truth["y"]) <= 0.05 * max(truth["x"], 100.0), (odo, truth)
    assert abs(odo["heading"] - truth["heading"]) < math.radians(1.25), (odo, truth)


def test_the_recording_carries_the_executed_body_pose_in_rep_103(recording):
    path, _ = recording
    states = _messages(path, "/hexapod/state")
    assert {s["pose"]["z"] for _, s in states if s["state"] == "walking"} == {0.0}
    when, state = [(t, s) for t, s in states if s["pose"]["z"] > 0.0299][-1]  # the longest settled in the pose
    pose, levelling = state["pose"], state["levelling"]
    assert state["state"] == "standing" and state["pose_scale"] == pytest.approx(1.0) and state["battery"] == "ok"
    # commanded: z 30 mm, roll 0.1 rad (right side down), pitch -0.08 rad (nose down), plus the levelling's correction
    assert pose["z"] == pytest.approx(0.030, abs=1e-9) and pose["x"] == pose["y"] == pose["yaw"] == 0.0
    assert pose["roll"] == pytest.approx(0.1 + levelling["roll"], abs=1e-9)
    assert pose["pitch"] == pytest.approx(0.08 + levelling["pitch"], abs=1e-9)
    assert levelling["roll"] != 0.0 and levelling["pitch"] != 0.0
    # the simulated IMU (MPU6050 emulator on the physics) measures the tilt the pose gave the body, REP 103 signs
    imu = state["imu"]
    assert imu["status"] == "ready"
    assert imu["roll"] == pytest.approx(0.1, abs=0.03) and imu["pitch"] == pytest.approx(0.08, abs=0.03)
    assert abs(imu["yaw"]) < 0.02 and abs(imu["angular_velocity"][0]) < 0.2
    assert imu["linear_acceleration"][2] == pytest.approx(9.8 * math.cos(0.1) * math.cos(0.08), abs=1.0)
    assert imu["linear_acceleration"][1] > 0.3  # rolled right side down: gravity's reaction leans to the left (+y)
    assert states[0][1]["imu"]["status"] == "calibrating" and states[0][1]["imu"]["roll"] is None

    body = dict(_messages(path, "/hexapod/body_pose"))[when]
    assert body.frame_id == "stance" and body.pose.position.z == pytest.approx(0.030, abs=1e-9)
    q = body.pose.orientation
    rotation = _matrix(q.x, q.y, q.z, q.w)
    assert math.atan2(rotation[2][1], rotation[2][2]) == pytest.approx(pose["roll"], abs=1e-9)  # + right side down
    assert -math.asin(rotation[2][0]) == pytest.approx(pose["pitch"], abs=1e-9)  # REP 103 pitch + = nose down

    # /tf at that tick: odom → base_link is odom → stance (level, the odometry) composed with the pose
    tf = dict(_messages(path, "/tf"))[when]
    frames = {(t.parent_frame_id, t.child_frame_id): t for t in tf.transforms}
    stance, base = frames["odom", "stance"], frames["odom", "base_link"]
    assert stance.rotation.x == stance.rotation.y == 0.0 and 0.05 < stance.translation.z < 0.2
    assert base.translation.z == pytest.approx(stance.translation.z + 0.030, abs=1e-9)
    assert base.rotation.x != 0.0 and base.rotation.y != 0.0


def test_the_recording_carries_the_contact_switches_and_the_ground_finder(recording):
    path, _ = recording
    states = {t: s["state"] for t, s in _messages(path, "/hexapod/state")}
    legs = _messages(path, "/hexapod/legs")
    assert all(len(m["legs"]) == 6 and all("switch" in leg and "ground" in leg for leg in m["legs"]) for _, m in legs)
    walking = [leg for t, m in legs if states[t] == "walking" for leg in m["legs"]]
    assert {"stance", "swing", "searching"} <= {leg["ground"] for leg in walking}
    assert {True, False} == {leg["switch"] for leg in walking}
    standing = [leg for t, m in legs if states[t] == "standing" for leg in m["legs"]]
    assert sum(leg["switch"] for leg in standing) > 0.9 * len(standing)  # feet down press their switches


def _matrix(x, y, z, w):
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


def _strict(name):
    raise AssertionError(f"{name} in a JSON message")


def test_jsonl_records_keep_their_format_with_the_odometry(tmp_path):
    path = tmp_path / "walk.jsonl"
    done = subprocess.run([sys.executable, "-m", "hexapod", "run", "--bus", "fake", "--input", "none",
                           "--duration", "0.5", "--record", str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    rows = [json.loads(line) for line in Path(path).read_text(encoding="utf-8").splitlines()]
    assert rows and {"t", "state", "q", "feet", "counts", "odometry"} <= set(rows[0])
    assert rows[-1]["odometry"] == [0.0, 0.0, 0.0]


def test_the_shipped_layout_is_the_generated_one_and_uses_the_bridge_topics():
    from hexapod.bridges.foxglove import CMD_VEL, layout_path
    from hexapod.bridges.layout import build_layout

    shipped = layout_path().read_text(encoding="utf-8")
    assert shipped == build_layout(), "regenerate: python -m hexapod.bridges.layout > src/hexapod/data/foxglove-layout.json"
    text = json.dumps(json.loads(shipped))
    used = set(re.findall(r'"(/[a-z_/]+)[.\[]', text)) | set(re.findall(r'"(/[a-z_/]+)"', text))
    assert used <= set(TOPICS) | set(OPTIONAL_TOPICS) | {CMD_VEL}, used
    assert {"/hexapod/command", "/hexapod/executed", "/hexapod/state", CMD_VEL} <= used
    assert URDF_PACKAGE_URL in text and '"publishRate": 10.0' in text
