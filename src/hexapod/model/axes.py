"""Sensor axes named as body axes: the mounting of an IMU (pure).

A chip's three axes are each named by the body axis they point along
(``"x"`` right, ``"y"`` forward, ``"z"`` up, with ``-`` for the opposite
way). `parse_axes` turns those names into the rotation that takes a vector in
chip axes into body axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["AXES_DEFAULT", "parse_axes"]

AXES_DEFAULT = ("x", "y", "z")
"""Chip axes as body axes: chip x = body x (right), y = forward, z = up."""


def parse_axes(axes: Sequence[str]) -> NDArray:
    """The 3×3 matrix M with body = M · chip, from three signed body-axis names per chip axis.

    ``axes[i]`` names the body axis that chip axis i points along, e.g.
    ("y", "-x", "z") for a chip mounted turned 90° counter-clockwise. Each body
    axis must appear once; ValueError otherwise.
    """
    if len(axes) != 3:
        raise ValueError(f"axes needs three entries (chip x, y, z), got {list(axes)!r}")
    m = np.zeros((3, 3))
    for chip, name in enumerate(axes):
        if not isinstance(name, str):
            raise ValueError(f"axes entry {name!r} is not one of x, y, z, -x, -y, -z")
        sign = -1.0 if name.startswith("-") else 1.0
        body = name.lstrip("+-")
        if body not in ("x", "y", "z"):
            raise ValueError(f"axes entry {name!r} is not one of x, y, z, -x, -y, -z")
        m["xyz".index(body), chip] = sign
    if not np.allclose(np.abs(m).sum(axis=1), 1.0):
        raise ValueError(f"axes {list(axes)!r} must name each body axis once")
    return m
