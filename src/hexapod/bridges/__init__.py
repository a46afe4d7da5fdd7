"""Network bridges: the robot seen and driven from outside (Foxglove, the phone page, ROS).

A bridge serves the control loop's telemetry to the network and, if it
accepts operators, feeds their commands back as a `RemoteTeleop` channel.
The daemon builds a `TelemetryHub` and, per teleop-capable bridge, one
`RemoteTeleop` (its name is the bridge's), combines them with the local
input in a `PriorityInput`, and calls `start(hub, teleop)` before the robot
stands up and `close()` on every way out. Bridges run on their own threads:
the control thread only publishes into the hub and never waits on them.

Frames for the outside world follow ROS REP 103 (see `hexapod.bridges.frames`).
Heavy dependencies (foxglove-sdk, aiohttp, zenoh) are imported inside the
bridge that needs them, when it starts.
"""

from __future__ import annotations

import ipaddress
from typing import NamedTuple, Protocol, runtime_checkable

from hexapod.control.telemetry import TelemetryHub
from hexapod.inputs.remote import RemoteTeleop

__all__ = ["LOCALHOST", "Bridge", "BridgeError", "Endpoint", "is_loopback", "parse_endpoint"]

LOCALHOST = "127.0.0.1"


class BridgeError(RuntimeError):
    """A bridge that cannot start (port in use, missing package, bad address); the message says what to do."""


@runtime_checkable
class Bridge(Protocol):
    """What the daemon starts beside the control loop."""

    name: str
    """The bridge's name, also its teleop channel's ("foxglove", "web", "ros")."""

    teleop: bool
    """Whether it accepts operators: the daemon then gives it a `RemoteTeleop` channel."""

    def start(self, hub: TelemetryHub, teleop: RemoteTeleop | None) -> None:
        """Start serving (its own threads); raise `BridgeError` when it cannot."""
        ...

    def close(self) -> None:
        """Stop serving and join its threads (idempotent; also after a failed start)."""
        ...


class Endpoint(NamedTuple):
    """Where a bridge listens: host (an address or "localhost") and TCP port."""

    host: str
    port: int

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


def parse_endpoint(text: str, *, default_port: int, option: str) -> Endpoint:
    """`[HOST:]PORT` (IPv6 as `[::1]:PORT`) → Endpoint; the host defaults to 127.0.0.1 (localhost only).

    Binding beyond localhost takes an explicit host (`0.0.0.0:8765`). Port 0
    picks a free one. `option` names the command-line option in errors.
    """
    text = text.strip()
    host, port_text = LOCALHOST, text
    if text.startswith("["):
        inside, sep, rest = text[1:].partition("]")
        if not sep or not rest.startswith(":"):
            raise BridgeError(f"{option} {text!r}: write an IPv6 address as [ADDRESS]:PORT, e.g. [::1]:{default_port}")
        host, port_text = inside, rest[1:]
    elif ":" in text:
        host, _, port_text = text.rpartition(":")
    if not port_text:
        port_text = str(default_port)
    try:
        port = int(port_text)
    except ValueError:
        raise BridgeError(f"{option} {text!r}: the port must be a number 0–65535, e.g. {LOCALHOST}:{default_port}") from None
    if not 0 <= port <= 65535:
        raise BridgeError(f"{option} {text!r}: the port must be a number 0–65535, got {port}")
    if not host:
        raise BridgeError(f"{option} {text!r}: empty host; leave it out for {LOCALHOST} (localhost only)")
    return Endpoint(host, port)


def is_loopback(host: str) -> bool:
    """True for addresses only this machine reaches (127.0.0.0/8, ::1, "localhost")."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
