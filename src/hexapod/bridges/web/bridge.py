"""`WebBridge`: the phone page as one of the daemon's bridges (start(hub, teleop) / close())."""

from __future__ import annotations

import ipaddress
import logging
import secrets
import socket
import sys
from collections.abc import Callable
from typing import IO, Any

from hexapod.bridges.web.protocol import Capabilities, WebClient, WebOperators
from hexapod.config import RobotConfig
from hexapod.control.telemetry import TelemetryHub
from hexapod.inputs.remote import RemoteTeleop

__all__ = ["DEFAULT_BIND", "WebBridge", "WebError", "parse_bind"]

log = logging.getLogger(__name__)

DEFAULT_BIND = ("127.0.0.1", 8080)
"""Loopback only: a phone on the robot's Wi-Fi needs the LAN binding asked for, e.g. ``--web 0.0.0.0:8080``."""

_ANY = ("0.0.0.0", "::")


class WebError(RuntimeError):
    """The page cannot be served (aiohttp missing, the address in use); the text says what to do."""


def parse_bind(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` → (host, port): "8080" listens on 127.0.0.1, "0.0.0.0:8080" on every IPv4
    interface, "[::]:8080" on IPv6; port 0 takes any free port. ValueError names what is wrong."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_BIND[0], text
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(f"{text!r}: write an IPv6 address in brackets, e.g. [::1]:8080")
    if not host:
        raise ValueError(f"{text!r}: the host before ':' is empty (use PORT alone for 127.0.0.1)")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"{text!r}: the port must be a number 0–65535, got {port_text!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"{text!r}: the port must be 0–65535, got {port}")
    return host, port


class WebBridge:
    """`hexapod run --web`: the phone page and its WebSocket on `bind` (see `parse_bind`).

    config: the robot description ([web] token, [gamepad] mapping, [gait] limits).
    capabilities / command_options: the gait and pose controls to offer and how a page's
    choice enters a `Command` (see `WebOperators`).
    out: where the address with its token is printed.
    """

    name = "web"

    def __init__(self, config: RobotConfig, bind: str | tuple[str, int] = DEFAULT_BIND, *,
                 capabilities: Capabilities | None = None,
                 command_options: Callable[[WebClient], dict[str, Any]] | None = None,
                 out: IO[str] | None = None) -> None:
        self.config = config
        self.host, self.port = parse_bind(bind) if isinstance(bind, str) else bind
        self.token = config.web.token or secrets.token_urlsafe(12)
        self.capabilities = capabilities or Capabilities()
        self._command_options = command_options
        self._out = out
        self._server: Any = None
        self.operators: WebOperators | None = None

    def start(self, hub: TelemetryHub, teleop: RemoteTeleop) -> None:
        """Listen and print the page's address; WebError when that is impossible."""
        try:
            from hexapod.bridges.web.server import WebServer  # aiohttp: imported only when --web is given
        except ImportError as exc:
            raise WebError(f"the phone page needs aiohttp ({exc}): pip install 'hexapod[web]'") from exc
        self.operators = WebOperators(teleop, self.config, self.capabilities, command_options=self._command_options)
        server = WebServer(self.operators, hub, host=self.host, port=self.port, token=self.token)
        try:
            server.start()
        except OSError as exc:
            raise WebError(str(exc)) from exc
        self._server = server
        self.port = server.port
        out = self._out if self._out is not None else sys.stdout
        lan = self.host in _ANY
        print(f"web: the phone page is at {self.urls[0]}" + ("" if lan else "  (this machine only; "
              "--web 0.0.0.0:PORT for phones on the network)"), file=out)
        for url in self.urls[1:]:
            print(f"web:                  or {url}", file=out)
        out.flush()

    @property
    def urls(self) -> list[str]:
        """The page's address(es) with the token: one per interface when listening on all of them."""
        hosts = _lan_hosts() if self.host in _ANY else [self.host]
        return [f"http://{_url_host(h)}:{self.port}/?token={self.token}" for h in hosts]

    def close(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None


def _url_host(host: str) -> str:
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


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
