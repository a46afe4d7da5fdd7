"""`WebBridge`: the phone page as one of the daemon's bridges (start(hub, teleop) / close())."""

from __future__ import annotations

import logging
import secrets
import socket
import sys
from typing import IO, Any

from hexapod.bridges import LOCALHOST, BridgeError, Endpoint, is_loopback, parse_endpoint
from hexapod.bridges.web.protocol import Capabilities, WebOperators
from hexapod.config import RobotConfig
from hexapod.control.telemetry import TelemetryHub
from hexapod.inputs.remote import RemoteTeleop

__all__ = ["DEFAULT_BIND", "DEFAULT_PORT", "WebBridge"]

log = logging.getLogger(__name__)

DEFAULT_PORT = 8080
DEFAULT_BIND = f"{LOCALHOST}:{DEFAULT_PORT}"
"""Loopback only: a phone on the robot's Wi-Fi needs the LAN binding asked for, e.g. ``--web 0.0.0.0:8080``."""

_ANY = ("0.0.0.0", "::")


class WebBridge:
    """`hexapod run --web`: the phone page and its WebSocket on `bind`, ``[HOST:]PORT`` (see `parse_endpoint`).

    config: the robot description ([web] token, [gamepad] mapping, [gait] limits).
    capabilities: the gait and pose controls to offer (default: what the robot description has).
    out: where the address with its token is printed.
    """

    name = "web"
    teleop = True

    def __init__(self, config: RobotConfig, bind: str | Endpoint = DEFAULT_BIND, *,
                 capabilities: Capabilities | None = None,
                 out: IO[str] | None = None) -> None:
        self.config = config
        self.host, self.port = parse_endpoint(bind, default_port=DEFAULT_PORT, option="--web") \
            if isinstance(bind, str) else bind
        self.token = config.web.token or secrets.token_urlsafe(12)
        self.capabilities = capabilities
        self._out = out
        self._server: Any = None
        self.operators: WebOperators | None = None

    def start(self, hub: TelemetryHub, teleop: RemoteTeleop | None) -> None:
        """Listen and print the page's address; BridgeError when that is impossible."""
        if teleop is None:
            raise BridgeError("web: the phone page needs a teleop channel")
        try:
            from hexapod.bridges.web.server import WebServer  # aiohttp: imported only when --web is given
        except ImportError as exc:
            raise BridgeError(f"web: the phone page needs aiohttp ({exc}): pip install 'hexapod[web]'") from exc
        self.operators = WebOperators(teleop, self.config, self.capabilities, hub=hub)
        server = WebServer(self.operators, hub, host=self.host, port=self.port, token=self.token)
        try:
            server.start()
        except OSError as exc:
            raise BridgeError(str(exc)) from exc
        self._server = server
        self.port = server.port
        out = self._out if self._out is not None else sys.stdout
        local = is_loopback(self.host)
        print(f"web: the phone page is at {self.urls[0]}" + ("  (this machine only; --web 0.0.0.0:PORT for "
              "phones on the network)" if local else ""), file=out)
        for url in self.urls[1:]:
            print(f"web:                  or {url}", file=out)
        out.flush()

    @property
    def urls(self) -> list[str]:
        """The page's address(es) with the token: one per interface when listening on all of them."""
        hosts = _lan_hosts() if self.host in _ANY else [self.host]
        return [f"http://{Endpoint(h, self.port)}/?token={self.token}" for h in hosts]

    def close(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None


def _lan_hosts() -> list[str]:
    """This machine's own addresses (from its host name, no traffic), then NAME.local for mDNS."""
    name = socket.gethostname()
    found: list[str] = []
    try:
        for info in socket.getaddrinfo(name, None, family=socket.AF_INET, type=socket.SOCK_STREAM):
            address = info[4][0]
            if not address.startswith("127.") and address not in found:
                found.append(address)
    except OSError as exc:
        log.debug("web: no addresses for host name %s: %s", name, exc)
    return [*found, f"{name}.local"]
