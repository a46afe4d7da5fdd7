"""The Foxglove bridge: a live view and teleop over the Foxglove WebSocket protocol, and MCAP recordings.

`hexapod run --foxglove [HOST:]PORT` serves, with the foxglove-sdk package
(extra `foxglove`), on a thread of its own (the control tick only publishes
into the `TelemetryHub`):

=====================  ==========================  ==========================================================
topic                  schema                      what
=====================  ==========================  ==========================================================
/tf                    foxglove.FrameTransforms    odom → stance (the odometry), odom → base_link (stance and the
                                                   body pose) and every link of the URDF
/joint_states          foxglove.JointStates        the 18 joints (rad, within each servo's window)
/odom                  foxglove.PoseInFrame        the stance frame in odom (REP 103), the odometry as a pose
/odometry              foxglove.Odometry           the same with the executed twist as velocities (m/s, rad/s)
/hexapod/body_pose     foxglove.PoseInFrame        the executed body pose: base_link in stance (m, REP 103)
/robot_description     std_msgs/msg/String (JSON)  the URDF text (also the asset URDF_PACKAGE_URL)
/hexapod/command       hexapod.Twist (JSON)        the command acted on: mm/s, rad/s, and ROS units
/hexapod/executed      hexapod.Twist (JSON)        the twist the tick executed (after limits and ramps)
/hexapod/state         hexapod.State (JSON)        state, who drives, phase, scale, body pose, IMU attitude,
                                                   levelling, battery level, loop health, …
/hexapod/power         hexapod.Power (JSON)        with a [power] sensor or the Pi's throttled flags: the battery
                                                   (V, average V, V/cell, A, level, fault) and the flags, at each
                                                   new sample or change, else once a second
/hexapod/legs          hexapod.Legs (JSON)         swing / stance per leg, the contact switches and the ground
                                                   finder's state ([contacts]), the simulated contacts (--sim)
/sim/body              foxglove.PoseInFrame        --sim only: where the simulated body really is, in odom
/log                   foxglove.Log                the daemon's log messages
=====================  ==========================  ==========================================================

The stance frame is base_link with the body pose at neutral: level, at the
odometry's pose, its height the lowest foot's; base_link sits in it where the
executed `BodyPose` puts the body (REP 103: x forward, y left, z up in m; roll
+ = right side down, pitch + = nose down, yaw + = counter-clockwise), so the
3D view shows the body tilting over feet that stay on the floor.

Every message carries the robot's time (the start wall time plus the robot
clock: simulated time in --sim), so a recording of a fast simulation plays
back at the robot's pace.

Teleop: a client-published ``geometry_msgs/msg/Twist`` in JSON on /cmd_vel
(what Foxglove's Teleop panel sends) becomes ``Command.from_twist`` with
linear.x m/s → mm/s and angular.z rad/s (counter-clockwise), limited like
any command. One client controls at a time (`RemoteTeleop`: 0.5 s without a
message stops the robot; a silent controller gives way to the next sender);
the local input (gamepad) takes precedence whenever it is connected and not
neutral. ``[foxglove] teleop = false`` serves the view without accepting
clients' publishing.

`--record FILE.mcap` writes the same channels to an MCAP file, with or
without the server.

Security: the Foxglove WebSocket protocol has no authentication. Anyone who
reaches the port can watch and, with teleop on, drive the robot; so the
server listens on 127.0.0.1 unless a host is named (reach it from a laptop
through ``ssh -L 8765:localhost:8765 pi@robot``). A named address beyond
localhost gets the server behind a `TokenGate` (``ws://HOST:PORT/?token=…``,
HTTP 401 without it; ``[foxglove] token`` or a new one at every start).
"""

from __future__ import annotations

import json
import logging
import math
import secrets
import threading
import time
from collections import deque
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hexapod.bridges import LOCALHOST, BridgeError, Endpoint, is_loopback
from hexapod.bridges.frames import (
    BASE_FRAME,
    MM,
    ODOM_FRAME,
    STANCE_FRAME,
    Transform,
    body_in_odom,
    compose,
    imu_to_base,
    odom_to_base,
    quaternion_rpy,
)
from hexapod.bridges.gate import TokenGate
from hexapod.bridges.urdf import URDF_PACKAGE_URL, build_urdf, joint_names, joint_positions, kinematic_tree, link_transforms
from hexapod.config import RobotConfig
from hexapod.control.odometry import heading_source
from hexapod.control.power import BatteryStatus
from hexapod.control.telemetry import Sample, Subscription, TelemetryHub
from hexapod.drivers.pi_supply import ThrottledFlags
from hexapod.gait import Command, Twist
from hexapod.inputs.remote import RemoteTeleop, command_from_twist

__all__ = ["CMD_VEL", "FOXGLOVE_PORT", "LAYOUT_FILE", "OPTIONAL_TOPICS", "POWER_PERIOD", "TOPICS", "FoxgloveBridge",
           "imu_message", "layout_path", "power_message", "twist_to_command"]

log = logging.getLogger(__name__)

FOXGLOVE_PORT = 8765
CMD_VEL = "/cmd_vel"
LAYOUT_FILE = "foxglove-layout.json"
TOPICS = ("/tf", "/joint_states", "/odom", "/odometry", "/hexapod/body_pose", "/robot_description", "/hexapod/command",
          "/hexapod/executed", "/hexapod/state", "/hexapod/legs", "/log")
OPTIONAL_TOPICS = ("/hexapod/power", "/sim/body")
"""Advertised when there is something to say: a [power] sensor or throttled flags; --sim's ground truth."""
POWER_PERIOD = 1.0
"""s of robot time between /hexapod/power messages when nothing changed."""

_INSTALL_HINT = "the Foxglove bridge needs the foxglove-sdk package: pip install 'hexapod[foxglove]'"


def layout_path() -> Path:
    """The Foxglove layout shipped in the package (import it in Foxglove: Layouts → Import from file)."""
    return Path(str(resources.files("hexapod") / "data" / LAYOUT_FILE))


# -- teleop ---------------------------------------------------------------------------------------------

def twist_to_command(data: bytes) -> Command:
    """A JSON ``geometry_msgs/msg/Twist`` (linear.x m/s forward, angular.z rad/s CCW) → `Command` (mm/s, rad/s).

    Raises ValueError naming what is wrong with a malformed message.
    """
    try:
        msg = json.loads(data, parse_constant=_no_constant)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not JSON: {exc}") from None
    if not isinstance(msg, dict):
        raise ValueError("a Twist is a JSON object with 'linear' and 'angular'")
    values = []
    for part, axis in (("linear", "x"), ("angular", "z")):
        vector = msg.get(part, {})
        if not isinstance(vector, dict):
            raise ValueError(f"{part} must be an object {{x, y, z}}")
        value = vector.get(axis, 0.0)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{part}.{axis} must be a finite number, got {value!r}")
        values.append(float(value))
    return command_from_twist(*values)


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


class _Listener:
    """The server's callbacks (its threads): /cmd_vel publishers into the teleop channel, subscription hints."""

    def __init__(self, teleop: RemoteTeleop | None, bridge: FoxgloveBridge) -> None:
        self._teleop = teleop
        self._bridge = bridge
        self._lock = threading.Lock()
        self._cmd_vel: dict[tuple[int, int], str] = {}  # (client, client channel) → encoding
        self._warned: dict[str, float] = {}

    def on_subscribe(self, client, channel) -> None:
        if channel.topic == "/robot_description":
            self._bridge.resend_description()

    def on_unsubscribe(self, client, channel) -> None:
        pass

    def on_client_advertise(self, client, channel) -> None:
        if channel.topic != CMD_VEL or self._teleop is None:
            return
        if channel.encoding != "json":
            self._warn(f"{CMD_VEL} from client {client.id}: encoding {channel.encoding!r} ignored, send JSON")
            return
        with self._lock:
            self._cmd_vel[client.id, channel.id] = channel.encoding

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        with self._lock:
            if self._cmd_vel.pop((client.id, client_channel_id), None) is None:
                return
            still = any(c == client.id for c, _ in self._cmd_vel)
        if not still:
            self._teleop.release(client.id)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        with self._lock:
            if (client.id, client_channel_id) not in self._cmd_vel:
                return
        try:
            command = twist_to_command(data)
        except ValueError as exc:
            self._warn(f"{CMD_VEL} from client {client.id} ignored: {exc}")
            return
        if not self._teleop.submit(client.id, command):
            self._warn(f"{CMD_VEL} from client {client.id} ignored: client {self._teleop.controller} is driving")

    def _warn(self, text: str) -> None:
        """Log and tell the clients, at most once every 2 s per kind of message."""
        key = text.split(":", 1)[0] + text.rsplit(":", 1)[-1][:20]
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) < 2.0:
            return
        self._warned[key] = now
        log.warning("%s", text)
        self._bridge.status(text)


# -- the bridge -----------------------------------------------------------------------------------------

class _LogQueue(logging.Handler):
    """Log records from any thread, queued for the publisher thread (never blocks the control thread)."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.records: deque[logging.LogRecord] = deque(maxlen=1000)

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


_TWIST_SCHEMA = {
    "title": "hexapod.Twist",
    "type": "object",
    "properties": {
        "forward": {"type": "number", "description": "mm/s along the body's heading"},
        "yaw_rate": {"type": "number", "description": "rad/s, counter-clockwise"},
        "radius": {"type": "number", "description": "mm, + turns left; 0 spins in place, absent when straight"},
        "linear_x": {"type": "number", "description": "m/s (ROS)"},
        "angular_z": {"type": "number", "description": "rad/s (ROS)"},
        "text": {"type": "string"},
    },
}
_STATE_SCHEMA = {
    "title": "hexapod.State",
    "type": "object",
    "properties": {
        "state": {"type": "string"}, "driver": {"type": "string", "description": "local, foxglove, web, … or none"},
        "input_connected": {"type": "boolean"}, "phase": {"type": "number"},
        "scale": {"type": "number", "description": "factor the gait's limits applied to the command"},
        "gait": {"type": "string"}, "stance_count": {"type": "integer"},
        "stability_margin": {"type": ["number", "null"], "description": "mm to the support polygon's edge"},
        "period_error_ms": {"type": "number"}, "overruns": {"type": "integer"},
        "odometry": {"type": "object", "description": "stance in odom: x, y mm (REP 103), heading rad (CCW)",
                     "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "heading": {"type": "number"},
                                    "heading_source": {"type": "string", "enum": ["gyro", "twist"], "description":
                                                       "gyro: the IMU is ready; twist: dead reckoning"}}},
        "pose": {"type": "object", "description": "the executed body pose, REP 103: x forward, y left, z up (m); "
                                                  "roll (+ right side down), pitch (+ nose down), yaw (+ CCW) (rad)",
                 "properties": {axis: {"type": "number"} for axis in ("x", "y", "z", "roll", "pitch", "yaw")}},
        "pose_scale": {"type": "number", "description": "factor in [0, 1] the workspace shrank the commanded pose by"},
        "battery": {"type": ["string", "null"], "description": "ok, warn or critical; null without a [power] sensor"},
        "imu": {"type": ["object", "null"], "description": "with an [imu]; angles REP 103 like pose", "properties": {
            "status": {"type": "string", "description": "calibrating, ready, failed"},
            "roll": {"type": ["number", "null"]}, "pitch": {"type": ["number", "null"]},
            "yaw": {"type": ["number", "null"], "description": "rad, integrated gyro (drifts)"},
            "angular_velocity": {"type": ["array", "null"], "description": "rad/s about x forward, y left, z up"},
            "linear_acceleration": {"type": ["array", "null"], "description": "m/s², gravity included"}}},
        "levelling": {"type": ["object", "null"], "description": "the correction (rad, REP 103) the levelling adds "
                                                                   "to the commanded pose", "properties": {
            "roll": {"type": "number"}, "pitch": {"type": "number"}}},
    },
}
_POWER_SCHEMA = {
    "title": "hexapod.Power",
    "type": "object",
    "properties": {
        "battery": {"type": ["object", "null"], "properties": {
            "volts": {"type": ["number", "null"], "description": "V, the latest valid reading (null before the first)"},
            "average": {"type": ["number", "null"], "description": "V, the moving average the thresholds use"},
            "cell_volts": {"type": ["number", "null"], "description": "V per cell of the average"},
            "cells": {"type": "integer"}, "amps": {"type": ["number", "null"], "description": "A, null: not measured"},
            "saturated": {"type": "boolean", "description": "the current is beyond the sensor's range"},
            "level": {"type": "string", "description": "ok, warn, critical"},
            "fault": {"type": ["string", "null"], "description": "why the latest sample was not a voltage"},
            "samples": {"type": "integer"}, "text": {"type": "string"}}},
        "pi": {"type": ["object", "null"], "description": "the Pi firmware's throttled flags (null: none)", "properties": {
            "value": {"type": "integer"}, "hex": {"type": "string"}, "under_voltage": {"type": "boolean"},
            "throttled": {"type": "boolean"}, "under_voltage_occurred": {"type": "boolean"},
            "throttled_occurred": {"type": "boolean"}, "text": {"type": "string"}}},
    },
}
_LEGS_SCHEMA = {
    "title": "hexapod.Legs",
    "type": "object",
    "properties": {
        "legs": {"type": "array", "items": {"type": "object", "properties": {
            "name": {"type": "string"}, "swing": {"type": "boolean"},
            "contact": {"type": "boolean", "description": "--sim: the simulated foot touches the floor"},
            "switch": {"type": "boolean", "description": "the foot's contact switch, debounced ([contacts])"},
            "ground": {"type": "string", "description": "the ground finder: stance, swing, searching, no-ground, blind"},
            "foot": {"type": "array", "items": {"type": "number"}, "description": "mm, base_link"}}}},
        "stance": {"type": "integer"},
    },
}
_STRING_SCHEMA = {"type": "object", "properties": {"data": {"type": "string"}}}


class FoxgloveBridge:
    """The Foxglove server and/or MCAP recorder fed from the telemetry hub (see the module docstring).

    endpoint: where the WebSocket server listens, None for a recording alone.
    record: an MCAP file to write the same channels to (overwritten), or None.
    """

    name = "foxglove"

    def __init__(self, config: RobotConfig, endpoint: Endpoint | None, *, record: Path | None = None) -> None:
        self.config = config
        self.endpoint = endpoint
        self.record = record
        self.teleop = endpoint is not None and config.foxglove.teleop
        self.urdf = build_urdf(config)
        self._tree = kinematic_tree(config)
        self._joint_names = joint_names(config)
        self._leg_names = [leg.name for leg in config.legs]
        self._fg: Any = None
        self._context: Any = None
        self._server: Any = None
        self._gate: TokenGate | None = None
        self.token: str | None = None
        """The access token when the server is reachable beyond localhost ([foxglove] token, or a new one)."""
        self._mcap: Any = None
        self._channels: dict[str, Any] = {}
        self._thread: threading.Thread | None = None
        self._subscription: Subscription | None = None
        self._stop = threading.Event()
        self._resend = threading.Event()
        self._logs = _LogQueue()
        self._t0_ns: int | None = None
        self._last_t = 0.0
        self._power_key: tuple | None = None
        self._power_t = -float("inf")
        self.published = 0
        """Ticks published so far."""

    @property
    def port(self) -> int | None:
        """The port clients connect to (the one picked when asked for 0): the server's, or its token gate's
        beyond localhost; None without a server."""
        if self._gate is not None:
            return self._gate.port
        return self._server.port if self._server is not None else None

    # -- life cycle -----------------------------------------------------------------------------------
    def start(self, hub: TelemetryHub, teleop: RemoteTeleop | None) -> None:
        try:
            import foxglove
            import foxglove.channels
            import foxglove.messages
        except ImportError:
            raise BridgeError(_INSTALL_HINT) from None
        self._fg = foxglove
        self._context = foxglove.Context()
        self._make_channels()
        logging.getLogger("hexapod").addHandler(self._logs)
        if self.record is not None:
            try:
                self._mcap = foxglove.open_mcap(self.record, allow_overwrite=True, context=self._context)
            except Exception as exc:
                raise BridgeError(f"--record {self.record}: cannot write the MCAP file: {exc}") from None
        if self.endpoint is not None:
            self._start_server(teleop)
        self._subscription = hub.subscribe(maxlen=500)
        self._thread = threading.Thread(target=self._run, name="foxglove", daemon=True)
        self._thread.start()

    def _start_server(self, teleop: RemoteTeleop | None) -> None:
        fg = self._fg
        host, port = self.endpoint
        gated = not is_loopback(host)  # beyond localhost: the SDK's server behind a token (bridges/gate.py)
        capabilities = [fg.Capability.ClientPublish] if teleop is not None else []
        try:
            self._server = fg.start_server(
                name="hexapod", host=LOCALHOST if gated else host, port=0 if gated else port,
                capabilities=capabilities, supported_encodings=["json"],
                server_listener=_Listener(teleop, self), asset_handler=self._asset, context=self._context)
        except Exception as exc:
            raise BridgeError(f"--foxglove {self.endpoint}: cannot listen there ({exc}); "
                              f"is another server on that port? Pick another with --foxglove {host}:PORT") from None
        mode = "" if teleop is not None else "; teleop off"
        if not gated:
            log.info("Foxglove: ws://%s (Open connection → Foxglove WebSocket); layout: %s%s",
                     Endpoint(host, self._server.port), layout_path(), mode)
            return
        self.token = self.config.foxglove.token or secrets.token_urlsafe(12)
        self._gate = TokenGate(Endpoint(host, port), self._server.port, self.token)
        try:
            self._gate.start()
        except BridgeError:
            self._server.stop()
            self._server = None
            raise
        log.info("Foxglove: ws://%s/?token=%s (Open connection → Foxglove WebSocket, the whole address; reachable "
                 "from the network, refused without the token); layout: %s%s", Endpoint(host, self._gate.port),
                 self.token, layout_path(), mode)

    def close(self) -> None:
        self._stop.set()
        logging.getLogger("hexapod").removeHandler(self._logs)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._subscription is not None:
            self._subscription.close()
        if self._gate is not None:
            self._gate.close()
            self._gate = None
        if self._server is not None:
            self._server.stop()
            self._server = None
        if self._mcap is not None:
            self._mcap.close()
            self._mcap = None

    # -- serving --------------------------------------------------------------------------------------
    def _asset(self, uri: str) -> bytes | None:
        return self.urdf.encode("utf-8") if uri == URDF_PACKAGE_URL else None

    def status(self, text: str) -> None:
        """A warning in the connected clients' problem list."""
        if self._server is not None:
            self._server.publish_status(text, self._fg.StatusLevel.Warning)

    def resend_description(self) -> None:
        """Log /robot_description again soon (a client just subscribed to it)."""
        self._resend.set()

    def _make_channels(self) -> None:
        fg, ctx = self._fg, self._context
        ch = fg.channels
        self._channels = {
            "/tf": ch.FrameTransformsChannel("/tf", context=ctx),
            "/joint_states": ch.JointStatesChannel("/joint_states", context=ctx),
            "/odom": ch.PoseInFrameChannel("/odom", context=ctx),
            "/odometry": ch.OdometryChannel("/odometry", context=ctx),
            "/hexapod/body_pose": ch.PoseInFrameChannel("/hexapod/body_pose", context=ctx),
            "/log": ch.LogChannel("/log", context=ctx),
            "/robot_description": fg.Channel("/robot_description", context=ctx, message_encoding="json", schema=fg.Schema(
                name="std_msgs/msg/String", encoding="jsonschema", data=json.dumps(_STRING_SCHEMA).encode())),
            "/hexapod/command": fg.Channel("/hexapod/command", schema=_TWIST_SCHEMA, context=ctx),
            "/hexapod/executed": fg.Channel("/hexapod/executed", schema=_TWIST_SCHEMA, context=ctx),
            "/hexapod/state": fg.Channel("/hexapod/state", schema=_STATE_SCHEMA, context=ctx),
            "/hexapod/legs": fg.Channel("/hexapod/legs", schema=_LEGS_SCHEMA, context=ctx),
        }

    def _run(self) -> None:
        self._resend.set()
        stopping = False
        while not stopping:
            # Once stopped, one more drain: a recording ends with the ticks published before the stop.
            stopping = self._stop.is_set()
            samples = self._subscription.drain(0.0 if stopping else 0.1)
            try:
                for sample in samples:
                    self._publish(sample)
                self._publish_logs()
            except Exception:  # a bad value must not kill the view for the rest of the run
                log.exception("Foxglove bridge: could not publish a tick")

    def _time(self, t: float) -> tuple[int, Any]:
        if self._t0_ns is None:  # the first tick is now: robot time t maps onto the wall clock from here on
            self._t0_ns = time.time_ns() - round(t * 1e9)
        ns = self._t0_ns + round(t * 1e9)
        return ns, self._fg.messages.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def _publish(self, sample: Sample) -> None:
        m = self._fg.messages
        ch = self._channels
        report, extra = sample.report, sample.extra
        ns, stamp = self._time(sample.t)
        self._last_t = sample.t
        if self._resend.is_set():
            self._resend.clear()
            ch["/robot_description"].log({"data": self.urdf}, log_time=ns)

        feet = np.asarray(report.feet, dtype=float)
        stance_tf, body_tf = body_in_odom(report.odometry, report.pose, feet)
        transforms = [_frame_transform(m, stamp, ODOM_FRAME, STANCE_FRAME, stance_tf),
                      _frame_transform(m, stamp, ODOM_FRAME, BASE_FRAME, compose(stance_tf, body_tf))]
        transforms += [_frame_transform(m, stamp, parent, child, (xyz, rotation))
                       for parent, child, xyz, rotation in link_transforms(self._tree, report.q)]
        ch["/tf"].log(m.FrameTransforms(transforms=transforms), log_time=ns)

        q = joint_positions(self.config, report.q).reshape(-1).tolist()
        ch["/joint_states"].log(m.JointStates(timestamp=stamp, joints=[
            m.JointState(name=name, position=value) for name, value in zip(self._joint_names, q, strict=True)]),
            log_time=ns)

        pose = _pose(m, stance_tf)
        ch["/odom"].log(m.PoseInFrame(timestamp=stamp, frame_id=ODOM_FRAME, pose=pose), log_time=ns)
        ch["/hexapod/body_pose"].log(m.PoseInFrame(timestamp=stamp, frame_id=STANCE_FRAME, pose=_pose(m, body_tf)),
                                     log_time=ns)
        forward, yaw = report.twist
        ch["/odometry"].log(m.Odometry(timestamp=stamp, frame_id=ODOM_FRAME, body_frame_id=BASE_FRAME, pose=pose,
                                       linear_velocity=m.Vector3(x=forward * MM, y=0.0, z=0.0),
                                       angular_velocity=m.Vector3(x=0.0, y=0.0, z=yaw)), log_time=ns)

        ch["/hexapod/command"].log(_twist_message(report.command.twist, report.command.describe()), log_time=ns)
        executed = Command.from_twist(report.twist)
        ch["/hexapod/executed"].log(_twist_message(report.twist, executed.describe()), log_time=ns)

        swing = [bool(v) for v in extra.get("swing", [False] * 6)]
        contacts = extra.get("contacts")
        base_feet = np.stack((feet[:, 1], -feet[:, 0], feet[:, 2]), axis=-1)  # body → base_link (mm)
        legs = [{"name": name, "swing": swing[i], "foot": [round(float(v), 2) for v in base_feet[i]]}
                for i, name in enumerate(self._leg_names)]
        if contacts is not None:
            for leg, touching in zip(legs, contacts, strict=True):
                leg["contact"] = bool(touching)
        if report.contacts is not None:
            for leg, pressed in zip(legs, report.contacts, strict=True):
                leg["switch"] = bool(pressed)
        if report.ground is not None:
            for leg, foot in zip(legs, report.ground, strict=True):
                leg["ground"] = str(foot)
        stance = int(getattr(report, "stance_count", 6 - sum(swing)))
        ch["/hexapod/legs"].log({"legs": legs, "stance": stance}, log_time=ns)

        odo = report.odometry
        state = {
            "state": str(report.state), "driver": extra.get("driver", "local"),
            "input_connected": bool(extra.get("input_connected", True)), "phase": float(report.phase),
            "scale": float(report.scale), "gait": str(report.gait), "stance_count": stance,
            "stability_margin": _finite(report.stability_margin),
            "period_error_ms": float(extra.get("period_error", 0.0)) * 1e3, "overruns": int(extra.get("overruns", 0)),
            "odometry": {"x": odo.x, "y": odo.y, "heading": odo.heading,
                         "heading_source": str(heading_source(report.imu))},
            "command": report.command.describe(), "limited": report.executed.describe(),
            "pose": _pose_rep103(report.pose), "pose_scale": float(report.pose_scale),
            "battery": None if report.battery is None else report.battery.level.value,
            "imu": None if report.imu is None else imu_message(report.imu, report.imu_reading),
            "levelling": None if report.levelling is None else {"roll": report.levelling.roll,
                                                                 "pitch": -report.levelling.pitch},
        }
        truth = extra.get("ground_truth")
        if truth is not None:
            state["ground_truth"] = {"x": truth.x, "y": truth.y, "heading": truth.heading}
            if "/sim/body" not in ch:
                ch["/sim/body"] = self._fg.channels.PoseInFrameChannel("/sim/body", context=self._context)
            ch["/sim/body"].log(m.PoseInFrame(timestamp=stamp, frame_id=ODOM_FRAME,
                                              pose=_pose(m, odom_to_base(truth, stance_tf[0][2] / MM))), log_time=ns)
        ch["/hexapod/state"].log(state, log_time=ns)
        self._publish_power(report.battery, report.pi_supply, sample.t, ns)
        self.published += 1

    def _publish_power(self, battery: BatteryStatus | None, pi: ThrottledFlags | None, t: float, ns: int) -> None:
        """/hexapod/power at each new sample or change of level, fault or flags, else every POWER_PERIOD s."""
        if battery is None and pi is None:
            return
        key = (None if battery is None else (battery.samples, battery.level, battery.fault, battery.saturated),
               None if pi is None else pi.value)
        if key == self._power_key and t - self._power_t < POWER_PERIOD - 1e-9:
            return
        self._power_key, self._power_t = key, t
        if "/hexapod/power" not in self._channels:
            self._channels["/hexapod/power"] = self._fg.Channel("/hexapod/power", schema=_POWER_SCHEMA,
                                                                context=self._context)
        self._channels["/hexapod/power"].log(power_message(battery, pi), log_time=ns)

    def _publish_logs(self) -> None:
        m = self._fg.messages
        levels = {logging.DEBUG: m.LogLevel.Debug, logging.INFO: m.LogLevel.Info, logging.WARNING: m.LogLevel.Warning,
                  logging.ERROR: m.LogLevel.Error, logging.CRITICAL: m.LogLevel.Fatal}
        while self._logs.records:
            record = self._logs.records.popleft()
            ns, stamp = self._time(self._last_t)
            self._channels["/log"].log(m.Log(timestamp=stamp, level=levels.get(record.levelno, m.LogLevel.Info),
                                             message=record.getMessage(), name=record.name, file=record.pathname,
                                             line=record.lineno), log_time=ns)


def power_message(battery: BatteryStatus | None, pi: ThrottledFlags | None) -> dict[str, Any]:
    """The /hexapod/power message (hexapod.Power): volts V, amps A, NaN as null."""
    message: dict[str, Any] = {"battery": None, "pi": None}
    if battery is not None:
        message["battery"] = {
            "volts": _finite(battery.volts), "average": _finite(battery.average),
            "cell_volts": _finite(battery.cell_volts), "cells": battery.cells,
            "amps": None if battery.amps is None else _finite(battery.amps), "saturated": battery.saturated,
            "level": battery.level.value, "fault": battery.fault, "samples": battery.samples, "text": battery.describe()}
    if pi is not None:
        message["pi"] = {"value": pi.value, "hex": f"0x{pi.value:X}", "under_voltage": pi.under_voltage,
                         "throttled": pi.throttled, "under_voltage_occurred": pi.under_voltage_occurred,
                         "throttled_occurred": pi.throttled_occurred, "text": pi.describe()}
    return message


def imu_message(status: Any, reading: Any) -> dict[str, Any]:
    """The IMU in /hexapod/state: its status and, when ready, roll, pitch, yaw (rad), rad/s and m/s², all REP 103."""
    message: dict[str, Any] = {"status": str(status), "roll": None, "pitch": None, "yaw": None,
                               "angular_velocity": None, "linear_acceleration": None}
    if reading is not None:
        q, gyro, accel = imu_to_base(*reading)
        message["roll"], message["pitch"], message["yaw"] = quaternion_rpy(q)
        message["angular_velocity"] = [float(v) for v in gyro]
        message["linear_acceleration"] = [float(v) for v in accel]
    return message


def _pose_rep103(pose: Any) -> dict[str, float]:
    """A `BodyPose` (body frame, mm, rad) in REP 103 axes, m and rad (see `pose_quaternion` for the angles' signs)."""
    return {"x": pose.y * MM, "y": -pose.x * MM, "z": pose.z * MM, "roll": pose.roll, "pitch": -pose.pitch,
            "yaw": pose.yaw}


def _frame_transform(m: Any, stamp: Any, parent: str, child: str, transform: Transform) -> Any:
    (x, y, z), (qx, qy, qz, qw) = transform
    return m.FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                            translation=m.Vector3(x=x, y=y, z=z), rotation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))


def _pose(m: Any, transform: Transform) -> Any:
    (x, y, z), (qx, qy, qz, qw) = transform
    return m.Pose(position=m.Vector3(x=x, y=y, z=z), orientation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))


def _finite(value: float) -> float | None:
    """JSON has no NaN: a value that is not finite goes out as null."""
    value = float(value)
    return value if math.isfinite(value) else None


def _twist_message(twist: Twist, text: str) -> dict[str, Any]:
    forward, yaw = float(twist[0]), float(twist[1])
    msg: dict[str, Any] = {"forward": forward, "yaw_rate": yaw, "linear_x": forward * MM, "angular_z": yaw, "text": text}
    if yaw != 0.0:
        msg["radius"] = forward / yaw
    return msg
