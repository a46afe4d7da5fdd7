"""Operators over the network (Foxglove teleop, the phone page, ROS /cmd_vel), and who wins.

A `RemoteTeleop` is one network channel's mailbox. Its server threads call
`claim`, `submit`, `request` and `release`; the control loop reads it as an
`InputSource` (`poll`, `pop_events`), so a remote operator is just another
input. Only one client controls a channel at a time; a new claim takes
control over, and the robot stops until the new controller's first command.
A controller silent for longer than the timeout (since its last command or
its claim) no longer holds the channel: the next client to send takes over,
so an operator who walked away from one Foxglove window does not lock out
another.

The watchdog runs on the wall clock, since the network sets that pace: a
controller whose last command is older than ``timeout`` (default 0.5 s) gets
`Command.stop()`, as does a released (disconnected) one.

`PriorityInput` puts the local input first: the gamepad (or keyboard, or
script) takes precedence whenever it is connected and not neutral — its
command asks to walk or spin; otherwise the remote channel that most
recently received a live command drives. Events (stand, sit, …) from every
source pass through in order.

Thread safety: every method takes one small lock; the control thread never
waits on the network.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from hexapod.control.state import Request
from hexapod.gait import Command, Twist
from hexapod.inputs.base import InputSource

__all__ = ["MAX_TWIST_ANGULAR", "MAX_TWIST_LINEAR", "PriorityInput", "RemoteTeleop", "command_from_twist", "is_neutral"]

Clock = Callable[[], float]

MAX_TWIST_LINEAR = 5.0
"""m/s: a teleop twist (Foxglove, ROS /cmd_vel) faster than this is malformed, not fast."""
MAX_TWIST_ANGULAR = 20.0
"""rad/s: likewise for its yaw rate."""


def command_from_twist(linear_x: float, angular_z: float) -> Command:
    """A teleop twist (linear.x m/s forward, angular.z rad/s counter-clockwise) → a `Command` (mm/s, rad/s).

    The one rule of every twist channel (Foxglove's Teleop panel, ROS /cmd_vel). ValueError names the
    value for a non-finite or absurd twist (beyond ±`MAX_TWIST_LINEAR` m/s, ±`MAX_TWIST_ANGULAR` rad/s):
    a malformed message, dropped before it can reach the gait. What passes is limited like any command.
    """
    v, w = float(linear_x), float(angular_z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f"non-finite twist (linear.x {v!r} m/s, angular.z {w!r} rad/s)")
    if abs(v) > MAX_TWIST_LINEAR or abs(w) > MAX_TWIST_ANGULAR:
        raise ValueError(f"twist out of range: linear.x {v:g} m/s, angular.z {w:g} rad/s (beyond "
                         f"±{MAX_TWIST_LINEAR:g} m/s / ±{MAX_TWIST_ANGULAR:g} rad/s)")
    return Command.from_twist(Twist(v * 1000.0, w))


def is_neutral(command: Command) -> bool:
    """True when the command asks for no motion: no speed and no yaw rate (mm/s, rad/s)."""
    return command.is_stop


class RemoteTeleop:
    """One network channel's commands: one controlling client, a wall-clock watchdog.

    name: the channel ("foxglove", "web", "ros"), used in logs and status.
    timeout: seconds without a command before the channel asks to stop.
    """

    def __init__(self, name: str, *, timeout: float = 0.5, clock: Clock = time.monotonic) -> None:
        if not (math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"{name}: the teleop timeout must be a positive number of seconds, got {timeout!r}")
        self.name = name
        self.timeout = timeout
        self._clock = clock
        self._lock = threading.Lock()
        self._controller: Any = None
        self._command = Command.stop()
        self._last: float = -math.inf
        self._held: float = -math.inf  # clock time of the controller's last command or claim
        self._events: list[Request] = []

    # -- server side (any thread) -----------------------------------------------------------

    @property
    def controller(self) -> Any:
        """The client in control, or None."""
        with self._lock:
            return self._controller

    def claim(self, client: Any) -> None:
        """Give `client` control; the robot stops until it sends its first command."""
        with self._lock:
            if self._controller != client:
                self._controller = client
                self._command = Command.stop()
                self._last = -math.inf
            self._held = self._clock()

    def _take_if_free(self, client: Any) -> bool:
        """Under the lock: whether `client` controls now, taking a free or abandoned channel."""
        now = self._clock()
        if self._controller is None or (self._controller != client and now - self._held > self.timeout):
            self._controller = client
            self._command = Command.stop()
            self._last = -math.inf
        if self._controller != client:
            return False
        self._held = now
        return True

    def submit(self, client: Any, command: Command) -> bool:
        """A command from `client`; False (and ignored) when another client controls the channel.

        A channel nobody controls, or whose controller has been silent for longer
        than the timeout, is taken by the sender.
        """
        with self._lock:
            if not self._take_if_free(client):
                return False
            self._command = command
            self._last = self._held
            return True

    def request(self, client: Any, request: Request) -> bool:
        """A discrete `Request` (stand, sit, …) from the controlling client; False when it is not in control."""
        with self._lock:
            if not self._take_if_free(client):
                return False
            self._events.append(request)
            return True

    def release(self, client: Any) -> None:
        """`client` disconnected or gave up control: the robot stops (when it was the controller)."""
        with self._lock:
            if self._controller == client:
                self._controller = None
                self._command = Command.stop()
                self._last = -math.inf

    # -- control side (the loop's thread) ---------------------------------------------------

    @property
    def active(self) -> bool:
        """A controller is sending commands within the timeout."""
        with self._lock:
            return self._controller is not None and self._clock() - self._last <= self.timeout

    @property
    def last_command_time(self) -> float:
        """Clock time (s) of the last accepted command; −inf when none is live."""
        with self._lock:
            return self._last

    @property
    def connected(self) -> bool:
        return True

    def poll(self) -> Command:
        """The controller's latest command, or `Command.stop()` past the timeout or with nobody in control."""
        with self._lock:
            if self._controller is None or self._clock() - self._last > self.timeout:
                return Command.stop()
            return self._command

    def pop_events(self) -> list[Request]:
        with self._lock:
            events, self._events = self._events, []
        return events

    def close(self) -> None:
        with self._lock:
            self._controller = None
            self._command = Command.stop()
            self._last = -math.inf


class PriorityInput:
    """The local input first, then the most recently active remote channel.

    The local source (gamepad, keyboard, script, none) drives whenever it is
    connected and its command is not neutral. Otherwise the live remote
    channel with the latest command drives; with none live, `Command.stop()`.
    A connected local source that asks for no motion but holds a body pose
    (a trigger held for height, a stick for tilt) keeps that pose: the remote
    operator then drives the motion (and gait) under it.
    `connected` is the local source's (a lost gamepad still stops the robot
    unless a remote operator is driving).
    """

    def __init__(self, local: InputSource, remotes: Sequence[RemoteTeleop]) -> None:
        self.local = local
        self.remotes = tuple(remotes)
        self.driver: str = "local"
        """Who drove at the last poll: "local", a channel's name, or "none"."""

    @property
    def connected(self) -> bool:
        return self.local.connected

    def poll(self) -> Command:
        command = self.local.poll()
        if self.local.connected and not is_neutral(command):
            self.driver = "local"
            return command
        live = [r for r in self.remotes if r.active]
        if not live:
            self.driver = "local" if self.local.connected else "none"
            return command
        remote = max(live, key=lambda r: r.last_command_time)
        self.driver = remote.name
        wanted = remote.poll()
        if self.local.connected and not command.pose.is_neutral:
            return wanted.with_pose(command.pose)
        return wanted

    def pop_events(self) -> list[Request]:
        events = list(self.local.pop_events())
        for remote in self.remotes:
            events.extend(remote.pop_events())
        return events

    def close(self) -> None:
        for remote in self.remotes:
            remote.close()
        self.local.close()
