"""What every input source is: the `InputSource` protocol, its requests and `InputError`.

Speeds are mm/s, yaw rates rad/s, radii mm (+ turns left), times s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

from hexapod.control.state import Action, Request
from hexapod.gait import Command

EVENTS = tuple(action.value for action in Action if action is not Action.POSE)
"""The names of the requests a script's ``action`` can make ("stand", "sit", "toggle-stand", "hold", "quit")."""

INPUT_SPECS = ("gamepad", "keyboard", "script:FILE", "none")

Clock = Callable[[], float]


class InputError(RuntimeError):
    """An input source that cannot be opened (e.g. the keyboard without a terminal)."""


@runtime_checkable
class InputSource(Protocol):
    """What the daemon's loop calls once per tick (50 Hz). No method may block."""

    @property
    def connected(self) -> bool:
        """False while the source is lost (pad removed or frozen, keyboard at EOF)."""
        ...

    def poll(self) -> Command:
        """The command to act on now; `Command.stop()` when lost, released or not connected."""
        ...

    def pop_events(self) -> list[Request]:
        """Discrete requests since the last call, in order."""
        ...

    def close(self) -> None:
        """Release the source (idempotent)."""
        ...



class NullInput:
    """No input: always `Command.stop()`, never any event, never lost."""

    connected = True

    def poll(self) -> Command:
        return Command.stop()

    def pop_events(self) -> list[Request]:
        return []

    def close(self) -> None:
        pass


