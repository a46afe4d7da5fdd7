"""The latest control tick, handed to readers on other threads (Foxglove, the phone page, ROS, MCAP).

The control thread calls `TelemetryHub.publish(report, t)` once per tick: one
reference swap and a notify under a lock no reader ever holds for long, so the
tick never waits on the network. Readers either take the newest `Sample`
(`latest`) or wait for the next one (`wait_newer`); a slow reader skips ticks
instead of queueing them, which keeps memory bounded. A reader that wants
every tick (a recording) takes a `Subscription`: a bounded queue that drops
its oldest samples, and counts them, when the reader falls that far behind.

`TickReport`s are immutable values whose arrays are fresh each tick, so a
reader may keep a sample as long as it likes.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

__all__ = ["Sample", "Subscription", "TelemetryHub"]


@dataclass(frozen=True)
class Sample:
    """One tick as the outside world sees it.

    tick: the control tick counter (0 at the first published tick).
    t: robot time in s since the start (ticks × Δt on the robot, simulated time in --sim).
    report: the `hexapod.robot.TickReport` of that tick.
    extra: what the application adds per tick (e.g. the loop's health, who is driving).
    """

    tick: int
    t: float
    report: Any
    extra: dict[str, Any]


class Subscription:
    """Every sample since the last `drain`, up to `maxlen` of them (see `TelemetryHub.subscribe`)."""

    def __init__(self, hub: TelemetryHub, maxlen: int) -> None:
        if maxlen < 1:
            raise ValueError(f"a subscription holds at least one sample, got maxlen={maxlen}")
        self._hub = hub
        self._queue: deque[Sample] = deque(maxlen=maxlen)
        self.dropped = 0
        """Samples lost because the reader fell more than maxlen ticks behind."""

    def drain(self, timeout: float) -> list[Sample]:
        """The queued samples, oldest first, waiting up to `timeout` s for one; [] on timeout or close."""
        with self._hub._cond:
            self._hub._cond.wait_for(lambda: self._queue or self._hub._closed, timeout)
            samples = list(self._queue)
            self._queue.clear()
            return samples

    def close(self) -> None:
        """Stop queueing (idempotent)."""
        with self._hub._cond:
            if self in self._hub._subscriptions:
                self._hub._subscriptions.remove(self)


class TelemetryHub:
    """A single-slot, latest-value mailbox from the control thread to any number of readers."""

    def __init__(self) -> None:
        self._cond = threading.Condition(threading.Lock())
        self._latest: Sample | None = None
        self._tick = -1
        self._closed = False
        self._subscriptions: list[Subscription] = []

    def publish(self, report: Any, t: float, **extra: Any) -> None:
        """Make this tick the newest sample (control thread; never blocks on readers)."""
        with self._cond:
            self._tick += 1
            self._latest = sample = Sample(self._tick, t, report, extra)
            for sub in self._subscriptions:
                if len(sub._queue) == sub._queue.maxlen:
                    sub.dropped += 1
                sub._queue.append(sample)
            self._cond.notify_all()

    def subscribe(self, maxlen: int = 500) -> Subscription:
        """A queue of every sample published from now on (bounded: the oldest go first, counted in `dropped`)."""
        sub = Subscription(self, maxlen)
        with self._cond:
            self._subscriptions.append(sub)
        return sub

    def latest(self) -> Sample | None:
        """The newest sample, or None before the first tick."""
        with self._cond:
            return self._latest

    def wait_newer(self, after_tick: int, timeout: float) -> Sample | None:
        """The newest sample with tick > after_tick, waiting up to `timeout` s; None on timeout or close."""
        with self._cond:
            self._cond.wait_for(lambda: self._closed or (self._latest is not None and self._latest.tick > after_tick),
                                timeout)
            if self._latest is not None and self._latest.tick > after_tick:
                return self._latest
            return None

    @property
    def closed(self) -> bool:
        with self._cond:
            return self._closed

    def close(self) -> None:
        """Wake every waiting reader for good (the daemon is stopping)."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
