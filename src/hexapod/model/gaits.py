"""Gaits as data: duty factor β, each leg's lift-off phase φ, and where the stride lies (docs/model.md, "Gaits").

A gait cycle is the time 0 ≤ t < 1 (a fraction of the cycle). Leg i lifts off
at φ_i, swings for 1 − β and is in stance for β. Legs 1–6 (indices 0…5) are
left front, left middle, left rear, right front, right middle, right rear.

Every swing lasts the thesis' T/2, so a cycle lasts (T/2)/(1 − β) and, on a
grid of n ticks per swing, N = round(n/(1 − β)) ticks. Pure data and
arithmetic: `hexapod.gait` schedules and plans with it, the robot description
adds gaits of its own (``[gaits.NAME]``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType

__all__ = ["BUILTIN_GAITS", "MIN_STANCE", "THESIS_TRIPOD", "Anchor", "Gait", "cycle_ticks", "min_stance", "tick_stance_counts"]

MIN_STANCE = 3
"""Feet that must be down at every instant of a gait (a support triangle at the least)."""


class Anchor(StrEnum):
    """Where a foot's start (home) position lies on its stride.

    START: every foot is at home at the start of each cycle — the thesis'
    tripod, whose legs 1, 3, 5 stride ahead of home and 2, 4, 6 behind it, so
    that the reset to the start pose at each period end applies.
    CENTRE: home is the middle of every stance stroke (Phoenix, Syropod): the
    support polygon stays centred on the body and a leg's workspace is used
    from both sides.
    """

    START = "start"
    CENTRE = "centre"


@dataclass(frozen=True)
class Gait:
    """One gait: name, duty factor β ∈ (0, 1), lift-off phases φ ∈ [0, 1) of legs 1–6, the stride's anchor.

    Raises ValueError naming the problem when β or a φ is out of range or
    fewer than `MIN_STANCE` feet would be down at some instant.
    """

    name: str
    duty: float
    phase: tuple[float, float, float, float, float, float]
    anchor: Anchor = Anchor.CENTRE

    def __post_init__(self) -> None:
        object.__setattr__(self, "phase", tuple(float(p) for p in self.phase))
        object.__setattr__(self, "anchor", Anchor(self.anchor))
        if not self.name:
            raise ValueError("a gait needs a name")
        if not (isinstance(self.duty, (int, float)) and 0.0 < self.duty < 1.0):
            raise ValueError(f"gait {self.name!r}: duty β = {self.duty!r} must lie in (0, 1)")
        if len(self.phase) != 6:
            raise ValueError(f"gait {self.name!r}: phase needs 6 lift-off phases (legs 1–6), got {len(self.phase)}")
        for i, p in enumerate(self.phase):
            if not (math.isfinite(p) and 0.0 <= p < 1.0):
                raise ValueError(f"gait {self.name!r}: phase[{i}] (leg {i + 1}) = {p!r} must lie in [0, 1)")
        fewest, at = min_stance(self.duty, self.phase)
        if fewest < MIN_STANCE:
            raise ValueError(f"gait {self.name!r}: only {fewest} feet are down at cycle phase {at:.3f}; "
                             f"a gait needs at least {MIN_STANCE} down at every instant")

    @property
    def swing_fraction(self) -> float:
        """1 − β: the part of the cycle a foot is in the air."""
        return 1.0 - self.duty

    def cycle_time(self, swing_time: float) -> float:
        """s, one cycle when every swing lasts `swing_time` s: swing_time / (1 − β)."""
        return swing_time / (1.0 - self.duty)


def min_stance(duty: float, phase: Sequence[float]) -> tuple[int, float]:
    """(fewest feet down, a cycle phase where that happens) over the whole continuous cycle.

    The count only changes at lift-offs φ_i and touchdowns φ_i + 1 − β, so it is
    evaluated between each pair of neighbouring events.
    """
    swing = 1.0 - duty
    events = sorted({round(p % 1.0, 12) for p in phase} | {round((p + swing) % 1.0, 12) for p in phase})
    events.append(events[0] + 1.0)
    fewest, at = len(phase) + 1, 0.0
    for a, b in itertools.pairwise(events):
        t = 0.5 * (a + b) % 1.0
        down = sum(1 for p in phase if (t - p) % 1.0 >= swing)
        if down < fewest:
            fewest, at = down, t
    return fewest, at


def cycle_ticks(gait: Gait, swing_ticks: int) -> tuple[int, tuple[int, ...]]:
    """(ticks per cycle N, each leg's lift-off tick) on a grid of `swing_ticks` ticks per swing."""
    n = int(swing_ticks)
    cycle = round(n / (1.0 - gait.duty))
    return cycle, tuple(round(p * cycle) % cycle for p in gait.phase)


def tick_stance_counts(gait: Gait, swing_ticks: int) -> list[int]:
    """Feet down during each tick of the cycle (a leg lifting off at tick L swings in ticks L … L + n − 1)."""
    cycle, liftoff = cycle_ticks(gait, swing_ticks)
    return [sum(1 for lift in liftoff if (k - lift) % cycle >= swing_ticks) for k in range(cycle)]


def _table(*gaits: Gait) -> Mapping[str, Gait]:
    return MappingProxyType({g.name: g for g in gaits})


THESIS_TRIPOD = Gait("thesis", 1 / 2, (0.0, 1 / 2, 0.0, 1 / 2, 0.0, 1 / 2), Anchor.START)
"""The thesis' tripod exactly (docs/model.md, "The tripod gait"): legs 1, 3, 5 stride ahead of their start
positions, 2, 4, 6 behind them, every foot home at each period end.

Not in the walking table: its strides make left and right arcs differ (a mirrored left arc swaps the roles
of the two tripods) and its support margin is 20 mm where the centred tripod's is 47 mm (a 60 mm stride).
`hexapod plan --drift` and the golden trace use it; a description walks it with `RobotConfig.with_gait`
or ``[gaits.thesis] duty = 0.5, phase = [0, 0.5, 0, 0.5, 0, 0.5], anchor = "start"``."""

BUILTIN_GAITS: Mapping[str, Gait] = _table(
    # The thesis' schedule (legs 1, 3, 5 swing in the first half, 2, 4, 6 in the second), its strides centred on
    # the start positions as in Phoenix and Syropod (docs/model.md, "Gaits": why).
    Gait("tripod", 1 / 2, (0.0, 1 / 2, 0.0, 1 / 2, 0.0, 1 / 2)),
    # Syropod / Phoenix: pairs of diagonal legs, two swinging at a time in three steps.
    Gait("tetrapod", 2 / 3, (0.0, 2 / 3, 1 / 3, 1 / 3, 2 / 3, 0.0)),
    # A wave on each side, the sides half a swing apart: two legs in the air, overlapping.
    Gait("ripple", 2 / 3, (2 / 3, 1 / 3, 0.0, 1 / 6, 5 / 6, 1 / 2)),
    # One leg at a time, rear to front, left then right: five feet down at every instant.
    Gait("wave", 5 / 6, (1 / 3, 1 / 6, 0.0, 5 / 6, 2 / 3, 1 / 2)),
)
"""The four gaits of the literature, by name; tripod first (the default)."""
