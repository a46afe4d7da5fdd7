"""Text tables for the terminal: the thesis' foot-velocity tables, a gait's limits and stability margin."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hexapod.config import RobotConfig
from hexapod.gait import Command, GaitPlanner, foot_velocities
from hexapod.model.support import stability_margin

__all__ = ["format_gait_table", "format_velocity_table", "walk_margins"]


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


def walk_margins(planner: GaitPlanner, command: Command, cycles: int = 2) -> tuple[float, int]:
    """(smallest stability margin mm, fewest feet down) over the last of `cycles` cycles walking `command`.

    The planner starts from standing; the earlier cycles let the twist ramp up
    and every foot step into its stride. Kinematics only (the planned feet).
    """
    planner.set_command(command)
    n = planner.schedule.ticks_per_period
    worst, fewest = math.inf, 6
    for k in range(cycles * n):
        step = planner.step()
        if k >= (cycles - 1) * n:
            down = step.positions[~step.swing]
            worst = min(worst, stability_margin(down.tolist()))
            fewest = min(fewest, len(down))
    return worst, fewest


def format_gait_table(config: RobotConfig, name: str, command: Command) -> str:
    """`hexapod plan --gait NAME`: the gait's timing, its limits (top speeds) and its stability margin."""
    gait = config.gaits[name]
    planner = GaitPlanner.from_config(config, responsiveness="tick")
    planner.set_command(Command(gait=name))
    schedule = planner.schedule
    dt = planner.dt
    cycle, swing, stance = (schedule.ticks_per_period * dt, schedule.swing_ticks * dt, schedule.stance_ticks * dt)
    phases = ", ".join(f"{p:.3f}" for p in gait.phase)
    lines = [f"Gait {name}: duty β = {gait.duty:.3f}, lift-off phases φ (legs 1–6) = {phases}, stride anchored at "
             f"the {gait.anchor.value} of the stance",
             f"  cycle {cycle:.2f} s = swing {swing:.2f} s + stance {stance:.2f} s; a swing foot moves "
             f"{schedule.swing_speed_ratio:.2f}× as fast as in stance"]
    g = config.gait
    lines.append(f"  limits (max_speed {g.max_speed:.0f} mm/s, max_foot_speed {g.max_foot_speed:.0f} mm/s, "
                 f"max_spin {g.max_spin:.2f} rad/s, workspace margin {g.workspace_margin:.0f} mm):")
    probes = [("straight", Command(1e4, gait=name)), ("R = +500 mm", Command(1e4, 500.0, gait=name)),
              ("R = -500 mm", Command(1e4, -500.0, gait=name)), ("spin", Command.spin(100.0))]
    for label, probe in probes:
        limited = planner.set_command(probe)
        forward, yaw = limited.command.twist
        top = f"{yaw:+.3f} rad/s" if label == "spin" else f"{forward:.1f} mm/s"
        lines.append(f"    {label:<12} up to {top}  ({'; '.join(limited.reasons[-1:])})")
    wanted = dataclasses.replace(command, gait=name)
    limited = planner.set_command(wanted)
    if limited.limited:
        lines.append(f"  this command: scaled by {limited.scale:.3f} to {limited.command.describe()}: "
                     + "; ".join(limited.reasons))
    else:
        lines.append(f"  this command: {command.describe()} within the limits")
    standing = stability_margin(config.start_positions.tolist())
    margin, fewest = walk_margins(GaitPlanner.from_config(config, responsiveness="tick"),
                                  dataclasses.replace(limited.command, gait=name))
    lines.append(f"  stability margin (body centre to the support polygon's nearest edge): standing {standing:.1f} mm; "
                 f"walking {limited.command.describe()}: at least {margin:.1f} mm with at least {fewest} feet down")
    return "\n".join(lines)
