"""Feet that find the ground: the swing and stance of each leg adapted to what its contact switch says.

The gait planner plans every foot for flat, level ground. `GroundFinder`
takes each planned tick (`GaitStep`, neutral frame) and the debounced contact
switches, and returns the tick with the feet where they really go:

- In the second half of its swing a foot aims `step_depth` mm below its nominal
  touchdown height (linearly, reaching that depth at the end of the swing).
- A contact in the second half of the swing, with the foot at most
  `step_height` above nominal, is the ground: the foot stops there and is a
  stance foot from then on — it moves with the stance feet (the body's twist)
  and holds the height it found. At the end of the swing nothing changes for it.
- A foot that reaches full depth without contact holds there (in stance) and
  reports NO_GROUND; two misses in a row on one leg ask for the walk to stop.
- A switch still pressed 30 % into a swing (pressed since the lift-off) is a
  fault reported with the leg's name: that leg walks blind from then on, as
  without switches.
- What a foot found is carried through its stance (rigidly with the other
  stance feet) and blended out over its next swing, which aims at the ground
  plane again.

The body follows the ground: each tick the least-squares plane z = a + b·x + c·y
through the heights (relative to nominal) of the feet on the ground is fitted,
and the body moves towards it — up by a, tilted by the plane's roll and pitch —
no foothold's nominal height changing faster than `height_rate` mm/s. The move
is a rigid motion of every foot in the planner's frame (the feet stay put on
the ground while the body moves over them), so the planner's nominal footholds
lie on the followed plane and nothing accumulates: the feet on the ground stay
around their nominal heights whatever the terrain. The body pose (the
operator's, the levelling's) is taken over this followed frame, through the
pose limiter: the body's posture over its stance feet stays within the pose
limits.

Units: mm, s; positions in the neutral frame of the body pose (the planner's).
Tuned only in the MuJoCo simulation (see the README).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hexapod.gait import GaitStep, Twist, arc_coefficients
from hexapod.model.numeric import smoothstep

__all__ = ["MISSES_TO_STOP", "REACH", "SEARCH_FROM", "STUCK_AT", "FootState", "GroundFinder", "plane_tilt"]

log = logging.getLogger(__name__)

SEARCH_FROM = 0.5
"""Share of a swing after which it searches below nominal and a contact is the ground."""
STUCK_AT = 0.3
"""Share of a swing after which a switch pressed since lift-off is stuck."""
MISSES_TO_STOP = 2
"""Swings in a row on one leg without ground that stop the walk."""
WARP = True
RISE = 0.2
DEPTH_POWER = 1
STEP_UP = 10.0
"""mm above nominal: a touchdown this high is on a step up (or its edge)."""
SETTLE = 10.0
"""mm a foot that touched down on a step up goes on along its swing, over the ground: off the step's edge, onto it."""
REACH = 10.0
"""mm a stance foot whose switch opened (a neighbour landed low and lifted the body off it) is lowered at most,
at height_rate, until its switch closes again."""


class FootState(StrEnum):
    """Where a foot is, as the ground finder sees it."""

    STANCE = "stance"
    """On the ground: planned stance, or touched down during its swing."""
    SWING = "swing"
    """In the air, not searching yet (first half of the swing)."""
    SEARCHING = "searching"
    """Second half of the swing: descending until its switch closes."""
    NO_GROUND = "no-ground"
    """Reached full depth without contact: held there until its next swing."""
    BLIND = "blind"
    """Its switch is faulty (stuck) or absent: the leg walks as planned, without searching."""


_SIN_RISE = math.sin(math.pi * RISE)


def plane_tilt(b: float, c: float) -> tuple[float, float]:
    """(roll, pitch) rad of the plane z = a + b·x + c·y, as the body pose counts them (+ roll = right side down)."""
    return -math.atan(b), math.atan(c)


def _tilt_rotation(roll: float, pitch: float) -> tuple[tuple[float, float, float], ...]:
    """Rx(pitch)·Ry(roll), row by row: the body pose's rotation without yaw (hexapod.model.body_pose)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    return (cr, 0.0, sr), (sp * sr, cp, -sp * cr), (-cp * sr, sp, cp * cr)


class GroundFinder:
    """The feet's adaptation to the ground, one tick at a time (see the module docstring).

    start: (6, 3) mm the feet's start (nominal) positions; names: the legs'
    names for messages; swing_ticks: ticks per swing; dt: s; step_height,
    step_depth: mm; height_rate: mm/s. present: (6,) bool, the legs with a
    switch (the others walk blind).

    The tick works on plain float lists, leg by leg (numpy's per-call overhead
    dominates on six feet); the arrays are built where they leave it.
    """

    def __init__(self, start: ArrayLike, names: Sequence[str], *, swing_ticks: int, dt: float, step_height: float,
                 step_depth: float, height_rate: float, present: ArrayLike | None = None) -> None:
        self.start = np.array(start, dtype=float)
        self.names = tuple(names)
        self.swing_ticks = int(swing_ticks)
        self.dt = float(dt)
        self.step_height = float(step_height)
        self.step_depth = float(step_depth)
        self.height_rate = float(height_rate)
        n = len(self.start)
        self._blind = (~np.asarray(present, dtype=bool)).tolist() if present is not None else [False] * n
        self._start_rows = self.start.tolist()
        self._start_xy = [(x, y) for x, y, _ in self._start_rows]
        self._misses = [0] * n
        self.faults: list[str] = []
        """Messages of the faults found so far (a stuck switch), one per leg."""
        self.stop_reason: str | None = None
        """Set when the walk should stop (two misses in a row on one leg); cleared by `clear_stop`."""
        self.reset()

    def reset(self) -> None:
        """Every foot on the ground at its planned position, nothing followed (after a staged move)."""
        n = len(self.start)
        self._offset = [[0.0, 0.0, 0.0] for _ in range(n)]
        self.state = [FootState.BLIND if b else FootState.STANCE for b in self._blind]
        self.plane = (0.0, 0.0, 0.0)
        """(height mm, roll rad, pitch rad) of the plane through the feet on the ground, relative to the body's
        nominal, as last fitted: what the body is moving towards."""
        self._progress = [-1] * n  # ticks into the current swing, −1 in planned stance
        self._landed = [False] * n
        self._pressed_since_liftoff = [False] * n
        self._liftoff = [[0.0, 0.0, 0.0] for _ in range(n)]
        self._on_ground = [True] * n
        self._settle = [0.0] * n  # mm a foot on a step up still goes on along its swing
        self._lift_planned = [list(row) for row in self._start_rows]  # where the plan lifted each foot off
        self._lag = [[0.0, 0.0] for _ in range(n)]  # mm the swing is behind its plan, over the ground, after touching
        self._reached = [0.0] * n  # mm a stance foot was lowered to close its switch again (`REACH`)

    def clear_stop(self) -> None:
        self.stop_reason = None

    @property
    def offset(self) -> NDArray:
        """(6, 3) mm where each foot is relative to where the planner has it."""
        return np.array(self._offset)

    @property
    def blind(self) -> NDArray:
        """(6,) bool: the legs walking blind (no switch, or a faulty one)."""
        return np.array(self._blind)

    @property
    def misses(self) -> NDArray:
        """(6,) int: each leg's swings in a row that found no ground."""
        return np.array(self._misses)

    @property
    def on_ground(self) -> NDArray:
        """(6,) bool: the feet the finder has on the ground (in stance, or touched down during the swing)."""
        return np.array(self._on_ground)

    # -- the tick --------------------------------------------------------------------------------------
    def step(self, step: GaitStep, contacts: Sequence[bool], touching: Sequence[bool] | None = None) -> GaitStep:
        """The planned tick with each foot where the ground lets it go.

        contacts: (6,) bool, the debounced switches read now (touchdown, lift-off,
        stuck); touching: the raw readings (a foot on its way up that touches
        something), default the debounced ones. The returned step's twist is
        (0, 0) whenever a foot leaves its plan, so the Jacobian integration takes
        the chords of the adapted feet as they are.
        """
        contacts = contacts.tolist() if isinstance(contacts, np.ndarray) else list(contacts)
        touching = contacts if touching is None else (
            touching.tolist() if isinstance(touching, np.ndarray) else list(touching))
        planned, before = step.positions.tolist(), step.previous.tolist()
        actual_before = [[b0 + o0, b1 + o1, b2 + o2] for (b0, b1, b2), (o0, o1, o2) in zip(before, self._offset,
                                                                                          strict=True)]
        forward, yaw = float(step.twist[0]), float(step.twist[1])
        theta = -yaw * self.dt
        rotation = (math.cos(theta), math.sin(theta))
        # Where a foot standing on the ground goes this tick: the stance feet's arc (arc_displacement of the
        # negated twist, in its (c, s, ex, ey) form).
        stance_arc = arc_coefficients(-forward, -yaw, self.dt)
        swing = step.swing.tolist()
        # The body rests on the ground: at least three stance feet with a working switch are pressed.
        resting = sum(1 for i, lifted in enumerate(swing) if contacts[i] and not lifted and not self._blind[i]) >= 3
        ticks = step.ticks  # of the schedule in this Δt: more than 1 for the steps home at rest
        out = []
        for i, lifted in enumerate(swing):
            if lifted:
                out.append(self._swing(i, planned[i], before[i], actual_before[i], contacts[i], touching[i],
                                       stance_arc, ticks))
            else:
                out.append(self._stance(i, planned[i], before[i], actual_before[i], rotation, contacts[i], resting))
        out = self._follow_ground(out, planned)
        if out == planned:  # every foot as planned (a NaN never compares equal: it counts as a change)
            self._offset = [[0.0, 0.0, 0.0] for _ in out]
            return step
        self._offset = [[a0 - p0, a1 - p1, a2 - p2] for (a0, a1, a2), (p0, p1, p2) in zip(out, planned, strict=True)]
        return step._replace(positions=np.array(out), previous=np.array(actual_before), twist=Twist(0.0, 0.0))

    def _stance(self, i: int, planned: list[float], previous: list[float], actual: list[float],
                rotation: tuple[float, float], pressed: bool, resting: bool) -> list[float]:
        if self._progress[i] >= 0:  # the swing ended this tick
            self._end_swing(i)
            self._reached[i] = 0.0
        # The offset rides along with the stance feet: rotated by the tick's yaw, as the planner moves them.
        c, s = rotation
        dx, dy, dz = actual[0] - previous[0], actual[1] - previous[1], actual[2] - previous[2]
        if self._blind[i] or self.state[i] is not FootState.STANCE:
            pass
        elif pressed:
            self._on_ground[i] = True
        elif resting and self._reached[i] < REACH:
            # Down, but its switch open while the body rests on the others (a neighbour landed low and lifted
            # the body off it, or the ground gave way): lowered until it presses again, out of the plane fit.
            lower = min(self.height_rate * self.dt, REACH - self._reached[i])
            self._reached[i] += lower
            self._on_ground[i] = False
            dz -= lower
        return [planned[0] + (c * dx - s * dy), planned[1] + (s * dx + c * dy), planned[2] + dz]

    def _end_swing(self, i: int) -> None:
        self._progress[i] = -1
        if self._blind[i] or self._landed[i]:
            self._on_ground[i] = True
            return
        self._misses[i] += 1
        self.state[i] = FootState.NO_GROUND
        log.warning("%s found no ground %.0f mm below its nominal touchdown height (%d in a row)",
                    self.names[i], self.step_depth, self._misses[i])
        if self._misses[i] >= MISSES_TO_STOP and self.stop_reason is None:
            self.stop_reason = f"{self.names[i]} found no ground {self._misses[i]} swings in a row"

    def _swing(self, i: int, planned: list[float], previous: list[float], actual: list[float], pressed: bool,
               touching: bool, stance_arc: tuple[float, float, float, float], ticks: int = 1) -> list[float]:
        n = self.swing_ticks
        if self._progress[i] < 0:  # lift-off
            self._progress[i] = 0
            self._landed[i] = False
            self._liftoff[i] = [actual[0] - previous[0], actual[1] - previous[1], actual[2] - previous[2]]
            self._lift_planned[i] = list(previous)
            self._lag[i] = [0.0, 0.0]
            self._pressed_since_liftoff[i] = bool(pressed)
            self._on_ground[i] = False
            if not self._blind[i]:
                self.state[i] = FootState.SWING
        k = self._progress[i]
        self._progress[i] = k + ticks
        if self._landed[i]:  # touched down early: a stance foot until the plan's swing ends
            return self._touched_down(i, planned, previous, actual, stance_arc)
        done = k / n  # how far into the swing the foot was when the switch was read
        if not self._blind[i]:
            self._pressed_since_liftoff[i] = self._pressed_since_liftoff[i] and bool(pressed)
            height = actual[2] - self._start_rows[i][2]
            if self._pressed_since_liftoff[i] and done >= STUCK_AT:
                self._fault(i)
            elif pressed and done >= SEARCH_FROM and height <= self.step_height + 1e-9:
                self._landed[i] = True
                self._on_ground[i] = True
                self._misses[i] = 0
                self.state[i] = FootState.STANCE
                self._settle[i] = SETTLE if height > STEP_UP else 0.0
                return self._touched_down(i, planned, previous, actual, stance_arc)
        s = min(k + ticks, n) / n
        blend = smoothstep(s)
        lx, ly, lz = self._liftoff[i]
        target = [planned[0] + lx * (1.0 - blend), planned[1] + ly * (1.0 - blend), planned[2] + lz * (1.0 - blend)]
        if self._blind[i]:
            return target
        if WARP:
            # Clear what the foot may meet: up and down faster than the plan's h·sin(πs), the height held in
            # between, and the way forward mostly covered up there (smoothstep progress instead of even).
            lift = math.sin(math.pi * s)
            target[2] += self.step_height * (min(1.0, lift / _SIN_RISE) - lift)
            px, py, _ = self._lift_planned[i]
            stretch = blend / s - 1.0
            target[0] += (planned[0] - px) * stretch
            target[1] += (planned[1] - py) * stretch
        lag = self._lag[i]
        if s > SEARCH_FROM:
            target[2] -= self.step_depth * ((s - SEARCH_FROM) / (1.0 - SEARCH_FROM)) ** DEPTH_POWER
            self.state[i] = FootState.SEARCHING
        elif touching:
            # Touching something on the way up (a riser behind or in front): rise first, go on when free —
            # the foot stays put over the ground meanwhile instead of pushing into it.
            c, sn, ex, ey = stance_arc
            hx, hy = c * actual[0] - sn * actual[1] + ex, sn * actual[0] + c * actual[1] + ey
            self._lag[i] = [target[0] - hx, target[1] - hy]
            target[0], target[1] = hx, hy
            return target
        if lag[0] != 0.0 or lag[1] != 0.0:  # caught up by the end of the swing
            ahead = 1.0 - smoothstep(k / n)
            shrink = (1.0 - blend) / ahead if ahead > 0.0 else 0.0
            lag[0] *= shrink
            lag[1] *= shrink
            target[0] -= lag[0]
            target[1] -= lag[1]
        return target

    def _touched_down(self, i: int, planned: list[float], previous: list[float], actual: list[float],
                      stance_arc: tuple[float, float, float, float]) -> list[float]:
        """A foot on the ground during its planned swing: it stays put on the ground (moves as a stance foot) —
        after a touchdown on a step up, first `SETTLE` mm on along its swing, so it does not rest on the edge."""
        c, s, ex, ey = stance_arc
        x, y, z = actual
        stance = [c * x - s * y + ex, s * x + c * y + ey, z]
        if self._settle[i] <= 0.0:
            return stance
        ax = x + (planned[0] - previous[0]) - stance[0]  # over the ground
        ay = y + (planned[1] - previous[1]) - stance[1]
        length = math.hypot(ax, ay)
        move = min(length, self._settle[i])
        self._settle[i] -= move
        if length > 0.0:
            stance[0] += ax * (move / length)
            stance[1] += ay * (move / length)
        return stance

    def _fault(self, i: int) -> None:
        self._blind[i] = True
        self.state[i] = FootState.BLIND
        message = (f"{self.names[i]}: contact switch still pressed {STUCK_AT:.0%} into the swing (stuck or shorted?): "
                   "that leg walks blind from now on")
        self.faults.append(message)
        log.error("%s", message)

    # -- the body follows the ground -------------------------------------------------------------------
    def _follow_ground(self, feet: list[list[float]], planned: list[list[float]]) -> list[list[float]]:
        """The feet after the body moved one tick towards the plane through the feet on the ground."""
        fit = self._fit_plane([f[2] - p[2] for f, p in zip(feet, planned, strict=True)])
        if fit is None:
            return feet
        a, b, c = fit
        self.plane = (a, *plane_tilt(b, c))
        fastest = max(abs(a + b * x + c * y) for x, y in self._start_xy)
        limit = self.height_rate * self.dt
        if fastest > limit:
            a, b, c = (v * limit / fastest for v in (a, b, c))
        if a == 0.0 and b == 0.0 and c == 0.0:
            return feet
        # The body moves up by a and tilts with the plane over feet that stay put: p → Rᵀ(p − t), row-vector form.
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = _tilt_rotation(*plane_tilt(b, c))
        return [[x * r00 + y * r10 + (z - a) * r20, x * r01 + y * r11 + (z - a) * r21, x * r02 + y * r12 + (z - a) * r22]
                for x, y, z in feet]

    def _fit_plane(self, heights: list[float]) -> tuple[float, float, float] | None:
        """Least squares z = a + b·x + c·y through the feet on the ground (x, y at their starts); None without
        three of them off one line. The 3×3 normal equations by Cramer's rule."""
        n = sx = sy = sxx = sxy = syy = sz = sxz = syz = 0.0
        for (x, y), z, down in zip(self._start_xy, heights, self._on_ground, strict=True):
            if down:
                n += 1.0
                sx, sy, sxx, sxy, syy = sx + x, sy + y, sxx + x * x, sxy + x * y, syy + y * y
                sz, sxz, syz = sz + z, sxz + x * z, syz + y * z
        if n < 3.0:
            return None
        # Cramer's rule on [[n, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]] · (a, b, c) = (sz, sxz, syz).
        det = n * (sxx * syy - sxy * sxy) - sx * (sx * syy - sxy * sy) + sy * (sx * sxy - sxx * sy)
        if abs(det) < 1e-6 * max(1.0, sxx * syy):
            return None
        a = (sz * (sxx * syy - sxy * sxy) - sx * (sxz * syy - sxy * syz) + sy * (sxz * sxy - sxx * syz)) / det
        b = (n * (sxz * syy - syz * sxy) - sz * (sx * syy - sxy * sy) + sy * (sx * syz - sxz * sy)) / det
        c = (n * (sxx * syz - sxy * sxz) - sx * (sx * syz - sxz * sy) + sz * (sx * sxy - sxx * sy)) / det
        return a, b, c
