"""Figures of the thesis, reproduced from the model (extra `plot`: matplotlib).

Figs 5.1–5.3: foot velocity vectors at the start positions for R = 100, 500
and 10⁹ mm; Fig 5.4: one leg's joint angles over time; Fig 5.5: that foot's
path in the body frame. Units on every axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexapod.config import LEG_NAMES, RobotConfig
from hexapod.gait import THESIS_TRIPOD, Command, foot_velocities, simulate_gait

__all__ = ["plot_joint_angles", "plot_velocity_field", "write_thesis_figures"]


def _pyplot():
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise SystemExit("hexapod plot needs matplotlib: pip install 'hexapod[plot]'") from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_velocity_field(config: RobotConfig, speed: float, radius: float, path: Path) -> Path:
    """Figs 5.1–5.3: body outline, mount points, start positions and their swing velocity vectors."""
    plt = _pyplot()
    feet = config.start_positions
    v = foot_velocities(feet, Command(speed, radius))
    fig, ax = plt.subplots(figsize=(6, 6))
    origins = config.origins
    outline = origins[[0, 3, 4, 5, 2, 1, 0]]
    ax.plot(outline[:, 0], outline[:, 1], "k-", lw=1.5, label="body (mounts)")
    for i in range(6):
        ax.plot([origins[i, 0], feet[i, 0]], [origins[i, 1], feet[i, 1]], color="0.6", lw=1)
    ax.quiver(feet[:, 0], feet[:, 1], v[:, 0], v[:, 1], angles="xy", scale_units="xy", scale=2.0,
              color="tab:blue", label="v_i (swing): 1 mm drawn per 2 mm/s")
    ax.plot(feet[:, 0], feet[:, 1], "o", color="tab:red", label="feet (start)")
    for i in range(6):
        speed_i = np.hypot(*v[i, :2])
        ax.annotate(f"{i + 1}: {speed_i:.1f}", feet[i, :2], textcoords="offset points", xytext=(6, -12), fontsize=8)
    if abs(radius) < 2000:
        ax.plot([-radius], [0.0], "x", color="k", ms=10, label="arc centre")
    tips = feet[:, :2] + v[:, :2] / 2.0
    span = np.vstack((feet[:, :2], tips, origins))
    ax.set_xlim(span[:, 0].min() - 40, span[:, 0].max() + 40)
    ax.set_ylim(span[:, 1].min() - 40, span[:, 1].max() + 40)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm] (right)")
    ax.set_ylabel("y [mm] (forward)")
    label = "10⁹" if abs(radius) >= 1e9 else f"{radius:g}"
    ax.set_title(f"Foot velocities, R = {label} mm, v = {speed:g} mm/s")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="center", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_joint_angles(config: RobotConfig, path_angles: Path, path_foot: Path, *, leg: int = 0,
                      speed: float = 80.0, radius: float = 500.0, seconds: float = 5.0) -> tuple[Path, Path]:
    """Figs 5.4 and 5.5: one leg's q1, q2, q3 over `seconds` and its foot path in the body frame."""
    plt = _pyplot()
    periods = seconds / config.timing.gait_period
    run = simulate_gait(config.with_gait(THESIS_TRIPOD), Command(speed, radius), periods=periods, responsiveness="period")
    t, q, feet = run["t"], run["q"][:, leg], run["actual"][:, leg]
    fig, ax = plt.subplots(figsize=(7, 4))
    for j, name in enumerate(("q1 coxa", "q2 femur", "q3 tibia")):
        ax.plot(t, np.degrees(q[:, j]), label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("joint angle [deg]")
    ax.set_title(f"Leg {leg + 1} ({LEG_NAMES[leg]}) joint angles, v = {speed:g} mm/s, R = {radius:g} mm, "
                 f"T = {config.timing.gait_period:g} s")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path_angles, dpi=110)
    plt.close(fig)

    fig = plt.figure(figsize=(9, 4))
    ax1 = fig.add_subplot(1, 2, 1)
    ax1.plot(feet[:, 0], feet[:, 1], "-", color="tab:blue")
    ax1.plot(*config.start_positions[leg, :2], "o", color="tab:red", label="start")
    ax1.set_aspect("equal")
    ax1.set_xlabel("x [mm]")
    ax1.set_ylabel("y [mm]")
    ax1.set_title("foot path, top view")
    ax1.grid(True, alpha=0.3)
    ax1.legend()
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(feet[:, 1], feet[:, 2], "-", color="tab:blue")
    ax2.set_xlabel("y [mm]")
    ax2.set_ylabel("z [mm]")
    ax2.set_title("foot path, side view")
    ax2.grid(True, alpha=0.3)
    fig.suptitle(f"Leg {leg + 1} foot in the body frame over {seconds:g} s")
    fig.tight_layout()
    fig.savefig(path_foot, dpi=110)
    plt.close(fig)
    return path_angles, path_foot


def write_thesis_figures(config: RobotConfig, out: Path) -> list[Path]:
    """Write the PNGs of Figs 5.1–5.5 into `out`; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_velocity_field(config, 80.0, r, out / f"fig5_{i}_velocities_R{name}.png")
             for i, (r, name) in enumerate(((100.0, "100"), (500.0, "500"), (1e9, "1e9")), start=1)]
    paths.extend(plot_joint_angles(config, out / "fig5_4_joint_angles.png", out / "fig5_5_foot_path.png"))
    return paths
