"""Gait planning: commands, foot velocities, the gait table, the schedule and the per-tick update.

The model: docs/model.md, "Commands and the velocity field" to "Joint integration, drift and the reset", and "Gaits".

Units: mm, s, mm/s, rad/s. Body frame: x right, y forward, z up. Positive
radius turns left (the arc centre is at (−R, 0) in the body frame).

The pieces, each usable alone:

- `Command` — what the operator wants: body-centre speed and arc radius, or a
  spin in place; `Twist` is the same as (forward speed, yaw rate).
- `foot_velocities` — the protraction (swing) velocity field u (docs/model.md, "Commands and the velocity field").
- `arc_displacement` — the exact motion of points under a constant twist (`arc_coefficients`: the same for
  one Δt as four floats, for the per-tick loops).
- `Odometry` — the body's pose by dead reckoning of the executed twist (REP 103 odom frame).
- `GAITS` — the gait table (tripod, tetrapod, ripple, wave; a robot
  description adds its own under ``[gaits.NAME]``, see `RobotConfig.gaits`);
  `THESIS_TRIPOD`, the thesis' tripod exactly (its strides not centred).
- `GaitSchedule` — which legs swing at which tick, for any gait
  (`TripodSchedule(n)` is the thesis' tripod).
- `limit_command` — scales a command down so no foot is too fast and no stride
  leaves the workspace (with the body at its pose over the feet).
- `GaitPlanner` — the planned foot positions tick by tick, with the command
  read once a period (the thesis) or every tick with rate limits.
- `JointIntegrator` — planned feet → joint angles, by the thesis' Jacobian
  increments (`"jacobian"`) or by inverse kinematics (`"exact"`).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import pairwise
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.config import TimingConfig
from hexapod.kinematics import (
    SINGULARITY_TOLERANCE,
    LegGeometry,
    body_to_leg,
    in_workspace,
    leg_forward,
    leg_forward_terms_rows,
    leg_inverse,
    leg_inverse_rows,
    leg_jacobian_inverse,
    leg_jacobian_solve_rows,
    leg_to_body,
    reach_clearances,
)
from hexapod.model.body_pose import NEUTRAL_POSE, BodyPose
from hexapod.model.gaits import BUILTIN_GAITS, THESIS_TRIPOD, Anchor, Gait, cycle_ticks
from hexapod.model.numeric import TAU, smoothstep, wrap_angle

__all__ = [
    "GAITS",
    "GROUP_A",
    "GROUP_B",
    "STRAIGHT_RADIUS",
    "THESIS_TRIPOD",
    "Command",
    "Gait",
    "GaitPlanner",
    "GaitSchedule",
    "GaitStep",
    "JointIntegrator",
    "Limited",
    "Odometry",
    "TripodSchedule",
    "Twist",
    "arc_coefficients",
    "arc_displacement",
    "foot_velocities",
    "limit_command",
    "simulate_gait",
    "stride_envelope",
    "stride_times",
    "swing_height",
    "swing_step_bound",
    "unwrap_coxa",
]

STRAIGHT_RADIUS = 1e9
"""mm; the thesis' stand-in for an infinite radius. |radius| ≥ this means straight."""

GROUP_A = (0, 2, 4)
"""Legs 1, 3, 5 (indices 0, 2, 4): swing in the first phase of every period."""
GROUP_B = (1, 3, 5)
"""Legs 2, 4, 6: swing in the second phase."""

GAITS: Mapping[str, Gait] = BUILTIN_GAITS
"""The built-in gait table by name (read-only): tripod (the thesis, the default), tetrapod, ripple, wave.

`RobotConfig.gaits` is this table plus the robot description's ``[gaits.NAME]``.
"""


class Twist(NamedTuple):
    """Body motion: forward speed of the body centre (mm/s, along +y) and yaw rate (rad/s, + = left)."""

    forward: float
    yaw_rate: float


@dataclass(frozen=True)
class Command:
    """An operator's command.

    speed: body-centre speed in mm/s along the arc (negative = backwards).
    radius: arc radius in mm; positive turns left (counter-clockwise), negative
        right; ±inf or |radius| ≥ 1e9 is straight ahead.
    turn_rate: set only by `Command.spin`: turning in place at this yaw rate
        (rad/s, positive = counter-clockwise) with the body centre still.
    gait: the gait to walk (a name of the robot's gait table); None keeps the current one.
    pose: the body pose wanted over the feet (mm, rad; see `BodyPose`), held
        while standing and carried into walking; the controller moves towards it
        within the [pose] limits (`hexapod.control.pose`).

    ValueError at construction for what no robot could execute: a non-finite speed
    or spin rate, a NaN radius, radius 0 with a speed, or a radius so small that
    the yaw rate speed/radius overflows (e.g. Command(1e308, 1e-10)).
    """

    speed: float = 0.0
    radius: float = math.inf
    turn_rate: float | None = None
    gait: str | None = None
    pose: BodyPose = NEUTRAL_POSE

    def __post_init__(self) -> None:
        if not math.isfinite(self.speed):
            raise ValueError(f"Command.speed must be finite (mm/s), got {self.speed!r}")
        if math.isnan(self.radius):
            raise ValueError("Command.radius must not be NaN (use math.inf for straight)")
        if self.turn_rate is not None:
            if not math.isfinite(self.turn_rate):
                raise ValueError(f"Command.turn_rate must be finite (rad/s), got {self.turn_rate!r}")
            if self.speed != 0.0:
                raise ValueError("a spin in place has no body speed: use Command.spin(rate)")
        elif self.radius == 0.0 and self.speed != 0.0:
            raise ValueError("radius 0 with a speed is an infinite yaw rate: use Command.spin(rate) to turn in place")
        elif self.speed != 0.0 and not math.isinf(self.radius) and not math.isfinite(self.speed / self.radius):
            raise ValueError(f"Command({self.speed!r} mm/s, radius {self.radius!r} mm): the yaw rate speed/radius "
                             "overflows; use a larger radius or Command.spin(rate)")
        if self.gait is not None and (not isinstance(self.gait, str) or not self.gait):
            raise ValueError(f"Command.gait must be a gait's name or None, got {self.gait!r}")
        if not isinstance(self.pose, BodyPose):
            raise TypeError(f"Command.pose must be a BodyPose, got {self.pose!r}")

    @classmethod
    def spin(cls, rate: float, pose: BodyPose = NEUTRAL_POSE) -> Command:
        """Turn in place at `rate` rad/s (positive = counter-clockwise, seen from above), the body at `pose`."""
        return cls(speed=0.0, radius=0.0, turn_rate=float(rate), pose=pose)

    @classmethod
    def stop(cls, pose: BodyPose = NEUTRAL_POSE) -> Command:
        """Stand still, the body at `pose`."""
        return cls(pose=pose)

    def with_pose(self, pose: BodyPose) -> Command:
        """The same motion (and gait) with another body pose."""
        return dataclasses.replace(self, pose=pose)

    @classmethod
    def from_twist(cls, twist: Twist, pose: BodyPose = NEUTRAL_POSE) -> Command:
        """The command with this (forward speed mm/s, yaw rate rad/s), the body at `pose`."""
        forward, yaw = float(twist[0]), float(twist[1])
        if yaw == 0.0:
            return cls(speed=forward, pose=pose)
        if forward == 0.0:
            return cls.spin(yaw, pose=pose)
        return cls(speed=forward, radius=forward / yaw, pose=pose)

    @cached_property
    def twist(self) -> Twist:
        """(forward speed mm/s, yaw rate rad/s): ω = v / R (docs/model.md, "Commands and the velocity field").

        Worked out once per command (a command is immutable; the tick asks its twist several times)."""
        if self.turn_rate is not None:
            return Twist(0.0, self.turn_rate)
        if math.isinf(self.radius) or abs(self.radius) >= STRAIGHT_RADIUS or self.speed == 0.0:
            yaw = 0.0 if self.speed == 0.0 else self.speed / self.radius
            return Twist(self.speed, yaw if math.isfinite(yaw) else 0.0)
        return Twist(self.speed, self.speed / self.radius)

    @cached_property
    def is_stop(self) -> bool:
        forward, yaw = self.twist
        return forward == 0.0 and yaw == 0.0

    def describe(self) -> str:
        """Short human-readable form, e.g. '80 mm/s R=+500 mm', 'spin +0.50 rad/s', 'stop', 'stop; pose z +30 mm'."""
        pose = "" if self.pose.is_neutral else f"; pose {self.pose.describe()}"
        if self.turn_rate is not None:
            return f"spin {self.turn_rate:+.2f} rad/s{pose}"
        if self.is_stop:
            return f"stop{pose}"
        if math.isinf(self.radius) or abs(self.radius) >= STRAIGHT_RADIUS:
            return f"{self.speed:+.0f} mm/s straight{pose}"
        return f"{self.speed:+.0f} mm/s R={self.radius:+.0f} mm{pose}"


def _as_twist(command: Command | Twist | Sequence[float]) -> tuple[float, float]:
    if isinstance(command, Command):
        return command.twist
    forward, yaw = command
    return float(forward), float(yaw)


def foot_velocities(feet: ArrayLike, command: Command | Twist) -> NDArray:
    """Protraction (swing) velocities (mm/s) of feet at body-frame positions `feet` (mm), shape (n, 3).

    v_i = ω ẑ × (s_i + (R, 0, 0)) = (−ω·s_y, v + ω·s_x, 0);
    written with v = ω·R it stays finite for straight lines and spins.
    Stance (retraction) velocities are the negatives (docs/model.md, "Commands and the velocity field").
    """
    forward, yaw = _as_twist(command)
    feet = np.asarray(feet, dtype=float)
    out = np.zeros((*feet.shape[:-1], 3))
    out[..., 0] = -yaw * feet[..., 1]
    out[..., 1] = forward + yaw * feet[..., 0]
    return out


def _sinc_terms(theta: NDArray | float) -> tuple[NDArray, NDArray]:
    """sin θ / θ and (1 − cos θ) / θ, accurate near θ = 0."""
    theta = np.asarray(theta, dtype=float)
    small = np.abs(theta) < 1e-4
    safe = np.where(small, 1.0, theta)
    t2 = theta * theta
    s = np.where(small, 1.0 - t2 / 6.0, np.sin(safe) / safe)
    c = np.where(small, theta / 2.0 - theta * t2 / 24.0, (1.0 - np.cos(safe)) / safe)
    return s, c


def arc_displacement(points: ArrayLike, twist: Twist | Sequence[float], t: ArrayLike) -> NDArray:
    """Where points (mm, body frame) are after moving for t seconds under the velocity field of `twist`.

    The exact solution of ṗ = (−ω·p_y, v + ω·p_x): a rotation by θ = ω·t about
    the arc centre (−v/ω, 0), or a straight shift by v·t when ω = 0. z is kept.
    Use a negated twist for stance feet.
    """
    forward, yaw = float(twist[0]), float(twist[1])
    points = np.asarray(points, dtype=float)
    t = np.asarray(t, dtype=float)
    theta = yaw * t
    c, s = np.cos(theta), np.sin(theta)
    sinc, cosc = _sinc_terms(theta)
    x, y = points[..., 0], points[..., 1]
    out_x = c * x - s * y - forward * t * cosc
    out_y = s * x + c * y + forward * t * sinc
    return np.stack((out_x, out_y, np.broadcast_to(points[..., 2], out_x.shape)), axis=-1)


def swing_height(t_swing: ArrayLike, half_period: float, step_height: float) -> NDArray:
    """Swing z offset h·sin(π·t_s/(T/2)) in mm for swing time t_s ∈ [0, T/2] s; zero outside."""
    t_swing = np.asarray(t_swing, dtype=float)
    inside = (t_swing >= 0.0) & (t_swing <= half_period)
    return np.where(inside, step_height * np.sin(np.pi * np.clip(t_swing, 0.0, half_period) / half_period), 0.0)


def swing_step_bound(chord: float, aim: float, steepest: float) -> float:
    """mm: the most a swing foot moves in one tick while the twist holds, the foot following its aim.

    The foot is at its nominal point N plus σ times its aim a (`GaitPlanner`, docs/model.md "Limits"); a tick
    moves N by its chord (mm, the same every tick: N turns rigidly about the turning centre) and σ by at most
    `steepest`, so the foot by at most chord + steepest·|a|. `aim`: |a| mm.
    """
    return chord + steepest * aim


def arc_coefficients(forward: float, yaw: float, t: float) -> tuple[float, float, float, float]:
    """(c, s, ex, ey) with which `arc_displacement` moves a point by (x, y) → (c·x − s·y + ex, s·x + c·y + ey).

    The same formulas in plain floats, for the per-tick planner (numpy's
    per-call overhead dominates on three or six points).
    """
    theta = yaw * t
    c, s = math.cos(theta), math.sin(theta)
    if -1e-4 < theta < 1e-4:
        t2 = theta * theta
        sinc, cosc = 1.0 - t2 / 6.0, theta / 2.0 - theta * t2 / 24.0
    else:
        sinc, cosc = s / theta, (1.0 - c) / theta
    return c, s, -(forward * t * cosc), forward * t * sinc


_NO_MOVE = (1.0, 0.0, 0.0, 0.0)
"""`arc_coefficients` that leave every point where it is."""


class Odometry(NamedTuple):
    """The body's (the stance frame's) pose in the odom frame: ROS REP 103, x forward and y left of the start pose.

    x, y: mm; heading: rad, counter-clockwise from the start heading and not
    wrapped (full turns add up, so a plot of it never jumps). `advance` is one
    tick's exact arc; `hexapod.control.odometry.Odometer` chains them, with ω
    the executed twist's (dead reckoning) or the gyro's.
    """

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0

    def advance(self, twist: Twist | Sequence[float], t: float) -> Odometry:
        """The pose after holding `twist` (forward mm/s, yaw rate rad/s) for t s: exactly along its arc."""
        forward, yaw = float(twist[0]), float(twist[1])
        _, _, ex, ey = arc_coefficients(forward, yaw, t)
        ahead, left = ey, -ex  # the body frame's (x right, y forward) displacement, seen as REP 103's (x, y)
        c, s = math.cos(self.heading), math.sin(self.heading)
        return Odometry(self.x + c * ahead - s * left, self.y + s * ahead + c * left, self.heading + yaw * t)


@dataclass(frozen=True)
class GaitSchedule:
    """Which legs swing at which tick of a gait's cycle.

    Every swing lasts `swing_ticks` ticks (the thesis' T/2); a cycle has
    N = round(n/(1 − β)) ticks and leg i swings in ticks L_i … L_i + n − 1
    (mod N), L_i = round(φ_i·N). Tick k (0-based, modulo N) runs from k·Δt to
    (k + 1)·Δt of the cycle.
    """

    gait: Gait
    swing_ticks: int
    ticks_per_period: int = field(init=False)
    liftoff: tuple[int, ...] = field(init=False)
    touchdown_fraction: tuple[float, ...] = field(init=False)
    has_boundaries: bool = field(init=False)
    swing_speed_ratio: float = field(init=False, repr=False, compare=False)
    """Swing over stance speed of a foot relative to the body: stance / swing ticks ≈ β/(1 − β)."""
    progress_at: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)
    swing_at: tuple[tuple[bool, ...], ...] = field(init=False, repr=False, compare=False)
    swing_groups_at: tuple[tuple[tuple[int, float, tuple[int, ...]], ...], ...] = field(init=False, repr=False,
                                                                                       compare=False)
    stance_legs_at: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)
    lifting_at: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)
    landing_at: tuple[tuple[int, ...], ...] = field(init=False, repr=False, compare=False)
    legs_at: tuple[tuple, ...] = field(init=False, repr=False, compare=False)
    """Per tick: (swing_at, swing_groups_at, stance_legs_at, lifting_at, landing_at) of the tick, in one look-up."""

    def __post_init__(self) -> None:
        if self.swing_ticks < 2:
            raise ValueError(f"a swing needs at least 2 ticks, got {self.swing_ticks}")
        cycle, liftoff = cycle_ticks(self.gait, self.swing_ticks)
        object.__setattr__(self, "ticks_per_period", cycle)
        object.__setattr__(self, "liftoff", liftoff)
        object.__setattr__(self, "swing_speed_ratio", (cycle - self.swing_ticks) / self.swing_ticks)
        n, m = self.swing_ticks, cycle - self.swing_ticks
        fractions = []
        for lift in liftoff:
            if self.gait.anchor == Anchor.CENTRE:
                stance_done = m / 2
            else:  # START: where the foot is on its stride at the cycle's start
                since = (0 - lift) % cycle
                stance_done = since - n if since >= n else m * (1.0 - since / n)
            fractions.append(stance_done / n)
        object.__setattr__(self, "touchdown_fraction", tuple(fractions))
        # Whether the cycle has any `boundary` tick (the ripple's overlapping swings have none).
        object.__setattr__(self, "has_boundaries", any(self.boundary(k) for k in range(cycle)))
        # Per tick of the cycle, for the planner: each leg's progress, whether it swings, the legs in swing (by
        # progress and touchdown fraction, see `_swing_groups`) and in stance, the legs lifting off and the legs
        # starting their stance.
        table = tuple(tuple(self.progress(k)) for k in range(cycle))
        object.__setattr__(self, "progress_at", table)
        object.__setattr__(self, "swing_at", tuple(tuple(p < n for p in row) for row in table))
        object.__setattr__(self, "swing_groups_at", tuple(_swing_groups(row, swing, fractions) for row, swing in
                                                          zip(table, self.swing_at, strict=True)))
        object.__setattr__(self, "stance_legs_at", tuple(tuple(i for i, p in enumerate(row) if p >= n)
                                                         for row in table))
        object.__setattr__(self, "lifting_at", tuple(tuple(i for i, p in enumerate(row) if p == 0) for row in table))
        object.__setattr__(self, "landing_at", tuple(tuple(i for i, p in enumerate(row) if p == n) for row in table))
        object.__setattr__(self, "legs_at", tuple(zip(self.swing_at, self.swing_groups_at, self.stance_legs_at,
                                                      self.lifting_at, self.landing_at, strict=True)))

    @property
    def ticks_per_phase(self) -> int:
        """Ticks of one swing (the thesis' phase T/2)."""
        return self.swing_ticks

    @property
    def stance_ticks(self) -> int:
        """Ticks of one stance: N − n."""
        return self.ticks_per_period - self.swing_ticks

    def progress(self, tick: int) -> list[int]:
        """Per leg, the ticks since its last lift-off at tick `tick`; < swing_ticks means in swing."""
        cycle = self.ticks_per_period
        return [(tick - lift) % cycle for lift in self.liftoff]

    def phase(self, tick: int) -> int:
        """Which swing-length slot of the cycle tick `tick` lies in (0 or 1 for the tripod)."""
        return (tick % self.ticks_per_period) // self.swing_ticks

    def swing_mask(self, tick: int) -> NDArray:
        """(6,) bool: the legs the gait has in swing (protraction) during tick `tick`."""
        return np.array([p < self.swing_ticks for p in self.progress(tick)])

    def stance_mask(self, tick: int) -> NDArray:
        return ~self.swing_mask(tick)

    def boundary(self, tick: int) -> bool:
        """No leg is part-way through a swing at the start of tick `tick` (all feet down, none lifting yet)."""
        return all(p == 0 or p >= self.swing_ticks for p in self.progress(tick))


def _swing_groups(progress: Sequence[int], swing: Sequence[bool],
                  fractions: Sequence[float]) -> tuple[tuple[int, float, tuple[int, ...]], ...]:
    """The legs in swing as (progress in ticks, touchdown fraction, legs) groups, in the order of their first legs:
    legs that lifted off together share the swing's timing and its touchdown arc."""
    groups: dict[tuple[int, float], list[int]] = {}
    for i, lifted in enumerate(swing):
        if lifted:
            groups.setdefault((progress[i], fractions[i]), []).append(i)
    return tuple((p, ahead, tuple(legs)) for (p, ahead), legs in groups.items())


def TripodSchedule(ticks_per_phase: int) -> GaitSchedule:
    """The thesis' tripod: group A (legs 1, 3, 5) swings in ticks 0 … n − 1, group B (2, 4, 6) in n … 2n − 1."""
    return GaitSchedule(THESIS_TRIPOD, ticks_per_phase)


class Limited(NamedTuple):
    """A command after `limit_command`: what will be executed, the factor applied (≤ 1), and why."""

    command: Command
    scale: float
    reasons: tuple[str, ...]

    @property
    def limited(self) -> bool:
        return self.scale < 1.0


def stride_times(schedule: GaitSchedule, half_period: float) -> tuple[float, float]:
    """(ahead, behind) s of stance: how far a stride carries a foot ahead of and behind home, the same for every leg.

    For the thesis' tripod one phase each way (legs 1, 3, 5 stride ahead, 2, 4, 6
    behind); for a centred gait half a stance. `half_period`: s of one swing.
    """
    ratio = schedule.swing_speed_ratio
    ahead = half_period * max(schedule.touchdown_fraction)
    behind = max(half_period * ratio - half_period * f for f in schedule.touchdown_fraction)
    return ahead, behind


def stride_envelope(start: ArrayLike, twist: Twist | Sequence[float], step_height: float, ahead: float,
                    behind: float) -> NDArray:
    """(6, 6, 3) mm: the points a stride under `twist` carries the feet through, in the neutral frame.

    From `start` (6, 3): along the twist's arcs half-way and all of `ahead` s
    ahead and `behind` s behind (see `stride_times`), and the lifted mid-swing
    points `step_height` mm up, ahead and behind — what `limit_command` and the
    pose limiter check against the workspace. `arc_displacement`'s motion, in
    one broadcast.
    """
    start = np.asarray(start, dtype=float)
    forward, yaw = float(twist[0]), float(twist[1])
    k = np.array([arc_coefficients(sign * forward, sign * yaw, t)
                  for sign, t in ((1.0, 0.5 * ahead), (1.0, ahead), (-1.0, 0.5 * behind), (-1.0, behind))])
    c, s, ex, ey = (k[:, i, None] for i in range(4))
    x, y = start[:, 0], start[:, 1]
    moved = np.empty((4, *start.shape))
    moved[..., 0] = c * x - s * y + ex
    moved[..., 1] = s * x + c * y + ey
    moved[..., 2] = start[:, 2]
    lifted = moved[[0, 2]]
    lifted[..., 2] += step_height
    return np.concatenate((moved, lifted))


def stride_rows(start_rows: Sequence[Sequence[float]], forward: float, yaw: float, step_height: float, ahead: float,
                behind: float) -> list[tuple[float, float, float]]:
    """`stride_envelope` in plain floats, flattened: its (6, n, 3) points as rows, point k of leg i at n·k + i
    (mm; `start_rows`: the n feet's start positions; the twist forward mm/s, yaw rad/s; ahead, behind: s)."""
    rows: list[tuple[float, float, float]] = []
    for sign, t in ((1.0, 0.5 * ahead), (1.0, ahead), (-1.0, 0.5 * behind), (-1.0, behind)):
        c, s, ex, ey = arc_coefficients(sign * forward, sign * yaw, t)
        rows += [(c * x - s * y + ex, s * x + c * y + ey, z) for x, y, z in start_rows]
    n = len(start_rows)
    return rows + [(x, y, z + step_height) for x, y, z in rows[:n]] + [(x, y, z + step_height)
                                                                        for x, y, z in rows[2 * n:3 * n]]


class StrideBalls:
    """Balls (mm, body frame) about the points of the stride last checked in full, each of a radius within which
    every point passes that check — `limit_command`'s reach (`reach_clearances`), the pose limiter's reach and servo
    windows — less 1 ppb and 1 nm for the check's own rounding. In the body frame (a leg's frame shifted by its mount)
    they hold whatever moved the points there: a stick moving changes the twist and so the stride, the levelling
    the pose over it, every tick. A stride whose points, in the body frame, all lie in their balls needs no check.
    Under the pose the balls were made in, how far the twist is from theirs bounds how far the points moved
    (`hold_motion`), without working them out (docs/model.md, "Limits")."""

    def __init__(self) -> None:
        self.key: tuple[tuple, tuple] | None = None
        """What the balls were made for: (the geometry, the start, … by identity; the margin, … by value)."""
        self.centres: list[tuple[float, float, float, float]] = []
        """Per point its ball's centre (body frame) and radius squared (mm, mm²); radius² −1: no ball."""
        self.pose: object = None
        """The pose (the object) the balls were made under."""
        self.twist: tuple[float, float] | None = None
        """The twist (mm/s, rad/s) whose stride the balls were made about (None: not all of them: no twist bound)."""
        self.smallest = -1.0
        """mm, the smallest radius."""
        self.reach = (0.0, 0.0)
        """(T s, R mm): the stride's longest time and its start points' largest distance from the body centre."""
        self.extent = 0.0
        """mm: the balls' centres' largest distance from the body centre."""
        self.lost = 0
        """Questions in a row that `hold_motion` could not answer."""
        self.patience = 8
        self.held = False
        """Whether `hold_motion` has held since the balls were made."""

    def stale(self) -> bool:
        """Whether `hold_motion` has not held for `patience` questions in a row (the twist and the pose went far
        from the balls', or some balls were renewed): balls made all anew would give the bound back. The patience
        doubles each time new balls never held (up to 1024 questions), and is 8 again once they do."""
        return self.lost >= self.patience

    def made_for(self, key: tuple[tuple, tuple]) -> bool:
        """Made for `key`: (objects, compared by identity; numbers, compared by value)."""
        if self.key is None:
            return False
        (objects, values), (mine, numbers) = key, self.key
        return values == numbers and all(a is b for a, b in zip(objects, mine, strict=True))

    def hold_motion(self, key: tuple, pose: BodyPose | None, twist: tuple[float, float]) -> bool:
        """Whether every point of `twist`'s stride (from the same start) under `pose` (None: neutral) lies in its
        ball, from how far the twist and the pose are from the balls' own: a point carried for t ≤ T moves by at most
        t·|Δv| + t·(R + |v|·t)·|Δω| (`stride_shift`), and a pose change moves a body-frame point b by at most
        |Δt| + (|Δroll| + |Δpitch| + |Δyaw|)·|b| (`pose_shift`)."""
        if self.twist is not None and self.made_for(key):
            shift = stride_shift(self.twist, twist, self.reach)
            if pose is not self.pose:
                shift += pose_shift(self.pose, pose, self.extent)
            if shift < self.smallest:  # (NaN: not held)
                self.lost, self.held = 0, True
                return True
        self.lost += 1
        return False

    def outside(self, key: tuple, points: Sequence[Sequence[float]]) -> list[int] | None:
        """The indices of the points (body frame) outside their balls (None: the balls are not for `key` and
        these points)."""
        if len(points) != len(self.centres) or not self.made_for(key):
            return None
        out = []
        for j, ((x, y, z), (cx, cy, cz, r2)) in enumerate(zip(points, self.centres, strict=True)):
            dx, dy, dz = x - cx, y - cy, z - cz
            if not dx * dx + dy * dy + dz * dz < r2:  # NaN fails
                out.append(j)
        return out

    def renew(self, indices: Sequence[int], points: Sequence[Sequence[float]], clearances: Sequence[float]) -> None:
        """New balls about the points at `indices` (body frame; of their clearances, mm); no twist bound from now."""
        for j, c in zip(indices, clearances, strict=True):
            x, y, z = points[j]
            r = c * (1.0 - 1e-9) - 1e-6
            self.centres[j] = (x, y, z, r * r if r > 0.0 else -1.0)
        self.twist, self.smallest = None, -1.0

    def make(self, key: tuple, pose: object, points: Sequence[Sequence[float]], clearances: Sequence[float],
             twist: tuple[float, float] | None = None, reach: tuple[float, float] = (0.0, 0.0)) -> None:
        """New balls about `points` (body frame, under `pose`), of their clearances (mm); `twist`, `reach`: the
        stride's (see `hold_motion`; None: no such bound)."""
        self.key, self.pose, self.twist, self.reach, self.lost = key, pose, twist, reach, 0
        self.patience, self.held = 8 if self.held else min(2 * self.patience, 1024), False
        self.extent = max(math.sqrt(x * x + y * y + z * z) for x, y, z in points) if points else 0.0
        radii = [c * (1.0 - 1e-9) - 1e-6 for c in clearances]
        self.centres = [(x, y, z, r * r if r > 0.0 else -1.0) for (x, y, z), r in zip(points, radii, strict=True)]
        self.smallest = min(radii) if radii and min(radii) > 0.0 else -1.0


def stride_shift(twist: tuple[float, float], other: tuple[float, float], reach: tuple[float, float]) -> float:
    """mm: how far a point of a stride moves at most when its twist (mm/s, rad/s) changes to `other`, `reach` =
    `stride_reach`'s (T, R): t·|Δv| + t·(R + |v|·t)·|Δω| for t ≤ T, |v| the larger speed. (A point carried for t s
    from p₀ changes by ≤ t per mm/s of v, and by ≤ ∫|p| ≤ t·(|p₀| + |v|·t) per rad/s of ω: docs/model.md.)"""
    (v0, w0), (v, w) = twist, other
    t, radius = reach
    fastest = abs(v) if abs(v) > abs(v0) else abs(v0)
    return t * abs(v - v0) + t * (radius + fastest * t) * abs(w - w0)


def pose_shift(pose: BodyPose | None, other: BodyPose | None, extent: float) -> float:
    """mm: how far a body-frame point within `extent` mm of the body centre moves at most when the body pose (None:
    neutral) changes to `other` with the neutral-frame point held: |Δt| + (|Δroll| + |Δpitch| + |Δyaw|)·extent.
    (b = Rᵀ(p − t); R = Rz·Rx·Ry, and each factor's change is at most its angle's: docs/model.md.)"""
    a = (0.0,) * 6 if pose is None else (pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw)
    b = (0.0,) * 6 if other is None else (other.x, other.y, other.z, other.roll, other.pitch, other.yaw)
    return (math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
            + (abs(b[3] - a[3]) + abs(b[4] - a[4]) + abs(b[5] - a[5])) * extent)


def stride_reach(start_rows: Sequence[Sequence[float]], ahead: float, behind: float) -> tuple[float, float]:
    """(T s, R mm) for `StrideBalls.hold_motion`: the stride's longest time, its start points' largest distance from the
    body centre."""
    return (ahead if ahead > behind else behind), max(math.hypot(x, y) for x, y, _ in start_rows)


def limit_command(
    command: Command,
    start: ArrayLike,
    origins: ArrayLike,
    geometry: LegGeometry,
    *,
    half_period: float,
    step_height: float,
    max_speed: float,
    max_foot_speed: float,
    max_spin: float,
    margin: float = 0.0,
    schedule: GaitSchedule | None = None,
    first_steps: tuple[ArrayLike, ArrayLike] | None = None,
    pose: BodyPose | None = None,
    reach: StrideBalls | None = None,
) -> Limited:
    """Scale `command` (speed and yaw rate together, so the radius is kept) until it is feasible.

    Feasible: |v| ≤ max_speed (mm/s), |ω| ≤ max_spin (rad/s), no foot faster
    than max_foot_speed (mm/s) anywhere along its stride — a swing foot moves
    at stance/swing time ≈ β/(1 − β) times the stance speed — and every foot's
    stance and swing path stays `margin` mm inside the leg's workspace
    (docs/model.md, "Limits": near small radii the thesis' strides leave it).
    The strides are those of `schedule` (default: the thesis' tripod with
    phases of `half_period` s). `first_steps` = (feet (6, 3) mm, stance s (6,)):
    after a gait switch, each foot still walks from where it is for that long
    before its first swing; those paths must stay inside the workspace too.
    `pose`: the body pose over the feet (docs/model.md, "Body pose"); the
    workspace is checked with the body there, so a lowered or tilted body walks
    with shorter strides where its workspace demands. The limited command
    keeps the command's pose. `reach`: the balls of the last stride checked (the
    caller's `StrideBalls`, kept between its calls), which prove most strides reachable when
    the command changed a little; where they cannot, the full check decides.
    """
    forward, yaw = command.twist
    if forward == 0.0 and yaw == 0.0:
        return Limited(command, 1.0, ())
    start = np.asarray(start, dtype=float)
    if schedule is None:
        schedule = TripodSchedule(2)
    ratio = schedule.swing_speed_ratio
    ahead_time, behind_time = stride_times(schedule, half_period)
    posed = pose is not None and not pose.is_neutral
    scale = 1.0
    reasons: list[str] = []
    if abs(forward) > max_speed:
        scale = min(scale, max_speed / abs(forward))
        reasons.append(f"speed {forward:.0f} mm/s > max_speed {max_speed:.0f}")
    if abs(yaw) > max_spin:
        scale = min(scale, max_spin / abs(yaw))
        reasons.append(f"yaw rate {yaw:.2f} rad/s > max_spin {max_spin:.2f}")

    if first_steps is None:  # (the usual case, every time the command changes: in plain floats)
        start_rows, origin_rows = start.tolist(), [(*o, 0.0)[:3] for o in np.asarray(origins, dtype=float).tolist()]
        key = ((geometry, start, origins), (margin, step_height, ahead_time, behind_time))
        spread = stride_reach(start_rows, ahead_time, behind_time)
        if reach is not None and scale >= 1.0:
            # Proven from the twist and the pose alone where it can be: no foot faster than |v| + |ω|·(R + |v|·T) (a
            # point of the stride is at most R + |v|·T from the body centre), the stride in the last one's balls.
            t, radius = spread
            bound = abs(forward) + abs(yaw) * (radius + abs(forward) * t)
            bound *= (ratio if ratio > 1.0 else 1.0) * (1.0 + 1e-9)  # (room for the rounding of the speeds)
            if bound <= max_foot_speed and reach.hold_motion(key, pose, (forward, yaw)):
                return Limited(command, 1.0, ())

        def stride_points(s: float) -> list:
            return stride_rows(start_rows, forward * s, yaw * s, step_height, ahead_time, behind_time)

        def fastest_foot(points: list, forward: float, yaw: float) -> float:  # |foot_velocities|, mm/s
            spin = -yaw
            return math.sqrt(max((spin * y) * (spin * y) + (forward + yaw * x) * (forward + yaw * x)
                                 for x, y, _ in points))  # (the root of the largest square: the largest root)

        def reachable(points: list, s: float) -> bool:
            points = start_rows + points
            if posed:
                points = pose.rows_in_body(points)
            if reach is not None and reach.outside(key, points) == [] and not reach.stale():
                return True  # (balls left far behind are made anew, for the motion bound)
            clearances = reach_clearances(points, origin_rows, geometry, margin)
            if clearances is None:
                return False
            if reach is not None:
                reach.make(key, pose, points, clearances, (forward * s, yaw * s), spread)
            return True
    else:
        fractions = np.array([0.5, 1.0])
        feet_now = np.asarray(first_steps[0], dtype=float)
        walked = np.asarray(first_steps[1], dtype=float)

        def stride_points(s: float) -> NDArray:
            tw = (forward * s, yaw * s)
            points = stride_envelope(start, tw, step_height, ahead_time, behind_time)
            first = arc_displacement(feet_now[None], (-tw[0], -tw[1]), fractions[:, None] * walked[None, :])
            return np.concatenate((points, first))

        def fastest_foot(points: NDArray, forward: float, yaw: float) -> float:
            return float(np.max(np.linalg.norm(foot_velocities(points, (forward, yaw)), axis=-1)))

        def reachable(points: NDArray, s: float) -> bool:
            points = np.concatenate((start[None], points))
            if posed:
                points = pose.feet_in_body(points)
            return bool(np.all(in_workspace(body_to_leg(points, origins), geometry, margin)))

    points = stride_points(scale)
    fastest = fastest_foot(points, forward * scale, yaw * scale)
    if ratio > 1.0:
        fastest *= ratio
    if fastest > max_foot_speed:
        scale *= max_foot_speed / fastest
        reasons.append(f"fastest foot {fastest:.0f} mm/s > max_foot_speed {max_foot_speed:.0f}")
        points = None

    def feasible(s: float, points=None) -> bool:
        return reachable(stride_points(s) if points is None else points, s)

    if not feasible(scale, points):
        lo, hi = 0.0, scale
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
        scale = lo
        reasons.append("stride would leave the workspace" + (f" with the body at {pose.describe()}" if posed else ""))
    if scale >= 1.0:
        return Limited(command, 1.0, ())
    return Limited(Command.from_twist(Twist(forward * scale, yaw * scale), pose=command.pose), scale, tuple(reasons))


_NO_TWIST = Twist(0.0, 0.0)
_new_step = object.__new__


class GaitStep:
    """One planner tick (an immutable value: treat what it hands out as read-only).

    positions: (6, 3) planned feet at the end of the tick, body frame, mm.
    previous: (6, 3) planned feet at its start.
    swing: (6,) bool, the legs in swing during the tick (the rest are in stance, on the ground).
    tick: index of the tick in its cycle (0 … N−1).
    period_end: whether this tick completed a gait cycle (or ended the walk, or a gait switch began).
    twist: the (rate-limited) twist the tick executed; (0, 0) once moved into a posed body frame (`in_body`).
    ticks: how many ticks of the schedule this Δt covered: 1 while walking, more for the steps home at rest
        (`GaitPlanner.settle_pace`).

    The feet and the swing mask travel between the tick's parts (planner, ground finder, pose, integrator) as
    plain float rows — `position_rows`, `previous_rows` (six rows of x, y, z mm) and `swing_list` (six bools) —
    because numpy's per-call cost dominates at six legs; the arrays are built from them on first use. Give
    the constructor the arrays or the rows (as keywords), or both when they hold the same values.
    """

    __slots__ = ("_positions", "_previous", "_swing", "period_end", "position_rows", "previous_rows", "swing_list",
                 "tick", "ticks", "twist")

    def __init__(self, positions: NDArray | None = None, previous: NDArray | None = None,
                 swing: NDArray | None = None, tick: int = 0, period_end: bool = False,
                 twist: Twist = _NO_TWIST, ticks: int = 1, *,
                 position_rows: Sequence[Sequence[float]] | None = None,
                 previous_rows: Sequence[Sequence[float]] | None = None,
                 swing_list: Sequence[bool] | None = None) -> None:
        try:
            self.position_rows = positions.tolist() if position_rows is None else position_rows
            self.previous_rows = previous.tolist() if previous_rows is None else previous_rows
            self.swing_list = swing.tolist() if swing_list is None else swing_list
        except AttributeError:
            raise TypeError("GaitStep needs positions, previous and swing: each as an array or as rows") from None
        self._positions, self._previous, self._swing = positions, previous, swing
        self.tick, self.period_end, self.twist, self.ticks = tick, period_end, twist, ticks

    @property
    def positions(self) -> NDArray:
        if self._positions is None:
            self._positions = np.array(self.position_rows, dtype=float)
        return self._positions

    @property
    def previous(self) -> NDArray:
        if self._previous is None:
            self._previous = np.array(self.previous_rows, dtype=float)
        return self._previous

    @property
    def swing(self) -> NDArray:
        if self._swing is None:
            self._swing = np.array(self.swing_list, dtype=bool)
        return self._swing

    @classmethod
    def of_rows(cls, position_rows: Sequence[Sequence[float]], previous_rows: Sequence[Sequence[float]],
                swing_list: Sequence[bool], tick: int, period_end: bool, twist: Twist, ticks: int = 1,
                swing: NDArray | None = None) -> GaitStep:
        """A step from its rows (the planner's, every tick): the constructor without its keyword parsing."""
        step = _new_step(cls)
        step.position_rows, step.previous_rows, step.swing_list = position_rows, previous_rows, swing_list
        step._positions = step._previous = None
        step._swing, step.tick, step.period_end, step.twist, step.ticks = swing, tick, period_end, twist, ticks
        return step

    def moved(self, position_rows: Sequence[Sequence[float]], previous_rows: Sequence[Sequence[float]],
              twist: Twist = _NO_TWIST) -> GaitStep:
        """The same tick with the feet elsewhere (rows, mm) and this twist (default (0, 0): the feet left the
        twist's field, see `in_body`)."""
        return GaitStep.of_rows(position_rows, previous_rows, self.swing_list, self.tick, self.period_end, twist,
                                self.ticks, self._swing)

    def __repr__(self) -> str:
        return (f"GaitStep(positions={self.position_rows!r}, previous={self.previous_rows!r}, "
                f"swing={self.swing_list!r}, tick={self.tick}, period_end={self.period_end}, twist={self.twist}, "
                f"ticks={self.ticks})")

    def in_body(self, previous_pose: BodyPose, pose: BodyPose) -> GaitStep:
        """This tick's planned feet moved from the neutral frame into the posed body frame.

        `previous` goes through the pose at the tick's start, `positions` through
        the pose at its end (`BodyPose.rows_in_body`). The twist of a posed step
        is (0, 0): its feet no longer follow the twist's velocity field in the
        body frame, so the jacobian integration takes the planned chords as its
        increments. With both poses neutral the step is returned as it is.
        """
        start_neutral, end_neutral = previous_pose.is_neutral, pose.is_neutral
        if start_neutral and end_neutral:
            return self
        # The pose check (`PoseLimiter.secure`) has moved the planned feet already, and the feet at the start are
        # usually the last tick's planned feet: the poses recall them.
        previous = self.previous_rows if start_neutral else previous_pose.rows_in_body(self.previous_rows, recall=True)
        positions = self.position_rows if end_neutral else pose.rows_in_body(self.position_rows, recall=True)
        return self.moved(positions, previous)


_ALL_DOWN = (False,) * 6
"""The swing mask of a tick with every foot on the ground."""


def _at(point: Sequence[float], home: Sequence[float]) -> bool:
    """Whether an (x, y, z) mm point is within 1 µm of `home` on every axis (a NaN is never there)."""
    return abs(point[0] - home[0]) < 1e-6 and abs(point[1] - home[1]) < 1e-6 and abs(point[2] - home[2]) < 1e-6


@dataclass
class GaitPlanner:
    """Planned foot positions of a gait (the thesis' tripod by default), one Δt at a time.

    Constant command: exactly the thesis' trajectory — stance feet move along
    their arcs about the turning centre at −v_i, swing feet along theirs at
    +v_i·(stance/swing time) with the lift h·sin(π·t_s/(T/2)). Every swing lasts
    T/2. Where a stride lies is the gait's anchor: the thesis' tripod (START)
    has group A (legs 1, 3, 5) oscillate between its start position and one
    half-period's arc ahead of it and group B between one half-period behind
    and its start, so every foot is back at its start at the end of each
    period (docs/model.md, "The tripod gait"); a CENTRE gait strides from half
    a stance ahead of the start position to half a stance behind it
    (docs/model.md, "Gaits").

    responsiveness "period": the command is latched at the start of a cycle
    (the thesis). "tick": it is read every tick; the executed twist follows it
    within the acceleration limits, stance feet keep moving as one rigid body
    (they stay on the ground), and swing feet bend their path smoothly
    (smoothstep blend) to land at the footholds of the current command, never
    faster than max_foot_speed.

    From standing still, walking starts at the beginning of a cycle; a leg the
    gait has part-way through a swing then stays down until its next lift-off.
    A stop command is walked out: the twist ramps down and the feet keep
    stepping until every foot is back at its start, then the planner idles.

    A command naming another gait (`Command.gait`, from `gaits`) switches at
    once when standing. While walking the switch waits for an instant with all
    feet down (no new swing starts meanwhile), then the new gait's cycle begins
    there; until every leg has lifted off into the new gait, the speed is also
    limited so that the feet still on their old strides stay in the workspace
    (less than one new cycle), then it ramps back to the command.
    """

    start: NDArray
    origins: NDArray
    geometry: LegGeometry
    dt: float
    half_period: float
    step_height: float
    responsiveness: str = "tick"
    max_speed: float = 120.0
    max_foot_speed: float = 200.0
    max_spin: float = 0.6
    max_acceleration: float = 250.0
    max_yaw_acceleration: float = 2.0
    workspace_margin: float = 10.0
    gait: Gait = field(default_factory=lambda: GAITS["tripod"])
    gaits: Mapping[str, Gait] = field(default_factory=lambda: GAITS)
    tick: int = field(init=False, default=0)
    twist: Twist = field(init=False, default=Twist(0.0, 0.0))
    _target: Limited = field(init=False)
    _target_twist: Twist = field(init=False, repr=False)
    _target_stop: bool = field(init=False, repr=False)
    active: bool = field(init=False, default=False)
    _rows: list = field(init=False, repr=False)
    _positions: NDArray | None = field(init=False, default=None, repr=False, compare=False)
    _nominal: list = field(init=False, repr=False)  # per leg, its swing's nominal point (x, y) mm
    _aims: list = field(init=False, repr=False)  # per leg, its swing's (aim x, y mm; lift-off z; home − lift-off z;
    # free of the max_foot_speed clamp while the aim holds)
    _profile: tuple = field(init=False, repr=False, compare=False)  # per swing tick (blend, lift mm)
    _steepest: float = field(init=False, repr=False, compare=False)  # the blend's largest step in a tick
    _arcs: tuple = field(init=False, default=(None,), repr=False, compare=False)  # (twist, stance, nominal arcs)
    _checked: Twist | None = field(init=False, default=None, repr=False, compare=False)
    _latched: Twist = field(init=False, default=Twist(0.0, 0.0))
    _limit_cache: tuple = field(init=False, default=(None, None), repr=False)  # (key, Limited) of the last call
    _reach: StrideBalls = field(init=False, default_factory=StrideBalls, repr=False)  # limit_command's, kept
    _command: Command = field(init=False, default=Command())
    _pending: Gait | None = field(init=False, default=None)
    _held: list = field(init=False)
    _holding: bool = field(init=False, default=False)  # True in _held: a leg is held down through its swing
    _first_steps: tuple[NDArray, NDArray] | None = field(init=False, default=None)
    _first_until: int = field(init=False, default=0)
    _home_memo: tuple[NDArray, list] | None = field(init=False, default=None, repr=False, compare=False)
    _pace: int = field(init=False, default=0)
    settle_pace: int = field(init=False, default=3)
    """At most this many schedule ticks per Δt for the steps home once a stop has brought the body to rest
    (1 keeps the walking rhythm)."""

    def __post_init__(self) -> None:
        self.start = np.array(self.start, dtype=float)
        self.origins = np.array(self.origins, dtype=float)
        if self.responsiveness not in ("tick", "period"):
            raise ValueError(f"responsiveness must be 'tick' or 'period', got {self.responsiveness!r}")
        ticks = self.half_period / self.dt
        if abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks) or round(ticks) < 2:
            raise ValueError(f"dt = {self.dt} s must divide the phase T/2 = {self.half_period} s into ≥ 2 whole ticks")
        if self.gaits.get(self.gait.name) != self.gait:
            self.gaits = {**self.gaits, self.gait.name: self.gait}
        self.schedule = GaitSchedule(self.gait, round(ticks))
        self._profile, self._steepest = self._swing_profile()
        self.target = Limited(Command.stop(), 1.0, ())
        self.reset()

    @classmethod
    def from_config(cls, config, *, responsiveness: str | None = None) -> GaitPlanner:
        """A planner for a `RobotConfig` (see config.py), walking its [gait] gait."""
        g = config.gait
        return cls(
            start=config.start_positions, origins=config.origins, geometry=config.geometry,
            dt=config.timing.dt, half_period=config.timing.gait_period / 2, step_height=g.step_height,
            responsiveness=responsiveness or config.timing.responsiveness, max_speed=g.max_speed,
            max_foot_speed=g.max_foot_speed, max_spin=g.max_spin, max_acceleration=g.max_acceleration,
            max_yaw_acceleration=g.max_yaw_acceleration, workspace_margin=g.workspace_margin,
            gait=config.gaits[g.gait], gaits=config.gaits,
        )

    def reset(self) -> None:
        """All feet at their start positions, standing still, at the start of a cycle."""
        self.positions = self.start
        self._nominal = [(x, y) for x, y, _ in self._rows]
        self._aims = [(0.0, 0.0, z, 0.0, False) for _, _, z in self._rows]
        self.tick = 0
        self.twist = Twist(0.0, 0.0)
        self._latched = Twist(0.0, 0.0)
        self.active = False
        self._held, self._holding = [False] * 6, False
        self._first_steps = None
        if self._pending is not None:
            gait, self._pending = self._pending, None
            self._use_gait(gait)

    @property
    def positions(self) -> NDArray:
        """(6, 3) mm: the planned feet now, neutral frame (read-only; the plan itself is kept in `position_rows`)."""
        if self._positions is None:
            self._positions = np.array(self._rows, dtype=float)
            self._positions.flags.writeable = False
        return self._positions

    @positions.setter
    def positions(self, feet: ArrayLike) -> None:
        self._rows = [tuple(row) for row in np.array(feet, dtype=float).reshape(6, 3).tolist()]
        self._positions = None
        self._checked = None  # feet moved from outside: their speeds are checked again

    @property
    def target(self) -> Limited:
        """The command walked towards, as limited (`set_command`)."""
        return self._target

    @target.setter
    def target(self, limited: Limited) -> None:
        self._target = limited
        self._target_twist = limited.command.twist  # what the tick reads of it
        self._target_stop = limited.command.is_stop

    @property
    def position_rows(self) -> list[tuple[float, float, float]]:
        """`positions` as six (x, y, z) rows, mm (read-only)."""
        return self._rows

    @property
    def phase(self) -> float:
        """Position in the gait cycle as a fraction 0 ≤ phase < 1."""
        return self.tick / self.schedule.ticks_per_period

    @property
    def walking(self) -> bool:
        """Stepping with a non-zero target."""
        return self.active and not self._target_stop

    @property
    def stopping(self) -> bool:
        """Stepping out a stop: the target is zero but the feet are not all home yet."""
        return self.active and self._target_stop

    @property
    def switching(self) -> bool:
        """A gait switch is waiting for all feet to be down, or the new gait's first steps are under way."""
        return self._pending is not None or self._first_steps is not None

    def limits(self, command: Command, gait: Gait | None = None, pose: BodyPose | None = None) -> Limited:
        """`command` as `gait`'s limits (default: the current gait's) let it through, the body at `pose`
        (None = neutral); see `limit_command`."""
        ours = gait is None or gait == self.gait
        schedule = self.schedule if ours else GaitSchedule(gait, self.schedule.swing_ticks)
        return limit_command(
            command, self.start, self.origins, self.geometry, half_period=self.half_period,
            step_height=self.step_height, max_speed=self.max_speed, max_foot_speed=self.max_foot_speed,
            max_spin=self.max_spin, margin=self.workspace_margin, schedule=schedule,
            first_steps=self._first_steps if ours else None, pose=pose, reach=self._reach if ours else None,
        )

    def set_command(self, command: Command, pose: BodyPose | None = None) -> Limited:
        """Set the target command; returns it as limited (scale < 1 says it was scaled down).

        A `command.gait` not in `gaits` raises ValueError (nothing changes).
        `pose`: the body pose being executed over the planned feet (the pose
        limiter's output), for the workspace check of the stride; None = neutral.
        The limits are worked out again only when the command, the pose, the
        gait or a switch's state changed (a held stick and pose repeat).
        """
        if command.gait is not None:
            if command.gait != self.gait.name:
                wanted = self.gaits.get(command.gait)
                if wanted is None:
                    raise ValueError(f"unknown gait {command.gait!r}; known: {', '.join(self.gaits)}")
                if not self.active:
                    self._pending = None
                    self._use_gait(wanted)
                elif self._pending != wanted:
                    self._pending = wanted
            elif self._pending is not None:
                self._pending = None  # asked back for the gait it walks: no switch
        self._command = command
        key = (command, pose, self.gait, self._pending, self._first_steps is not None)
        cached = self._limit_cache
        if cached[0] == key:
            limited = cached[1]
        else:
            limited = self.limits(command, pose=pose)
            if self._pending is not None:  # settling into the switch: within both gaits' limits
                other = self.limits(command, self._pending, pose=pose)
                if other.scale < limited.scale:
                    limited = other
        # The key holds this call's objects: the next tick's equal ones are most often these very objects.
        self._limit_cache = (key, limited)
        if limited is not self._target:
            self.target = limited
        return limited

    def _use_gait(self, gait: Gait) -> None:
        self.gait = gait
        self.schedule = GaitSchedule(gait, self.schedule.swing_ticks)
        self._profile, self._steepest = self._swing_profile()
        self.tick = 0
        self._limit_cache = (None, None)
        self._arcs, self._checked = (None,), None  # another swing speed ratio; the stance changes

    def _swing_profile(self) -> tuple[tuple[tuple[float, float], ...], float]:
        """(per tick of a swing (0 … n − 1): the smoothstep blend from the lift-off point onto the touchdown point
        and the lift h·sin(π·t_s/(T/2)) mm, at the tick's end t_s = (p + 1)·Δt s; the blend's largest step from one
        tick to the next)."""
        half, profile = self.half_period, []
        for p in range(self.schedule.swing_ticks):
            t_s = (p + 1) * self.dt
            height = self.step_height * math.sin(math.pi * t_s / half) if 0.0 <= t_s <= half else 0.0
            profile.append((smoothstep(t_s / half), height))
        steepest = max((b - a for (a, _), (b, _) in pairwise(profile)), default=0.0)
        return tuple(profile), steepest

    def _executed_twist(self) -> Twist:
        target = self._target_twist
        if self.responsiveness == "period":
            if self.tick == 0:
                self._latched = target
            return self._latched
        if self.twist is target:  # walking at the target already
            return target
        # Move along the straight line to the target in (v, ω) space, as fast as both rate limits allow:
        # from rest or to a stop the radius v/ω stays the commanded one all the way.
        forward, yaw = self.twist
        dv = target[0] - forward
        dw = target[1] - yaw
        if dv == 0.0 and dw == 0.0:
            return target
        scale = 1.0
        if abs(dv) > 0.0:
            scale = min(scale, self.max_acceleration * self.dt / abs(dv))
        if abs(dw) > 0.0:
            scale = min(scale, self.max_yaw_acceleration * self.dt / abs(dw))
        if scale >= 1.0:
            return target
        return Twist(forward + scale * dv, yaw + scale * dw)

    def _within_foot_speed(self, twist: Twist, feet: Sequence[Sequence[float]], stance: Sequence[int]) -> Twist:
        """`twist` scaled down (radius kept) until no stance foot, where it stands, moves faster than max_foot_speed.

        `limit_command` bounds the speeds along the nominal strides; a foot that landed
        short (catching up on a changed command) may stand farther from the turning
        centre, and the stance feet all move with the body's one twist. feet: six (x, y, z) rows, mm;
        stance: the indices of the legs in stance.
        """
        forward, yaw = twist
        if forward == 0.0 and yaw == 0.0:
            return twist
        fastest = 0.0
        for i in stance:
            x, y, _ = feet[i]
            speed = math.hypot(yaw * y, forward + yaw * x)
            if not speed <= fastest:  # a NaN is kept
                fastest = speed
        if fastest <= self.max_foot_speed * (1.0 + 1e-9):
            return twist
        scale = self.max_foot_speed / fastest
        return Twist(forward * scale, yaw * scale)
    def _home_rows(self) -> list[list[float]]:
        """`start` as float rows, converted again only when `start` is another array."""
        if self._home_memo is None or self._home_memo[0] is not self.start:
            self._home_memo = (self.start, self.start.tolist())
            self._arcs = (None,)  # the swings aim anew
        return self._home_memo[1]

    def _at_home(self) -> bool:
        return all(_at(row, home) for row, home in zip(self._rows, self._home_rows(), strict=True))

    def _switch_gait(self) -> None:
        """All feet are down: the pending gait's cycle begins now."""
        gait, self._pending = self._pending, None
        self._use_gait(gait)
        n = self.schedule.swing_ticks
        progress = self.schedule.progress(0)
        self._held = [0 < p < n for p in progress]
        self._holding = True in self._held
        # Until its first swing of the new gait, each foot walks on from where it is.
        first = list(self.schedule.liftoff)
        self._first_steps = (np.array(self._rows, dtype=float), np.array(first, dtype=float) * self.dt)
        self._first_until = (max(first) + 1) % self.schedule.ticks_per_period
        self.set_command(self._command)

    def step(self) -> GaitStep:
        """Advance the plan by one Δt and return the tick's planned feet.

        Once a stop has brought the body to rest (target and executed twist zero), the steps that bring the
        feet home no longer keep the walking rhythm: the schedule runs up to `settle_pace` ticks per Δt (as many
        as keep the fastest homing foot within max_foot_speed), and a stretch of the cycle in which no foot
        has a step left to take passes in one Δt (docs/model.md, "Gaits": stopping).
        """
        step = self._advance()
        if not self._target_stop:  # walking: its rhythm
            self._pace = 0
            return step
        pace = self._settle_pace()
        if pace == 1:
            return step
        # Nothing moves at rest while no foot swings: that part of the cycle (feet already home, held) is skipped,
        # up to one cycle in a Δt.
        previous, swing, period_end = step.previous_rows, step.swing_list, step.period_end
        done, idle = 1, self.schedule.ticks_per_period
        while self.active and (done < pace or (idle > 0 and True not in swing)):
            step = self._advance()
            swing = [a or b for a, b in zip(swing, step.swing_list, strict=True)]
            period_end = period_end or step.period_end
            if done >= pace:
                idle -= 1
            done += 1
        return GaitStep.of_rows(step.position_rows, previous, swing, step.tick, period_end, step.twist, done)

    def _settle_pace(self) -> int:
        """Schedule ticks per Δt: 1 while walking; at rest after a stop, as many as the steps home allow."""
        # The thesis' tripod (START) keeps its rhythm: every foot is home only at a period end.
        resting = (self.active and self._target_stop and self.responsiveness == "tick"
                   and self.gait.anchor == Anchor.CENTRE
                   and self.twist == (0.0, 0.0) and self._pending is None and self._first_steps is None)
        if not resting:
            self._pace = 0
            return 1
        if not self._pace or not any(self._in_swing()):
            # A homing swing at rest follows the smoothstep from lift-off to home: its peak horizontal speed is
            # 1.5·d/(T/2) at the walking rhythm, so W times the rhythm stays within max_foot_speed while
            # 1.5·d·W/(T/2) ≤ max_foot_speed, d the farthest foot from home. W is chosen anew between swings
            # only: a swing keeps the pace it lifted off with.
            d = float(np.max(np.hypot(*(self.positions - self.start)[:, :2].T)))
            fits = self.max_foot_speed * self.half_period / (1.5 * d) if d > 0.0 else math.inf
            self._pace = int(max(1, min(self.settle_pace, fits)))  # int() floors: fits ≥ 0, and may be inf
        return self._pace

    def _advance(self) -> GaitStep:
        """One tick of the schedule as its step. The feet before it are the rows it replaces (`_rows` is never
        changed in place)."""
        previous = self._rows
        switched = False
        if not self.active:
            if self._target_stop:
                return GaitStep.of_rows(previous, previous, _ALL_DOWN, self.tick, False, self.twist)
            self.active = True
            self.tick = 0
            n = self.schedule.swing_ticks
            self._held = [0 < p < n for p in self.schedule.progress(0)]
            self._holding, self._checked = True in self._held, None
        elif self._pending is not None and not any(self._in_swing()):
            self._switch_gait()
            switched = True
        schedule = self.schedule
        tick = self.tick
        swing, groups, stance_legs, lifting, landing = schedule.legs_at[tick]
        held = self._held
        twist = self._target_twist
        if twist is not self.twist:  # not yet walking at the target (else the usual tick: nothing to ramp)
            twist = self._executed_twist()
        self.twist = twist
        if lifting:
            settling = self._pending is not None
            # A foot already home when a stop has come to rest has no step left to take. (The thesis' tripod steps
            # in place until its phase ends instead; a gait without an all-feet-down instant could never finish.)
            resting = (twist[0] == 0.0 and twist[1] == 0.0 and self._target_stop
                       and (self.gait.anchor == Anchor.CENTRE or not schedule.has_boundaries))
            homes = self._home_rows()
            for i in lifting:
                # A new swing starts, except while settling into a gait switch or for a resting foot at home.
                held[i] = settling or (resting and _at(previous[i], homes[i]))
            self._holding = True in held
        if landing:
            for i in landing:
                held[i] = False  # a stance begins: a leg held down through a swing takes part again
            self._holding, self._checked = True in held, None  # feet landed: their speeds are checked
        if self._holding:  # the legs held down through their swing stand
            n, progress = schedule.swing_ticks, schedule.progress_at[tick]
            swing = tuple(p < n and not h for p, h in zip(progress, held, strict=True))
            groups = _swing_groups(progress, swing, schedule.touchdown_fraction)
            stance_legs = tuple(i for i in range(6) if not swing[i])
        if twist is not self._checked:
            # The stance feet turn rigidly about the turning centre: while the twist holds and no foot lands, each
            # keeps the speed this check found (docs/model.md, "Limits").
            checked = self._within_foot_speed(twist, previous, stance_legs)
            self._checked = twist if checked is twist else None
            twist = self.twist = checked
        arcs = self._arcs
        held_twist = arcs[0] is twist or arcs[0] == twist  # the last tick's: the swings keep their aims
        if held_twist:
            _, c, s, ex, ey, cd, sd, exd, eyd = arcs
        else:  # the stance feet's arc over Δt, and the nominal swing point's at the swing's speed
            forward, yaw = twist
            ratio = schedule.swing_speed_ratio
            cd, sd, exd, eyd = arc_coefficients(forward, yaw, self.dt * ratio)
            if ratio == 1.0:  # a swing as fast as a stance (duty ½): the stance arc is the nominal swing arc backwards
                c, s, ex, ey = cd, -sd, exd, -eyd
            else:
                c, s, ex, ey = arc_coefficients(-forward, -yaw, self.dt)
            self._arcs = (twist, c, s, ex, ey, cd, sd, exd, eyd)

        # Six feet in plain floats (numpy's per-call overhead dominates here). The stance feet move on their arcs
        # about the turning centre at −v_i.
        positions = list(previous)
        for i in stance_legs:
            x, y, z = previous[i]
            positions[i] = (c * x - s * y + ex, s * x + c * y + ey, z)
        # Each swing foot follows its nominal point bent by the smoothstep blend onto the touchdown point, lifted by
        # h·sin(π·t_s/(T/2)). The nominal point starts at lift-off and advances along the field of the twist executed
        # this tick, scaled to the swing's speed (not the whole arc re-planned with today's twist, which would add
        # t_s·dv/dt to the foot speed while the twist ramps). The blend carries the foot by the swing's aim: from
        # where the nominal point would land if the twist held for the rest of the swing to the touchdown point.
        # The aim is worked out at lift-off and when the twist changes; while the twist holds, the nominal point
        # turns rigidly along its arc and would land at the same place, so the aim holds too.
        nominal, aims, profile = self._nominal, self._aims, self._profile
        for p, ahead, legs in groups:
            if p == 0:  # lift-off
                for i in legs:
                    nominal[i] = previous[i][:2]
            aimed = p == 0 or not held_twist
            if aimed:  # the arcs of the rest of the swing and of the touchdown point ahead of home
                forward, yaw = twist
                cr, sr, exr, eyr = arc_coefficients(forward, yaw, (self.half_period - (p + 1) * self.dt)
                                                    * schedule.swing_speed_ratio)
                ch, sh, exh, eyh = arc_coefficients(forward, yaw, self.half_period * ahead) if ahead else _NO_MOVE
                homes = self._home_rows()
            blend, height = profile[p]
            for i in legs:
                sx, sy = nominal[i]
                nx, ny = cd * sx - sd * sy + exd, sd * sx + cd * sy + eyd
                nominal[i] = (nx, ny)
                if aimed:
                    hx, hy, hz = homes[i]
                    lz = previous[i][2] if p == 0 else aims[i][2]
                    ax = ch * hx - sh * hy + exh - (cr * nx - sr * ny + exr)
                    ay = sh * hx + ch * hy + eyh - (sr * nx + cr * ny + eyr)
                    dz, free = hz - lz, False
                else:
                    ax, ay, lz, dz, free = aims[i]
                tx, ty = nx + blend * ax, ny + blend * ay
                # Catching up on a changed command (starting to walk: the twist ramps while the touchdown point
                # moves out) never makes the foot faster than max_foot_speed; a foot that cannot catch up lands
                # short, where it is, and its next swing corrects the rest. A foot free of the clamp cannot be
                # too fast while it follows its aim (docs/model.md, "Limits").
                if not free:
                    x, y, _ = previous[i]
                    moved, step_limit = math.hypot(tx - x, ty - y), self.max_foot_speed * self.dt
                    clamped = moved > step_limit
                    if clamped:
                        tx, ty = x + (tx - x) * step_limit / moved, y + (ty - y) * step_limit / moved
                    if aimed:  # free of the clamp while the aim holds if its bound says so (lifting off, twist held)
                        free = held_twist and not clamped and swing_step_bound(
                            math.hypot(nx - sx, ny - sy), math.hypot(ax, ay), self._steepest) <= step_limit * (1.0 - 1e-9)
                        aims[i] = (ax, ay, lz, dz, free)
                positions[i] = (tx, ty, lz + blend * dz + height)
        self._rows = positions
        self._positions = None

        self.tick = (tick + 1) % schedule.ticks_per_period
        period_end = self.tick == 0 or switched
        if self._first_steps is not None and self.tick == self._first_until:
            self._first_steps = None  # every leg has lifted off into the new gait: the gait's own limits again
            self.set_command(self._command)
        if (self._target_stop and twist == (0.0, 0.0) and self._at_home()
                and (self.schedule.boundary(self.tick) or not self.schedule.has_boundaries)):
            self.active = False
            self.tick = 0
            self.positions = self.start
            period_end = True  # walking ends like a period: the thesis' reset applies
            if self._pending is not None:
                gait, self._pending = self._pending, None
                self._use_gait(gait)
        return GaitStep.of_rows(self._rows, previous, swing, tick, period_end, twist)

    def _in_swing(self) -> list[bool]:
        """Per leg: lifted part-way through a swing at the start of the current tick."""
        n = self.schedule.swing_ticks
        return [0 < p < n and not held for p, held in zip(self.schedule.progress(self.tick), self._held, strict=True)]


def unwrap_coxa(q: NDArray, reference: NDArray) -> NDArray:
    """Joint angles (rad, (..., 3)) with each q1 moved by whole turns to within π of the reference's q1."""
    q = q.copy()
    q[..., 0] = wrap_angle(q[..., 0], reference[..., 0])
    return q


def _legs(rows: list[float]) -> Iterator[tuple[float, float, float]]:
    """Flat joint rows (q1, q2, q3 of each leg in turn) as one (q1, q2, q3) per leg."""
    it = iter(rows)
    return zip(it, it, it, strict=True)


_STILL = (0.0, 0.0, 0.0)
_HALF_TURN = TAU / 2
_JOINT_ROW = np.dtype((np.float64, (3,)))
"""One leg's (q1, q2, q3), rad: packed floats read as this are a (legs, 3) float array."""


class JointIntegrator:
    """Turns planned foot positions into joint angles (rad), all six legs at once.

    mode "jacobian" (the thesis; docs/model.md, "Joint integration, drift and the reset"): Δs = v_i·Δt (+ the lift increment),
    the rectangle method with v_i evaluated at the foot's current position;
    Δq = J⁻¹(q)·Δs,
    q += Δq; the feet are whatever forward kinematics makes of q, so the
    linearisation error accumulates over a period and is cleared by the reset
    to the planned (start) pose at each period end (`reset_each_period`).

    The thesis' reset is a jump. With `max_foot_speed` (mm/s; the robot passes
    [gait] max_foot_speed) no foot ever moves faster than that horizontally:
    the reset is applied as far as the limit allows in that tick and the rest
    is carried into the following ticks, and a Jacobian step whose
    linearisation error would make a foot too fast is held back the same way
    (docs/model.md, "Joint integration, drift and the reset"). Where nothing would exceed the limit the joints
    are exactly the thesis' (the reset at a period end included). Without it
    (the thesis' figures, `simulate_gait`) the reset jumps.

    mode "exact": q = leg_inverse(planned(t+Δt)) every tick; nothing
    accumulates and no reset is needed.

    `q` holds the (6, 3) joints (rad). The arrays `step` and `reset` make are read-only: the integrator keeps
    their values in plain floats for the next tick. Set the joints from outside by assigning an array to `q`.
    """

    FAST_HEADROOM = 0.03
    """A foot whose planned step is this far below max_foot_speed (and with nothing pending) skips the
    forward-kinematics check (the linearisation error, measured: ≤ 0.3 %; the field evaluated at a foot a few mm
    off its plan: ≤ 1 %)."""

    def __init__(self, mode: str, geometry: LegGeometry, origins: ArrayLike, dt: float, *,
                 reset_each_period: bool = True, leg_names: Sequence[str] | None = None,
                 max_foot_speed: float | None = None) -> None:
        if mode not in ("jacobian", "exact"):
            raise ValueError(f"integration mode must be 'jacobian' or 'exact', got {mode!r}")
        self.mode = mode
        self.geometry = geometry
        self.origins = np.asarray(origins, dtype=float)
        self.dt = dt
        self.reset_each_period = reset_each_period
        self.leg_names = list(leg_names) if leg_names is not None else None
        self.max_foot_speed = max_foot_speed
        self.q = np.zeros((6, 3))
        self._origin_rows = [(*o, 0.0)[:3] for o in self.origins.tolist()]
        self._links = (geometry.coxa, geometry.femur, geometry.tibia)
        self._fast = math.inf if max_foot_speed is None else (max_foot_speed * dt * (1.0 - self.FAST_HEADROOM)) ** 2
        """mm²: a planned horizontal step whose square is more than this is checked against max_foot_speed
        (FAST_HEADROOM)."""
        self._shape = (len(self._origin_rows), 3)
        self._pack = struct.Struct(f"{3 * len(self._origin_rows)}d").pack
        self._mine: NDArray | None = None
        """The joints array this integrator made last (read-only): `q` until someone assigns another."""
        self._rows: list[float] = []
        """`_mine` in plain floats, flat: q1, q2, q3 of each leg in turn (rad)."""
        self._terms: list | None = None
        """`leg_forward_terms_rows` of `_rows` once worked out: what the next tick's Jacobian step is made of."""
        self._feet: list | None = None
        """The body-frame feet (mm) of `_rows` once worked out."""
        self._pending: dict[int, tuple[float, float, float]] | None = None
        """mm, body frame: the part of the reset (and of held-back steps) still to apply, by leg."""
        self._settled: tuple[NDArray, Mapping[int, tuple[float, float, float]]] | None = None
        """(q, {leg: foot}) after the last step: the feet the speed limit placed (where forward kinematics of q
        puts them to rounding), while self.q is still that array."""

    # -- the joints in plain floats --------------------------------------------------------------------
    def _joints(self) -> list[float]:
        """The current joints (rad) flat: q1, q2, q3 of each leg in turn."""
        return self._rows if self.q is self._mine else self.q.ravel().tolist()

    def _set(self, rows: list[float], terms: list | None = None, feet: list | None = None) -> NDArray:
        """Make flat joint rows (rad) the joints (with their terms and feet when worked out): `q` becomes their
        read-only (6, 3) array."""
        self.q = self._mine = np.frombuffer(self._pack(*rows), _JOINT_ROW)
        self._rows, self._terms, self._feet = rows, terms, feet
        return self.q

    def _six(self, feet: NDArray) -> bool:
        """Whether the joints and these feet are one row per leg (the tick's case, run in plain floats)."""
        return feet.shape == self._shape and (self.q is self._mine or self.q.shape == self._shape)

    def _terms_now(self) -> list:
        """`leg_forward_terms_rows` of the current joints, worked out once for the joints set here."""
        if self.q is not self._mine:
            return leg_forward_terms_rows(self.q.tolist(), self.geometry)
        if self._terms is None:
            self._terms = leg_forward_terms_rows(_legs(self._rows), self.geometry)
        return self._terms

    def _feet_now(self) -> list:
        """The body-frame feet (mm) of the current joints, worked out once for the joints set here."""
        if self.q is not self._mine:
            return self._feet_of(self._terms_now(), self._origin_rows)
        if self._feet is None:
            self._feet = self._feet_of(self._terms_now(), self._origin_rows)
        return self._feet

    @staticmethod
    def _feet_of(terms: list, origins: list) -> list[tuple[float, float, float]]:
        """Body-frame feet (mm) from legs' `leg_forward_terms_rows` and their mounts: T_i + (ρ·c1, ρ·s1, −a)."""
        return [(c1 * rho + ox, s1 * rho + oy, oz - a)
                for (c1, s1, _, _, _, rho, a, _), (ox, oy, oz) in zip(terms, origins, strict=True)]

    def _inverse_rows(self, feet: Sequence, joints: list[float]) -> list[float]:
        """Flat joint rows (rad) for rows of body-frame feet (mm), each q1 moved by whole turns to within π of
        the q1 of the flat rows `joints`. UnreachableError names the leg whose foot is out of reach."""
        legs = leg_inverse_rows([(x - ox, y - oy, z) for (x, y, z), (ox, oy, _) in zip(feet, self._origin_rows,
                                                                                     strict=True)],
                                self.geometry, names=self.leg_names)
        rows: list[float] = []
        for (q1, q2, q3), reference in zip(legs, joints[::3], strict=True):
            rows += (reference + (q1 - reference + _HALF_TURN) % TAU - _HALF_TURN, q2, q3)  # wrap_angle, written out
        return rows

    # -- the public side -------------------------------------------------------------------------------
    def inverse(self, feet_body: ArrayLike) -> NDArray:
        """Joint angles for body-frame feet (mm), q1 kept continuous with the current angles.

        UnreachableError names the leg whose foot is out of reach.
        """
        feet = np.asarray(feet_body, dtype=float)
        if self._six(feet):  # the tick's case, in plain floats
            return np.array(self._inverse_rows(feet.tolist(), self._joints())).reshape(-1, 3)
        q = leg_inverse(body_to_leg(feet, self.origins), self.geometry, names=self.leg_names)
        return unwrap_coxa(q, self.q)

    def reset(self, feet_body: ArrayLike) -> NDArray:
        """Set the joints to the inverse kinematics of these feet (the thesis' reset)."""
        feet = np.asarray(feet_body, dtype=float)
        if self._six(feet):
            return self._set(self._inverse_rows(feet.tolist(), self._joints()))
        self.q = self.inverse(feet)
        return self.q

    def feet_for(self, q: NDArray) -> NDArray:
        """(6, 3) feet in the body frame (mm) of six legs' joints `q` (rad), by the forward kinematics of `feet`;
        reads nothing that a step changes (a report works it out on another thread)."""
        return np.array(self._feet_of(leg_forward_terms_rows(q.tolist(), self.geometry), self._origin_rows))

    @property
    def feet(self) -> NDArray:
        """(6, 3) feet in the body frame (mm) by forward kinematics of the current joints."""
        if self.q is self._mine or self.q.shape == self._shape:
            return np.array(self._feet_now())
        return leg_to_body(leg_forward(self.q, self.geometry), self.origins)

    def step(self, step: GaitStep) -> NDArray:
        """Joint angles after one planner tick.

        UnreachableError / SingularPoseError name the leg whose foot or joints the tick could not handle.
        """
        positions = step.position_rows
        if len(positions) != len(self._origin_rows) or not (self.q is self._mine or self.q.shape == self._shape):
            if self.mode == "exact":
                return self.reset(step.positions)
            q = self._jacobian_step_arrays(step)
            self.q = self.inverse(step.positions) if step.period_end and self.reset_each_period else q
            return self.q
        if self.mode == "exact":
            return self._set(self._inverse_rows(positions, self._joints()))
        joints, terms, near = self._jacobian_rows(step, positions, step.previous_rows)
        if self.max_foot_speed is not None:
            return self._within_foot_speed(joints, terms, step, positions, near)
        if step.period_end and self.reset_each_period:
            return self._set(self._inverse_rows(positions, self._joints() if joints is None else joints))
        return self.q if joints is None else self._set(joints, terms)

    # -- the thesis' Jacobian step ---------------------------------------------------------------------
    def _jacobian_rows(self, step: GaitStep, positions: Sequence,
                       previous: Sequence) -> tuple[list[float] | None, list | None, list[int]]:
        """q + J⁻¹(q)·Δs for the six legs in plain floats (`_jacobian_step_arrays` in numpy): (the new joints as
        flat rows, rad, and their `leg_forward_terms_rows` — both None where no foot moves —; the legs whose
        planned horizontal move comes within FAST_HEADROOM of max_foot_speed). One pass over the legs: J⁻¹ applied
        factored from the terms of the joints, and the terms of the new joints worked out for the next tick
        (docs/model.md, "The Jacobian"). A leg whose foot does not move keeps its joints and terms.

        SingularPoseError names the first leg too near a singularity (as `leg_jacobian_solve_rows` does).
        """
        l1, l2, l3 = self._links
        l23, tolerance, cos, sin = l2 * l3, SINGULARITY_TOLERANCE, math.cos, math.sin
        if self.q is self._mine and self._terms is not None:  # the usual tick: the last step's joints
            joints, terms = self._rows, self._terms
        else:
            joints, terms = self._joints(), self._terms_now()
        fast = self._fast
        forward, yaw = step.twist
        field = forward != 0.0 or yaw != 0.0
        if field:  # per leg kind: the arc's (c, s, ex, ey) over Δt and σ·ω·Δt, σ·v·Δt (σ = +1 swing, −1 stance)
            dt, origins, swing = self.dt, self._origin_rows, step.swing_list
            ahead = (*arc_coefficients(forward, yaw, dt), yaw * dt, forward * dt)
            back = (*arc_coefficients(-forward, -yaw, dt), -yaw * dt, -forward * dt)
        rows: list[float] = []
        new: list[tuple] = []
        near: list[int] = []
        kept, moved, singular = 0, False, False
        it = iter(joints)
        for leg, (q1, q2, q3, (x, y, z), (px, py, pz), (c1, s1, c23, s23, s3, rho, a, b)) in enumerate(
                zip(it, it, it, positions, previous, terms, strict=True)):
            dx, dy, dz = x - px, y - py, z - pz
            if not dx * dx + dy * dy <= fast:  # (NaN too)
                near.append(leg)
            if field:
                # The rectangle method of the thesis: the plan's step less the field's own chord, plus the field
                # σ·u·Δt at the foot's current position f (forward kinematics: T + (ρ·c1, ρ·s1)); what the plan
                # adds beyond the field (the lift, the tick-mode landing blend) is kept as planned.
                c, s, ex, ey, w, v = ahead if swing[leg] else back
                ox, oy, _ = origins[leg]
                dx = x - (c * px - s * py + ex) - w * (s1 * rho + oy)
                dy = y - (s * px + c * py + ey) + v + w * (c1 * rho + ox)
            if ((s3 >= tolerance and rho >= tolerance) or (abs(s3) >= tolerance and abs(rho) >= tolerance)) and (
                    dx or dy or dz):  # away from a singularity, and the foot moves (NaN counts as a move)
                along = c1 * dx + s1 * dy  # the foot's step along the leg, mm
                q1 += (c1 * dy - s1 * dx) / rho
                q2 += (c23 * along - s23 * dz) / (l2 * s3)
                q3 += (a * dz - b * along) / (l23 * s3)
                q23 = q2 + q3  # the new joints' terms, as leg_forward_terms_rows works them out
                c23, s23 = cos(q23), sin(q23)
                b = l2 * cos(q2) + l3 * c23
                rows += (q1, q2, q3)
                new.append((cos(q1), sin(q1), c23, s23, sin(q3), l1 + b, l2 * sin(q2) + l3 * s23, b))
                continue
            rows += (q1, q2, q3)  # the foot stays: its joints and terms too
            new.append(terms[leg])
            kept += 1
            if not (abs(s3) >= tolerance and abs(rho) >= tolerance):  # (NaN joints too)
                singular = True
                moved = moved or bool(dx or dy or dz)
        moved = moved or kept < len(new)
        if singular and moved:  # the solve's own error, naming the first leg at a singularity
            leg_jacobian_solve_rows(list(_legs(joints)), [_STILL] * len(terms), self.geometry, names=self.leg_names)
        if not moved:
            return None, None, near
        return rows, new, near

    def _within_foot_speed(self, joints: list[float] | None, terms: list | None, step: GaitStep,
                           positions: Sequence, near: list[int]) -> NDArray:
        """The Jacobian step's `joints` with their `terms` (None: the joints as they are) and the period-end reset,
        neither moving a foot faster than max_foot_speed (`near`: the legs whose plan comes within FAST_HEADROOM
        of it).

        Each foot aims at where the step puts it plus what is pending (at a period
        end: the planned position, the thesis' reset); its horizontal move this tick
        is cut to max_foot_speed·Δt and the remainder stays pending. Vertical
        corrections are applied at once, as the thesis' reset does.
        """
        settled = self._settled
        ours = settled is not None and settled[0] is self.q
        pending = self._pending if ours else None  # (joints set from outside: a stand-up, a re-seed: none carries)
        if step.period_end and self.reset_each_period:
            checked: Sequence[int] = range(len(self._origin_rows))
        else:
            # Only the linearisation could make a foot with nothing pending too fast: the Jacobian step moves it by
            # its planned displacement within a few per cent, so a plan with FAST_HEADROOM to spare needs no check.
            checked = near if pending is None else sorted({*near, *pending})
            if not checked:
                q = self.q if joints is None else self._set(joints, terms)
                self._settled, self._pending = (q, {}), None
                return q
            positions = None
        before = settled[1] if ours else {}
        unchanged = joints is None
        start_terms = self._terms_now()  # of the joints at the tick's start
        if unchanged:
            joints, terms = self._joints(), start_terms
        origins = self._origin_rows
        limit = self.max_foot_speed * self.dt * (1.0 + 1e-9)
        hypot = math.hypot
        placed: dict[int, tuple[float, float, float]] = {}
        left: dict[int, tuple[float, float, float]] = {}
        for i in checked:
            ox, oy, oz = origins[i]
            c1, s1, _, _, _, rho, a, _ = terms[i]
            nx, ny, nz = c1 * rho + ox, s1 * rho + oy, oz - a  # where the Jacobian step puts the foot
            aimed = True  # elsewhere than that
            if positions is not None:
                tx, ty, tz = positions[i]
            elif pending is not None and i in pending:
                px, py, pz = pending[i]
                tx, ty, tz = nx + px, ny + py, nz + pz
            else:
                tx, ty, tz, aimed = nx, ny, nz, False
            if i in before:  # where the limit placed the foot
                fx, fy, _ = before[i]
            else:  # where the joints at the tick's start put it
                c1, s1, _, _, _, rho, _, _ = start_terms[i]
                fx, fy = c1 * rho + ox, s1 * rho + oy
            dx, dy = tx - fx, ty - fy
            distance = hypot(dx, dy)
            if distance > limit:
                ax, ay = fx + dx * limit / distance, fy + dy * limit / distance
                placed[i] = (ax, ay, tz)
                if tx != ax or ty != ay:
                    left[i] = (tx - ax, ty - ay, 0.0)
            elif aimed and (tx != nx or ty != ny or tz != nz):
                placed[i] = (tx, ty, tz)
        self._pending = left or None
        if not placed:
            q = self.q if unchanged else self._set(joints, terms)
            self._settled = (q, placed)
            return q
        # The placed feet's joints by inverse kinematics, q1 kept continuous with the Jacobian step's.
        names = self.leg_names
        solved = leg_inverse_rows([(x - origins[i][0], y - origins[i][1], z) for i, (x, y, z) in placed.items()],
                                  self.geometry,
                                  names=[names[i] if names is not None else f"target [{i}]" for i in placed])
        if unchanged:  # the lists are the joints' own: change copies
            joints, terms = list(joints), list(terms)
        for i, (q1, q2, q3) in zip(placed, solved, strict=True):
            reference = joints[3 * i]
            joints[3 * i:3 * i + 3] = reference + (q1 - reference + _HALF_TURN) % TAU - _HALF_TURN, q2, q3  # wrap_angle
        for i, leg_terms in zip(placed, leg_forward_terms_rows([joints[3 * i:3 * i + 3] for i in placed],
                                                                self.geometry), strict=True):
            terms[i] = leg_terms
        q = self._set(joints, terms)
        self._settled = (q, placed)
        return q

    def _jacobian_step_arrays(self, step: GaitStep) -> NDArray:
        """The thesis' Jacobian increment, q + J⁻¹(q)·Δs, for any number of legs (numpy)."""
        delta = step.positions - step.previous
        if step.twist != (0.0, 0.0):
            # The rectangle method of the thesis: the field part of Δs is v_i·Δt with v_i evaluated at the
            # foot's current (forward-kinematics) position. What the plan adds beyond the field's own
            # motion (the lift, the tick-mode landing blend) is kept as planned.
            sign = np.where(step.swing, 1.0, -1.0)[:, None]
            twist = np.array(step.twist)
            chord = np.where(sign > 0, arc_displacement(step.previous, twist, self.dt),
                             arc_displacement(step.previous, -twist, self.dt)) - step.previous
            feet = leg_to_body(leg_forward(self.q, self.geometry), self.origins)
            delta = delta - chord + sign * foot_velocities(feet, step.twist) * self.dt
        if not np.any(delta):
            return self.q
        jinv = leg_jacobian_inverse(self.q, self.geometry, names=self.leg_names)
        return self.q + np.einsum("nij,nj->ni", jinv, delta)


def simulate_gait(config, command: Command, *, periods: float = 1.0, mode: str | None = None,
                  reset_each_period: bool = True, responsiveness: str = "period", dt: float | None = None,
                  start_ticks: int = 0) -> dict[str, NDArray]:
    """Run planner and integrator open loop (kinematics only) for a number of gait periods.

    Returns arrays over ticks: "t" (s), "planned" and "actual" feet (n, 6, 3)
    mm in the body frame, "q" (n, 6, 3) rad, "swing" (n, 6). Index 0 is the
    start pose. For the thesis' figures and for measuring integration drift.
    """
    if dt is not None:
        config = config.replace(timing=TimingConfig(dt=dt, gait_period=config.timing.gait_period,
                                                    responsiveness=responsiveness,
                                                    integration=config.timing.integration))
    planner = GaitPlanner.from_config(config, responsiveness=responsiveness)
    # Long runs without the reset need the command held: no limiting by the current stride.
    planner.set_command(command)
    integrator = JointIntegrator(mode or config.timing.integration, config.geometry, config.origins,
                                 planner.dt, reset_each_period=reset_each_period, leg_names=[leg.name for leg in config.legs])
    integrator.reset(planner.positions)
    ticks = round(periods * planner.schedule.ticks_per_period) + start_ticks
    t = [0.0]
    planned = [planner.positions.copy()]
    actual = [integrator.feet]
    qs = [integrator.q.copy()]
    swings = [np.zeros(6, dtype=bool)]
    for k in range(ticks):
        step = planner.step()
        integrator.step(step)
        t.append((k + 1) * planner.dt)
        planned.append(step.positions)
        actual.append(integrator.feet)
        qs.append(integrator.q.copy())
        swings.append(step.swing)
    return {"t": np.array(t), "planned": np.array(planned), "actual": np.array(actual), "q": np.array(qs),
            "swing": np.array(swings)}
