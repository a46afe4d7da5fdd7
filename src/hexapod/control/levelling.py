"""Levelling: a PI controller on roll and pitch whose output is a body-pose correction.

The error is the measured tilt minus the tilt the operator's pose commands
(`Command.pose`): a body told to lean 5° to the right is level when it leans
5°. With a deadband of `deadband_deg` (errors within it count as zero, larger
ones less the band, so the output is continuous) the correction is

    u = −(Kp·e + Ki·∫e dt),

clamped to ±`max_correction_deg` (the integral too: no wind-up) and moved by
at most `max_rate_deg`/s per tick. The robot adds it to the commanded pose,
so the pose limiter's bounds and workspace scaling apply to it (docs/model.md,
"Body pose"). While inactive (standing up, sitting down, an IMU that failed)
the correction returns to zero at the same rate.

Config in degrees ([levelling]); the interface in rad. The defaults (Kp 0.3,
Ki 2 s⁻¹) were tuned only in the MuJoCo simulation (see the README).
"""

from __future__ import annotations

import math

from hexapod.config import LevellingConfig
from hexapod.control.attitude import LEVEL, Tilt

__all__ = ["Levelling"]


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


class Levelling:
    """The PI levelling of [levelling], one `step` per control tick of `dt` s (see the module docstring)."""

    def __init__(self, config: LevellingConfig, dt: float) -> None:
        self.config = config
        self.dt = float(dt)
        self.kp = config.kp
        self.ki = config.ki
        self.deadband = math.radians(config.deadband_deg)
        self.limit = math.radians(config.max_correction_deg)
        self.rate = math.radians(config.max_rate_deg)
        self.correction = LEVEL
        """The correction (rad) to add to the commanded pose's roll and pitch."""
        self.error = LEVEL
        """The last error (measured − commanded, rad), before the deadband."""
        self._integral = [0.0, 0.0]

    def reset(self) -> None:
        self.correction = LEVEL
        self.error = LEVEL
        self._integral = [0.0, 0.0]

    def step(self, measured: Tilt | None, commanded: tuple[float, float] = LEVEL, *, active: bool = True) -> Tilt:
        """One tick: the correction for the measured tilt (rad); None or `active` False: back to zero.

        commanded: the (roll, pitch) rad the operator's pose asks for (a `Tilt` or a plain pair)."""
        if measured is None or not active:
            out = [self._towards(c, 0.0) for c in self.correction]
            self._integral = [_clamp(o, self.limit) for o in out]  # resumes from where the output is
            self.error = LEVEL
            self.correction = Tilt(*out)
            return self.correction
        errors = (measured[0] - commanded[0], measured[1] - commanded[1])
        # Per axis: the deadband (errors within it count as zero, larger ones less the band), then `_clamp` and
        # `_towards` written out as comparisons (builtin max/min cost ~10× as much; the same values for the finite
        # angles a working IMU gives): this runs every tick.
        band, limit, ki, kp, dt = self.deadband, self.limit, self.ki, self.kp, self.dt
        rate = self.rate * dt
        integral, correction = self._integral, self.correction
        out = []
        for axis in (0, 1):
            error = errors[axis]
            e = error - band if error > band else error + band if error < -band else math.copysign(0.0, error)
            held = integral[axis] - ki * e * dt
            held = integral[axis] = limit if held > limit else -limit if held < -limit else held
            wanted = held - kp * e
            wanted = limit if wanted > limit else -limit if wanted < -limit else wanted
            value = correction[axis]
            move = wanted - value
            out.append(value + (rate if move > rate else -rate if move < -rate else move))
        self.error = Tilt(*errors)
        self.correction = Tilt(*out)
        return self.correction

    def _towards(self, value: float, goal: float) -> float:
        step = self.rate * self.dt
        return value + _clamp(goal - value, step)
