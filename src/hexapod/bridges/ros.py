"""A ROS 2 bridge over Zenoh that speaks rmw_zenoh's wire conventions — no ROS install on the Pi (extra `ros`).

The robot joins a ROS 2 graph as the node ``/hexapod``: a Zenoh peer that
connects to a router (``tcp/localhost:7447`` by default, as rmw_zenoh nodes
do). It follows rmw_zenoh's conventions:

- data keys ``<domain>/<topic>/<pkg>::msg::dds_::<Name>_/<type hash>``, with
  the RIHS01 type hashes and the message definitions taken from the rosbags
  typestore of a ROS 2 distribution (Jazzy by default; Kilted also works);
- payloads in CDR (little-endian, rosbags' serializer);
- a 33-byte attachment per sample: sequence number (int64), source timestamp
  (int64 ns), the GID length 16 and the publisher's 16-byte GID;
- liveliness tokens under ``@ros2_lv/<domain>/<zenoh id>/...`` for the node
  (NN), its publishers (MP) and its subscription (MS), which is what
  ``ros2 node list`` and ``ros2 topic list`` read.

Topics, REP 103 frames (``odom`` and ``base_link``: x forward, y left, z up;
SI units):

- subscribed: ``/cmd_vel`` (geometry_msgs/Twist): linear.x m/s and angular.z
  rad/s become a `Command`, through the bridge's `RemoteTeleop` channel (0.5 s
  watchdog, one publisher at a time, the local input first);
- published every tick: ``/joint_states`` (sensor_msgs/JointState, the 18
  joints named LEG_coxa/femur/tibia as in the URDF), ``/odom``
  (nav_msgs/Odometry), ``/tf`` (tf2_msgs/TFMessage: odom → base_link);
  ``/battery_state`` (sensor_msgs/BatteryState) with a `[power]` sensor, once per
  battery sample (10 Hz): pack voltage V and current A, per-cell values unknown;
  ``/imu/data`` (sensor_msgs/Imu) with an `[imu]`, every tick once its gyro
  bias is measured: the AHRS attitude (yaw is integrated gyro: it drifts),
  angular velocity rad/s and linear acceleration m/s² (gravity included), in
  ``base_link`` axes; covariances unknown (all zero, the ROS convention).

The bridge runs on its own threads (Zenoh's, and one publisher thread fed by
the `TelemetryHub`); the control thread never waits on it.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import struct
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hexapod.bridges import BridgeError
from hexapod.bridges.frames import imu_to_base
from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.control.telemetry import TelemetryHub
from hexapod.inputs.remote import RemoteTeleop, command_from_twist

__all__ = ["DEFAULT_ENDPOINT", "DISTRIBUTIONS", "RosBridge", "RosTopic", "joint_names"]

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/localhost:7447"
DISTRIBUTIONS = ("jazzy", "kilted")
"""ROS 2 distributions whose message definitions and type hashes the bridge can use."""

ADMIN_SPACE = "@ros2_lv"
GID_LENGTH = 16
DEFAULT_QOS = "::,10:,:,:,,"
"""rmw_zenoh's QoS token for the default profile: reliable, volatile, keep last 10 (defaults left empty)."""



def joint_names(config: RobotConfig) -> list[str]:
    """The 18 joint names, legs 1–6 × (coxa, femur, tibia): ``left_front_coxa`` … (as in the URDF and MJCF)."""
    return [f"{leg.name}_{joint}" for leg in config.legs for joint in JOINT_NAMES]


def _mangle(name: str) -> str:
    """rmw_zenoh's name mangling in liveliness tokens: '/' → '%', an empty name is '%'."""
    return name.replace("/", "%") if name and name != "/" else "%"


def dds_type_name(ros_type: str) -> str:
    """``geometry_msgs/msg/Twist`` → ``geometry_msgs::msg::dds_::Twist_`` (the DDS name rmw_zenoh keys on)."""
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


@dataclass(frozen=True)
class RosTopic:
    """One topic of the bridge: its name, ROS type, the key expression and the liveliness token."""

    name: str
    ros_type: str
    type_hash: str
    key: str
    token: str


class RosBridge:
    """The ROS 2 node ``hexapod`` on Zenoh. `start` connects; `close` leaves the graph.

    endpoint: the Zenoh router to connect to (``tcp/HOST:PORT``).
    domain: ROS_DOMAIN_ID (default: the environment's, else 0).
    distribution: which ROS 2 distribution's type hashes to use ("jazzy", "kilted").
    teleop_enabled: subscribe to /cmd_vel (otherwise publish only).
    """

    name = "ros"

    def __init__(self, config: RobotConfig, endpoint: str = DEFAULT_ENDPOINT, *, domain: int | None = None,
                 node: str = "hexapod", namespace: str = "/", distribution: str = "jazzy",
                 teleop_enabled: bool = True) -> None:
        if distribution not in DISTRIBUTIONS:
            raise BridgeError(f"--ros: unknown ROS 2 distribution {distribution!r}; use one of {', '.join(DISTRIBUTIONS)}")
        if not endpoint.startswith(("tcp/", "udp/", "tls/", "quic/")):
            raise BridgeError(f"--ros {endpoint!r}: give a Zenoh endpoint such as {DEFAULT_ENDPOINT}")
        if domain is None:
            env = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
            if not env.isdigit() or not 0 <= int(env) <= 232:
                raise BridgeError(f"ROS_DOMAIN_ID={env!r} is not a domain id 0–232")
            domain = int(env)
        self.config = config
        self.endpoint = endpoint
        self.domain = domain
        self.node = node
        self.namespace = namespace
        self.distribution = distribution
        self.teleop = teleop_enabled
        self.joint_names = joint_names(config)
        self._session: Any = None
        self._tokens: list[Any] = []
        self._publishers: dict[str, tuple[Any, bytes]] = {}
        self._sequence: dict[str, int] = {}
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._hub: TelemetryHub | None = None
        self._channel: RemoteTeleop | None = None
        self._malformed_from: set[bytes] = set()
        self.topics: dict[str, RosTopic] = {}
        self.published = 0
        self.received = 0

    # -- set-up ---------------------------------------------------------------------------------

    def start(self, hub: TelemetryHub, teleop: RemoteTeleop | None) -> None:
        try:
            import zenoh
            from rosbags.typesys import Stores, get_typestore
        except ImportError as exc:
            raise BridgeError(f"--ros needs eclipse-zenoh and rosbags: pip install 'hexapod[ros]' ({exc})") from None
        store = {"jazzy": Stores.ROS2_JAZZY, "kilted": Stores.ROS2_KILTED}[self.distribution]
        self._types = get_typestore(store)
        self._hub, self._channel = hub, teleop
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("connect/endpoints", f'["{self.endpoint}"]')
        conf.insert_json5("listen/endpoints", '["tcp/localhost:0"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        try:
            self._session = zenoh.open(conf)
        except Exception as exc:  # zenoh raises its own ZError
            raise BridgeError(f"--ros: cannot open a Zenoh session to {self.endpoint}: {exc}") from None
        zid = str(self._session.info.zid())
        liveliness = self._session.liveliness()
        node_id = 0
        ns = _mangle(self.namespace)
        node_token = f"{ADMIN_SPACE}/{self.domain}/{zid}/{node_id}/{node_id}/NN/%/{ns}/{self.node}"
        self._tokens.append(liveliness.declare_token(node_token))
        published = ["/joint_states", "/odom", "/tf"]
        if self.config.power.sensor != "none":
            published.append("/battery_state")
        if self.config.imu.enabled:
            published.append("/imu/data")
        types = {"/joint_states": "sensor_msgs/msg/JointState", "/odom": "nav_msgs/msg/Odometry",
                 "/tf": "tf2_msgs/msg/TFMessage", "/cmd_vel": "geometry_msgs/msg/Twist",
                 "/battery_state": "sensor_msgs/msg/BatteryState", "/imu/data": "sensor_msgs/msg/Imu"}
        subscribed = ["/cmd_vel"] if teleop is not None and self.teleop else []
        for entity, topic in enumerate([*published, *subscribed], start=1):
            kind = "MS" if topic == "/cmd_vel" else "MP"
            ros_type = types[topic]
            type_hash = self._types.hash_rihs01(ros_type)
            key = f"{self.domain}/{topic.lstrip('/')}/{dds_type_name(ros_type)}/{type_hash}"
            token = (f"{ADMIN_SPACE}/{self.domain}/{zid}/{node_id}/{entity}/{kind}/%/{ns}/{self.node}/"
                     f"{_mangle(topic)}/{dds_type_name(ros_type)}/{type_hash}/{DEFAULT_QOS}")
            self.topics[topic] = RosTopic(topic, ros_type, type_hash, key, token)
            self._tokens.append(liveliness.declare_token(token))
            if kind == "MP":
                self._publishers[topic] = (self._session.declare_publisher(key), os.urandom(GID_LENGTH))
                self._sequence[topic] = 0
            else:
                self._tokens.append(self._session.declare_subscriber(key, self._on_cmd_vel))
        self._thread = threading.Thread(target=self._publish_loop, name="hexapod-ros", daemon=True)
        self._thread.start()
        log.info("ROS 2 bridge: node /%s on domain %d via %s (%s type hashes)", self.node, self.domain,
                 self.endpoint, self.distribution)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for entity in [*self._tokens, *(publisher for publisher, _gid in self._publishers.values())]:
            with contextlib.suppress(Exception):  # already gone with the session
                entity.undeclare()
        self._tokens.clear()
        self._publishers.clear()
        if self._session is not None:
            self._session.close()
            self._session = None

    # -- /cmd_vel ---------------------------------------------------------------------------------

    def _on_cmd_vel(self, sample: Any) -> None:
        """A Twist from the graph → a Command on the teleop channel; the publisher's GID is the client."""
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else b""
        client = attachment[17:17 + GID_LENGTH] if len(attachment) >= 17 + GID_LENGTH else attachment
        try:
            twist = self._types.deserialize_cdr(sample.payload.to_bytes(), "geometry_msgs/msg/Twist")
            command = command_from_twist(twist.linear.x, twist.angular.z)
        except Exception as exc:  # any malformed payload: CDR, NaN, out of range
            if client not in self._malformed_from:
                self._malformed_from.add(client)
                log.warning("ROS 2 bridge: dropped a malformed /cmd_vel from publisher %s: %s", client.hex() or "?", exc)
            return
        self.received += 1
        if self._channel is not None:
            self._channel.submit(client, command)

    # -- publishing -------------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        hub = self._hub
        last = -1
        battery = 0
        while not self._stop.is_set() and hub is not None:
            sample = hub.wait_newer(last, timeout=0.2)
            if sample is None:
                if hub.closed:
                    return
                continue
            last = sample.tick
            try:
                battery = self._publish(sample, battery)
            except Exception as exc:  # the bridge must never take the robot down
                log.warning("ROS 2 bridge: publishing failed: %s", exc)

    def _put(self, topic: str, message: Any, stamp_ns: int) -> None:
        publisher, gid = self._publishers[topic]
        payload = bytes(self._types.serialize_cdr(message, self.topics[topic].ros_type))
        seq = self._sequence[topic] = self._sequence[topic] + 1
        attachment = struct.pack("<qqB", seq, stamp_ns, GID_LENGTH) + gid
        publisher.put(payload, attachment=attachment)
        self.published += 1

    def _publish(self, sample: Any, last_battery: int = 0) -> int:
        """Publish one tick; returns the battery samples seen (a BatteryState goes out per new sample)."""
        t = self._types.types
        stamp_ns = time.time_ns()
        stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        report = sample.report
        q = np.asarray(report.q, dtype=float).reshape(-1)
        header = t["std_msgs/msg/Header"]
        self._put("/joint_states", t["sensor_msgs/msg/JointState"](
            header=header(stamp=stamp, frame_id=""), name=self.joint_names, position=q,
            velocity=np.zeros(0), effort=np.zeros(0)), stamp_ns)
        x_mm, y_mm, heading = report.odometry.x, report.odometry.y, report.odometry.heading
        forward, yaw_rate = report.executed.twist
        vec = t["geometry_msgs/msg/Vector3"]
        quat = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(heading / 2), w=math.cos(heading / 2))
        point = t["geometry_msgs/msg/Point"](x=x_mm / 1000.0, y=y_mm / 1000.0, z=0.0)
        pose = t["geometry_msgs/msg/PoseWithCovariance"](pose=t["geometry_msgs/msg/Pose"](position=point, orientation=quat),
                                                        covariance=np.zeros(36))
        twist = t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=vec(x=forward / 1000.0, y=0.0, z=0.0),
                                                angular=vec(x=0.0, y=0.0, z=yaw_rate)), covariance=np.zeros(36))
        self._put("/odom", t["nav_msgs/msg/Odometry"](header=header(stamp=stamp, frame_id="odom"),
                                                       child_frame_id="base_link", pose=pose, twist=twist), stamp_ns)
        transform = t["geometry_msgs/msg/TransformStamped"](
            header=header(stamp=stamp, frame_id="odom"), child_frame_id="base_link",
            transform=t["geometry_msgs/msg/Transform"](translation=vec(x=x_mm / 1000.0, y=y_mm / 1000.0, z=0.0),
                                                        rotation=quat))
        self._put("/tf", t["tf2_msgs/msg/TFMessage"](transforms=[transform]), stamp_ns)
        if report.battery is not None and "/battery_state" in self._publishers and report.battery.samples > last_battery:
            self._put("/battery_state", self._battery_state(header(stamp=stamp, frame_id="base_link"), report.battery),
                      stamp_ns)
        if report.imu_reading is not None and "/imu/data" in self._publishers:
            self._put("/imu/data", self._imu(header(stamp=stamp, frame_id="base_link"), report.imu_reading), stamp_ns)
        return report.battery.samples if report.battery is not None else last_battery

    def _imu(self, header: Any, reading: Any) -> Any:
        """sensor_msgs/Imu from an `ImuReading` (body axes) turned into base_link's (REP 103); covariances unknown."""
        t = self._types.types
        (qx, qy, qz, qw), gyro, accel = imu_to_base(*reading)
        vec = t["geometry_msgs/msg/Vector3"]
        unknown = np.zeros(9)  # all zero: the covariance is not known (−1 in [0] would say "no such estimate")
        return t["sensor_msgs/msg/Imu"](
            header=header, orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            orientation_covariance=unknown, angular_velocity=vec(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2])),
            angular_velocity_covariance=unknown,
            linear_acceleration=vec(x=float(accel[0]), y=float(accel[1]), z=float(accel[2])),
            linear_acceleration_covariance=unknown)

    def _battery_state(self, header: Any, battery: Any) -> Any:
        """sensor_msgs/BatteryState from a `BatteryStatus`: pack volts and amps measured, the rest unknown (NaN)."""
        message = self._types.types["sensor_msgs/msg/BatteryState"]
        nan = math.nan
        health = 5 if battery.fault is not None else 1  # UNSPEC_FAILURE / GOOD
        return message(header=header, voltage=battery.volts, temperature=nan,
                       current=nan if battery.amps is None else -battery.amps,  # ROS: negative while discharging
                       charge=nan, capacity=nan, design_capacity=nan, percentage=nan,
                       power_supply_status=2, power_supply_health=health, power_supply_technology=3,  # discharging, LiPo
                       present=battery.fault is None, cell_voltage=np.full(battery.cells, nan, dtype=np.float32),
                       cell_temperature=np.zeros(0, dtype=np.float32), location="", serial_number="")
