"""Text tables for the terminal: the thesis' foot-velocity tables."""

from __future__ import annotations

import math

import numpy as np

from hexapod.config import RobotConfig
from hexapod.gait import Command, foot_velocities

__all__ = ["format_velocity_table"]


def format_velocity_table(config: RobotConfig, command: Command) -> str:
    """The thesis' Tables 5.1–5.3: per leg the start position (mm) and swing velocity (mm/s)."""
    feet = config.start_positions
    v = foot_velocities(feet, command)
    radius = "10⁹ (straight)" if math.isinf(command.radius) or abs(command.radius) >= 1e9 else f"{command.radius:g}"
    lines = [f"Foot velocities (protraction/swing; stance is the negative), v = {command.speed:g} mm/s, R = {radius} mm",
             f"{'leg':<16}{'s_x':>9}{'s_y':>9}{'v_x':>10}{'v_y':>10}{'|v|':>10}",
             f"{'':<16}{'[mm]':>9}{'[mm]':>9}{'[mm/s]':>10}{'[mm/s]':>10}{'[mm/s]':>10}"]
    v = np.round(v, 2) + 0.0  # no "-0.00" for the straight case's 1e-5 mm/s
    for leg, s, vi in zip(config.legs, feet, v, strict=True):
        lines.append(f"{leg.index + 1} {leg.name:<14}{s[0]:9.1f}{s[1]:9.1f}{vi[0]:10.2f}{vi[1]:10.2f}"
                     f"{np.hypot(vi[0], vi[1]):10.2f}")
    return "\n".join(lines)
