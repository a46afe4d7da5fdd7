"""The two small shapes the model uses everywhere: the smoothstep easing and the angle wrap.

Plain Python floats and numpy arrays alike (the wrap), so the per-tick float
kernels and their numpy twins share one formula.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

__all__ = ["TAU", "smoothstep", "wrap_angle"]

TAU = 2 * math.pi
"""One turn in rad."""

Angle = TypeVar("Angle", float, np.ndarray)


def smoothstep(x: float) -> float:
    """3x² − 2x³ for x clamped to [0, 1]: 0 → 0, 1 → 1, zero slope at both ends, peak slope 1.5 at x = ½."""
    x = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x  # min(max(x, 0), 1) without two builtin calls (NaN stays NaN)
    return x * x * (3.0 - 2.0 * x)


def wrap_angle(angle: Angle, centre: float | np.ndarray = 0.0, turn: float = TAU) -> Angle:
    """`angle` moved by whole turns into [centre − turn/2, centre + turn/2).

    rad by default; pass turn = 360.0 for degrees. `centre` (same unit) may be an
    array broadcasting with `angle`: a joint angle kept continuous with the last
    one is ``wrap_angle(q, q_previous)``.
    """
    half = turn / 2
    return centre + (angle - centre + half) % turn - half
