"""The robot's states and the requests that move it between them: small typed values.

`RobotState` values are the strings the records, the JSON lines of
``--record`` and the status line have always shown ("standing-up", …), so a
state compares equal to its string and serialises as one.

A `Request` is what an input source (gamepad, keyboard, script) or a caller
asks of the robot besides the continuous `Command`: stand up, sit down, toggle
between the two, move to a named pose, hold, or quit the program.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import ClassVar

__all__ = ["Action", "Request", "RobotState"]


class RobotState(StrEnum):
    """Where the robot is in its life cycle (see `hexapod.robot.Robot`)."""

    OFF = "off"
    """Servos released (or held after exit): nothing is written."""
    STANDING_UP = "standing-up"
    STANDING = "standing"
    WALKING = "walking"
    STOPPING = "stopping"
    """Walking out the current steps to a full stance."""
    SITTING_DOWN = "sitting-down"
    SITTING = "sitting"
    POSING = "posing"
    """Moving to, or holding, a named pose other than stand and sit."""


class Action(StrEnum):
    """The kinds of discrete request."""

    STAND = "stand"
    SIT = "sit"
    TOGGLE_STAND = "toggle-stand"
    """Sit down if standing (or on the way up), else stand up."""
    POSE = "pose"
    """Move to the named pose `Request.pose`."""
    HOLD = "hold"
    """Stop walking (walking out the steps) and hold the stance reached."""
    QUIT = "quit"
    """End the program (the daemon stops, sits down and releases as configured)."""


@dataclass(frozen=True, slots=True)
class Request:
    """One discrete request: an `Action`, and the pose name for `Action.POSE` (e.g. "transport").

    The parameterless ones exist once each: `Request.STAND`, `Request.SIT`,
    `Request.TOGGLE_STAND`, `Request.HOLD`, `Request.QUIT`; a pose move is
    `Request.to_pose("transport")`.
    """

    action: Action
    pose: str | None = None

    STAND: ClassVar[Request]
    SIT: ClassVar[Request]
    TOGGLE_STAND: ClassVar[Request]
    HOLD: ClassVar[Request]
    QUIT: ClassVar[Request]

    def __post_init__(self) -> None:
        if not isinstance(self.action, Action):
            object.__setattr__(self, "action", Action(self.action))
        if (self.action is Action.POSE) != (self.pose is not None):
            raise ValueError(f"a {self.action.value!r} request {'needs' if self.action is Action.POSE else 'takes no'}"
                             " pose name")

    @classmethod
    def to_pose(cls, name: str) -> Request:
        """Move to the named pose `name` (see `hexapod.model.poses.POSE_NAMES`)."""
        return cls(Action.POSE, str(name))

    def __str__(self) -> str:
        return f"pose {self.pose}" if self.action is Action.POSE else self.action.value


Request.STAND = Request(Action.STAND)
Request.SIT = Request(Action.SIT)
Request.TOGGLE_STAND = Request(Action.TOGGLE_STAND)
Request.HOLD = Request(Action.HOLD)
Request.QUIT = Request(Action.QUIT)
