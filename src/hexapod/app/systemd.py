"""The sd_notify protocol, spoken with the standard library's socket module.

Under a ``Type=notify`` unit systemd passes the daemon the name of an AF_UNIX
datagram socket in ``$NOTIFY_SOCKET``; each state change is one datagram of
newline-separated ``KEY=value`` assignments, e.g. ``b"READY=1\\nSTATUS=standing"``.
A leading ``@`` in the name means a socket in the abstract namespace (the ``@``
stands for a NUL byte). With ``WatchdogSec=`` set, systemd also exports
``$WATCHDOG_USEC`` (the timeout, µs) and ``$WATCHDOG_PID`` (the process that must
ping), and kills the service with SIGABRT when no ``WATCHDOG=1`` arrives in time.

`Notifier` is built for the control loop: without ``$NOTIFY_SOCKET`` (not
started by systemd) every call is a cheap no-op returning False; a failure to
send is logged once and then disables the notifier, it never raises into the
caller; `Notifier.watchdog` may be called every tick and sends at most once per
half watchdog timeout. The socket is non-blocking: a full queue drops the
message (logged once) rather than stalling a tick. One Notifier belongs to one
thread; it keeps no module-level state.

    notifier = Notifier()
    notifier.ready("standing up")
    while running:
        robot.step(command)
        notifier.watchdog()
    notifier.stopping("sitting down")
"""

from __future__ import annotations

import logging
import os
import re
import socket
import time
from collections.abc import Callable, Mapping
from types import TracebackType

__all__ = ["MAX_DATAGRAM", "Notifier"]

MAX_DATAGRAM = 4096
"""Bytes; systemd ignores longer notification datagrams, so they are not sent."""

_KEY = re.compile(r"[A-Z][A-Z0-9_]*\Z")


class Notifier:
    """Sends sd_notify datagrams to the socket named by ``$NOTIFY_SOCKET``.

    Args:
        environ: where to read ``NOTIFY_SOCKET``, ``WATCHDOG_USEC`` and
            ``WATCHDOG_PID`` (default `os.environ`); read once, here.
        clock: monotonic clock in seconds used to rate-limit the watchdog
            (default `time.monotonic`).
        logger: where the one-time warnings go (default ``hexapod.systemd``).

    Every sending method returns True when a datagram went out and False
    otherwise (not under systemd, disabled after an error, rate-limited, or
    dropped); none of them raises for a send failure.
    """

    def __init__(self, environ: Mapping[str, str] | None = None, *,
                 clock: Callable[[], float] = time.monotonic, logger: logging.Logger | None = None) -> None:
        env = os.environ if environ is None else environ
        self._clock = clock
        self._log = logger if logger is not None else logging.getLogger(__name__)
        self._warned: set[str] = set()
        self._sock: socket.socket | None = None
        self._address = self._parse_address(env.get("NOTIFY_SOCKET", ""))
        self._watchdog_timeout = self._parse_watchdog(env)
        self._last_ping: float | None = None
        self.dropped = 0
        """Datagrams not sent because the socket's queue was full (count)."""

    # -- configuration read from the environment ------------------------------------------------

    def _parse_address(self, value: str) -> bytes | None:
        if not value:
            return None
        raw = os.fsencode(value)
        if raw.startswith(b"@"):
            return b"\0" + raw[1:]
        if raw.startswith(b"/"):
            return raw
        self._warn_once("address", "NOTIFY_SOCKET=%r is neither a path nor an abstract '@' name; "
                        "not notifying systemd", value)
        return None

    def _parse_watchdog(self, env: Mapping[str, str]) -> float | None:
        usec = env.get("WATCHDOG_USEC", "")
        if not usec:
            return None
        try:
            timeout_us = int(usec)
        except ValueError:
            timeout_us = 0
        if timeout_us <= 0:
            self._warn_once("watchdog", "WATCHDOG_USEC=%r is not a positive integer; watchdog off", usec)
            return None
        pid = env.get("WATCHDOG_PID", "")
        if pid:
            try:
                for_us = int(pid) == os.getpid()
            except ValueError:
                for_us = False
            if not for_us:
                return None  # the watchdog is someone else's (e.g. we are a child of the main process)
        return timeout_us / 1e6

    # -- state -------------------------------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """True while datagrams are being sent: under systemd and no send error so far."""
        return self._address is not None

    @property
    def watchdog_timeout(self) -> float | None:
        """Seconds systemd waits for a ping (``WATCHDOG_USEC``), or None when there is no watchdog for us."""
        return self._watchdog_timeout if self.enabled else None

    @property
    def watchdog_interval(self) -> float | None:
        """Seconds between the pings `watchdog` sends (half the timeout), or None when there is no watchdog."""
        timeout = self.watchdog_timeout
        return None if timeout is None else timeout / 2

    # -- the protocol --------------------------------------------------------------------------

    def notify(self, **fields: str | int | float) -> bool:
        """Send one datagram with ``KEY=value`` lines in the order given.

        Keys are upper case (``READY``, ``STATUS``, ``WATCHDOG``…; a bad key is a
        programming error and raises ValueError). Booleans are sent as 1/0 and
        newlines inside a value are replaced by spaces, so a value cannot smuggle
        in another assignment.
        """
        if not fields:
            raise ValueError("notify() needs at least one field")
        for key in fields:
            if not _KEY.match(key):
                raise ValueError(f"sd_notify field name {key!r} must be upper case letters, digits and '_'")
        if self._address is None:
            return False
        lines = []
        for key, value in fields.items():
            text = str(int(value)) if isinstance(value, bool) else str(value)
            lines.append(f"{key}={text.replace(chr(13), ' ').replace(chr(10), ' ')}")
        sent = self._send("\n".join(lines).encode("utf-8", "replace"))
        if sent and "WATCHDOG" in fields:
            self._last_ping = self._clock()
        return sent

    def ready(self, status: str | None = None) -> bool:
        """Start-up is complete (``READY=1``), optionally with a status line."""
        if status is None:
            return self.notify(READY=1)
        return self.notify(READY=1, STATUS=status)

    def status(self, text: str) -> bool:
        """A one-line status for ``systemctl status`` (``STATUS=…``)."""
        return self.notify(STATUS=text)

    def stopping(self, status: str | None = None) -> bool:
        """Shut-down has begun (``STOPPING=1``), optionally with a status line."""
        if status is None:
            return self.notify(STOPPING=1)
        return self.notify(STOPPING=1, STATUS=status)

    def extend_timeout(self, seconds: float) -> bool:
        """Ask for ``seconds`` more before the current start or stop times out (``EXTEND_TIMEOUT_USEC``)."""
        if not seconds > 0:
            raise ValueError(f"extend_timeout needs a positive number of seconds, got {seconds!r}")
        return self.notify(EXTEND_TIMEOUT_USEC=round(seconds * 1e6))

    def watchdog(self) -> bool:
        """Ping the watchdog (``WATCHDOG=1``) if half the timeout has passed since the last ping.

        Cheap enough to call every control tick; does nothing without a watchdog
        for this process. A ping that could not be sent is retried on the next call.
        """
        interval = self.watchdog_interval
        if interval is None:
            return False
        if self._last_ping is not None and self._clock() - self._last_ping < interval:
            return False
        return self.notify(WATCHDOG=1)

    # -- transport ---------------------------------------------------------------------------

    def _send(self, payload: bytes) -> bool:
        address = self._address
        if address is None:
            return False
        if len(payload) > MAX_DATAGRAM:
            self._warn_once("size", "sd_notify message of %d bytes exceeds %d; not sent", len(payload), MAX_DATAGRAM)
            return False
        try:
            if self._sock is None:
                sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                sock.setblocking(False)
                self._sock = sock
            self._sock.sendto(payload, socket.MSG_NOSIGNAL, address)
        except BlockingIOError:
            self.dropped += 1
            self._warn_once("busy", "systemd's notify socket is full; dropping notifications")
            return False
        except (OSError, ValueError) as exc:
            self._warn_once("error", "cannot notify systemd at %r (%s); notifications disabled",
                            address.replace(b"\0", b"@", 1).decode("utf-8", "replace"), exc)
            self._address = None
            self.close()
            return False
        return True

    def _warn_once(self, topic: str, message: str, *args: object) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self._log.warning(message, *args)

    def close(self) -> None:
        """Close the socket (a later send opens a new one)."""
        if self._sock is not None:
            sock, self._sock = self._sock, None
            sock.close()

    def __enter__(self) -> Notifier:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "disabled" if self._address is None else repr(self._address)
        return f"Notifier({state}, watchdog_interval={self.watchdog_interval})"
