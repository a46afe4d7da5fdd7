"""`make demo` / `hexapod demo`: the controller walks a scripted tour in the MuJoCo simulation.

The tour — straight, arc left, arc right, spin in place, stop, then the body
pose: standing raised and rolled, pitched nose down, a walk lowered and nose
up, and back to level — runs the real `Robot` on the simulated PCA9685 boards
(`hexapod.sim`) in lockstep with the physics, faster than real time. It
prints the summary per segment and writes into --out: summary.json, the
pictures (sim_path.png: body path against the commanded arcs; sim_feet.png:
foot trajectories; sim_joints.png: joint angles, servo target vs simulated;
sim_body.png: height, attitude (against the executed body pose), speed and
yaw rate over time), sim_walk.gif where an OpenGL context can be had
(MUJOCO_GL=egl or osmesa), and the thesis' figures 5.1–5.5 with its velocity
tables.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from hexapod.app.exitcode import ExitCode
from hexapod.app.tables import format_velocity_table
from hexapod.config import LEG_NAMES, RobotConfig
from hexapod.gait import Command
from hexapod.model.body_pose import BodyPose

__all__ = ["TOUR", "demo", "pick_gl_backend", "plot_body", "plot_feet", "plot_joints", "plot_path", "run_tour",
           "write_gif"]

TOUR = (
    ("straight", Command(80.0), 8.0),
    ("arc left R=+500", Command(80.0, 500.0), 10.0),
    ("arc right R=-500", Command(80.0, -500.0), 10.0),
    ("spin +0.5 rad/s", Command.spin(0.5), 6.0),
    ("stop", Command.stop(), 3.0),
    ("pose z +30 mm roll +10°", Command.stop(pose=BodyPose(z=30.0, roll=math.radians(10.0))), 3.0),
    ("pose z +30 mm pitch -8°", Command.stop(pose=BodyPose(z=30.0, pitch=math.radians(-8.0))), 3.0),
    ("walk z -20 mm pitch +5°", Command(80.0, pose=BodyPose(z=-20.0, pitch=math.radians(5.0))), 6.0),
    ("level, stop", Command.stop(), 3.0),
)
"""(name, command, seconds) of the demo tour, after standing up; it sits down afterwards."""

_SEGMENT_COLOURS = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:gray", "tab:olive", "tab:cyan", "tab:pink",
                    "tab:brown", "tab:orange")
_LEG_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def run_tour(config: RobotConfig, tour=TOUR, *, integration: str | None = None):
    """Stand up, walk the tour, sit down; returns (simulation, robot, [(name, start s, end s)], wall s)."""
    from hexapod.robot import Robot
    from hexapod.sim import Segment, Simulation, run_segments, stand_up

    sim = Simulation(config)
    robot = Robot(config, sim.bus, integration=integration)
    wall = time.perf_counter()
    t_stand = stand_up(sim, robot)
    windows = [("stand up", 0.0, t_stand)]
    windows += run_segments(sim, robot, [Segment(name, command, seconds) for name, command, seconds in tour])
    t_sit = sim.clock()
    robot.shutdown()
    while not robot.is_off and sim.clock() < t_sit + 20.0:
        robot.step(None)
        sim.advance(robot.dt)
    sim.advance(0.5)
    windows.append(("sit down", t_sit, sim.clock()))
    return sim, robot, windows, time.perf_counter() - wall


TERRAIN = "slope:8"
"""The terrain walk after the tour: an 8° slope rising to the left, walked across."""
TERRAIN_STAND = 3.0
"""s standing on it before walking (the levelling settles)."""
TERRAIN_WALK = (Command(80.0), 8.0)


def with_sensors(config: RobotConfig) -> RobotConfig:
    """The robot description with its foot-contact switches, its IMU and the levelling on."""
    return config.replace(contacts=dataclasses.replace(config.contacts, enabled=True),
                          imu=dataclasses.replace(config.imu, enabled=True),
                          levelling=dataclasses.replace(config.levelling, enabled=True))


def run_terrain_walk(config: RobotConfig, terrain: str = TERRAIN, *, sensing: bool = True):
    """Stand on `terrain` for TERRAIN_STAND s, walk TERRAIN_WALK across it; with `sensing` the switches (gpiozero
    MockFactory pins driven by the feet) and the levelling are on. Returns (simulation, [(name, start s, end s)])."""
    from gpiozero.pins.mock import MockFactory

    from hexapod.robot import Robot
    from hexapod.sim import Segment, Simulation, Terrain, run_segments, stand_up

    config = with_sensors(config) if sensing else config
    sim = Simulation(config, terrain=Terrain.parse(terrain))
    pins = MockFactory()
    sim.connect_contact_pins(pins, [leg.contact_pin for leg in config.legs])
    robot = Robot(config, sim.bus, pin_factory=pins)
    stand_up(sim, robot, settle=0.0)
    command, seconds = TERRAIN_WALK
    windows = run_segments(sim, robot, [Segment("stand", None, TERRAIN_STAND),
                                        Segment(f"walk across, {command.describe()}", command, seconds)])
    return sim, windows


def _rms_deg(record, window) -> tuple[float, float]:
    idx = record.window(window[1], window[2])
    roll, pitch = np.sqrt(np.mean(np.degrees(record.rpy[idx, :2]) ** 2, axis=0))
    return float(roll), float(pitch)


def plot_terrain(runs: dict[str, tuple[Any, list]], path: Path, *, terrain: str = TERRAIN) -> Path:
    """Body roll and pitch over the terrain walk, one line per run (e.g. with and without the sensors)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
    for (label, (sim, windows)), colour in zip(runs.items(), _SEGMENT_COLOURS, strict=False):
        record = sim.record
        t0 = windows[0][1]
        idx = record.window(t0, None)
        for ax, k, name in ((axes[0], 0, "roll"), (axes[1], 1, "pitch")):
            ax.plot(record.t[idx] - t0, np.degrees(record.rpy[idx, k]), color=colour, lw=1.0, label=label)
            ax.set_ylabel(f"{name} [deg]")
    walk_start = runs[next(iter(runs))][1][1][1] - runs[next(iter(runs))][1][0][1]
    for ax in axes:
        ax.axvline(walk_start, color="k", ls=":", lw=0.8)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.legend(fontsize=8, loc="upper right")
    axes[0].set_title(f"Standing on, then walking across, {terrain} (dotted: walking starts)", fontsize=10)
    axes[1].set_xlabel("t [s] after standing up (simulated)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- pictures -----------------------------------------------------------------------------------------------

def _pyplot():
    from hexapod.app.plots import _pyplot as pyplot

    return pyplot()


def _commanded_path(record, i0: int, i1: int) -> np.ndarray:
    """(n, 2) mm: where the commanded twist (as the gait's limits let it through) takes the body from sample i0."""
    x, y = record.body[i0, :2]
    heading = record.rpy[i0, 2]
    out = [(x, y)]
    for k in range(i0, i1):
        dt = record.t[k + 1] - record.t[k]
        v, w = record.commanded[k]
        if w == 0.0:
            x, y = x - v * dt * math.sin(heading), y + v * dt * math.cos(heading)
        else:
            r = v / w
            x -= r * (math.cos(heading) - math.cos(heading + w * dt))
            y -= r * (math.sin(heading) - math.sin(heading + w * dt))
            heading += w * dt
        out.append((x, y))
    return np.array(out)


def _body_outline(config: RobotConfig, position, heading: float) -> tuple[np.ndarray, np.ndarray]:
    origins = config.origins
    ring = origins[[0, 3, 4, 5, 2, 1, 0]]
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    return (ring @ rot.T + position[:2]), (config.start_positions[:, :2] @ rot.T + position[:2])


def plot_path(config: RobotConfig, record, windows, path: Path) -> Path:
    """Top view: the simulated body path per segment, the commanded path from each segment's start, the robot."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 8))
    walking = [w for w in windows if w[0] not in ("stand up", "sit down")]
    for k, (name, a, b) in enumerate(walking):
        i0, i1 = record.window(a, b)[[0, -1]]
        colour = _SEGMENT_COLOURS[k % len(_SEGMENT_COLOURS)]
        body = record.body[i0:i1 + 1]
        turned = record.rpy[i1, 2] - record.rpy[i0, 2]
        moved = float(np.hypot(*(body[-1, :2] - body[0, :2])))
        label = name if moved > 50 else f"{name}: turned {math.degrees(turned):+.0f}°, moved {moved:.0f} mm"
        ax.plot(body[:, 0], body[:, 1], "-", color=colour, lw=2.2, label=label)
        planned = _commanded_path(record, i0, i1)
        ax.plot(planned[:, 0], planned[:, 1], "--", color=colour, lw=1.2, alpha=0.9)
        ring, feet = _body_outline(config, body[0], record.rpy[i0, 2])
        ax.plot(ring[:, 0], ring[:, 1], "-", color=colour, lw=0.8, alpha=0.6)
        ax.plot(feet[:, 0], feet[:, 1], "o", color=colour, ms=3, alpha=0.6)
    end = record.window(walking[-1][1], walking[-1][2])[-1]
    ring, feet = _body_outline(config, record.body[end], record.rpy[end, 2])
    ax.plot(ring[:, 0], ring[:, 1], "k-", lw=1.0, alpha=0.8, label="robot outline (mounts, feet) at each start / the end")
    ax.plot(feet[:, 0], feet[:, 1], "ko", ms=3, alpha=0.8)
    ax.plot([], [], "k-", lw=2.2, label="simulated body path")
    ax.plot([], [], "k--", lw=1.2, label="commanded, from each segment's start pose")
    ax.plot(*record.body[0, :2], "k^", ms=9, label="start (heading +y)")
    ax.set_aspect("equal")
    ax.margins(0.08)
    ax.set_xlabel("x [mm] (world; the robot's right at the start)")
    ax.set_ylabel("y [mm] (world; forward at the start)")
    ax.set_title("Body path: simulated (solid) vs commanded (dashed)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_feet(config: RobotConfig, record, window: tuple[str, float, float], path: Path, *, periods: float = 2.0) -> Path:
    """Foot trajectories while walking straight: footholds in the world, paths in the body frame, side view."""
    plt = _pyplot()
    name, a, b = window
    period = config.timing.gait_period
    # Two periods from the middle of the segment: steady walking.
    t_mid = 0.5 * (a + b)
    idx = record.window(t_mid, t_mid + periods * period)
    world_idx = record.window(a, b)
    sim_body = record.feet_in_body()
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), gridspec_kw={"width_ratios": [1.0, 1.15, 1.25]})
    ax = axes[0]
    for leg in range(6):
        feet = record.feet[world_idx, leg]
        down = record.contact[world_idx, leg]
        ax.plot(feet[:, 0], feet[:, 1], "-", color=_LEG_COLOURS[leg], lw=0.6, alpha=0.6)
        ax.plot(feet[down, 0], feet[down, 1], ".", color=_LEG_COLOURS[leg], ms=3, label=f"{leg + 1} {LEG_NAMES[leg]}")
    ax.plot(record.body[world_idx, 0], record.body[world_idx, 1], "k-", lw=1.2, label="body centre")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm] (world)")
    ax.set_ylabel("y [mm] (world)")
    ax.set_title(f"Footholds, {name} (dots: foot on the floor)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))

    ax = axes[1]
    t = record.t[idx] - record.t[idx[0]]
    spacing = 1.6 * config.gait.step_height + 10.0
    for leg in range(6):
        base = (5 - leg) * spacing
        planned = record.planned[idx, leg, 2] - config.start_positions[leg, 2]
        simulated = sim_body[idx, leg, 2] - config.start_positions[leg, 2]
        ax.plot(t, base + planned, "--", color=_LEG_COLOURS[leg], lw=1.0)
        ax.plot(t, base + simulated, "-", color=_LEG_COLOURS[leg], lw=1.4)
        down = np.where(record.contact[idx, leg], base + simulated, np.nan)
        ax.plot(t, down, "-", color="k", lw=3.0, alpha=0.55, solid_capstyle="butt")
        ax.text(t[-1] + 0.03, base, f"{leg + 1}", va="center", fontsize=8, color=_LEG_COLOURS[leg])
    ax.set_yticks([(5 - leg) * spacing for leg in range(6)],
                  [f"{leg + 1} {LEG_NAMES[leg]}" for leg in range(6)], fontsize=8)
    ax.plot([], [], "k--", lw=1.0, label="planned lift (controller)")
    ax.plot([], [], "k-", lw=1.4, label="simulated foot height")
    ax.plot([], [], "k-", lw=3.0, alpha=0.55, label="foot on the floor")
    ax.set_xlabel(f"t [s] from {record.t[idx[0]]:.1f} s")
    ax.set_title(f"Foot height above its start z, body frame (lift {config.gait.step_height:g} mm)", fontsize=10)
    ax.grid(True, alpha=0.3, axis="x")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3)

    ax = axes[2]
    for leg in (0, 3):
        ax.plot(record.planned[idx, leg, 1], record.planned[idx, leg, 2], "--", color=_LEG_COLOURS[leg], lw=1.0)
        ax.plot(sim_body[idx, leg, 1], sim_body[idx, leg, 2], "-", color=_LEG_COLOURS[leg], lw=1.6,
                label=f"leg {leg + 1} ({LEG_NAMES[leg]})")
        down = record.contact[idx, leg]
        ax.plot(sim_body[idx, leg, 1][down], sim_body[idx, leg, 2][down], "o", color="k", ms=2.5, alpha=0.6)
    floor = -np.mean(record.body[idx, 2]) + config.sim.foot_radius
    ax.axhline(floor, color="k", lw=0.8, ls=":", label="foot centre on the floor")
    ax.set_xlabel("y [mm] (body, forward)")
    ax.set_ylabel("z [mm] (body, up)")
    ax.set_title("Side view (body frame); black dots = contact", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _shade(ax, windows) -> None:
    for k, (_name, a, b) in enumerate(windows):
        ax.axvspan(a, b, color=_SEGMENT_COLOURS[k % len(_SEGMENT_COLOURS)], alpha=0.07, lw=0)


def _label_segments(ax, windows) -> None:
    """Each segment's name above the axes; short neighbours take turns on two rows."""
    span = max(b for _, _, b in windows) - min(a for _, a, _ in windows)
    row = 0
    for name, a, b in windows:
        row = 1 - row if (b - a) < 0.1 * span else 0
        ax.text(0.5 * (a + b), 1.02 + 0.07 * row, name, transform=ax.get_xaxis_transform(), ha="center", fontsize=7)


def plot_joints(config: RobotConfig, record, windows, path: Path, *, legs=(0, 3), zoom: float = 2.4) -> Path:
    """Joint angles over the whole run and a zoom into the first arc: servo target (from the bytes) vs simulated."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(15, 8), sharex="col", gridspec_kw={"width_ratios": [2.6, 1.0]})
    arc = next((w for w in windows if w[0].startswith("arc")), windows[len(windows) // 2])
    z0 = 0.5 * (arc[1] + arc[2])
    zoom_idx = record.window(z0, z0 + zoom)
    for j, joint in enumerate(("q1 coxa", "q2 femur", "q3 tibia")):
        for col, idx in enumerate((np.arange(len(record)), zoom_idx)):
            ax = axes[j, col]
            t = record.t[idx]
            for leg in legs:
                colour = _LEG_COLOURS[leg]
                ax.plot(t, np.degrees(record.target[idx, leg, j]), "--", color=colour, lw=0.9)
                ax.plot(t, np.degrees(record.q[idx, leg, j]), "-", color=colour, lw=1.3 if col else 0.9,
                        label=f"leg {leg + 1} {LEG_NAMES[leg]}")
            if col == 0:
                _shade(ax, windows)
                ax.set_ylabel(f"{joint} [deg]")
            ax.grid(True, alpha=0.3)
    _label_segments(axes[0, 0], windows)
    axes[0, 1].set_title(f"zoom: {zoom:g} s of '{arc[0]}'", fontsize=9, pad=14)
    axes[0, 0].plot([], [], "k--", lw=0.9, label="servo target (decoded from the PCA9685 bytes)")
    axes[0, 0].plot([], [], "k-", lw=0.9, label="simulated joint")
    axes[0, 0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.02), ncol=4)
    axes[-1, 0].set_xlabel("t [s] (simulated)")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle("Joint angles (left legs' q1 near 180°: the leg frame is parallel to the body)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or len(x) < n:
        return x
    kernel = np.ones(n) / n
    return np.convolve(x, kernel, mode="same")


def plot_body(config: RobotConfig, record, windows, path: Path, *, standing_height: float) -> Path:
    """Body height, roll and pitch against the body pose; forward speed and yaw rate (averaged over a gait period) against
    the command."""
    plt = _pyplot()
    t = record.t
    dt = np.diff(t)
    heading = record.rpy[:, 2]
    mid = 0.5 * (heading[1:] + heading[:-1])
    step = np.diff(record.body[:, :2], axis=0)
    speed = (-step[:, 0] * np.sin(mid) + step[:, 1] * np.cos(mid)) / dt
    yaw = np.diff(heading) / dt
    n = max(1, round(config.timing.gait_period / config.timing.dt))
    tm = 0.5 * (t[1:] + t[:-1])
    fig, axes = plt.subplots(4, 1, figsize=(12, 9), sharex=True)
    ax = axes[0]
    ax.plot(t, record.body[:, 2], color="tab:blue", lw=1.0, label="body centre height")
    ax.plot(t, standing_height + record.pose[:, 2], color="k", ls="--", lw=0.8,
            label="standing height + body pose z (commanded, rate-limited)")
    ax.axhline(standing_height / 2, color="tab:red", ls=":", lw=0.8, label="fall threshold")
    ax.set_ylabel("height [mm]")
    ax.legend(fontsize=7, loc="lower center", ncol=3)
    ax = axes[1]
    ax.plot(t, np.degrees(record.rpy[:, 0]), color="tab:blue", lw=0.9, label="roll (about forward y)")
    ax.plot(t, np.degrees(record.rpy[:, 1]), color="tab:orange", lw=0.9, label="pitch (about right x)")
    ax.plot(t, np.degrees(record.pose[:, 3]), color="tab:blue", ls="--", lw=0.8, label="body pose roll (executed)")
    ax.plot(t, np.degrees(record.pose[:, 4]), color="tab:orange", ls="--", lw=0.8, label="body pose pitch (executed)")
    ax.set_ylabel("attitude [deg]")
    ax.legend(fontsize=7, loc="upper left", ncol=4)
    ax = axes[2]
    ax.plot(tm, _moving_average(speed, n), color="tab:blue", lw=1.2, label="simulated (one-period average)")
    ax.plot(t, record.commanded[:, 0], "k--", lw=0.9, label="commanded")
    ax.plot(t, record.executed[:, 0], color="tab:orange", lw=0.8, alpha=0.8, label="executed by the gait (rate-limited)")
    ax.set_ylabel("forward speed [mm/s]")
    ax.legend(fontsize=7, loc="lower left", ncol=3)
    ax = axes[3]
    ax.plot(tm, _moving_average(yaw, n), color="tab:blue", lw=1.2, label="simulated (one-period average)")
    ax.plot(t, record.commanded[:, 1], "k--", lw=0.9, label="commanded")
    ax.plot(t, record.executed[:, 1], color="tab:orange", lw=0.8, alpha=0.8, label="executed by the gait")
    ax.set_ylabel("yaw rate [rad/s]")
    ax.set_xlabel("t [s] (simulated)")
    ax.legend(fontsize=7, loc="lower left", ncol=3)
    for ax in axes:
        _shade(ax, windows)
        ax.grid(True, alpha=0.3)
    _label_segments(axes[0], windows)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# -- video --------------------------------------------------------------------------------------------------

_PROBE = ("import mujoco\n"
          "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type=\"sphere\" size=\".1\"/></worldbody></mujoco>')\n"
          "r = mujoco.Renderer(m, 16, 16)\nd = mujoco.MjData(m)\nmujoco.mj_forward(m, d)\nr.update_scene(d)\nr.render()\n")


def pick_gl_backend() -> tuple[str | None, str]:
    """Choose MUJOCO_GL for off-screen rendering before mujoco is imported: (backend or None, explanation).

    An explicit MUJOCO_GL is kept. Otherwise egl, then osmesa, each tried in a
    child process (a failed OpenGL set-up can abort a process).
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip()
    if chosen.lower() in ("disable", "disabled", "off", "false", "0"):
        return None, f"MUJOCO_GL={chosen}: rendering disabled"
    if chosen:
        return chosen, f"MUJOCO_GL={chosen} (from the environment)"
    if "mujoco" in sys.modules:
        return None, "mujoco was imported before a GL back end could be chosen"
    tried = []
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend)
        try:
            probe = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired) as exc:
            tried.append(f"{backend}: {exc}")
            continue
        if probe.returncode == 0:
            os.environ["MUJOCO_GL"] = backend
            return backend, f"MUJOCO_GL={backend}"
        last = (probe.stderr.strip().splitlines() or ["failed"])[-1]
        tried.append(f"{backend}: {last}")
    return None, "no OpenGL context: " + "; ".join(tried)


def write_gif(sim, path: Path, *, fps: float = 8.0, speed: float = 2.5, size: tuple[int, int] = (320, 240),
              start: float = 0.0, end: float | None = None) -> Path:
    """Render the recorded walk (replayed from the record) into an animated GIF; `speed` × real time."""
    import mujoco
    from PIL import Image

    record = sim.record
    end = record.t[-1] if end is None else end
    width, height = size
    renderer = mujoco.Renderer(sim.model, height, width)
    data = mujoco.MjData(sim.model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = sim.model.body("torso").id
    camera.distance = 1.1
    camera.elevation = -28.0
    camera.azimuth = -120.0  # from ahead and to the right of the start heading
    frames = []
    try:
        for t in np.arange(start, end, speed / fps):
            k = int(np.searchsorted(record.t, t))
            data.qpos[:] = record.qpos[min(k, len(record) - 1)]
            mujoco.mj_forward(sim.model, data)
            renderer.update_scene(data, camera=camera)
            image = Image.fromarray(renderer.render())
            # One palette for all frames (from the first): no flicker, and GIF frame differencing stays exact.
            palette = frames[0] if frames else None
            frames.append(image.quantize(colors=64, palette=palette, dither=Image.Dither.NONE) if palette else
                          image.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE))
    finally:
        renderer.close()
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0, optimize=True)
    return path


# -- the command --------------------------------------------------------------------------------------------

def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else round(float(value), 6)
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def _terrain_demo(config: RobotConfig, out: Path) -> Path:
    """The terrain walk with the switches and levelling on, and blind; prints both, plots them, adds to summary.json."""
    command, seconds = TERRAIN_WALK
    print(f"\nTerrain walk on {TERRAIN}: stand {TERRAIN_STAND:g} s, then {command.describe()} for {seconds:g} s "
          "across the slope — with the foot switches and the levelling on, and blind:")
    runs = {"switches + levelling": run_terrain_walk(config), "blind": run_terrain_walk(config, sensing=False)}
    results = {}
    for label, (sim, windows) in runs.items():
        stand, walk = windows
        roll, pitch = np.degrees(sim.record.rpy[sim.record.window(stand[2], stand[2])[-1], :2])
        rms = _rms_deg(sim.record, walk)
        s = sim.summary(walk[1], walk[2])
        results[label] = {"standing_roll_deg": float(roll), "standing_pitch_deg": float(pitch),
                          "walking_rms_roll_deg": rms[0], "walking_rms_pitch_deg": rms[1], **s}
        print(f"  {label:<21} standing: roll {roll:+.1f}°, pitch {pitch:+.1f}°; walking: rms roll {rms[0]:.1f}°, "
              f"pitch {rms[1]:.1f}°, forward {s['forward']:+.0f} mm, fell: {'YES' if s['fell'] else 'no'}")
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    summary["terrain_walk"] = {"terrain": TERRAIN, **results}
    summary_path.write_text(json.dumps(_jsonable(summary), indent=2) + "\n", encoding="utf-8")
    path = plot_terrain(runs, out / "sim_terrain.png")
    for sim, _ in runs.values():
        sim.close()
    return path


def demo(config: RobotConfig, out: str | os.PathLike, *, video: bool = True) -> ExitCode:
    """`hexapod demo`: the simulated tour, its summary and pictures (and a GIF with `video`) written to `out`."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    backend, gl_note = pick_gl_backend() if video else (None, "video not requested")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # PyOpenGL's import-time INFO line

    from hexapod.sim import format_summary

    print("Simulated tour: stand up, " + ", ".join(name for name, _, _ in TOUR) + ", sit down "
          f"(MuJoCo, physics Δt {config.sim.timestep * 1e3:g} ms, control Δt {config.timing.dt * 1e3:g} ms, "
          f"integration {config.timing.integration}, responsiveness {config.timing.responsiveness})")
    try:
        sim, _robot, windows, wall = run_tour(config)
    except ImportError as exc:
        print(f"hexapod demo: {exc}", file=sys.stderr)
        return ExitCode.HARDWARE
    segments = []
    for name, a, b in windows:
        s = sim.summary(a, b)
        segments.append({"name": name, **s})
        if name in ("stand up", "sit down"):
            continue
        print()
        print(format_summary(s, title=name))
    overall = sim.summary()
    simulated = sim.clock()
    print(f"\n{simulated:.1f} s simulated in {wall:.1f} s wall: {simulated / wall:.1f}× real time "
          f"(physics alone {sim.physics_real_time_factor:.0f}×)")
    summary = {"config": str(config.path), "timestep_s": config.sim.timestep, "dt_s": config.timing.dt,
               "integration": config.timing.integration, "responsiveness": config.timing.responsiveness,
               "simulated_s": simulated, "wall_s": wall, "real_time_factor": simulated / wall,
               "standing_height_mm": sim.standing_height, "segments": segments, "overall": overall}
    paths = [out / "summary.json"]
    paths[0].write_text(json.dumps(_jsonable(summary), indent=2) + "\n", encoding="utf-8")

    record = sim.record
    walking = [w for w in windows if w[0] not in ("stand up", "sit down")]
    paths.append(plot_path(config, record, walking, out / "sim_path.png"))
    paths.append(plot_feet(config, record, walking[0], out / "sim_feet.png"))
    paths.append(plot_joints(config, record, windows, out / "sim_joints.png"))
    paths.append(plot_body(config, record, windows, out / "sim_body.png", standing_height=sim.standing_height))
    if backend is not None:
        try:
            paths.append(write_gif(sim, out / "sim_walk.gif"))
        except Exception as exc:  # any OpenGL failure: the pictures above are still there
            print(f"no video: rendering failed ({type(exc).__name__}: {exc})")
    else:
        print(f"no video ({gl_note})")
    sim.close()

    paths.append(_terrain_demo(config, out))

    print("\nThe thesis' tables and figures (kinematic model):")
    for radius in (100.0, 500.0, 1e9):
        print(format_velocity_table(config, Command(80.0, radius)))
        print()
    from hexapod.app.plots import write_thesis_figures

    paths.extend(write_thesis_figures(config, out))
    for path in paths:
        print(f"wrote {path}")
    return ExitCode.OK
