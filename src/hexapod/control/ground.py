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
_LEVEL = (0.0, 0.0, 0.0)
"""`GroundFinder.plane` where the feet on the ground are level (this very tuple)."""

Row = tuple[float, float, float] | list[float]
"""A foot's (x, y, z), mm."""


def plane_tilt(b: float, c: float) -> tuple[float, float]:
    """(roll, pitch) rad of the plane z = a + b·x + c·y, as the body pose counts them (+ roll = right side down)."""
    return -math.atan(b), math.atan(c)


class GroundFinder:
    """The feet's adaptation to the ground, one tick at a time (see the module docstring).

    start: (6, 3) mm the feet's start (nominal) positions; names: the legs'
    names for messages; swing_ticks: ticks per swing; dt: s; step_height,
    step_depth: mm; height_rate: mm/s. present: (6,) bool, the legs with a
    switch (the others walk blind).

    The tick works on plain float rows, leg by leg (numpy's per-call overhead
    dominates on six feet); the arrays are built where they leave it. What it
    keeps from tick to tick is where it put the feet (and the planner's rows
    it put them from): a foot on the ground moves from there on the stance
    arc of the tick's twist, as the planner moves its stance feet (the planner
    does, but at a period end, when a walk's end sets them home); a foot in
    the air is its plan plus what it is off it, worked out from its swing's
    record (what the foot was off its plan at lift-off, blended out). A foot
    exactly as planned is the planned row itself. The swing's shape (its
    blend, warp and search depth per tick of it) is worked out once, and so is
    the plane fit's inverse for each set of feet on the ground.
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
        self._reach = max(abs(x) for x, _ in self._start_xy), max(abs(y) for _, y in self._start_xy)
        self._shares = [self._share(k, 1) for k in range(self.swing_ticks)]  # the swing's shape, tick by tick
        self._plane_fits: dict[tuple[bool, ...], tuple[float, ...] | None] = {}
        # The tick's twist and the stance feet's arc over Δt (`_stance_arc`), kept while the twist holds.
        self._twist: Twist | None = None
        self._arc: tuple[float, float, float, float] | None = None
        self._misses = [0] * n
        self.faults: list[str] = []
        """Messages of the faults found so far (a stuck switch), one per leg."""
        self.stop_reason: str | None = None
        """Set when the walk should stop (two misses in a row on one leg); cleared by `clear_stop`."""
        self.reset()

    def reset(self) -> None:
        """Every foot on the ground at its planned position, nothing followed (after a staged move)."""
        n = len(self.start)
        # Where the last tick put the feet, and the planner's rows it put them from (None: every foot as planned).
        self._feet: list[Row] = []
        self._planned: list[Row] | None = None
        self.state = [FootState.BLIND if b else FootState.STANCE for b in self._blind]
        self.plane = _LEVEL
        """(height mm, roll rad, pitch rad) of the plane through the feet on the ground, relative to the body's
        nominal, as last fitted: what the body is moving towards."""
        self._progress = [-1] * n  # ticks into the current swing, −1 in planned stance
        # Each leg's swing (since its last lift-off): (touched down, its switch pressed since the lift-off, walking
        # blind, the x, y, z mm the foot was off its plan at lift-off — less any lag, `_held_back` —, the plan's x, y
        # mm then); read in one go on every tick of the swing, written on its events.
        self._swings = [(False, False, blind, 0.0, 0.0, 0.0, x, y)
                        for blind, (x, y, _) in zip(self._blind, self._start_rows, strict=True)]
        self._lifted = list(self._swings)  # each as it lifted off
        self._on_ground = [True] * n
        self._settle = [0.0] * n  # mm a foot on a step up still goes on along its swing
        self._reached = [0.0] * n  # mm a stance foot was lowered to close its switch again (`REACH`)

    def clear_stop(self) -> None:
        self.stop_reason = None

    @property
    def offset(self) -> NDArray:
        """(6, 3) mm where each foot is relative to where the planner has it."""
        if self._planned is None:
            return np.zeros((len(self.start), 3))
        return np.array(self._feet, dtype=float) - np.array(self._planned, dtype=float)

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
        if step.twist != self._twist:  # (held between the planner's ramps)
            self._twist, self._arc = step.twist, None
        c, s, ex, ey = self._arc or self._stance_arc()
        ticks = step.ticks  # of the schedule in this Δt: more than 1 for the steps home at rest
        progress, on_ground = self._progress, self._on_ground
        # Where the feet really were: where this finder put them last tick, while the planner goes on from the
        # rows it planned then (else its new rows, each foot as far off them as it was off the old ones).
        actual_before = self._feet if before is self._planned else self._placed(before)
        feet = list(planned)  # (a foot as planned is left as it is: the very row)
        moved = False
        sz = sxz = syz = 0.0  # the sums of the heights of the feet on the ground, for the plane fit (`_follow_ground`)
        shape_k = -1
        for i, (lifted, pressed, (p0, p1, p2), previous, actual, k, record) in enumerate(
                zip(swing, contacts, planned, before, actual_before, progress, self._swings, strict=True)):
            if lifted:
                if k < 0:
                    record = self._lift_off(i, previous, actual, pressed)
                    k = 0
                progress[i] = k + ticks
                if k != shape_k:  # (the feet that lifted off together share it)
                    shape_k = k
                    done, searching, rest, stretch, height = (
                        self._shares[k] if ticks == 1 and k < self.swing_ticks else self._share(k, ticks))
                landed, held, walks_blind, lx, ly, lz, ox, oy = record
                if pressed and not (landed or walks_blind):
                    landed = self._pressed_in_swing(i, done, actual)
                    if not landed:  # (it may have turned blind)
                        _, held, walks_blind, lx, ly, lz, ox, oy = self._swings[i]
                elif held and not pressed:
                    held = False
                    self._swings[i] = (landed, held, walks_blind, lx, ly, lz, ox, oy)
                if not landed:
                    # The plan's swing, with what the foot was off its plan at lift-off blended out (rest:
                    # 1 − smoothstep(s), s the share of the swing done by the tick's end).
                    if walks_blind:
                        d0, d1, d2 = lx * rest, ly * rest, lz * rest
                    else:
                        # Clear what the foot may meet: up and down faster than the plan's h·sin(πs), the height
                        # held in between, and the way forward mostly covered up there (smoothstep progress
                        # instead of even).
                        d0, d1, d2 = lx * rest + (p0 - ox) * stretch, ly * rest + (p1 - oy) * stretch, lz * rest + height
                        if searching:
                            self.state[i] = _SEARCHING
                        elif touching[i]:
                            d0, d1 = self._held_back(i, planned[i], actual, d0, d1, rest)
                    if d0 or d1 or d2:  # (a NaN is true: it counts as a change)
                        feet[i] = (p0 + d0, p1 + d1, p2 + d2)
                        moved = True
                    continue  # (in the air: out of the plane fit)
                # On the ground (touched down early): a stance foot until the plan's swing ends, staying put on the
                # ground (after a touchdown on a step up, first on along its swing: `_settled`).
                x, y, fz = actual
                feet[i] = (c * x - s * y + ex, s * x + c * y + ey, fz)
                if self._settle[i] > 0.0:
                    feet[i] = self._settled(i, planned[i], previous, actual, feet[i])
            else:
                if pressed and k < 0 and on_ground[i]:  # standing on the ground
                    if actual is previous:  # where planned
                        continue
                    x, y, fz = actual
                else:  # the swing ended this tick, its switch is open, or it is not on the ground (found none)
                    lower = self._stance(i, pressed, contacts, swing)
                    if actual is previous and lower == 0.0:
                        continue
                    x, y, fz = actual
                    fz -= lower
                if not step.period_end:  # on the ground, it moves as the planner moves its stance feet (not set
                    # home at a walk's end)
                    feet[i] = (c * x - s * y + ex, s * x + c * y + ey, fz)
                else:  # as far off the plan as it was, rotated by the tick's yaw
                    b0, b1, b2 = previous
                    dx, dy = x - b0, y - b1
                    fz = p2 + (fz - b2)
                    feet[i] = (p0 + (c * dx - s * dy), p1 + (s * dx + c * dy), fz)
            moved = True
            d2 = fz - p2
            if d2 and on_ground[i]:  # (a zero adds nothing: the sums are never −0)
                x, y = self._start_xy[i]
                sz, sxz, syz = sz + d2, sxz + x * d2, syz + y * d2
        if sz or sxz or syz:  # (a NaN is true)
            if self._follow_ground(feet, planned, sz, sxz, syz):
                moved = True
        elif self.plane is not _LEVEL and self._fit() is not None:  # level, and not too few feet to tell
            self.plane = _LEVEL
        self._planned = planned
        if not moved:  # every foot as planned
            self._feet = planned
            return step
        self._feet = feet
        return step.moved(feet, actual_before)

    def _placed(self, rows: list[Row]) -> list[Row]:
        """The feet where this finder put them last tick, moved with the plan onto its `rows`."""
        if self._planned is None:
            return rows
        placed = []
        for row, foot, old in zip(rows, self._feet, self._planned, strict=True):
            placed.append(row if foot is old else
                          (row[0] + (foot[0] - old[0]), row[1] + (foot[1] - old[1]), row[2] + (foot[2] - old[2])))
        return placed

    def _stance_arc(self) -> tuple[float, float, float, float]:
        """Where a foot standing on the ground goes this tick: the stance feet's arc (arc_displacement of the
        negated twist, in its (c, s, ex, ey) form), as the planner moves them; kept while the twist holds."""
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
        if self._blind[i] or self._swings[i][0]:
            self._on_ground[i] = True
            return
        self._misses[i] += 1
        self.state[i] = FootState.NO_GROUND
        log.warning("%s found no ground %.0f mm below its nominal touchdown height (%d in a row)",
                    self.names[i], self.step_depth, self._misses[i])
        if self._misses[i] >= MISSES_TO_STOP and self.stop_reason is None:
            self.stop_reason = f"{self.names[i]} found no ground {self._misses[i]} swings in a row"

    def _lift_off(self, i: int, previous: Row, actual: Row, pressed: bool) -> tuple:
        """A swing begins, the plan's foot lifting off `previous`, the foot at `actual`: its record (`_swings`)."""
        self._progress[i] = 0
        x, y, z = previous
        self._swings[i] = self._lifted[i] = record = (False, bool(pressed), self._blind[i], actual[0] - x,
                                                      actual[1] - y, actual[2] - z, x, y)
        self._on_ground[i] = False
        if not self._blind[i]:
            self.state[i] = FootState.SWING
        return record

    def _pressed_in_swing(self, i: int, done: float, actual: Row) -> bool:
        """A swing foot's switch pressed, `done` into the swing, the foot at `actual`: whether it touched down (in
        the second half, at most step_height above nominal); pressed since the lift-off after `STUCK_AT`, a fault."""
        _, held, *lift = self._swings[i]
        if held:
            if done >= STUCK_AT:
                self._fault(i)
                # Blind, it follows the plan from its lift-off (what it lagged behind forgotten), as a blind leg does.
                self._swings[i] = (False, True, True, *self._lifted[i][3:])
            return False
        if done >= SEARCH_FROM and actual[2] - self._start_rows[i][2] <= self.step_height + 1e-9:
            self._swings[i] = (True, False, *lift)
            self._on_ground[i] = True
            self._misses[i] = 0
            self.state[i] = _STANCE
            self._settle[i] = SETTLE if actual[2] - self._start_rows[i][2] > STEP_UP else 0.0
            return True
        return False

    def _held_back(self, i: int, planned: Row, actual: Row, dx: float, dy: float, rest: float) -> tuple[float, float]:
        """Touching something on the way up (a riser behind or in front): the foot rises first and goes on when
        free — it stays put over the ground meanwhile instead of pushing into it (its offset (dx, dy) from
        `planned` in the swing becomes the returned one), and is as far behind its plan then, shrinking as
        what it was off at lift-off does (`rest`: caught up by the end of the swing)."""
        c, s, ex, ey = self._stance_arc()
        x, y, _ = actual
        hx, hy = c * x - s * y + ex - planned[0], s * x + c * y + ey - planned[1]
        landed, held, blind, lx, ly, lz, ox, oy = self._swings[i]
        self._swings[i] = (landed, held, blind, lx - (dx - hx) / rest, ly - (dy - hy) / rest, lz, ox, oy)
        return hx, hy

    def _share(self, k: int, ticks: int) -> tuple:
        """The swing's shape `ticks` ticks on from tick k of it: (k/n; whether it searches by the tick's end, s >
        `SEARCH_FROM`, s the share done then; 1 − smoothstep(s); the warp's stretch of the way forward; its rise
        less the search's depth, mm)."""
        n = self.swing_ticks
        s = min(k + ticks, n) / n
        blend = smoothstep(s)
        lift = math.sin(math.pi * s)
        rise, stretch = (self.step_height * (min(1.0, lift / _SIN_RISE) - lift), blend / s - 1.0) if WARP else (0.0, 0.0)
        depth = self.step_depth * ((s - SEARCH_FROM) / (1.0 - SEARCH_FROM)) ** DEPTH_POWER if s > SEARCH_FROM else 0.0
        return k / n, s > SEARCH_FROM, 1.0 - blend, stretch, rise - depth

    def _settled(self, i: int, planned: Row, previous: Row, actual: Row, put: Row) -> Row:
        """A foot that touched down on a step up during its swing, moved this tick as a stance foot from `actual` to
        `put`: first `SETTLE` mm on along its swing (the plan's way from `previous` to `planned`, over the ground),
        so it does not rest on the step's edge."""
        x, y, z = actual
        sx, sy, _ = put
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
    def _follow_ground(self, feet: list[Row], planned: list[Row], sz: float, sxz: float, syz: float) -> bool:
        """The body moved one tick towards the plane through the feet on the ground: `feet` moved in place;
        whether they moved.

        The plane z = a + b·x + c·y is the least-squares one through the heights z (off the plan) of the feet on the
        ground, x and y at their starts (Σz, Σxz, Σyz given, not all 0): the 3×3 normal equations, their inverse
        kept per set of feet on the ground (`_plane_fit`); none without three of them off one line.
        """
        fit = self._fit()
        if fit is None:
            return False
        m00, m01, m02, m11, m12, m22 = fit
        a, b, c = m00 * sz + m01 * sxz + m02 * syz, m01 * sz + m11 * sxz + m12 * syz, m02 * sz + m12 * sxz + m22 * syz
        roll, pitch = -math.atan(b), math.atan(c)  # (plane_tilt)
        self.plane = (a, roll, pitch)
        if a == 0.0 and b == 0.0 and c == 0.0:
            return False
        # No foothold's height changing faster than height_rate: the fastest of them (a NaN first stays, as in max()),
        # unless none can be (|a + b·x + c·y| ≤ |a| + |b|·max |x| + |c|·max |y|; a NaN is never within).
        limit = self.height_rate * self.dt
        reach_x, reach_y = self._reach
        tilt = (b if b >= 0.0 else -b) * reach_x + (c if c >= 0.0 else -c) * reach_y
        if not (a if a >= 0.0 else -a) + tilt <= limit:
            fastest = -1.0
            for x, y in self._start_xy:
                rate = abs(a + b * x + c * y)
                if rate > fastest or fastest == -1.0:
                    fastest = rate
            if fastest > limit:
                a, b, c = a * limit / fastest, b * limit / fastest, c * limit / fastest
                roll, pitch = -math.atan(b), math.atan(c)
        # The body moves up by a and tilts with the plane over feet that stay put: p → Rᵀ(p − t), R = Rx(pitch)·Ry(roll)
        # the body pose's rotation without yaw (hexapod.model.body_pose): rows (cr, 0, sr), (sp·sr, cp, −sp·cr),
        # (−cp·sr, sp, cp·cr).
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        spsr, spcr, cpsr, cpcr = sp * sr, sp * cr, cp * sr, cp * cr
        # Only a move without a tilt to speak of can leave a foot exactly as planned: the planned row then (as
        # planned, it takes the plan's twist on).
        for i, (x, y, z) in enumerate(feet):
            z -= a
            feet[i] = (x * cr + y * spsr - z * cpsr, y * cp + z * sp, x * sr - y * spcr + z * cpcr)
        if tilt < 1e-9:
            for i, foot in enumerate(feet):
                if foot == tuple(planned[i]):
                    feet[i] = planned[i]
        return True

    def _fit(self) -> tuple[float, ...] | None:
        """`_plane_fit` for the feet on the ground now, kept per set of them."""
        key = tuple(self._on_ground)
        fit = self._plane_fits.get(key, False)
        if fit is False:
            fit = self._plane_fits[key] = _plane_fit(self._start_xy, key)
        return fit


def _plane_fit(xy: list[tuple[float, float]], down: tuple[bool, ...]) -> tuple[float, ...] | None:
    """The inverse of the plane fit's normal equations [[n, Σx, Σy], [Σx, Σx², Σxy], [Σy, Σxy, Σy²]] through the
    feet `down` at `xy` (mm), a symmetric matrix: its entries 00, 01, 02, 11, 12, 22; None without three feet off
    one line."""
    n = sx = sy = sxx = sxy = syy = 0.0
    for (x, y), on in zip(xy, down, strict=True):
        if on:
            n += 1.0
            sx, sy, sxx, sxy, syy = sx + x, sy + y, sxx + x * x, sxy + x * y, syy + y * y
    if n < 3.0:
        return None
    # The cofactors (the matrix is symmetric, so is its adjugate).
    c00, c01, c02 = sxx * syy - sxy * sxy, sxy * sy - sx * syy, sx * sxy - sxx * sy
    c11, c12, c22 = n * syy - sy * sy, sx * sy - n * sxy, n * sxx - sx * sx
    det = n * c00 + sx * c01 + sy * c02
    if abs(det) < 1e-6 * max(1.0, sxx * syy):
        return None
    return c00 / det, c01 / det, c02 / det, c11 / det, c12 / det, c22 / det
