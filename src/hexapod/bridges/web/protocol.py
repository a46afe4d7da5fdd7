"""The phone page's WebSocket protocol: every message validated into a command, and the status it gets back.

No network code here (that is `server.py`): `WebOperators` takes the text of
each message from one client and acts on a `RemoteTeleop`, so the rules can be
tested without a socket.

Client → server, one JSON object per text frame, at most `MAX_MESSAGE` characters:

``{"type": "sticks", "speed": s, "turn": t, "spin": w}``
    Raw stick deflections in [−1, 1], sent at 20 Hz while a stick is touched
    and once with zeros on release. speed + = forward, turn + = right (arc to
    the right), spin + = right (clockwise). The server applies the robot's
    [gamepad] deadzone and mapping (`hexapod.gamepad.map_sticks`): the page
    drives exactly as the pad does (speed and curvature; spin only while the
    speed stick is centred).
``{"type": "stop"}``
    Stop now. Any page may press it: it takes control when another page had
    it, and the sticks are ignored until they have been seen centred (as the
    pad's stop button).
``{"type": "stand"}``, ``{"type": "sit"}``
    The controlling page's requests.
``{"type": "take"}``, ``{"type": "release"}``
    Take control from whoever has it, or give it up; the robot stops either way.
``{"type": "gait", "name": "wave"}``
    One of the advertised gaits; it goes with the page's commands until the
    robot reports walking it.
``{"type": "pose", "x": mm, "y": mm, "z": mm, "roll": rad, "pitch": rad, "yaw": rad}``
    Within the advertised limits; missing keys are 0. It goes with every
    command of the page, and the page keeps sending (sticks at 20 Hz) while
    the body is posed: a silent page's channel falls back to the local input,
    whose pose is level.

One page controls at a time: the first to send when nobody does, then the
one that takes control (or presses STOP). It keeps control while idle; the
others watch, and their sticks and requests are refused.

A message that is not JSON, not an object, of an unknown type, with an
unknown or missing key, a bool or string where a number belongs, a NaN, an
infinity or a number outside its range is dropped: the client is told the
first time (``{"type": "dropped", "why": …}``), the server logs it once per
client and counts the rest, and nothing reaches the gait. Beyond `MAX_RATE`
messages a second (the page sends at most 40) the excess is dropped unread.

Server → client: ``hello`` once (limits, capabilities, the client's id),
``status`` at 10 Hz (see `WebOperators.status`), ``refused`` when a request
came from a page that does not control the robot.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import logging
import math
import numbers
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hexapod.config import RobotConfig
from hexapod.control.state import Request
from hexapod.control.telemetry import Sample, TelemetryHub
from hexapod.gait import Command
from hexapod.gamepad import map_sticks, shape_axis
from hexapod.inputs.remote import RemoteTeleop
from hexapod.model.body_pose import POSE_AXES, BodyPose

__all__ = ["MAX_MESSAGE", "Capabilities", "Message", "MessageType", "ProtocolError", "WebClient", "WebOperators",
           "parse_message"]

log = logging.getLogger(__name__)

MAX_MESSAGE = 1024
"""Characters; the page's longest message (a pose) is about 110."""

MAX_RATE = 100
"""Messages a second one page may send (the page itself sends at most 40); more are dropped unread."""
MAX_BURST = 50.0

STALE_AFTER = 0.5
"""s of wall time without a new control tick before the status says the loop is not running."""


class ProtocolError(ValueError):
    """A message that is not part of the protocol; the text says what is wrong with it."""


class MessageType(enum.Enum):
    STICKS = "sticks"
    STOP = "stop"
    STAND = "stand"
    SIT = "sit"
    TAKE = "take"
    RELEASE = "release"
    GAIT = "gait"
    POSE = "pose"


_STICK_KEYS = ("speed", "turn", "spin")


@dataclass(frozen=True)
class Capabilities:
    """What the page may show beyond driving: the gaits to choose from, the pose limits (mm, rad; |value| ≤ limit)."""

    gaits: tuple[str, ...] = ()
    pose_limits: Mapping[str, float] | None = None


def capabilities_of(config: RobotConfig) -> Capabilities:
    """What this robot offers the page: its gait table (built-in and [gaits.NAME]) and the [pose] limits (mm, rad)."""
    pose = config.pose
    return Capabilities(gaits=tuple(config.gaits), pose_limits={
        "x": pose.max_shift, "y": pose.max_shift, "z": pose.max_height,
        "roll": pose.max_tilt, "pitch": pose.max_tilt, "yaw": pose.max_yaw})


@dataclass(frozen=True)
class Message:
    """One valid message: its type and values (sticks in [−1, 1]; pose in mm and rad; gait a name)."""

    type: MessageType
    sticks: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gait: str | None = None
    pose: Mapping[str, float] | None = None


def _reject_constant(name: str) -> float:
    raise ProtocolError(f"{name} is not a number the robot accepts")


def _number(data: dict, key: str, limit: float, unit: str = "") -> float:
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProtocolError(f"{key} must be a number, got {type(value).__name__}")
    value = float(value)  # an int too large for a float raises OverflowError, caught by the caller
    if not math.isfinite(value):
        raise ProtocolError(f"{key} must be finite, got {value!r}")
    if abs(value) > limit:
        raise ProtocolError(f"{key} = {value:g}{unit} is outside ±{limit:g}{unit}")
    return value


def parse_message(text: Any, capabilities: Capabilities | None = None) -> Message:
    """Validate one frame of the page into a `Message`; `ProtocolError` says why it is not one."""
    capabilities = capabilities or Capabilities()
    if not isinstance(text, str):
        raise ProtocolError("only JSON text frames are part of the protocol")
    if len(text) > MAX_MESSAGE:
        raise ProtocolError(f"message of {len(text)} characters, longer than {MAX_MESSAGE}")
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except ProtocolError:
        raise
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, too many digits, nesting
        raise ProtocolError(f"not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ProtocolError(f"must be a JSON object, got {type(data).__name__}")
    try:
        kind = MessageType(data.get("type"))
    except ValueError:
        known = ", ".join(t.value for t in MessageType)
        raise ProtocolError(f"unknown type {data.get('type')!r}; known: {known}") from None
    allowed = {"type"} | set(_allowed_keys(kind))
    extra = sorted(set(data) - allowed)
    if extra:
        raise ProtocolError(f"{kind.value}: unknown key(s) {', '.join(map(repr, extra))}")
    try:
        return _values(kind, data, capabilities)
    except OverflowError:
        raise ProtocolError(f"{kind.value}: a number too large for a float") from None


def _allowed_keys(kind: MessageType) -> tuple[str, ...]:
    return {MessageType.STICKS: _STICK_KEYS, MessageType.GAIT: ("name",), MessageType.POSE: POSE_AXES}.get(kind, ())


def _values(kind: MessageType, data: dict, capabilities: Capabilities) -> Message:
    if kind is MessageType.STICKS:
        missing = [k for k in _STICK_KEYS if k not in data]
        if missing:
            raise ProtocolError(f"sticks: missing {', '.join(missing)}")
        speed, turn, spin = (_number(data, k, 1.0) for k in _STICK_KEYS)
        return Message(kind, sticks=(speed, turn, spin))
    if kind is MessageType.GAIT:
        if not capabilities.gaits:
            raise ProtocolError("gait: this robot offers no gait choice")
        name = data.get("name")
        if name not in capabilities.gaits:
            raise ProtocolError(f"gait: unknown gait {name!r}; known: {', '.join(capabilities.gaits)}")
        return Message(kind, gait=name)
    if kind is MessageType.POSE:
        if capabilities.pose_limits is None:
            raise ProtocolError("pose: this robot offers no body pose")
        pose = {k: _number(data, k, capabilities.pose_limits[k], " mm" if k in "xyz" else " rad")
                for k in POSE_AXES if k in data}
        return Message(kind, pose={k: pose.get(k, 0.0) for k in POSE_AXES})
    return Message(kind)


@dataclass(eq=False)
class WebClient:
    """One connected page. Compared by identity: it is the teleop channel's controller key."""

    id: int
    peer: str
    sticks: tuple[float, float, float] = (0.0, 0.0, 0.0)
    latched: bool = False
    """STOP was pressed with a stick deflected: sticks are ignored until seen centred."""
    gait: str | None = None
    """A gait chosen on the page and not yet walked."""
    pose: Mapping[str, float] | None = None
    """The body pose set on the page (mm, rad), in every command it sends; the page keeps sending while it is
    not level, since a silent page's channel falls back to the local input's (neutral) pose."""
    malformed: int = 0
    throttled: int = 0
    """Messages over the rate budget, dropped unread."""
    tokens: float = 0.0
    refilled: float = -math.inf
    connected_at: float = field(default_factory=time.monotonic)


class WebOperators:
    """The pages connected to one `RemoteTeleop` channel, and what their messages do to it.

    config: the robot description ([gamepad] deadzone and mapping, [gait] max_speed mm/s and max_spin rad/s).
    capabilities: what the page may choose besides driving (default: the robot's gaits, see `capabilities_of`).
    hub: the control loop's telemetry: a chosen gait goes with the page's commands until the robot walks it,
    and the log names the tick a STOP arrived after.
    Called from the server's thread only; the teleop does its own locking.
    """

    def __init__(self, teleop: RemoteTeleop, config: RobotConfig, capabilities: Capabilities | None = None, *,
                 hub: TelemetryHub | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.teleop = teleop
        self._hub = hub
        self.config = config
        self.capabilities = capabilities if capabilities is not None else capabilities_of(config)
        self._clock = clock
        self._clients: dict[int, WebClient] = {}
        self._controller: WebClient | None = None
        self._next_id = 1
        self._last_tick = -1
        self._last_tick_at = -math.inf
        self._rate_window: tuple[float, int] | None = None
        self._rate = 0.0

    @property
    def clients(self) -> list[WebClient]:
        return list(self._clients.values())

    def connect(self, peer: str) -> WebClient:
        client = WebClient(self._next_id, peer)
        self._next_id += 1
        self._clients[client.id] = client
        log.info("web: page %d connected from %s", client.id, peer)
        return client

    @property
    def controller(self) -> WebClient | None:
        """The page in control, or None."""
        return self._controller

    def disconnect(self, client: WebClient) -> None:
        """The page's connection is gone: if it controlled the robot, the robot stops now."""
        self._clients.pop(client.id, None)
        was = self._controller is client
        self._give_up(client)
        log.info("web: page %d disconnected%s", client.id, " (it had control: stopping)" if was else "")

    def hello(self, client: WebClient) -> dict[str, Any]:
        gait, pad = self.config.gait, self.config.gamepad
        return {"type": "hello", "client": client.id, "send_hz": 20, "timeout_s": self.teleop.timeout,
                "max_speed": gait.max_speed, "max_spin": gait.max_spin, "deadzone": pad.deadzone,
                "min_radius": pad.min_radius, "gaits": list(self.capabilities.gaits),
                "pose_limits": None if self.capabilities.pose_limits is None else dict(self.capabilities.pose_limits)}

    # -- messages -------------------------------------------------------------------------------

    def handle(self, client: WebClient, text: Any) -> list[dict[str, Any]]:
        """Act on one frame from `client`; returns the replies for that client (possibly none)."""
        if not self._within_budget(client):
            return []
        try:
            message = parse_message(text, self.capabilities)
        except ProtocolError as exc:
            return self._malformed(client, str(exc))
        kind = message.type
        if kind is MessageType.STICKS:
            client.sticks = message.sticks
            if self._may_drive(client):
                self._drive(client)
            return []
        if kind is MessageType.STOP:
            self._take(client)
            client.latched = not self._centred(client.sticks)
            self.teleop.submit(client, self._command(client, Command.stop()))
            sample = self._hub.latest() if self._hub is not None else None
            log.info("web: page %d pressed STOP (after tick %s)", client.id, "?" if sample is None else sample.tick)
            return []
        if kind is MessageType.TAKE:
            if self._controller is not client:
                log.info("web: page %d takes control; stopping while control changes hands", client.id)
            self._take(client)
            return []
        if kind is MessageType.RELEASE:
            self._give_up(client)
            return []
        if kind in (MessageType.STAND, MessageType.SIT):
            if not self._may_drive(client):
                return [self._refused(kind.value)]
            self.teleop.request(client, Request.STAND if kind is MessageType.STAND else Request.SIT)
            return []
        if kind is MessageType.GAIT:
            return self._choose(client, "gait", message.gait)
        return self._choose(client, "pose", message.pose)

    def _choose(self, client: WebClient, what: str, value: Any) -> list[dict[str, Any]]:
        if not self._may_drive(client):
            return [self._refused(what)]
        setattr(client, what, value)
        self._drive(client)
        return []

    # Control is the bridge's own business: a page keeps it, idle or not, until it gives it up, disconnects or
    # another page takes it (Take control, or STOP). Only the controlling page's messages reach the teleop, so
    # the teleop's rule for abandoned channels (any sender takes over) never lets a watcher's stick drive.

    def _may_drive(self, client: WebClient) -> bool:
        if self._controller is None:
            self._take(client)
        return self._controller is client

    def _take(self, client: WebClient) -> None:
        self._controller = client
        self.teleop.claim(client)

    def _give_up(self, client: WebClient) -> None:
        if self._controller is client:
            self._controller = None
        self.teleop.release(client)

    def _drive(self, client: WebClient) -> None:
        if client.latched and self._centred(client.sticks):
            client.latched = False
        command = Command.stop() if client.latched else self._sticks_command(client.sticks)
        self.teleop.submit(client, self._command(client, command))

    def _command(self, client: WebClient, command: Command) -> Command:
        """The command with the page's body pose, and its gait choice until the robot reports walking that gait."""
        changes: dict[str, Any] = {}
        if client.pose is not None:
            changes["pose"] = BodyPose(**client.pose)
        if client.gait is not None:
            sample = self._hub.latest() if self._hub is not None else None
            if sample is not None and getattr(sample.report, "gait", None) == client.gait:
                client.gait = None  # done: from now on the page's commands keep whatever gait the robot walks
            else:
                changes["gait"] = client.gait
        return dataclasses.replace(command, **changes) if changes else command

    def _shape(self, sticks: tuple[float, float, float]) -> tuple[float, float, float]:
        deadzone = self.config.gamepad.deadzone
        speed, turn, spin = (shape_axis(v, deadzone) for v in sticks)
        return speed, turn, spin

    def _centred(self, sticks: tuple[float, float, float]) -> bool:
        return self._shape(sticks) == (0.0, 0.0, 0.0)

    def _sticks_command(self, sticks: tuple[float, float, float]) -> Command:
        speed, turn, spin = self._shape(sticks)
        return map_sticks(speed, turn, spin, self.config.gamepad, max_speed=self.config.gait.max_speed,
                          max_spin=self.config.gait.max_spin)

    def _within_budget(self, client: WebClient) -> bool:
        """A token bucket of MAX_RATE messages a second (MAX_BURST at once): the excess is dropped unread.

        The page sends at most 40 a second (sticks and pose at 20 Hz each); a flood
        costs the server's thread — and, through the GIL, the control loop — less
        when most of it is never parsed.
        """
        now = self._clock()
        client.tokens = min(MAX_BURST, client.tokens + (now - client.refilled) * MAX_RATE)
        client.refilled = now
        if client.tokens >= 1.0:
            client.tokens -= 1.0
            return True
        client.throttled += 1
        if client.throttled == 1:
            log.warning("web: page %d (%s) sends more than %d messages a second: the excess is dropped unread and "
                        "counted without a log line", client.id, client.peer, MAX_RATE)
        return False

    def _malformed(self, client: WebClient, why: str) -> list[dict[str, Any]]:
        client.malformed += 1
        if client.malformed > 1:
            return []
        log.warning("web: page %d (%s) sent a malformed message, dropped: %s; further ones are dropped and "
                    "counted without a log line", client.id, client.peer, why)
        return [{"type": "dropped", "why": why}]

    @staticmethod
    def _refused(what: str) -> dict[str, Any]:
        return {"type": "refused", "what": what, "why": "another page controls the robot: take control first"}

    # -- status ---------------------------------------------------------------------------------

    def status(self, client: WebClient, sample: Sample | None) -> dict[str, Any]:
        """The 10 Hz status for one page (speeds mm/s, yaw rate rad/s, radius mm + left, angles rad)."""
        now = self._clock()
        controller = self._controller
        control = "you" if controller is client else "free" if controller is None else "other"
        out: dict[str, Any] = {"type": "status", "control": control, "pages": len(self._clients),
                               "dropped": client.malformed + client.throttled, "latched": client.latched}
        out.update(self._loop_health(sample, now))
        if sample is None:
            out["state"] = "no data"
            return out
        report = sample.report
        forward, yaw = report.executed.twist
        spinning = report.executed.turn_rate is not None
        out.update({
            "tick": sample.tick, "t": round(sample.t, 3), "state": str(report.state),
            "speed": round(forward, 1), "yaw_rate": round(yaw, 3),
            "radius": None if spinning or yaw == 0.0 or forward == 0.0 else round(forward / yaw, 0),
            "command": report.command.describe(), "executed": report.executed.describe(),
            "scale": round(float(report.scale), 3),
        })
        for name in ("gait", "pose", "battery", "tilt", "odometry"):
            value = getattr(report, name, None)
            if value is None:
                value = sample.extra.get(name)
            out[name] = jsonable(value)
        out["driver"] = jsonable(sample.extra.get("driver"))
        return out

    def _loop_health(self, sample: Sample | None, now: float) -> dict[str, Any]:
        """The control loop as the page sees it: ticks per wall-clock second, stale when none came lately."""
        if sample is not None and sample.tick != self._last_tick:
            self._last_tick, self._last_tick_at = sample.tick, now
            if self._rate_window is None or now - self._rate_window[0] >= 1.0:
                if self._rate_window is not None:
                    self._rate = (sample.tick - self._rate_window[1]) / (now - self._rate_window[0])
                self._rate_window = (now, sample.tick)
        stale = now - self._last_tick_at > STALE_AFTER
        health: dict[str, Any] = {"stale": stale, "tick_hz": None if stale else round(self._rate, 1)}
        if sample is not None:
            error = sample.extra.get("period_error")
            health["period_error_ms"] = None if error is None else jsonable(error * 1e3)
            health["overruns"] = jsonable(sample.extra.get("overruns"))
        return health


def jsonable(value: Any) -> Any:
    """A value as plain JSON: dataclasses and mappings as objects, enums by value, floats rounded, NaN/inf as null."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, enum.Enum):
        return jsonable(value.value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        number = float(value)
        return round(number, 4) if math.isfinite(number) else None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, tuple) and hasattr(value, "_asdict"):  # a NamedTuple: Odometry, Twist
        return jsonable(value._asdict())
    if hasattr(value, "tolist"):
        return jsonable(value.tolist())
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    return str(value)
