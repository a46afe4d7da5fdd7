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
_STANCE, _SEARCHING = FootState.STANCE, FootState.SEARCHING  # (an enum member through its class is slow)
_ZERO = (0.0, 0.0, 0.0)
"""A foot's offset where it is as planned (`GroundFinder._offset` holds this very tuple then)."""
_NO_LAG = (0.0, 0.0)

Row = tuple[float, float, float] | list[float]
"""A foot's (x, y, z), mm."""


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

    The tick works on plain float rows, leg by leg (numpy's per-call overhead
    dominates on six feet); the arrays are built where they leave it. The
    swing's shape (its blend, warp and search depth per tick of it) is worked
    out once, and so are the plane fit's terms in x and y for each set of feet
    on the ground.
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
        self._start_rows = [tuple(row) for row in self.start.tolist()]
        self._start_xy = [(x, y) for x, y, _ in self._start_rows]
        self._shares = [self._share(k, 1) for k in range(self.swing_ticks)]  # the swing's shape, tick by tick
        self._plane_terms: dict[tuple[bool, ...], tuple[float, ...] | None] = {}
        self._twist, self._arc = Twist(0.0, 0.0), None  # this tick's twist and stance arc (`_stance_arc`)
        self._misses = [0] * n
        self.faults: list[str] = []
        """Messages of the faults found so far (a stuck switch), one per leg."""
        self.stop_reason: str | None = None
        """Set when the walk should stop (two misses in a row on one leg); cleared by `clear_stop`."""
        self.reset()

    def reset(self) -> None:
        """Every foot on the ground at its planned position, nothing followed (after a staged move)."""
        n = len(self.start)
        self._offset = [_ZERO] * n
        self.state = [FootState.BLIND if b else FootState.STANCE for b in self._blind]
        self.plane = (0.0, 0.0, 0.0)
        """(height mm, roll rad, pitch rad) of the plane through the feet on the ground, relative to the body's
        nominal, as last fitted: what the body is moving towards."""
        self._progress = [-1] * n  # ticks into the current swing, −1 in planned stance
        self._landed = [False] * n
        self._pressed_since_liftoff = [False] * n
        self._liftoff = [_ZERO] * n
        self._on_ground = [True] * n
        self._settle = [0.0] * n  # mm a foot on a step up still goes on along its swing
        self._lift_planned = list(self._start_rows)  # where the plan lifted each foot off
        self._lag = [_NO_LAG] * n  # mm the swing is behind its plan, over the ground, after touching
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
        if isinstance(contacts, np.ndarray):
            contacts = contacts.tolist()
        if touching is None:
            touching = contacts
        elif isinstance(touching, np.ndarray):
            touching = touching.tolist()
        planned, before, swing = step.position_rows, step.previous_rows, step.swing_list
        self._twist, self._arc = step.twist, None
        theta = -float(self._twist[1]) * self.dt  # the stance feet's rotation this tick (see `_stance_arc`)
        c, s = math.cos(theta), math.sin(theta)
        ticks = step.ticks  # of the schedule in this Δt: more than 1 for the steps home at rest
        progress, on_ground, offsets = self._progress, self._on_ground, self._offset
        feet, actual_before, new_offsets = [], [], []
        moved = False
        for i, lifted in enumerate(swing):
            p, b, o = planned[i], before[i], offsets[i]
            if o is _ZERO:
                actual = b
            else:  # where the foot really was
                b0, b1, b2 = b
                actual = (a0, a1, a2) = (b0 + o[0], b1 + o[1], b2 + o[2])
            actual_before.append(actual)
            if lifted:
                x, y, z = foot = self._swing(i, p, b, actual, contacts[i], touching[i], ticks)
                p0, p1, p2 = p
            else:
                pressed = contacts[i]
                if progress[i] >= 0 or not pressed:  # the swing ended this tick, or its switch is open
                    lower = self._stance(i, pressed, contacts, swing)
                else:
                    lower = 0.0
                    if not on_ground[i] and not self._blind[i] and self.state[i] is _STANCE:
                        on_ground[i] = True
                if o is _ZERO:
                    if lower == 0.0:  # on the ground where planned
                        feet.append(p)
                        new_offsets.append(_ZERO)
                        continue
                    (a0, a1, a2) = (b0, b1, b2) = b
                # The offset rides along with the stance feet: rotated by the tick's yaw, as the planner moves them.
                dx, dy, dz = a0 - b0, a1 - b1, a2 - b2 - lower
                p0, p1, p2 = p
                foot = (x, y, z) = (p0 + (c * dx - s * dy), p1 + (s * dx + c * dy), p2 + dz)
            feet.append(foot)
            d0, d1, d2 = x - p0, y - p1, z - p2
            if d0 or d1 or d2:  # (a NaN is true: it counts as a change)
                new_offsets.append((d0, d1, d2))
                moved = True
            else:
                new_offsets.append(_ZERO)
        if self._follow_ground(feet, planned, new_offsets):
            moved = True
        self._offset = new_offsets
        if not moved:  # every foot as planned
            return step
        return step.moved(feet, actual_before)

    def _stance_arc(self) -> tuple[float, float, float, float]:
        """Where a foot standing on the ground goes this tick: the stance feet's arc (arc_displacement of the
        negated twist, in its (c, s, ex, ey) form); worked out on first use in the tick."""
        if self._arc is None:
            forward, yaw = self._twist
            self._arc = arc_coefficients(-float(forward), -float(yaw), self.dt)
        return self._arc

    def _stance(self, i: int, pressed: bool, contacts: Sequence[bool], swing: Sequence[bool]) -> float:
        """A stance foot's end of swing and open switch; mm it is lowered this tick."""
        if self._progress[i] >= 0:  # the swing ended this tick
            self._end_swing(i)
            self._reached[i] = 0.0
        if self._blind[i] or self.state[i] is not _STANCE:
            return 0.0
        if pressed:
            self._on_ground[i] = True
            return 0.0
        if self._reached[i] < REACH and self._resting(contacts, swing):
            # Down, but its switch open while the body rests on the others (a neighbour landed low and lifted
            # the body off it, or the ground gave way): lowered until it presses again, out of the plane fit.
            lower = min(self.height_rate * self.dt, REACH - self._reached[i])
            self._reached[i] += lower
            self._on_ground[i] = False
            return lower
        return 0.0

    def _resting(self, contacts: Sequence[bool], swing: Sequence[bool]) -> bool:
        """The body rests on the ground: at least three stance feet with a working switch are pressed."""
        return sum(1 for i, lifted in enumerate(swing) if contacts[i] and not lifted and not self._blind[i]) >= 3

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

    def _lift_off(self, i: int, previous: Row, actual: Row, pressed: bool) -> None:
        self._progress[i] = 0
        self._landed[i] = False
        self._liftoff[i] = (actual[0] - previous[0], actual[1] - previous[1], actual[2] - previous[2])
        self._lift_planned[i] = tuple(previous)
        self._lag[i] = _NO_LAG
        self._pressed_since_liftoff[i] = bool(pressed)
        self._on_ground[i] = False
        if not self._blind[i]:
            self.state[i] = FootState.SWING

    def _swing(self, i: int, planned: Row, previous: Row, actual: Row, pressed: bool, touching: bool,
               ticks: int = 1) -> Row:
        k = self._progress[i]
        if k < 0:
            self._lift_off(i, previous, actual, pressed)
            k = 0
        self._progress[i] = k + ticks
        if self._landed[i]:  # touched down early: a stance foot until the plan's swing ends
            return self._touched_down(i, planned, previous, actual)
        # How far into the swing the foot was when the switch was read, and the swing's shape at the tick's end.
        done, s, rest, stretch, rise, depth, ahead = (
            self._shares[k] if ticks == 1 and k < self.swing_ticks else self._share(k, ticks))
        if not self._blind[i]:
            held = self._pressed_since_liftoff[i]
            if held and not pressed:
                held = self._pressed_since_liftoff[i] = False
            if held and done >= STUCK_AT:
                self._fault(i)
            elif pressed and done >= SEARCH_FROM and actual[2] - self._start_rows[i][2] <= self.step_height + 1e-9:
                self._landed[i] = True
                self._on_ground[i] = True
                self._misses[i] = 0
                self.state[i] = _STANCE
                self._settle[i] = SETTLE if actual[2] - self._start_rows[i][2] > STEP_UP else 0.0
                return self._touched_down(i, planned, previous, actual)
        # The plan's swing, with what the foot was off its plan at lift-off blended out (rest: 1 − smoothstep).
        px, py, pz = planned
        lx, ly, lz = self._liftoff[i]
        x, y, z = px + lx * rest, py + ly * rest, pz + lz * rest
        if self._blind[i]:
            return x, y, z
        # Clear what the foot may meet: up and down faster than the plan's h·sin(πs), the height held in
        # between, and the way forward mostly covered up there (smoothstep progress instead of even).
        ox, oy, _ = self._lift_planned[i]
        x += (px - ox) * stretch
        y += (py - oy) * stretch
        z += rise
        if s > SEARCH_FROM:
            z -= depth
            self.state[i] = _SEARCHING
        elif touching:
            # Touching something on the way up (a riser behind or in front): rise first, go on when free —
            # the foot stays put over the ground meanwhile instead of pushing into it.
            c, sn, ex, ey = self._stance_arc()
            hx, hy = c * actual[0] - sn * actual[1] + ex, sn * actual[0] + c * actual[1] + ey
            self._lag[i] = (x - hx, y - hy)
            return hx, hy, z
        lag = self._lag[i]
        if lag[0] != 0.0 or lag[1] != 0.0:  # caught up by the end of the swing
            shrink = rest / ahead if ahead > 0.0 else 0.0
            lag = self._lag[i] = (lag[0] * shrink, lag[1] * shrink)
            x -= lag[0]
            y -= lag[1]
        return x, y, z

    def _share(self, k: int, ticks: int) -> tuple[float, ...]:
        """The swing's shape `ticks` ticks on from tick k of it: (k/n; s, the share done at the tick's end;
        1 − smoothstep(s); the warp's stretch of the way forward and its rise, mm; the search's depth, mm;
        1 − smoothstep(k/n))."""
        n = self.swing_ticks
        s = min(k + ticks, n) / n
        blend = smoothstep(s)
        lift = math.sin(math.pi * s)
        rise, stretch = (self.step_height * (min(1.0, lift / _SIN_RISE) - lift), blend / s - 1.0) if WARP else (0.0, 0.0)
        depth = self.step_depth * ((s - SEARCH_FROM) / (1.0 - SEARCH_FROM)) ** DEPTH_POWER if s > SEARCH_FROM else 0.0
        return k / n, s, 1.0 - blend, stretch, rise, depth, 1.0 - smoothstep(k / n)

    def _touched_down(self, i: int, planned: Row, previous: Row, actual: Row) -> Row:
        """A foot on the ground during its planned swing: it stays put on the ground (moves as a stance foot) —
        after a touchdown on a step up, first `SETTLE` mm on along its swing, so it does not rest on the edge."""
        c, s, ex, ey = self._stance_arc()
        x, y, z = actual
        sx, sy = c * x - s * y + ex, s * x + c * y + ey
        if self._settle[i] <= 0.0:
            return sx, sy, z
        ax = x + (planned[0] - previous[0]) - sx  # over the ground
        ay = y + (planned[1] - previous[1]) - sy
        length = math.hypot(ax, ay)
        move = min(length, self._settle[i])
        self._settle[i] -= move
        if length > 0.0:
            sx += ax * (move / length)
            sy += ay * (move / length)
        return sx, sy, z

    def _fault(self, i: int) -> None:
        self._blind[i] = True
        self.state[i] = FootState.BLIND
        message = (f"{self.names[i]}: contact switch still pressed {STUCK_AT:.0%} into the swing (stuck or shorted?): "
                   "that leg walks blind from now on")
        self.faults.append(message)
        log.error("%s", message)

    # -- the body follows the ground -------------------------------------------------------------------
    def _follow_ground(self, feet: list[Row], planned: list[Row], offsets: list[Row]) -> bool:
        """The body moved one tick towards the plane through the feet on the ground: `feet` and their `offsets`
        from the plan moved in place; whether they moved."""
        fit = self._fit_plane(offsets)
        if fit is None:
            return False
        a, b, c = fit
        self.plane = (a, *plane_tilt(b, c))
        if a == 0.0 and b == 0.0 and c == 0.0:
            return False
        # No foothold's height changing faster than height_rate: the fastest of them (a NaN first stays, as in max()).
        fastest = -1.0
        for x, y in self._start_xy:
            rate = abs(a + b * x + c * y)
            if rate > fastest or fastest == -1.0:
                fastest = rate
        limit = self.height_rate * self.dt
        if fastest > limit:
            a, b, c = a * limit / fastest, b * limit / fastest, c * limit / fastest
        # The body moves up by a and tilts with the plane over feet that stay put: p → Rᵀ(p − t), row-vector form
        # (Rᵀ's row 0 column 1 is 0).
        (r00, _, r02), (r10, r11, r12), (r20, r21, r22) = _tilt_rotation(*plane_tilt(b, c))
        for i, (x, y, z) in enumerate(feet):
            z -= a
            feet[i] = (fx, fy, fz) = (x * r00 + y * r10 + z * r20, y * r11 + z * r21, x * r02 + y * r12 + z * r22)
            p0, p1, p2 = planned[i]
            d0, d1, d2 = fx - p0, fy - p1, fz - p2
            offsets[i] = (d0, d1, d2) if d0 or d1 or d2 else _ZERO
        return True

    def _fit_plane(self, offsets: list[Row]) -> tuple[float, float, float] | None:
        """Least squares z = a + b·x + c·y through the heights (offsets) of the feet on the ground (x, y at their
        starts); None without three of them off one line. The 3×3 normal equations by Cramer's rule, their terms
        in x and y kept per set of feet on the ground."""
        key = tuple(self._on_ground)
        terms = self._plane_terms.get(key, False)
        if terms is False:
            terms = self._plane_terms[key] = _plane_terms(self._start_xy, key)
        if terms is None:
            return None
        sz = sxz = syz = 0.0
        for i, x, y in terms[0]:
            z = offsets[i][2]
            if z != 0.0:  # (a zero adds nothing: the sums are never −0)
                sz, sxz, syz = sz + z, sxz + x * z, syz + y * z
        if sz == 0.0 and sxz == 0.0 and syz == 0.0:
            return 0.0, 0.0, 0.0
        _, n, sx, sy, sxx, sxy, syy, det, ca, cb, cc = terms
        # Cramer's rule on [[n, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]] · (a, b, c) = (sz, sxz, syz).
        a = (sz * ca - sx * (sxz * syy - sxy * syz) + sy * (sxz * sxy - sxx * syz)) / det
        b = (n * (sxz * syy - syz * sxy) - sz * cb + sy * (sx * syz - sxz * sy)) / det
        c = (n * (sxx * syz - sxy * sxz) - sx * (sx * syz - sxz * sy) + sz * cc) / det
        return a, b, c


def _plane_terms(xy: list[tuple[float, float]], down: tuple[bool, ...]) -> tuple | None:
    """The terms in x and y of the plane fit through the feet `down` at `xy` (mm): ((leg, x, y) of each foot down,
    n, Σx, Σy, Σx², Σxy, Σy², the determinant, the cofactors of Σz in a, b, c); None without three feet off one
    line."""
    n = sx = sy = sxx = sxy = syy = 0.0
    for (x, y), on in zip(xy, down, strict=True):
        if on:
            n += 1.0
            sx, sy, sxx, sxy, syy = sx + x, sy + y, sxx + x * x, sxy + x * y, syy + y * y
    if n < 3.0:
        return None
    det = n * (sxx * syy - sxy * sxy) - sx * (sx * syy - sxy * sy) + sy * (sx * sxy - sxx * sy)
    if abs(det) < 1e-6 * max(1.0, sxx * syy):
        return None
    legs = tuple((i, x, y) for i, ((x, y), on) in enumerate(zip(xy, down, strict=True)) if on)
    return (legs, n, sx, sy, sxx, sxy, syy, det, sxx * syy - sxy * sxy, sx * syy - sxy * sy,
            sx * sxy - sxx * sy)
