"""The support polygon of the feet on the ground and the static stability margin (docs/model.md, "Stability margin").

Plain floats: called every control tick on at most six points, where numpy's
per-call overhead would dominate. Units mm, body frame (x right, y forward).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

__all__ = ["stability_margin", "support_polygon"]


def _cross(o: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def support_polygon(points: Iterable[Sequence[float]]) -> list[tuple[float, float]]:
    """The convex hull of the points' (x, y), counter-clockwise, without collinear points (Andrew's monotone chain)."""
    pts = sorted({(float(p[0]), float(p[1])) for p in points})
    if len(pts) < 3:
        return pts
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def stability_margin(points: Iterable[Sequence[float]], centre: Sequence[float] = (0.0, 0.0)) -> float:
    """mm: the smallest distance from `centre` to an edge of the support polygon of `points`; negative outside.

    Outside, it is minus the distance beyond the edge line that the centre
    lies farthest beyond. Fewer than three points not on one line support
    nothing: -inf.
    """
    pts = [(float(p[0]), float(p[1])) for p in points]
    if len(pts) == 3:  # a tripod's triangle, every tick: the hull is the points themselves, counter-clockwise
        a, b, c = pts
        turn = _cross(a, b, c)
        if turn == 0.0:
            return -math.inf
        hull = [a, b, c] if turn > 0.0 else [a, c, b]
    else:
        hull = support_polygon(pts)
        if len(hull) < 3:
            return -math.inf
    cx, cy = float(centre[0]), float(centre[1])
    margin = math.inf
    for k, a in enumerate(hull):
        b = hull[(k + 1) % len(hull)]
        ex, ey = b[0] - a[0], b[1] - a[1]
        # Counter-clockwise: the inside is to the left of each edge.
        margin = min(margin, (ex * (cy - a[1]) - ey * (cx - a[0])) / math.hypot(ex, ey))
    return margin
