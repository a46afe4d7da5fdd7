"""The pose limiter: the body pose executed tick by tick on the way to the commanded one.

The operator's `Command.pose`, plus any offset another controller adds (the
robot's `pose_offset`, e.g. a levelling correction), is the target. Each tick
`PoseLimiter.step`:

1. clamps every component to its absolute limit ([pose] max_shift for x and y,
   max_height for z, max_tilt for roll and pitch, max_yaw), times
   walking_fraction (0.5: halved) while walking;
2. scales the clamped target as a whole (all six components by one factor, so
   its direction is kept) until every foot keeps `workspace_margin` mm from the
   edge of its workspace, at the start positions and along the current stride
   (`stride_envelope` of the twist being executed). The workspace is what the
   leg can reach and its servos can turn to: the leg's reach, each joint within
   its servo's [min, max] travel, and the body's underside (at [poses] sit_z
   below each mount, where it rests when sitting) at least `workspace_margin`
   above the feet on the floor. That factor is the reported scale; the scaled
   target is the goal;
3. moves the executed pose towards the goal along a straight line in pose space
   as fast as max_linear_rate (mm/s, the norm of the x, y, z change) and
   max_angular_rate (rad/s, of the roll, pitch, yaw change) allow.

While the pose moves, it is also checked where the feet are now. A pose that
got out of the workspace anyway (the stride grew under it, the feet are still
out on a stride being walked out) is cut back at once, faster than the rate
limits: reachable feet come first, and the reason is reported; `secure`
checks the planned feet of the tick itself (margin 0) before they reach the
inverse kinematics (most of them proven without it: `PoseLimiter._secured`).
The gait's limiter, in turn, shortens the stride to fit the executed pose
(`limit_command(pose=…)`): whichever moved first is kept, and the other gives
way.

Units: mm, rad, mm/s, rad/s, s. The pose is that of the body over its neutral
standing frame (`hexapod.model.body_pose`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from math import dist
from operator import lt
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.config import LegConfig, PoseConfig, RobotConfig
from hexapod.gait import (
    GaitPlanner,
    StrideBalls,
    Twist,
    stride_envelope,
    stride_reach,
    stride_rows,
    stride_times,
)
from hexapod.kinematics import LegGeometry, body_to_leg, in_workspace, leg_inverse, leg_inverse_rows
from hexapod.model.body_pose import NEUTRAL_POSE, POSE_AXES, BodyPose
from hexapod.model.numeric import TAU, wrap_angle
from hexapod.model.servo_mapping import servo_degrees_to_joint

__all__ = ["PoseLimited", "PoseLimiter"]

_FIT_ITERATIONS = 14  # bisection steps of the workspace factor: resolution 1/16384


class PoseLimited(NamedTuple):
    """One tick of the pose limiter.

    pose: the executed pose. goal: where it is heading — the target within the
    absolute limits and scaled into the workspace. scale: that workspace factor
    in [0, 1] (1 = the clamped target fits). reasons: why it differs from the
    target ("" when it does not).
    """

    pose: BodyPose
    goal: BodyPose
    scale: float
    reasons: tuple[str, ...]


_NEUTRAL = PoseLimited(NEUTRAL_POSE, NEUTRAL_POSE, 1.0, ())


class PoseLimiter:
    """The [pose] limits applied to a target body pose, one Δt at a time (see the module docstring).

    limits: the [pose] section; planner: the gait planner whose feet the pose
    carries — its start positions, mounts, geometry, Δt and stride shape (half
    period, step height) are the ones checked. legs: the legs' servo
    calibrations, whose [min, max] windows the joints must stay in (None: not
    checked); sit_z: mm, the body's underside below each mount in foot-centre
    terms ([poses] sit_z; None: not checked).
    """

    def __init__(self, limits: PoseConfig, planner: GaitPlanner, *, legs: tuple[LegConfig, ...] | None = None,
                 sit_z: float | None = None) -> None:
        self.limits = limits
        self.planner = planner
        self.dt = planner.dt
        self.pose = NEUTRAL_POSE
        """The executed pose (mm, rad)."""
        self.last = _NEUTRAL
        self._envelope: tuple[tuple, NDArray] | None = None
        self._goal: tuple[tuple, tuple[BodyPose, float, tuple[str, ...]]] | None = None
        self._windows = None if legs is None else _servo_windows(legs)
        self._underside = None
        if sit_z is not None:  # the mounts at the underside's height, and the floor under each (its stance feet)
            origins = np.asarray(planner.origins, dtype=float)
            self._underside = (np.column_stack((origins[:, :2], np.full(len(origins), float(sit_z)))),
                               np.asarray(planner.start, dtype=float)[:, 2])
        self._underside_rows = None if self._underside is None else (self._underside[0].tolist(),
                                                                        self._underside[1].tolist())
        # The same in plain floats, for `feasible` on one tick's six feet: the mounts, and each joint's window.
        self._origin_rows = [(*o, 0.0)[:3] for o in np.asarray(planner.origins, dtype=float).tolist()]
        self._window_rows = None
        if self._windows is not None:
            lo, hi = self._windows
            self._window_rows = [list(zip(*rows, strict=True)) for rows in zip(
                lo.tolist(), ((lo + hi) / 2).tolist(), hi.tolist(), strict=True)]
        self._underside_memo: tuple[BodyPose, float, bool] | None = None
        self._legs = len(self._origin_rows)
        self._balls = _Balls(planner.geometry, self._legs)
        self._stride_balls = StrideBalls()
        """The balls of `_stride_proven`."""
        self._stride_of: tuple | None = None
        """(schedule, start, the start as rows, the stride times, `stride_reach`) for `_stride_proven`."""
        self._stride_planned: tuple | None = None
        """(stride, times, step height, the start and the stride's points in the neutral frame) of the last stride."""
        self._clamped: tuple[tuple, tuple[BodyPose, list[str]]] | None = None
        """((target, walking), `clamp`'s answer) of the last clamp (a held pose repeats it)."""
        self._settled: tuple | None = None
        """(target, walking, twist, schedule, what it returned, the pose) of the last step, if it left the pose at
        its goal: asked the same (equal values) with nothing changed since, the step has nothing to do."""

    @classmethod
    def from_config(cls, config: RobotConfig, planner: GaitPlanner | None = None) -> PoseLimiter:
        """The limiter of a robot description, for `planner` (default: a new one from the same description)."""
        return cls(config.pose, planner if planner is not None else GaitPlanner.from_config(config), legs=config.legs,
                   sit_z=config.poses.sit_z)

    def reset(self) -> None:
        """Back to the neutral pose at once (after a staged move put the body there)."""
        self.pose = NEUTRAL_POSE
        self.last = _NEUTRAL
        self._settled = None

    # -- the three limits ------------------------------------------------------------------------------
    def bounds(self, walking: bool) -> NDArray:
        """(6,) the largest |x|, |y|, |z| (mm), |roll|, |pitch|, |yaw| (rad) allowed now."""
        return np.array(self._bounds(walking))

    def _bounds(self, walking: bool) -> list[float]:
        """`bounds` in floats (`clamp` runs every tick the levelling moves the target)."""
        lim = self.limits
        fraction = lim.walking_fraction if walking else 1.0
        return [b * fraction for b in (lim.max_shift, lim.max_shift, lim.max_height, lim.max_tilt, lim.max_tilt,
                                       lim.max_yaw)]

    def clamp(self, target: BodyPose, walking: bool) -> tuple[BodyPose, list[str]]:
        """The target with each component within its absolute limit (`bounds`), and what was clamped."""
        values = (target.x, target.y, target.z, target.roll, target.pitch, target.yaw)
        bounds = self._bounds(walking)
        clamped = [b if v > b else -b if v < -b else v for v, b in zip(values, bounds, strict=True)]
        reasons = [f"{name} {_fmt(name, v)} beyond ±{_fmt(name, b)}{' (walking)' if walking else ''}"
                   for name, v, c, b in zip(POSE_AXES, values, clamped, bounds, strict=True) if v != c]
        return (BodyPose(*clamped) if reasons else target), reasons

    def feasible(self, pose: BodyPose, points: ArrayLike, margin: float | None = None) -> bool:
        """Whether the neutral-frame points (..., 6, 3) mm, under `pose`, are all inside the workspace.

        Inside: `margin` mm (default the [pose] one) from the edge of each leg's
        reach, every joint within its servo's window, and the body's underside
        `margin` above the floor (see the module docstring).
        """
        margin = self.limits.workspace_margin if margin is None else margin
        if self._underside is not None and not pose.is_neutral and not self._underside_clear(pose, margin):
            return False
        if isinstance(points, np.ndarray) and points.shape == (len(self._origin_rows), 3):
            return self._feasible_rows(pose, points.tolist(), margin)
        legs = body_to_leg(pose.feet_in_body(points), self.planner.origins)
        if not np.all(in_workspace(legs, self.planner.geometry, margin)):
            return False
        if self._windows is not None:
            lo, hi = self._windows
            q = wrap_angle(leg_inverse(legs, self.planner.geometry), (lo + hi) / 2, TAU)
            if not np.all((q >= lo) & (q <= hi)):
                return False
        return True

    def _underside_clear(self, pose: BodyPose, margin: float) -> bool:
        """The body's underside `margin` mm above the floor under `pose` (remembered for the last pose asked)."""
        memo = self._underside_memo
        if memo is not None and memo[0] == pose and memo[1] == margin:
            return memo[2]
        corners, floor = self._underside_rows
        _, _, _, _, _, _, r20, r21, r22, *_ = pose._frame[2]  # R's last row: a body point's height in the neutral frame
        z = pose.z
        clear = all(not x * r20 + y * r21 + c * r22 + z < f + margin for (x, y, c), f in zip(corners, floor, strict=True))
        self._underside_memo = (pose, margin, clear)
        return clear

    def _feasible_rows(self, pose: BodyPose, rows: list, margin: float) -> bool:
        """`feasible` for one (6, 3) set of points in plain floats: `in_workspace` and the servo windows, leg by leg."""
        g = self.planner.geometry
        inner, outer, out_from_axis = abs(g.femur - g.tibia) + margin, g.femur + g.tibia - margin, g.coxa / 2 + margin
        legs = []
        for (x, y, z), (ox, oy, oz) in zip(pose.rows_in_body(rows), self._origin_rows, strict=True):
            x, y, z = x - ox, y - oy, z - oz
            horizontal = math.hypot(x, y)
            distance = math.hypot(horizontal - g.coxa, z)
            if not (inner <= distance <= outer and horizontal > out_from_axis):  # NaN fails too
                return False
            legs.append((x, y, z))
        if self._window_rows is None:
            return True
        return all(_joint_margins(q_row, window) is not None
                   for q_row, window in zip(leg_inverse_rows(legs, g), self._window_rows, strict=True))

    def fit(self, pose: BodyPose, points: ArrayLike, margin: float | None = None) -> float:
        """The largest factor s in [0, 1] with `pose.scaled(s)` feasible for the points (0 if none is)."""
        if self.feasible(pose, points, margin):
            return 1.0
        lo, hi = 0.0, 1.0
        for _ in range(_FIT_ITERATIONS):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.feasible(pose.scaled(mid), points, margin) else (lo, mid)
        return lo

    def rate_limited(self, goal: BodyPose) -> BodyPose:
        """The executed pose one tick closer to `goal`, along the straight line, within both rate limits."""
        here = self.pose.as_array()
        delta = goal.as_array() - here
        linear, angular = math.hypot(*delta[:3]), math.hypot(*delta[3:])
        factor = 1.0
        if linear > 0.0:
            factor = min(factor, self.limits.max_linear_rate * self.dt / linear)
        if angular > 0.0:
            factor = min(factor, self.limits.max_angular_rate * self.dt / angular)
        return goal if factor >= 1.0 else BodyPose.from_array(here + factor * delta)

    # -- the tick --------------------------------------------------------------------------------------
    def check_points(self, twist: Twist | Sequence[float], positions: ArrayLike | None = None) -> NDArray:
        """(k, 6, 3) mm neutral-frame points the pose must keep reachable: start, the stride of `twist`, `positions`.

        The stride's envelope is computed once per twist (it changes only while the twist ramps).
        """
        p = self.planner
        stride = (float(twist[0]), float(twist[1]))
        key = (stride, p.schedule)
        if self._envelope is None or self._envelope[0] != key:
            envelope = p.start[None] if stride == (0.0, 0.0) else np.concatenate(
                (p.start[None], stride_envelope(p.start, stride, p.step_height, *stride_times(p.schedule, p.half_period))))
            self._envelope = (key, envelope)
        points = self._envelope[1]
        if positions is not None:
            points = np.concatenate((points, np.asarray(positions, dtype=float)[None]))
        return points

    def step(self, target: BodyPose, *, walking: bool, twist: Twist | Sequence[float] = (0.0, 0.0),
             positions: ArrayLike | None = None) -> PoseLimited:
        """Advance the executed pose one Δt towards `target`; returns what was done.

        walking: the robot is stepping (the absolute limits shrink by
        walking_fraction). twist: the twist being executed (forward mm/s, yaw
        rad/s), whose stride the pose must leave room for. positions: (6, 3) mm
        the planned feet now, in the neutral frame, checked while the pose moves.
        """
        if self._settled == (target, walking, twist, self.planner.schedule, self.last, self.pose):
            return self.last  # the same target, twist and gait as when the pose reached its goal: it stays there
        if target.is_neutral and self.pose.is_neutral:
            self.last = _NEUTRAL
            return _NEUTRAL
        stride = twist if type(twist) is Twist else (float(twist[0]), float(twist[1]))
        key = (target, walking, stride, self.planner.schedule)
        if self._goal is not None and self._goal[0] == key:
            goal, scale, reasons = self._goal[1]
        else:
            clamped, clamp_reasons = self._clamp_once(target, walking)
            scale = 1.0 if self._stride_proven(clamped, stride) else self.fit(clamped, self.check_points(stride))
            goal = clamped if scale >= 1.0 else clamped.scaled(scale)
            if scale < 1.0:
                clamp_reasons.append(f"scaled by {scale:.3f}: a foot would come within "
                                     f"{self.limits.workspace_margin:g} mm of the edge of its workspace")
            reasons = tuple(clamp_reasons)
            if self._goal is not None and self._goal[1][0] == goal:  # the same goal again (the stride changed):
                kept, kept_scale, kept_reasons = self._goal[1]  # its objects, so what follows sees nothing new
                goal, reasons = kept, kept_reasons if kept_reasons == reasons and kept_scale == scale else reasons
            self._goal = (key, (goal, scale, reasons))
        pose = goal
        if goal is not self.pose and goal != self.pose:
            pose = self.rate_limited(goal)
            # Proven (the stride from its balls, the feet now in floats) or else checked in full.
            if not (self._stride_proven(pose, stride) and (positions is None or self._feasible_rows(
                    pose, [tuple(row) for row in positions], self.limits.workspace_margin))) and not self.feasible(
                    pose, points := self.check_points(stride, positions)):
                # The stride grew under the pose, or the feet are off their stride: reachability comes first.
                pose = pose.scaled(self.fit(pose, points))
                reasons = (*reasons, "cut back faster than the rate limits: the feet were leaving their workspace")
        self.pose = pose
        last = self.last
        if not (last.pose is pose and last.goal is goal and last.scale == scale and last.reasons is reasons):
            self.last = PoseLimited(pose, goal, scale, reasons)
        self._settled = (target, walking, twist, self.planner.schedule, self.last, pose) if pose is goal else None
        return self.last

    def _clamp_once(self, target: BodyPose, walking: bool) -> tuple[BodyPose, list[str]]:
        """`clamp`, remembered for the last target and walking flag (a new list of its reasons each time)."""
        memo = self._clamped
        if memo is None or memo[0][1] is not walking or (memo[0][0] is not target and memo[0][0] != target):
            memo = self._clamped = ((target, walking), self.clamp(target, walking))
        clamped, reasons = memo[1]
        return clamped, list(reasons)

    def _stride_proven(self, pose: BodyPose, stride: tuple[float, float]) -> bool:
        """Whether the stride of the twist `stride` provably fits under `pose`: `feasible(pose, check_points(stride))`
        proven from balls, False where the proof cannot tell (then the full check decides).

        As `_secured` proves the tick's feet: a point of the stride that passed the full check has a ball (in the
        body frame, where the check is made) whose every point passes it too — the check of margin 0 (`_clearance`)
        less the limiter's margin: a move of δ changes the distances the margin applies to by ≤ δ. While the twist
        changes (a stick moving, a ramp) or the pose does (the levelling at work) the stride's points move a little
        each tick: the balls hold them — proven from how far the twist and the pose moved, or point by point —, and a
        point that leaves its ball is checked again and gets a new one (`StrideBalls`). The balls are kept per gait
        and margin.
        """
        p, margin = self.planner, self.limits.workspace_margin
        if not (stride[0] == stride[0] and stride[1] == stride[1]):  # (NaN: the full check)
            return False
        if self._stride_of is None or self._stride_of[0] is not p.schedule or self._stride_of[1] is not p.start:
            start = p.start.tolist()
            times = stride_times(p.schedule, p.half_period)
            self._stride_of = (p.schedule, p.start, start, times, stride_reach(start, *times))
        _, _, start, times, reach = self._stride_of
        if self._underside is not None and not pose.is_neutral and not self._underside_clear(pose, margin):
            return False  # (the underside depends on the pose alone, and is remembered for it)
        if stride == (0.0, 0.0):  # no stride: the start alone, checked in floats
            return self._feasible_rows(pose, start, margin)
        balls = self._stride_balls
        key = ((p.schedule, p.geometry, p.start), (margin, p.step_height, p.half_period))
        if balls.hold_motion(key, pose, stride):
            return True
        planned = self._stride_planned  # (the stride, asked twice a tick, under the goal and the pose on its way)
        if planned is None or planned[0] != stride or planned[1] is not times or planned[2] != p.step_height:
            planned = self._stride_planned = (stride, times, p.step_height,
                                              start + stride_rows(start, stride[0], stride[1], p.step_height, *times))
        rows = pose.rows_in_body(planned[3])
        outside = balls.outside(key, rows)
        if outside is not None and len(outside) <= len(start) and not balls.stale():
            if outside:  # a few points left their balls: new ones for them
                clearances = self._clearances([rows[j] for j in outside], margin, outside)
                if clearances is None:
                    return False
                balls.renew(outside, rows, clearances)
            return True
        clearances = self._clearances(rows, margin)
        if clearances is None:
            return False
        balls.make(key, pose, rows, clearances, stride, reach)  # (all new: the twist bound holds again)
        return True

    def _clearances(self, rows: list, margin: float, indices: Sequence[int] | None = None) -> list[float] | None:
        """Per body-frame point of `rows` (point j of leg j mod 6, j its index in `indices` if given) how far (mm) it
        may move and still pass `feasible`'s check of `margin` (`_clearance` less the margin); None if a point does
        not pass, or passes too narrowly to prove it."""
        legs, windows, geometry, origins = self._legs, self._window_rows, self.planner.geometry, self._origin_rows
        out = []
        for k, (bx, by, bz) in enumerate(rows):
            j = k if indices is None else indices[k]
            ox, oy, oz = origins[j % legs]
            radius = _clearance((bx - ox, by - oy, bz - oz), geometry, None if windows is None else windows[j % legs])
            if radius is None or not radius > margin:
                return None
            out.append(radius - margin)
        return out

    def secure(self, positions: ArrayLike) -> BodyPose:
        """The executed pose, scaled back at once if the tick's planned feet (6, 3) mm would be out of reach under it.

        The last line of defence before inverse kinematics (margin 0): the
        planned feet always stay reachable, and the cut is reported. positions:
        the neutral-frame feet as six (x, y, z) rows, read-only (a `GaitStep`'s
        `position_rows`: the pose remembers them moved into the body frame), or
        as an array.
        """
        if self.pose.is_neutral or self._secured(self.pose, positions):
            return self.pose
        factor = self.fit(self.pose, positions, margin=0.0)
        self.pose = self.pose.scaled(factor)
        last = self.last
        self.last = PoseLimited(self.pose, last.goal, last.scale * factor,
                                (*last.reasons, "cut back at once: a planned foot was out of reach"))
        return self.pose

    def _secured(self, pose: BodyPose, positions: ArrayLike) -> bool:
        """`feasible(pose, positions, margin=0.0)`, proven leg by leg from a ball around the last foot checked.

        After a full check (inverse kinematics, the servo windows) a leg keeps a
        ball that every foot inside it provably passes too (`_clearance`). The
        check depends on the foot in the leg frame alone (the body's underside,
        on the pose alone, is checked once per pose), so the ball stays where it
        was made in the body frame, whatever the pose: a foot still inside it
        needs no new check. Only a foot outside its ball is checked in full, and
        gets a new one. The feet are moved into the body frame for this once,
        and the pose remembers them (`BodyPose.rows_in_body`): the tick's
        `GaitStep.in_body` takes them from there.
        """
        if type(positions) is not list or len(positions) != self._legs:  # the tick gives rows
            positions = np.asarray(positions, dtype=float)
            if positions.shape != (self._legs, 3):
                return self.feasible(pose, positions, margin=0.0)
            positions = positions.tolist()
        balls = self._balls
        if balls.pose is not pose or balls.geometry is not self.planner.geometry:
            if self._underside is not None and not self._underside_clear(pose, 0.0):
                return False
            if balls.geometry is not self.planner.geometry:
                balls = self._balls = _Balls(self.planner.geometry, self._legs)
            balls.pose = pose
        feet = pose.rows_in_body(positions, remember=True)
        if feet is balls.proven:  # the same feet as last time (a robot standing still): proven then
            return True
        centres, radii = balls.centres, balls.radii
        if all(map(lt, map(dist, feet, centres), radii)):  # every foot inside its ball (a NaN is not)
            balls.proven = feet
            return True
        # A foot left its ball: the full check for each such leg, and a new ball for it.
        for i, foot in enumerate(feet):
            if dist(foot, centres[i]) < radii[i]:
                continue
            ox, oy, oz = self._origin_rows[i]
            radius = _clearance((foot[0] - ox, foot[1] - oy, foot[2] - oz), self.planner.geometry,
                                None if self._window_rows is None else self._window_rows[i])
            if radius is None:
                return False
            centres[i], radii[i] = foot, radius if radius > 0.0 else -1.0
        balls.proven = feet
        return True


class _Balls:
    """The legs' proven balls (`PoseLimiter._secured`): per leg its centre in the body frame (mm) and its radius
    (mm; −1 for none); the last pose whose underside was found clear, and the last feet (body frame) proven."""

    def __init__(self, geometry: LegGeometry, legs: int) -> None:
        self.geometry = geometry
        self.pose: BodyPose | None = None
        self.proven: list | None = None
        self.centres: list[Sequence[float]] = [(0.0, 0.0, 0.0)] * legs
        self.radii = [-1.0] * legs


_CLEARANCE_SAFETY = (0.99, 1e-6)
"""A proven ball's radius is shrunk to 99 % of the bound, less 1 nm: its feet pass the full check with room
to spare for the rounding of the check's own floats."""


def _joint_margins(q_row: Sequence[float], window: Sequence[tuple[float, float, float]]) -> list[float] | None:
    """Each joint's distance (rad) to the nearer end of its servo's window (lower, centre, upper), None if one is
    outside. The angle is taken modulo a turn about the window's centre (`wrap_angle`, written out)."""
    pi = math.pi
    margins = []
    for q, (lo, centre, hi) in zip(q_row, window, strict=True):
        wrapped = centre + (q - centre + pi) % TAU - pi
        if not lo <= wrapped <= hi:  # NaN fails too
            return None
        above, below = wrapped - lo, hi - wrapped
        margins.append(above if above < below else below)
    return margins


def _clearance(leg: tuple[float, float, float], geometry: LegGeometry,
               window: Sequence[tuple[float, float, float]] | None) -> float | None:
    """How far (mm) the foot `leg` (leg frame) can move in any direction and still pass the check of margin 0
    (`in_workspace`, its joints in their servo windows, `window`; None: not checked); None if it fails now.

    A move of δ changes the horizontal distance h from the coxa axis and the
    distance D from the femur joint by ≤ δ each; the coxa angle (the foot's
    bearing) by ≤ asin(δ/h); the tibia angle q3 = acos((D² − l2² − l3²)/(2 l2 l3))
    falls as D grows, so its window is a window of D; the femur angle
    q2 = φ − ψ, with φ the foot's direction seen from the femur joint (it turns
    by ≤ asin(δ/D)) and ψ(D) the femur-to-foot angle, which has at most one
    extremum in D (`_femur_to_foot`): its change over D ± δ is read at the ends
    and there.
    """
    l1, l2, l3 = geometry.coxa, geometry.femur, geometry.tibia
    inner, outer = abs(l2 - l3), l2 + l3
    x, y, z = leg
    horizontal = math.hypot(x, y)
    distance = math.hypot(horizontal - l1, z)
    if not (inner <= distance <= outer and horizontal > l1 / 2):  # NaN fails too
        return None
    radius = min(distance - inner, outer - distance, horizontal - l1 / 2)
    if window is not None:
        q = leg_inverse_rows([leg], geometry)[0]
        margins = _joint_margins(q, window)
        if margins is None:
            return None
        coxa, femur, tibia = margins
        q3 = q[2]
        radius = min(radius, horizontal * math.sin(min(coxa, math.pi / 2)))
        if q3 - tibia > 0.0:  # the knee straightens no further than q3 − margin: D stays below that D
            radius = min(radius, math.sqrt(l2 * l2 + l3 * l3 + 2 * l2 * l3 * math.cos(q3 - tibia)) - distance)
        if q3 + tibia < math.pi:  # nor folds beyond q3 + margin
            radius = min(radius, distance - math.sqrt(l2 * l2 + l3 * l3 + 2 * l2 * l3 * math.cos(q3 + tibia)))
        # The femur: the largest of a few shrinking moves whose turn of φ and change of ψ stay within its margin.
        psi = _femur_to_foot(distance, l2, l3)
        extremum = math.sqrt(l2 * l2 - l3 * l3) if l2 > l3 else math.nan  # where ψ turns (none if l2 ≤ l3)
        for _ in range(8):
            if radius <= 0.0:
                break
            ends = [distance - radius, distance + radius]
            if ends[0] < extremum < ends[1]:
                ends.append(extremum)
            change = max(abs(_femur_to_foot(d, l2, l3) - psi) for d in ends)
            if math.asin(min(1.0, radius / distance)) + change <= 0.999 * femur:
                break
            radius *= 0.8
        else:
            radius = 0.0
    scale, less = _CLEARANCE_SAFETY
    return max(0.0, scale * radius - less)


def _femur_to_foot(distance: float, l2: float, l3: float) -> float:
    """ψ (rad): the angle at the femur joint between the femur and the line to the foot, `distance` mm away
    (the triangle femur l2, tibia l3, that distance; `leg_inverse`'s atan2(l3 sin q3, l2 + l3 cos q3)). As D
    grows, cos ψ = (l2² + D² − l3²)/(2·l2·D) rises, except below D = √(l2² − l3²) where it falls."""
    if distance <= 0.0:  # at the femur joint (only with l2 = l3): the limit
        return math.pi / 2
    return math.acos(max(-1.0, min(1.0, (l2 * l2 + distance * distance - l3 * l3) / (2 * l2 * distance))))


def _servo_windows(legs: tuple[LegConfig, ...]) -> tuple[NDArray, NDArray]:
    """(6, 3) rad each: the joint angles at the two ends of each servo's [min, max], lower and upper."""
    ends = np.array([[servo_degrees_to_joint([j.min for j in leg.joints], leg),
                      servo_degrees_to_joint([j.max for j in leg.joints], leg)] for leg in legs])
    return ends.min(axis=1), ends.max(axis=1)


def _fmt(name: str, value: float) -> str:
    return f"{value:+.1f} mm" if name in ("x", "y", "z") else f"{math.degrees(value):+.1f}°"
