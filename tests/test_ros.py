"""The ROS 2 bridge against an independent rmw_zenoh implementation (zenoh-ros2-sdk) through a real Zenoh router.

There is no ROS 2 installation here (Debian has no ROS runtime and PyPI no
rclpy), so `ros2 topic list` itself cannot be run: the ROS side is
zenoh-ros2-sdk, which computes type hashes from .msg definitions itself, keys
and tokens from its own code, and decodes CDR with its own message classes.
Its definitions come from rosbags' Jazzy typestore, written out as .msg files
(the SDK would otherwise git-clone them, and there is no network).
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("rosbags")
sdk = pytest.importorskip("zenoh_ros2_sdk")
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from hexapod.bridges.ros import RosBridge, dds_type_name, joint_names  # noqa: E402
from hexapod.config import load_config  # noqa: E402
from hexapod.control.telemetry import TelemetryHub  # noqa: E402
from hexapod.emulators import FakeBus  # noqa: E402
from hexapod.gait import Command  # noqa: E402
from hexapod.inputs.remote import RemoteTeleop, command_from_twist  # noqa: E402
from hexapod.robot import Robot  # noqa: E402

CONFIG = load_config()
TYPES = ("geometry_msgs/msg/Twist", "sensor_msgs/msg/JointState", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage",
         "sensor_msgs/msg/BatteryState", "sensor_msgs/msg/Imu")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_msg_files(root: Path) -> None:
    """Every message the tests need (and what they use), as ROS 2 .msg files from rosbags' Jazzy typestore."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for ros_type in TYPES:
        text, _ = store.generate_msgdef(ros_type, ros_version=2)
        parts = text.split("=" * 80 + "\n")
        names = [ros_type] + [p.split("\n", 1)[0].removeprefix("MSG: ") for p in parts[1:]]
        bodies = [parts[0]] + [p.split("\n", 1)[1] for p in parts[1:]]
        for name, body in zip(names, bodies, strict=True):
            package, *_, msg = name.split("/")
            path = root / package / "msg" / f"{msg}.msg"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(body)


@pytest.fixture(scope="module")
def router(tmp_path_factory):
    """A Zenoh router on loopback, and the SDK's registry pointed at local .msg files."""
    port = free_port()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", f'["tcp/127.0.0.1:{port}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    messages = tmp_path_factory.mktemp("msg")
    write_msg_files(messages)
    import zenoh_ros2_sdk.message_registry as registry

    registry._registry = None
    sdk.get_registry(str(messages))
    sdk.ZenohSession._instance = None
    sdk.ZenohSession.get_instance("127.0.0.1", port)  # the SDK's one session, before anything asks for it
    yield port
    if sdk.ZenohSession._instance is not None:
        sdk.ZenohSession._instance.close()
        sdk.ZenohSession._instance = None
    session.close()


@pytest.fixture
def bridge(router):
    hub, teleop = TelemetryHub(), RemoteTeleop("ros")
    ros = RosBridge(CONFIG, f"tcp/127.0.0.1:{router}", domain=0)
    ros.start(hub, teleop)
    yield ros, hub, teleop
    hub.close()
    ros.close()


def wait_for(predicate, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_keys_and_type_hashes_come_from_the_jazzy_definitions(bridge):
    ros, _, _ = bridge
    store = get_typestore(Stores.ROS2_JAZZY)
    for topic in ros.topics.values():
        assert topic.type_hash == store.hash_rihs01(topic.ros_type)
        assert topic.key == f"0/{topic.name.lstrip('/')}/{dds_type_name(topic.ros_type)}/{topic.type_hash}"
    assert ros.topics["/joint_states"].type_hash.startswith("RIHS01_a13ee3a3")
    assert dds_type_name("geometry_msgs/msg/Twist") == "geometry_msgs::msg::dds_::Twist_"


def test_the_sdk_discovers_the_node_and_its_topics_from_the_liveliness_tokens(bridge, router):
    found: dict = {}

    def discovered() -> bool:
        found.update(sdk.get_topic_names_and_types(domain_id=0, router_port=router, timeout=0.5))
        return {"/joint_states", "/odom", "/tf", "/cmd_vel"} <= found.keys()

    assert wait_for(discovered)  # tokens reach the router a moment after they are declared
    assert found["/joint_states"] == ["sensor_msgs/msg/JointState"]
    assert found["/odom"] == ["nav_msgs/msg/Odometry"]
    assert found["/tf"] == ["tf2_msgs/msg/TFMessage"]
    assert found["/cmd_vel"] == ["geometry_msgs/msg/Twist"]
    nodes = zenoh_tokens(router, "@ros2_lv/0/**/NN/**")
    assert any(key.endswith("/NN/%/%/hexapod") for key in nodes)


def zenoh_tokens(port: int, selector: str) -> list[str]:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["tcp/127.0.0.1:{port}"]')
    with zenoh.open(conf) as session:
        return [str(r.ok.key_expr) for r in session.liveliness().get(selector, timeout=1.0) if r.ok is not None]


def test_joint_states_and_odometry_decode_in_the_sdk_with_the_robots_values(bridge, router):
    ros, hub, _ = bridge
    published = ros.published
    got: dict[str, list] = {"joints": [], "odom": []}
    subs = [sdk.ROS2Subscriber("/joint_states", "sensor_msgs/msg/JointState", got["joints"].append, router_port=router),
            sdk.ROS2Subscriber("/odom", "nav_msgs/msg/Odometry", got["odom"].append, router_port=router)]
    time.sleep(0.3)
    robot = Robot(CONFIG, FakeBus())
    robot.start()
    report = None
    for _ in range(400):
        report = robot.step(Command(80.0, 500.0))
    hub.publish(report, 8.0)
    # joint states, odometry and tf for the tick (the bridge's thread counts /tf after /odom may have arrived)
    assert wait_for(lambda: got["joints"] and got["odom"] and ros.published - published >= 3)
    joints = got["joints"][-1]
    assert list(joints.name) == joint_names(CONFIG) and len(joints.name) == 18
    assert np.allclose(joints.position, report.q.reshape(-1), atol=1e-12)
    odom = got["odom"][-1]
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    assert odom.pose.pose.position.x == pytest.approx(report.odometry.x / 1000, abs=1e-9)
    assert odom.pose.pose.position.y == pytest.approx(report.odometry.y / 1000, abs=1e-9)
    heading = 2 * math.atan2(odom.pose.pose.orientation.z, odom.pose.pose.orientation.w)
    assert heading == pytest.approx(report.odometry.heading, abs=1e-9)
    assert odom.twist.twist.linear.x == pytest.approx(report.executed.twist[0] / 1000)
    for sub in subs:
        sub.close()


def test_a_twist_from_the_sdk_becomes_a_command_and_garbage_is_dropped(bridge, router):
    ros, _, teleop = bridge
    assert ros.teleop
    vector = sdk.get_message_class("geometry_msgs/msg/Vector3")
    pub = sdk.ROS2Publisher("/cmd_vel", "geometry_msgs/msg/Twist", router_port=router)
    time.sleep(0.3)
    pub.publish(linear=vector(x=0.08, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.2))
    assert wait_for(lambda: teleop.active)
    assert teleop.poll().twist == pytest.approx((80.0, 0.2))
    before = ros.received
    pub.publish(linear=vector(x=math.nan, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0))
    pub.publish(linear=vector(x=1e300, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0))
    time.sleep(0.3)
    assert ros.received == before and teleop.poll().twist == pytest.approx((80.0, 0.2))
    pub.close()


def test_twist_units_and_refusals():
    """The one twist rule of every teleop channel (Foxglove's JSON twists go through it too: test_foxglove)."""
    assert command_from_twist(0.08, 0.0) == Command(80.0)
    assert command_from_twist(0.0, -0.5) == Command.spin(-0.5)
    assert command_from_twist(0.1, 0.2).radius == pytest.approx(500.0)
    for bad, error in (((math.inf, 0.0), "non-finite"), ((0.0, math.nan), "non-finite"), ((6.0, 0.0), "out of range"),
                       ((0.0, 25.0), "out of range")):
        with pytest.raises(ValueError, match=error):
            command_from_twist(*bad)


def test_close_leaves_the_graph(router):
    ros = RosBridge(CONFIG, f"tcp/127.0.0.1:{router}", node="hexapod_leaving")
    hub = TelemetryHub()
    ros.start(hub, None)
    assert any("hexapod_leaving" in k for k in zenoh_tokens(router, "@ros2_lv/**"))
    hub.close()
    ros.close()
    assert wait_for(lambda: not any("hexapod_leaving" in k for k in zenoh_tokens(router, "@ros2_lv/**")))
    assert "/cmd_vel" not in ros.topics  # no teleop channel, no subscription




def test_a_twist_drives_hexapod_run_sim_ros_forward_and_silence_stops_it(router, tmp_path):
    import json
    import subprocess
    import sys

    record = tmp_path / "walk.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "hexapod", "run", "--sim", "--realtime", "--input", "none",
                             "--ros", f"tcp/127.0.0.1:{router}", "--duration", "9", "--record", str(record)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert wait_for(lambda: any(k.endswith("/hexapod") for k in zenoh_tokens(router, "@ros2_lv/0/**/NN/**")),
                        timeout=20.0), "the node never appeared"
        states = wait_for(lambda: record.exists() and '"standing"' in record.read_text(), timeout=20.0)
        assert states, "the robot did not stand up"
        vector = sdk.get_message_class("geometry_msgs/msg/Vector3")
        pub = sdk.ROS2Publisher("/cmd_vel", "geometry_msgs/msg/Twist", router_port=router)
        odom: list = []
        sub = sdk.ROS2Subscriber("/odom", "nav_msgs/msg/Odometry", odom.append, router_port=router)
        time.sleep(0.3)
        start = time.monotonic()
        while time.monotonic() - start < 3.0:
            pub.publish(linear=vector(x=0.08, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0))
            time.sleep(0.1)
        time.sleep(1.2)
        pub.close()
        sub.close()
    finally:
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    rows = [json.loads(line) for line in record.read_text().splitlines()]
    x = [r["odometry"][0] for r in rows]
    assert max(x) - x[0] > 100.0, out  # > 100 mm forward in 3 s at 80 mm/s (ramps included)
    assert odom and odom[-1].pose.pose.position.x * 1000 == pytest.approx(max(x), abs=5.0)
    walking = [r["t"] for r in rows if r["state"] == "walking"]
    assert walking, "it never walked"
    last_command = max(r["t"] for r in rows if r["command"] != Command.stop().describe())
    assert last_command - walking[0] < 3.6  # the watchdog stopped it 0.5 s after the publisher went quiet


def test_battery_state_goes_out_per_sample_with_a_power_sensor(router, tmp_path):
    import dataclasses

    from hexapod.emulators import Battery, FakeINA226, VoltageProfile

    power = dataclasses.replace(CONFIG.power, sensor="ina226", address=0x44, shunt_ohms=0.01,
                                throttled_path=str(tmp_path / "get_throttled"))
    config = CONFIG.replace(power=power)
    hub = TelemetryHub()
    ros = RosBridge(config, f"tcp/127.0.0.1:{router}", node="hexapod_battery")
    ros.start(hub, None)
    got: list = []
    sub = sdk.ROS2Subscriber("/battery_state", "sensor_msgs/msg/BatteryState", got.append, router_port=router)
    time.sleep(0.3)
    bus = FakeBus(record=False)
    robot = Robot(config, bus)
    chip = bus.attach(FakeINA226(0x44, shunt_ohms=0.01))
    pack = Battery(VoltageProfile((0.0,), (11.1,), (0.0,)), lambda: robot.ticks * robot.dt, resistance=0.0)
    pack.load_amps = 1.5
    chip.source = pack.reading
    robot.start()
    report = _step(robot, hub, 20, pause=0.01)
    assert wait_for(lambda: len(got) >= 1)
    message = got[-1]
    assert message.voltage == pytest.approx(11.1, abs=0.01)
    assert message.current == pytest.approx(-1.5, abs=0.01)  # ROS: negative while discharging
    assert message.present and message.power_supply_technology == 3 and len(message.cell_voltage) == 3
    assert len(got) <= report.battery.samples  # one per sample, not one per tick
    sub.close()
    hub.close()
    ros.close()


def test_imu_data_goes_out_in_base_link_axes_with_the_ahrs_attitude(router):
    """An emulated MPU6050 rolled 0.1 rad right side down and turning: /imu/data says so in REP 103 (x forward, y left)."""
    import dataclasses

    from hexapod.emulators import FakeMPU6050
    from hexapod.model.body_pose import pose_rotation

    config = CONFIG.replace(imu=dataclasses.replace(CONFIG.imu, enabled=True))
    hub = TelemetryHub()
    ros = RosBridge(config, f"tcp/127.0.0.1:{router}", node="hexapod_imu")
    ros.start(hub, None)
    assert "/imu/data" in ros.topics
    got: list = []
    sub = sdk.ROS2Subscriber("/imu/data", "sensor_msgs/msg/Imu", got.append, router_port=router)
    time.sleep(0.3)
    bus = FakeBus(addresses=[b.address for b in config.boards.values()], record=False)
    chip = bus.attach(FakeMPU6050(noise_seed=5))
    robot = Robot(config, bus)
    robot.start()
    _step(robot, hub, 110)  # the 2 s gyro calibration, sitting level and still: nothing to publish yet
    up = pose_rotation(0.1, 0.0, 0.0).T @ np.array([0.0, 0.0, 1.0])  # earth's up in the body rolled right side down
    chip.set_motion(up, (0.0, 0.0, 0.0))
    _step(robot, None, 300)  # 6 s for the AHRS to settle on the new tilt
    chip.set_motion(up, (3.0, 6.0, 9.0))  # °/s about the body's x right, y forward, z up
    _step(robot, hub, 3, pause=0.05)
    assert wait_for(lambda: len(got) >= 3)
    message = got[-1]
    assert message.header.frame_id == "base_link"
    q = message.orientation
    roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x * q.x + q.y * q.y))
    pitch = math.asin(2 * (q.w * q.y - q.z * q.x))
    assert roll == pytest.approx(0.1, abs=0.01) and pitch == pytest.approx(0.0, abs=0.01)  # REP 103: + right side down
    assert math.isclose(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w, 1.0, rel_tol=1e-6)
    w = message.angular_velocity  # base_link: x forward = body y, y left = −body x
    assert (w.x, w.y, w.z) == pytest.approx(tuple(math.radians(v) for v in (6.0, -3.0, 9.0)), abs=0.01)
    a = message.linear_acceleration
    assert (a.x, a.y, a.z) == pytest.approx((up[1] * 9.80665, -up[0] * 9.80665, up[2] * 9.80665), abs=0.1)
    assert a.y > 0.5  # rolled right side down: the specific force leans left
    assert list(message.orientation_covariance) == [0.0] * 9  # unknown, not "no estimate"
    sub.close()
    hub.close()
    ros.close()


def _step(robot, hub, ticks: int, *, pause: float = 0.0):
    """Step the robot `ticks` times, each report into the hub (None: not published); the last report."""
    for _ in range(ticks):
        report = robot.step(None)
        if hub is not None:
            hub.publish(report, robot.ticks * robot.dt)
        time.sleep(pause)
    return report
