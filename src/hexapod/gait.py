"""Tripod gait planning: commands, foot velocities, the schedule and the per-tick update.

The model: docs/model.md, "Commands and the velocity field" to "Joint integration, drift and the reset".

Units: mm, s, mm/s, rad/s. Body frame: x right, y forward, z up. Positive
radius turns left (the arc centre is at (−R, 0) in the body frame).

The pieces, each usable alone:

- `Command` — what the operator wants: body-centre speed and arc radius, or a
  spin in place; `Twist` is the same as (forward speed, yaw rate).
- `foot_velocities` — the protraction (swing) velocity field u (docs/model.md, "Commands and the velocity field").
- `arc_displacement` — the exact motion of points under a constant twist.
- `Odometry` — the body's pose by dead reckoning of the executed twist (REP 103 odom frame).
- `TripodSchedule` — which legs swing at which tick.
- `limit_command` — scales a command down so no foot is too fast and no stride
  leaves the workspace.
- `GaitPlanner` — the planned foot positions tick by tick, with the command
  read once a period (the thesis) or every tick with rate limits.
- `JointIntegrator` — planned feet → joint angles, by the thesis' Jacobian
  increments (`"jacobian"`) or by inverse kinematics (`"exact"`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.config import TimingConfig
from hexapod.kinematics import (
    LegGeometry,
    body_to_leg,
    in_workspace,
    leg_forward,
    leg_forward_rows,
    leg_inverse,
    leg_inverse_rows,
    leg_jacobian_inverse,
    leg_jacobian_solve_rows,
    leg_to_body,
)
from hexapod.model.numeric import smoothstep, wrap_angle

__all__ = [
    "GROUP_A",
    "GROUP_B",
    "STRAIGHT_RADIUS",
    "Command",
    "GaitPlanner",
    "GaitStep",
    "JointIntegrator",
    "Limited",
    "Odometry",
    "TripodSchedule",
    "Twist",
    "arc_displacement",
    "foot_velocities",
    "limit_command",
    "simulate_gait",
    "swing_height",
    "unwrap_coxa",
]

STRAIGHT_RADIUS = 1e9
"""mm; the thesis' stand-in for an infinite radius. |radius| ≥ this means straight."""

GROUP_A = (0, 2, 4)
"""Legs 1, 3, 5 (indices 0, 2, 4): swing in the first phase of every period."""
GROUP_B = (1, 3, 5)
"""Legs 2, 4, 6: swing in the second phase."""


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
    """

    speed: float = 0.0
    radius: float = math.inf
    turn_rate: float | None = None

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

    @classmethod
    def spin(cls, rate: float) -> Command:
        """Turn in place at `rate` rad/s (positive = counter-clockwise, seen from above)."""
        return cls(speed=0.0, radius=0.0, turn_rate=float(rate))

    @classmethod
    def stop(cls) -> Command:
        """Stand still."""
        return cls()

    @classmethod
    def from_twist(cls, twist: Twist) -> Command:
        """The command with this (forward speed mm/s, yaw rate rad/s)."""
        forward, yaw = float(twist[0]), float(twist[1])
        if yaw == 0.0:
            return cls(speed=forward)
        if forward == 0.0:
            return cls.spin(yaw)
        return cls(speed=forward, radius=forward / yaw)

    @property
    def twist(self) -> Twist:
        """(forward speed mm/s, yaw rate rad/s): ω = v / R (docs/model.md, "Commands and the velocity field")."""
        if self.turn_rate is not None:
            return Twist(0.0, self.turn_rate)
        if math.isinf(self.radius) or abs(self.radius) >= STRAIGHT_RADIUS or self.speed == 0.0:
            yaw = 0.0 if self.speed == 0.0 else self.speed / self.radius
            return Twist(self.speed, yaw if math.isfinite(yaw) else 0.0)
        return Twist(self.speed, self.speed / self.radius)

    @property
    def is_stop(self) -> bool:
        forward, yaw = self.twist
        return forward == 0.0 and yaw == 0.0

    def describe(self) -> str:
        """Short human-readable form, e.g. '80 mm/s R=+500 mm', 'spin +0.50 rad/s', 'stop'."""
        if self.turn_rate is not None:
            return f"spin {self.turn_rate:+.2f} rad/s"
        if self.is_stop:
            return "stop"
        if math.isinf(self.radius) or abs(self.radius) >= STRAIGHT_RADIUS:
            return f"{self.speed:+.0f} mm/s straight"
        return f"{self.speed:+.0f} mm/s R={self.radius:+.0f} mm"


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


def _arc_coefficients(forward: float, yaw: float, t: float) -> tuple[float, float, float, float]:
    """(c, s, ex, ey) with which `arc_displacement` moves a point by (x, y) → (c·x − s·y + ex, s·x + c·y + ey).

    The same formulas in plain floats, for the per-tick planner (numpy's
    per-call overhead dominates on three or six points).
    """
    theta = yaw * t
    if abs(theta) < 1e-4:
        t2 = theta * theta
        sinc, cosc = 1.0 - t2 / 6.0, theta / 2.0 - theta * t2 / 24.0
    else:
        sinc, cosc = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta
    return math.cos(theta), math.sin(theta), -(forward * t * cosc), forward * t * sinc


class Odometry(NamedTuple):
    """The body's pose in the odom frame by dead reckoning: ROS REP 103, x forward and y left of the start pose.

    x, y: mm; heading: rad, counter-clockwise from the start heading and not
    wrapped (full turns add up, so a plot of it never jumps).
    """

    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0

    def advance(self, twist: Twist | Sequence[float], t: float) -> Odometry:
        """The pose after holding `twist` (forward mm/s, yaw rate rad/s) for t s: exactly along its arc."""
        forward, yaw = float(twist[0]), float(twist[1])
        _, _, ex, ey = _arc_coefficients(forward, yaw, t)
        ahead, left = ey, -ex  # the body frame's (x right, y forward) displacement, seen as REP 103's (x, y)
        c, s = math.cos(self.heading), math.sin(self.heading)
        return Odometry(self.x + c * ahead - s * left, self.y + s * ahead + c * left, self.heading + yaw * t)


@dataclass(frozen=True)
class TripodSchedule:
    """The tripod schedule: group A (legs 1, 3, 5) swings in phase 0, group B (2, 4, 6) in phase 1.

    A period has 2·ticks_per_phase ticks; tick k ∈ [0, 2n) is in phase k // n.
    """

    ticks_per_phase: int

    @property
    def ticks_per_period(self) -> int:
        return 2 * self.ticks_per_phase

    def phase(self, tick: int) -> int:
        """0 or 1: which half of the period tick `tick` (0-based, modulo the period) lies in."""
        return (tick % self.ticks_per_period) // self.ticks_per_phase

    def swing_mask(self, tick: int) -> NDArray:
        """(6,) bool: the legs in swing (protraction) during tick `tick`."""
        mask = np.zeros(6, dtype=bool)
        mask[list(GROUP_A if self.phase(tick) == 0 else GROUP_B)] = True
        return mask

    def stance_mask(self, tick: int) -> NDArray:
        return ~self.swing_mask(tick)


class Limited(NamedTuple):
    """A command after `limit_command`: what will be executed, the factor applied (≤ 1), and why."""

    command: Command
    scale: float
    reasons: tuple[str, ...]

    @property
    def limited(self) -> bool:
        return self.scale < 1.0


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
) -> Limited:
    """Scale `command` (speed and yaw rate together, so the radius is kept) until it is feasible.

    Feasible: |v| ≤ max_speed (mm/s), |ω| ≤ max_spin (rad/s), no foot faster
    than max_foot_speed (mm/s) anywhere along its stride, and every foot's stance
    and swing path over a phase of `half_period` s stays `margin` mm inside the
    leg's workspace (docs/model.md, "Limits": near small radii the thesis' strides leave it).
    """
    forward, yaw = command.twist
    if forward == 0.0 and yaw == 0.0:
        return Limited(command, 1.0, ())
    start = np.asarray(start, dtype=float)
    scale = 1.0
    reasons: list[str] = []
    if abs(forward) > max_speed:
        scale = min(scale, max_speed / abs(forward))
        reasons.append(f"speed {forward:.0f} mm/s > max_speed {max_speed:.0f}")
    if abs(yaw) > max_spin:
        scale = min(scale, max_spin / abs(yaw))
        reasons.append(f"yaw rate {yaw:.2f} rad/s > max_spin {max_spin:.2f}")

    fractions = np.array([0.5, 1.0])

    def stride_points(s: float) -> NDArray:
        tw = (forward * s, yaw * s)
        ahead = arc_displacement(start[None], tw, (fractions * half_period)[:, None])
        behind = arc_displacement(start[None], (-tw[0], -tw[1]), (fractions * half_period)[:, None])
        lifted = arc_displacement(start, tw, 0.5 * half_period)
        lifted[:, 2] += step_height
        lifted_back = arc_displacement(start, (-tw[0], -tw[1]), 0.5 * half_period)
        lifted_back[:, 2] += step_height
        return np.concatenate((ahead, behind, lifted[None], lifted_back[None]))

    points = stride_points(scale)
    fastest = float(np.max(np.linalg.norm(foot_velocities(points, (forward * scale, yaw * scale)), axis=-1)))
    if fastest > max_foot_speed:
        scale *= max_foot_speed / fastest
        reasons.append(f"fastest foot {fastest:.0f} mm/s > max_foot_speed {max_foot_speed:.0f}")

    def feasible(s: float) -> bool:
        return bool(np.all(in_workspace(body_to_leg(stride_points(s), origins), geometry, margin)))

    if not feasible(scale):
        lo, hi = 0.0, scale
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
        scale = lo
        reasons.append("stride would leave the workspace")
    if scale >= 1.0:
        return Limited(command, 1.0, ())
    return Limited(Command.from_twist(Twist(forward * scale, yaw * scale)), scale, tuple(reasons))


class GaitStep(NamedTuple):
    """One planner tick.

    positions: (6, 3) planned feet at the end of the tick, body frame, mm.
    previous: (6, 3) planned feet at its start.
    swing: (6,) bool, the legs in swing during the tick.
    tick: index of the tick in its period (0 … 2n−1).
    period_end: whether this tick completed a gait period (or ended the walk, at a phase boundary).
    twist: the (rate-limited) twist the tick executed.
    """

    positions: NDArray
    previous: NDArray
    swing: NDArray
    tick: int
    period_end: bool
    twist: Twist


@dataclass
class GaitPlanner:
    """Planned foot positions of the tripod gait, one Δt at a time.

    Constant command: exactly the thesis' trajectory — stance feet move along
    their arcs about the turning centre at −v_i, swing feet along theirs at
    +v_i with the lift h·sin(π·t_s/(T/2)); group A (legs 1, 3, 5) oscillates
    between its start position and one half-period's arc ahead of it, group B
    between one half-period behind and its start, so every foot is back at its
    start at the end of each period (docs/model.md, "The tripod gait").

    responsiveness "period": the command is latched at the start of a period
    (the thesis). "tick": it is read every tick; the executed twist follows it
    within the acceleration limits, stance feet keep moving as one rigid body
    (they stay on the ground), and swing feet bend their path smoothly
    (smoothstep blend) to land at the footholds of the current command, never
    faster than max_foot_speed.

    From standing still, walking starts at the beginning of a period. A stop
    command is walked out: the twist ramps down and the feet keep stepping until
    every foot is back at its start, then the planner idles.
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
    positions: NDArray = field(init=False)
    tick: int = field(init=False, default=0)
    twist: Twist = field(init=False, default=Twist(0.0, 0.0))
    target: Limited = field(init=False)
    active: bool = field(init=False, default=False)
    _liftoff: NDArray = field(init=False)
    _nominal: list = field(init=False)
    _latched: Twist = field(init=False, default=Twist(0.0, 0.0))
    _limit_cache: tuple[Command, Limited] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.start = np.array(self.start, dtype=float)
        self.origins = np.array(self.origins, dtype=float)
        if self.responsiveness not in ("tick", "period"):
            raise ValueError(f"responsiveness must be 'tick' or 'period', got {self.responsiveness!r}")
        ticks = self.half_period / self.dt
        if abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks) or round(ticks) < 2:
            raise ValueError(f"dt = {self.dt} s must divide the phase T/2 = {self.half_period} s into ≥ 2 whole ticks")
        self.schedule = TripodSchedule(round(ticks))
        self.target = Limited(Command.stop(), 1.0, ())
        self.reset()

    @classmethod
    def from_config(cls, config, *, responsiveness: str | None = None) -> GaitPlanner:
        """A planner for a `RobotConfig` (see config.py)."""
        g = config.gait
        return cls(
            start=config.start_positions, origins=config.origins, geometry=config.geometry,
            dt=config.timing.dt, half_period=config.timing.gait_period / 2, step_height=g.step_height,
            responsiveness=responsiveness or config.timing.responsiveness, max_speed=g.max_speed,
            max_foot_speed=g.max_foot_speed, max_spin=g.max_spin, max_acceleration=g.max_acceleration,
            max_yaw_acceleration=g.max_yaw_acceleration, workspace_margin=g.workspace_margin,
        )

    def reset(self) -> None:
        """All feet at their start positions, standing still, at the start of a period."""
        self.positions = self.start.copy()
        self._liftoff = self.start.copy()
        self._nominal = self.start[:, :2].tolist()
        self.tick = 0
        self.twist = Twist(0.0, 0.0)
        self._latched = Twist(0.0, 0.0)
        self.active = False

    @property
    def phase(self) -> float:
        """Position in the gait period as a fraction 0 ≤ phase < 1."""
        return self.tick / self.schedule.ticks_per_period

    @property
    def walking(self) -> bool:
        """Stepping with a non-zero target."""
        return self.active and not self.target.command.is_stop

    @property
    def stopping(self) -> bool:
        """Stepping out a stop: the target is zero but the feet are not all home yet."""
        return self.active and self.target.command.is_stop

    def set_command(self, command: Command) -> Limited:
        """Set the target command; returns it as limited (scale < 1 says it was scaled down)."""
        if self._limit_cache is not None and self._limit_cache[0] == command:
            self.target = self._limit_cache[1]
            return self.target
        limited = limit_command(
            command, self.start, self.origins, self.geometry, half_period=self.half_period,
            step_height=self.step_height, max_speed=self.max_speed, max_foot_speed=self.max_foot_speed,
            max_spin=self.max_spin, margin=self.workspace_margin,
        )
        self._limit_cache = (command, limited)
        self.target = limited
        return limited

    def _executed_twist(self) -> Twist:
        target = self.target.command.twist
        if self.responsiveness == "period":
            if self.tick == 0:
                self._latched = Twist(*target)
            return self._latched
        # Move along the straight line to the target in (v, ω) space, as fast as both rate limits allow:
        # from rest or to a stop the radius v/ω stays the commanded one all the way.
        dv = target[0] - self.twist.forward
        dw = target[1] - self.twist.yaw_rate
        scale = 1.0
        if abs(dv) > 0.0:
            scale = min(scale, self.max_acceleration * self.dt / abs(dv))
        if abs(dw) > 0.0:
            scale = min(scale, self.max_yaw_acceleration * self.dt / abs(dw))
        if scale >= 1.0:
            return Twist(*target)
        return Twist(self.twist.forward + scale * dv, self.twist.yaw_rate + scale * dw)

    def _at_home(self) -> bool:
        return bool(np.max(np.abs(self.positions - self.start)) < 1e-6)

    def step(self) -> GaitStep:
        """Advance the plan by one Δt and return the tick's planned feet."""
        previous = self.positions.copy()
        if not self.active:
            if self.target.command.is_stop:
                return GaitStep(previous, previous, np.zeros(6, dtype=bool), self.tick, False, self.twist)
            self.active = True
            self.tick = 0
        n = self.schedule.ticks_per_phase
        tick = self.tick
        twist = self._executed_twist()
        self.twist = twist
        swing = self.schedule.swing_mask(tick)
        in_phase = tick % n
        if in_phase == 0:
            self._liftoff[swing] = self.positions[swing]
            for i in np.flatnonzero(swing):
                self._nominal[i] = self.positions[i, :2].tolist()
        # Six feet in plain floats (numpy's per-call overhead dominates here): the stance feet follow their
        # arcs at −v_i; each swing foot follows its arc from lift-off, bent by the smoothstep blend onto the
        # touchdown point, lifted by h·sin(π·t_s/(T/2)).
        first = self.schedule.phase(tick) == 0
        forward, yaw = float(twist[0]), float(twist[1])
        positions = previous.tolist()
        c, s, ex, ey = _arc_coefficients(-forward, -yaw, self.dt)
        for i in (GROUP_B if first else GROUP_A):
            x, y, z = positions[i]
            positions[i] = [c * x - s * y + ex, s * x + c * y + ey, z]

        t_s = (in_phase + 1) * self.dt
        half = self.half_period
        blend = smoothstep(t_s / half)
        height = self.step_height * math.sin(math.pi * min(max(t_s, 0.0), half) / half) if 0.0 <= t_s <= half else 0.0
        # The nominal swing point advances along the field of the twist executed this tick (not the whole
        # arc re-planned with today's twist, which would add t_s·dv/dt to the foot speed while the twist
        # ramps); the blend bends it onto the touchdown point, correcting where it would land if the
        # twist held for the rest of the swing.
        step_limit = self.max_foot_speed * self.dt
        cd, sd, exd, eyd = _arc_coefficients(forward, yaw, self.dt)
        cr, sr, exr, eyr = _arc_coefficients(forward, yaw, half - t_s)
        ch, sh, exh, eyh = _arc_coefficients(forward, yaw, half)
        lifts, homes = self._liftoff.tolist(), self.start.tolist()
        for i in (GROUP_A if first else GROUP_B):
            nx, ny = self._nominal[i]
            nx, ny = cd * nx - sd * ny + exd, sd * nx + cd * ny + eyd
            self._nominal[i] = [nx, ny]
            lz = lifts[i][2]
            hx, hy, hz = homes[i]
            if first:  # touchdown one half-period's arc ahead of home
                hx, hy = ch * hx - sh * hy + exh, sh * hx + ch * hy + eyh
            x = nx + blend * (hx - (cr * nx - sr * ny + exr))
            y = ny + blend * (hy - (sr * nx + cr * ny + eyr))
            # Catching up on a changed command (starting to walk: the twist ramps while the touchdown point
            # moves out) never makes the foot faster than max_foot_speed; a foot that cannot catch up lands
            # short, where it is, and its next swing corrects the rest.
            px, py = positions[i][0], positions[i][1]
            moved = math.hypot(x - px, y - py)
            if moved > step_limit:
                x, y = px + (x - px) * step_limit / moved, py + (y - py) * step_limit / moved
            positions[i] = [x, y, lz + blend * (hz - lz) + height]
        self.positions[:] = positions

        self.tick = (tick + 1) % self.schedule.ticks_per_period
        period_end = self.tick == 0
        if self.tick % n == 0 and self.target.command.is_stop and twist == (0.0, 0.0) and self._at_home():
            self.active = False
            self.tick = 0
            self.positions = self.start.copy()
            period_end = True  # walking ends like a period: the thesis' reset applies
        return GaitStep(self.positions.copy(), previous, swing, tick, period_end, twist)


def unwrap_coxa(q: NDArray, reference: NDArray) -> NDArray:
    """Joint angles (rad, (..., 3)) with each q1 moved by whole turns to within π of the reference's q1."""
    q = q.copy()
    q[..., 0] = wrap_angle(q[..., 0], reference[..., 0])
    return q


class JointIntegrator:
    """Turns planned foot positions into joint angles (rad), all six legs at once.

    mode "jacobian" (the thesis; docs/model.md, "Joint integration, drift and the reset"): Δs = v_i·Δt (+ the lift increment),
    the rectangle method with v_i evaluated at the foot's current position;
    Δq = J⁻¹(q)·Δs,
    q += Δq; the feet are whatever forward kinematics makes of q, so the
    linearisation error accumulates over a period and is cleared by the reset
    to the planned (start) pose at each period end (`reset_each_period`).

    mode "exact": q = leg_inverse(planned(t+Δt)) every tick; nothing
    accumulates and no reset is needed.
    """

    def __init__(self, mode: str, geometry: LegGeometry, origins: ArrayLike, dt: float, *,
                 reset_each_period: bool = True, leg_names: Sequence[str] | None = None) -> None:
        if mode not in ("jacobian", "exact"):
            raise ValueError(f"integration mode must be 'jacobian' or 'exact', got {mode!r}")
        self.mode = mode
        self.geometry = geometry
        self.origins = np.asarray(origins, dtype=float)
        self.dt = dt
        self.reset_each_period = reset_each_period
        self.leg_names = list(leg_names) if leg_names is not None else None
        self.q = np.zeros((6, 3))
        self._origin_rows = [(*o, 0.0)[:3] for o in self.origins.tolist()]

    def inverse(self, feet_body: ArrayLike) -> NDArray:
        """Joint angles for body-frame feet (mm), q1 kept continuous with the current angles.

        UnreachableError names the leg whose foot is out of reach.
        """
        feet = np.asarray(feet_body, dtype=float)
        if feet.shape == self.q.shape == (len(self.origins), 3):  # the tick's case, in plain floats
            rows = leg_inverse_rows([(x - o[0], y - o[1], z) for (x, y, z), o in zip(feet.tolist(), self._origin_rows,
                                                                                     strict=True)],
                                    self.geometry, names=self.leg_names)
            return np.array([(wrap_angle(q1, r), q2, q3) for (q1, q2, q3), r in zip(rows, self.q[:, 0].tolist(),
                                                                                    strict=True)])
        q = leg_inverse(body_to_leg(feet, self.origins), self.geometry, names=self.leg_names)
        return unwrap_coxa(q, self.q)

    def reset(self, feet_body: ArrayLike) -> NDArray:
        """Set the joints to the inverse kinematics of these feet (the thesis' reset)."""
        self.q = self.inverse(feet_body)
        return self.q

    @property
    def feet(self) -> NDArray:
        """(6, 3) feet in the body frame (mm) by forward kinematics of the current joints."""
        if self.q.shape == (len(self.origins), 3):
            return np.array(self._feet_rows(self.q.tolist()))
        return leg_to_body(leg_forward(self.q, self.geometry), self.origins)

    def _feet_rows(self, q_rows: list) -> list[tuple[float, float, float]]:
        return [(x + o[0], y + o[1], z + o[2]) for (x, y, z), o in zip(
            leg_forward_rows(q_rows, self.geometry), self._origin_rows, strict=True)]

    def step(self, step: GaitStep) -> NDArray:
        """Joint angles after one planner tick.

        UnreachableError / SingularPoseError name the leg whose foot or joints the tick could not handle.
        """
        if self.mode == "exact":
            self.q = self.inverse(step.positions)
            return self.q
        if self.q.shape == step.positions.shape == (len(self.origins), 3):
            self.q = self._jacobian_step_floats(step)
        else:
            self.q = self._jacobian_step_arrays(step)
        if step.period_end and self.reset_each_period:
            self.q = self.inverse(step.positions)
        return self.q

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

    def _jacobian_step_floats(self, step: GaitStep) -> NDArray:
        """`_jacobian_step_arrays` for the six legs of a tick, in plain floats."""
        q_rows = self.q.tolist()
        positions, previous = step.positions.tolist(), step.previous.tolist()
        forward, yaw = float(step.twist[0]), float(step.twist[1])
        if forward == 0.0 and yaw == 0.0:
            delta = [(x - px, y - py, z - pz) for (x, y, z), (px, py, pz) in zip(positions, previous, strict=True)]
        else:
            dt = self.dt
            ahead, back = _arc_coefficients(forward, yaw, dt), _arc_coefficients(-forward, -yaw, dt)
            delta = []
            for (x, y, z), (px, py, pz), (fx, fy, _), swing in zip(positions, previous, self._feet_rows(q_rows),
                                                                   step.swing.tolist(), strict=True):
                c, s, ex, ey = ahead if swing else back
                sign = 1.0 if swing else -1.0
                delta.append(((x - px) - ((c * px - s * py + ex) - px) + sign * (-yaw * fy) * dt,
                              (y - py) - ((s * px + c * py + ey) - py) + sign * (forward + yaw * fx) * dt,
                              (z - pz) - (pz - pz) + sign * 0.0 * dt))
        if not any(v != 0.0 for row in delta for v in row):  # NaN counts as a change, as np.any does
            return self.q
        dq = leg_jacobian_solve_rows(q_rows, delta, self.geometry, names=self.leg_names)
        return np.array([(q1 + d1, q2 + d2, q3 + d3) for (q1, q2, q3), (d1, d2, d3) in zip(q_rows, dq, strict=True)])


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
