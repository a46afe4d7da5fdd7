"""MuJoCo simulation of the robot, driven by exactly the bytes the real PCA9685 boards would get (extra `sim`).

The model is generated from the robot description (`build_mjcf`): a body
plate with a free joint, six legs whose joints are exactly those of docs/model.md, "Leg kinematics" —
q1 about the body z axis at the mount point T_i, then DH Rot(X, −π/2), q2
and q3 about the horizontal axis perpendicular to the leg — foot spheres on
a flat floor, masses, servo gains, damping and stall torques from [sim].

`SimBus` is the register-level PCA9685 emulator (`FakeBus`) whose latched
outputs become actuator targets: pulse widths → servo angles → joint angles
through the *as-built* calibration (by default the same robot description
the controller uses; pass another one to model a mis-calibrated robot). A
channel at full OFF, or a board asleep, is a limp servo (no torque).

`Simulation.advance(seconds)` steps the physics with the latest targets;
`clock()` is the simulated time. While it runs it samples the body pose,
the feet, their contacts and slip, the joints and — when a `Robot` is
attached — the commanded and executed twist, so `summary()` can say how well
the gait walked. Units in the public API: mm, rad, s (MuJoCo itself runs in
SI: m, kg, N·m).

The pack is a `Battery`: its open-circuit voltage ([sim] battery_cell_volts
× [power] cells, or a `--battery FILE` profile on simulated time) minus the
sag of [sim] battery_resistance under the current the servos draw —
battery_idle_amps plus battery_amps_per_nm × the summed |torque| of all 18
actuators, updated every control Δt. The [power] sensor's emulator sits on
the SimBus and reads it, so the robot's power policy sees the sag its own
walking causes.
"""

from __future__ import annotations

import math
from array import array
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.control.state import RobotState
from hexapod.drivers.mpu6050 import MPU6050_ADDRESS
from hexapod.emulators import Battery, FakeBus, FakeMPU6050, VoltageProfile, attach_power_sensor
from hexapod.emulators.pca9685 import FakePCA9685
from hexapod.gait import Command, Odometry, Twist
from hexapod.model import shapes
from hexapod.model.numeric import wrap_angle
from hexapod.model.servo_mapping import joint_to_servo_degrees, pulse_us_to_servo_degrees, servo_degrees_to_joint
from hexapod.model.shapes import FOOT_MASS_SHARE, LINK_RADII
from hexapod.pca9685 import CHANNELS, COUNTS_PER_PERIOD, FULL_BIT
from hexapod.robot import pose_joint_angles

__all__ = [
    "KGCM_TO_NM",
    "TOUCH_THRESHOLD",
    "SimBus",
    "SimRecord",
    "Simulation",
    "Terrain",
    "TerrainKind",
    "build_mjcf",
    "fit_circle",
]

KGCM_TO_NM = 0.0980665
"""One kg·cm of servo torque in N·m."""

MM = 1e-3
"""One millimetre in metres (MuJoCo's length unit)."""



TOUCH_THRESHOLD = 0.5
"""N: a foot's touch sensor above this counts as a pressed contact switch."""

SIM_GYRO_BIAS_DPS = (0.4, -0.6, 0.3)
"""°/s: the simulated MPU6050's zero-rate offset (the datasheet allows ±20), for the gyro calibration to remove."""

_GROUND = 'contype="1" conaffinity="2"'


class TerrainKind(StrEnum):
    """The ground the simulated robot stands on."""

    FLAT = "flat"
    SLOPE = "slope"
    STEP = "step"
    ROUGH = "rough"


@dataclass(frozen=True)
class Terrain:
    """The ground: flat; a slope of `value` degrees rising to the robot's left (walking forward crosses it;
    standing on it rolls the body right side down); a step of `value` mm up whose edge is 300 mm ahead
    of the body centre's start (100 mm before the default front feet), across the whole path; or rough
    ground of ±`value` mm bumps on 40 mm cells (a seeded height field, level within 350 mm of the start).
    """

    kind: TerrainKind = TerrainKind.FLAT
    value: float = 0.0
    seed: int = 0

    STEP_AHEAD_MM = 300.0
    ROUGH_CLEAR_MM = 350.0

    @classmethod
    def parse(cls, text: str) -> Terrain:
        """``flat``, ``slope:DEG``, ``step:MM`` or ``rough:MM``; ValueError saying what is accepted."""
        name, _, value = text.partition(":")
        try:
            kind = TerrainKind(name)
        except ValueError:
            raise ValueError(f"unknown terrain {text!r}: use flat, slope:DEG, step:MM or rough:MM") from None
        if kind is TerrainKind.FLAT:
            if value:
                raise ValueError(f"terrain 'flat' takes no value, got {text!r}")
            return cls()
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"terrain {text!r} needs a number, e.g. {kind.value}:{_EXAMPLE[kind]}") from None
        low, high = _RANGE[kind]
        if not (math.isfinite(number) and low <= number <= high):
            raise ValueError(f"terrain {kind.value} must be within [{low:g}, {high:g}] "
                             f"({'deg' if kind is TerrainKind.SLOPE else 'mm'}), got {value}")
        return cls(kind, number)

    def __str__(self) -> str:
        return self.kind.value if self.kind is TerrainKind.FLAT else f"{self.kind.value}:{self.value:g}"

    def mjcf(self, floor_friction: float) -> tuple[list[str], list[str]]:
        """(asset lines, worldbody lines) of the ground geoms, all named ground*."""
        friction = f'friction="{_f(floor_friction)} 0.005 0.0001"'
        if self.kind is TerrainKind.SLOPE:
            a = math.radians(self.value)
            quat = _f(math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)
            return [], [f'    <geom name="ground" type="plane" size="0 0 0.05" quat="{quat}" material="floor" '
                        f'{_GROUND} {friction}/>']
        floor = f'    <geom name="ground" type="plane" size="0 0 0.05" material="floor" {_GROUND} {friction}/>'
        if self.kind is TerrainKind.STEP:
            h = self.value * MM
            y0 = self.STEP_AHEAD_MM * MM
            return [], [floor, f'    <geom name="ground_step" type="box" pos="0 {_f(y0 + 2.0)} {_f(h / 2)}" '
                               f'size="{_f(2.0, 2.0, h / 2)}" material="floor" {_GROUND} {friction}/>']
        if self.kind is TerrainKind.ROUGH:
            n, half = 101, 2.0  # a 4 m square, 40 mm cells
            elevation = self.heights(n, half)
            h = self.value * MM
            data = " ".join(f"{e:.4f}" for e in elevation.ravel())
            return ([f'    <hfield name="rough" nrow="{n}" ncol="{n}" size="{_f(half, half, 2 * h, 0.05)}" '
                     f'elevation="{data}"/>'],
                    [f'    <geom name="ground" type="hfield" hfield="rough" pos="0 0 {_f(-h)}" material="floor" '
                     f'{_GROUND} {friction}/>'])
        return [], [floor]

    def height(self, x: NDArray, y: NDArray) -> NDArray:
        """Ground height (mm) at world x, y (mm), exact for flat, slope and step; 0 near the rough start."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if self.kind is TerrainKind.SLOPE:
            return -x * math.tan(math.radians(self.value))
        if self.kind is TerrainKind.STEP:
            return np.where(y >= self.STEP_AHEAD_MM, self.value, 0.0)
        return np.zeros(np.broadcast(x, y).shape)

    def heights(self, n: int, half: float) -> NDArray:
        """(n, n) elevation in [0, 1] (0.5 = level) of the rough field, rows along y, on a 2·half m square."""
        rng = np.random.default_rng(self.seed)
        e = rng.uniform(0.0, 1.0, (n, n))
        e[0, 0], e[0, 1] = 0.0, 1.0  # MuJoCo normalises by the extremes: pin them so ±value is exact
        axis = np.linspace(-half, half, n)
        near = np.hypot(*np.meshgrid(axis, axis)) < self.ROUGH_CLEAR_MM * MM
        e[near] = 0.5
        return e


_EXAMPLE = {TerrainKind.SLOPE: "8", TerrainKind.STEP: "25", TerrainKind.ROUGH: "15"}
_RANGE = {TerrainKind.SLOPE: (-30.0, 30.0), TerrainKind.STEP: (0.0, 100.0), TerrainKind.ROUGH: (0.0, 50.0)}


def _torques(config: RobotConfig) -> tuple[float, float, float]:
    s = config.sim
    return s.coxa_torque * KGCM_TO_NM, s.femur_torque * KGCM_TO_NM, s.tibia_torque * KGCM_TO_NM


def _joint_range(joint, travel_deg: float) -> tuple[float, float]:
    """The joint angles (rad) a servo can reach: its whole travel 0 … travel_deg, in its calibration's window."""
    a = math.radians((0.0 - joint.offset) * joint.direction)
    b = math.radians((travel_deg - joint.offset) * joint.direction)
    return min(a, b), max(a, b)


def body_extent(config: RobotConfig) -> tuple[float, float, float, float]:
    """The body plate: half width (x), half length (y), bottom z and top z, mm in the body frame (see shapes.body_extent)."""
    return shapes.body_extent(config.origins, config.poses.sit_z, config.sim.foot_radius)


def _f(*values: float) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def build_mjcf(config: RobotConfig, *, as_built: RobotConfig | None = None, terrain: Terrain | None = None) -> str:
    """The MJCF text of the robot on its terrain (flat by default; SI units).

    Names: body "torso" (free joint "root"); per leg NAME the bodies
    NAME_coxa, NAME_femur, NAME_tibia with hinge joints of the same names,
    position actuators of the same names, the foot geom NAME_foot and the site
    NAME_foot at the tibia's tip (the kinematic foot point, the sphere's
    centre). Joint ranges are the servos' travel in `as_built`'s calibration.
    Sensors: "imu_gyro" and "imu_accel" at the site "imu" (the body centre,
    body axes), a touch sensor NAME_touch on a site just enclosing each foot, and
    for the simulation's own book-keeping NAME_ground (contacts of the foot geom
    with any ground geom), NAME_foot_velocity and NAME_foot_spin (the foot
    sphere's linear and angular velocity, world axes, m/s and rad/s).
    """
    terrain = terrain or Terrain()
    as_built = as_built or config
    s = config.sim
    g = config.geometry
    l1, l2, l3 = g.coxa * MM, g.femur * MM, g.tibia * MM
    r_foot = s.foot_radius * MM
    half_x, half_y, bottom, top = body_extent(config)
    torques = _torques(config)
    travel = as_built.pwm.travel_deg
    lines = [
        '<mujoco model="hexapod">',
        '  <compiler angle="radian" autolimits="true"/>',
        # Elliptic friction cones with impratio 10 make friction "hard" (MuJoCo's advice against creep): a
        # loaded rubber foot does not creep; with the default soft pyramidal friction the feet slipped
        # ≈ 16 mm/s instead of 9 and the walk came out 2–3 % short with more heading drift.
        f'  <option timestep="{_f(s.timestep)}" integrator="implicitfast" cone="elliptic" impratio="10" '
        'gravity="0 0 -9.81"/>',
        '  <visual><global offwidth="960" offheight="720"/><quality shadowsize="2048"/></visual>',
        "  <asset>",
        '    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.70 0.72 0.75" '
        'width="512" height="512"/>',
        '    <material name="floor" texture="grid" texrepeat="10 10" texuniform="true"/>',
        '    <material name="body" rgba="0.20 0.35 0.60 1"/>',
        '    <material name="link" rgba="0.85 0.55 0.15 1"/>',
        '    <material name="foot" rgba="0.15 0.15 0.15 1"/>',
        *terrain.mjcf(s.floor_friction)[0],
        "  </asset>",
        "  <default>",
        # Robot parts touch the floor but not each other: contype 2 / conaffinity 1 vs the floor's 1 / 2.
        f'    <geom contype="2" conaffinity="1" condim="3" friction="{_f(s.foot_friction)} 0.005 0.0001"/>',
        f'    <joint type="hinge" axis="0 0 1" damping="{_f(s.joint_damping)}" armature="{_f(s.servo_armature)}"/>',
        "  </default>",
        "  <worldbody>",
        *terrain.mjcf(s.floor_friction)[1],
        '    <body name="torso" pos="0 0 0.3">',
        '      <freejoint name="root"/>',
        # The light follows the robot, so its shadow map always covers it (pictures only).
        '      <light name="sun" mode="trackcom" pos="0 0 1.5" dir="0 0 -1" directional="true" '
        'diffuse="0.7 0.7 0.7"/>',
        '      <site name="imu" pos="0 0 0" size="0.005"/>',
        f'      <geom name="body" type="box" pos="0 0 {_f((top + bottom) / 2 * MM)}" '
        f'size="{_f(half_x * MM, half_y * MM, (top - bottom) / 2 * MM)}" mass="{_f(s.body_mass)}" material="body"/>',
        # Visual only (no mass, no contacts): a marker on the front edge so pictures show the heading.
        f'      <geom name="front" type="box" pos="0 {_f((half_y - 12.0) * MM)} {_f(top * MM)}" '
        f'size="{_f(0.4 * half_x * MM, 8.0 * MM, 6.0 * MM)}" mass="0" contype="0" conaffinity="0" rgba="0.95 0.95 0.95 1"/>',
    ]
    actuators = []
    # Rot(X, −π/2) as a quaternion (w, x, y, z).
    dh = _f(math.cos(-math.pi / 4), math.sin(-math.pi / 4), 0.0, 0.0)
    for leg, leg_built in zip(config.legs, as_built.legs, strict=True):
        n = leg.name
        ox, oy = leg.origin
        ranges = [_joint_range(j, travel) for j in leg_built.joints]
        foot_mass = s.tibia_mass * FOOT_MASS_SHARE
        lines += [
            f'      <body name="{n}_coxa" pos="{_f(ox * MM, oy * MM, 0.0)}">',
            f'        <joint name="{n}_coxa" range="{_f(*ranges[0])}"/>',
            f'        <geom name="{n}_coxa" type="capsule" fromto="0 0 0 {_f(l1)} 0 0" size="{_f(LINK_RADII[0] * MM)}" '
            f'mass="{_f(s.coxa_mass)}" material="link"/>',
            f'        <body name="{n}_femur" pos="{_f(l1)} 0 0" quat="{dh}">',
            f'          <joint name="{n}_femur" range="{_f(*ranges[1])}"/>',
            f'          <geom name="{n}_femur" type="capsule" fromto="0 0 0 {_f(l2)} 0 0" '
            f'size="{_f(LINK_RADII[1] * MM)}" mass="{_f(s.femur_mass)}" material="link"/>',
            f'          <body name="{n}_tibia" pos="{_f(l2)} 0 0">',
            f'            <joint name="{n}_tibia" range="{_f(*ranges[2])}"/>',
            f'            <geom name="{n}_tibia" type="capsule" fromto="0 0 0 {_f(l3)} 0 0" '
            f'size="{_f(LINK_RADII[2] * MM)}" mass="{_f(s.tibia_mass - foot_mass)}" material="link"/>',
            f'            <geom name="{n}_foot" type="sphere" pos="{_f(l3)} 0 0" size="{_f(r_foot)}" '
            f'mass="{_f(foot_mass)}" material="foot"/>',
            f'            <site name="{n}_foot" pos="{_f(l3)} 0 0" size="0.004"/>',
            f'            <site name="{n}_touch" pos="{_f(l3)} 0 0" size="{_f(r_foot * 1.25)}" rgba="0 0 0 0"/>',
            "          </body>",
            "        </body>",
            "      </body>",
        ]
        for j, joint in enumerate(JOINT_NAMES):
            actuators.append(
                f'    <position name="{n}_{joint}" joint="{n}_{joint}" kp="{_f(s.servo_kp)}" kv="{_f(s.servo_damping)}" '
                f'forcerange="{_f(-torques[j], torques[j])}"/>')
    sensors = ['    <gyro name="imu_gyro" site="imu"/>', '    <accelerometer name="imu_accel" site="imu"/>',
               *(f'    <touch name="{leg.name}_touch" site="{leg.name}_touch"/>' for leg in config.legs)]
    # What the per-step contact and slip book-keeping reads, in bulk once per control Δt (in this order: slices):
    # a foot geom touching a ground geom, the foot sphere's centre velocity and its angular velocity (world axes).
    names = [leg.name for leg in config.legs]
    sensors += [f'    <contact name="{n}_ground" geom1="{n}_foot" body2="world" data="found"/>' for n in names]
    sensors += [f'    <framelinvel name="{n}_foot_velocity" objtype="site" objname="{n}_foot"/>' for n in names]
    sensors += [f'    <frameangvel name="{n}_foot_spin" objtype="site" objname="{n}_foot"/>' for n in names]
    lines += ["    </body>", "  </worldbody>", "  <actuator>", *actuators, "  </actuator>",
              "  <sensor>", *sensors, "  </sensor>", "</mujoco>"]
    return "\n".join(lines) + "\n"


_ALL_FULL_OFF = bytes([0, 0, 0, FULL_BIT] * CHANNELS)
"""The LEDn registers of a board that drives no output."""
_FULL_WORD_BIT = FULL_BIT << 8
"""Full ON (in LEDn_ON) and full OFF (in LEDn_OFF), as a bit of the 16-bit register pair."""


class SimBus(FakeBus):
    """The emulated PCA9685 boards whose outputs drive the simulated servos.

    Every time a transfer latches new outputs, the simulation is told; before
    its next physics step it decodes each channel (this chip's oscillator and
    PRE_SCALE → pulse µs → servo angle, clamped to the servo's travel → joint
    angle through `as_built`'s calibration) into actuator targets. No pulse
    (full OFF, board asleep or absent) = a limp servo.
    """

    def __init__(self, simulation: Simulation, as_built: RobotConfig) -> None:
        addresses = [board.address for board in as_built.boards.values()]
        oscillators = {board.address: board.oscillator_hz for board in as_built.boards.values()}
        super().__init__(addresses, oscillators, bus_number=as_built.i2c_bus, record=False)
        self.simulation = simulation
        self.as_built = as_built
        self.latches = 0
        # The boards, and per servo (leg-major, leg·3 + joint) its board's index and the row of its channel in
        # the boards' latched LEDn registers laid end to end (4 bytes a channel, 16 channels a board).
        self._addresses = list(dict.fromkeys(as_built.boards[leg.board].address for leg in as_built.legs))
        board = [self._addresses.index(as_built.boards[leg.board].address) for leg in as_built.legs for _ in leg.joints]
        self._board_of = np.array(board)
        self._rows = np.array([CHANNELS * b + joint.channel
                               for b, joint in zip(board, (j for leg in as_built.legs for j in leg.joints), strict=True)])
        self._offset = np.array([[j.offset for j in leg.joints] for leg in as_built.legs], dtype=float)
        self._direction = np.array([[j.direction for j in leg.joints] for leg in as_built.legs], dtype=float)

    def outputs_latched(self, addresses: set[int]) -> None:
        self.latches += 1
        self.simulation.targets_changed()

    def decode_targets(self) -> NDArray:
        """(6, 3) joint targets (rad) the servos' pulses stand for, NaN where a servo gets no pulse.

        The same numbers as `decode_joint_angles` of the servo angles clamped to the travel, read from the
        latched registers of all channels at once.
        """
        latched, frequency = [], []
        for address in self._addresses:
            chip = self.devices.get(address)
            driving = isinstance(chip, FakePCA9685) and chip.output_enabled
            latched.append(bytes(chip.latched) if driving else _ALL_FULL_OFF)
            frequency.append(chip.frequency if driving else math.nan)
        # Per servo its LEDn_ON and LEDn_OFF words (little-endian: 12 count bits, bit 12 = full ON / full OFF);
        # 16-bit arithmetic wraps modulo a multiple of the 4096 counts.
        on, off = np.frombuffer(b"".join(latched), dtype="<u2").reshape(-1, 2)[self._rows].T
        counts = np.where(on & _FULL_WORD_BIT, COUNTS_PER_PERIOD, (off - on) & (COUNTS_PER_PERIOD - 1))
        pulse = counts * 1e6 / (np.array(frequency)[self._board_of] * COUNTS_PER_PERIOD)
        pulse[(off & _FULL_WORD_BIT) != 0] = np.nan
        pwm = self.as_built.pwm
        alpha = np.clip(pulse_us_to_servo_degrees(pulse.reshape(-1, 3), pwm), 0.0, pwm.travel_deg)
        return np.radians((alpha - self._offset) * self._direction)


@dataclass
class SimRecord:
    """What the simulation sampled, one row per sample (every control Δt of simulated time).

    t (n,) s; body (n, 3) mm world position of the body centre; rpy (n, 3)
    rad roll (about the body's forward y axis, + = right side down), pitch
    (about its right x axis, + = nose up), heading (yaw about z, unwrapped);
    feet (n, 6, 3) mm world positions of the foot points; contact (n, 6) bool;
    slip (n, 6) mm cumulative horizontal slip of each foot while in contact;
    q and target (n, 6, 3) rad, the joints and their servo targets (NaN =
    limp); torque (n, 6, 3) N·m actuator torques; battery (n,) V at the pack's
    terminals; qpos (n, nq) MuJoCo's raw state (for rendering). With a robot attached: state (n,) str; commanded
    and executed (n, 2) twists (forward mm/s, yaw rad/s); swing (n, 6) bool;
    planned (n, 6, 3) mm the controller's feet in the body frame; pose and
    pose_command (n, 6) the body pose executed and commanded (x, y, z mm,
    roll, pitch, yaw rad; see `BodyPose`).
    """

    t: NDArray
    body: NDArray
    rpy: NDArray
    feet: NDArray
    contact: NDArray
    slip: NDArray
    q: NDArray
    target: NDArray
    torque: NDArray
    battery: NDArray
    qpos: NDArray
    state: NDArray
    commanded: NDArray
    executed: NDArray
    swing: NDArray
    planned: NDArray
    pose: NDArray
    pose_command: NDArray

    def __len__(self) -> int:
        return len(self.t)

    def window(self, start: float | None = None, end: float | None = None) -> NDArray:
        """Indices of the samples with start ≤ t ≤ end (s)."""
        lo = -math.inf if start is None else start - 1e-9
        hi = math.inf if end is None else end + 1e-9
        return np.arange(np.searchsorted(self.t, lo, side="left"), np.searchsorted(self.t, hi, side="right"))

    def feet_in_body(self) -> NDArray:
        """(n, 6, 3) mm the simulated feet in the body frame (planar pose: heading only, as the controller sees it)."""
        rel = self.feet - self.body[:, None, :]
        c, s = np.cos(self.rpy[:, 2])[:, None], np.sin(self.rpy[:, 2])[:, None]
        out = np.empty_like(rel)
        out[..., 0] = c * rel[..., 0] + s * rel[..., 1]
        out[..., 1] = -s * rel[..., 0] + c * rel[..., 1]
        out[..., 2] = rel[..., 2]
        return out


@dataclass
class _Rows:
    t: list = field(default_factory=list)
    rpy: list = field(default_factory=list)
    feet: list = field(default_factory=list)
    contact: list = field(default_factory=list)
    slip: list = field(default_factory=list)
    target: list = field(default_factory=list)
    torque: list = field(default_factory=list)
    battery: list = field(default_factory=list)
    qpos: list = field(default_factory=list)
    state: list = field(default_factory=list)
    commanded: list = field(default_factory=list)
    executed: list = field(default_factory=list)
    swing: list = field(default_factory=list)
    planned: list = field(default_factory=list)
    pose: list = field(default_factory=list)
    pose_command: list = field(default_factory=list)


def _rpy(quat: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, heading) of a body quaternion (w, x, y, z); see SimRecord for the conventions."""
    w, x, y, z = quat
    right = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
    forward = (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x))
    heading = math.atan2(right[1], right[0])
    roll = math.asin(max(-1.0, min(1.0, -right[2])))
    pitch = math.asin(max(-1.0, min(1.0, forward[2])))
    return roll, pitch, heading


def fit_circle(xy: NDArray) -> tuple[float, float, float, float]:
    """Least-squares circle through points (n, 2): centre x, y, radius and rms residual (same units).

    The algebraic (Kåsa) fit on mean-centred points; a straight path gives
    a very large radius (inf when the points are exactly collinear).
    """
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 3:
        return math.nan, math.nan, math.nan, math.nan
    mean = xy.mean(axis=0)
    u = xy - mean
    a = np.column_stack((2 * u, np.ones(len(u))))
    b = (u * u).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy, c = sol
    r2 = c + cx * cx + cy * cy
    if not np.isfinite(r2) or r2 <= 0 or np.linalg.cond(a) > 1e12:
        return math.nan, math.nan, math.inf, math.nan
    r = math.sqrt(r2)
    residual = np.hypot(u[:, 0] - cx, u[:, 1] - cy) - r
    return float(cx + mean[0]), float(cy + mean[1]), r, float(np.sqrt(np.mean(residual**2)))


def _sensor_slice(model: Any, names: Sequence[str]) -> slice:
    """The slice of sensordata that holds these sensors' values, one after another (ValueError if they are not)."""
    start = int(model.sensor(names[0]).adr[0])
    stop = start
    for name in names:
        sensor = model.sensor(name)
        if int(sensor.adr[0]) != stop:
            raise ValueError(f"sensor {name!r} does not follow {names[0]!r}… in the model's sensordata")
        stop += int(sensor.dim[0])
    return slice(start, stop)


_ACTIVE_STATES = (RobotState.STANDING, RobotState.WALKING, RobotState.STOPPING)


class Simulation:
    """The robot in MuJoCo, driven through `bus` (a `SimBus`).

    `config` is the robot description the model is built from (geometry,
    masses, [sim]); `as_built` (default: the same) is the calibration and the
    boards the physical robot really has — give it a flipped direction or a
    wrong offset to see what a mis-calibrated robot does. `timestep` (s)
    overrides [sim] timestep. The robot starts resting in its power-on pose
    ([safety] power_on_pose, "sit" by default) with every servo limp, a hair
    above the floor. `battery` (a VoltageProfile on simulated time) replaces the
    pack's constant open-circuit voltage.

    `record=False` keeps no per-sample `record` (about 215 kB per simulated
    second with it): only what `summary()` and `summary_text()` print, updated
    sample by sample in bounded memory (`StreamingSummary`) — for long runs
    (`hexapod run --sim`).
    """

    def __init__(self, config: RobotConfig, *, as_built: RobotConfig | None = None,
                 timestep: float | None = None, terrain: Terrain | None = None,
                 battery: VoltageProfile | None = None, record: bool = True) -> None:
        try:
            import mujoco
        except ImportError as exc:  # pragma: no cover - depends on the extra
            raise ImportError(f"the simulation needs MuJoCo: pip install 'hexapod[sim]' ({exc})") from exc

        self._mj = mujoco
        if timestep is not None:
            import dataclasses

            config = config.replace(sim=dataclasses.replace(config.sim, timestep=float(timestep)))
        ratio = config.timing.dt / config.sim.timestep
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"{config.path}: [sim] timestep = {config.sim.timestep:g} s must divide [timing] dt = "
                             f"{config.timing.dt:g} s into whole physics steps")
        self.config = config
        self.as_built = as_built or config
        self.terrain = terrain or Terrain()
        self.xml = build_mjcf(config, as_built=self.as_built, terrain=self.terrain)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.timestep = float(m.opt.timestep)
        names = [leg.name for leg in config.legs]
        self._qadr = np.array([[m.joint(f"{n}_{j}").qposadr[0] for j in JOINT_NAMES] for n in names])
        self._act = np.array([[m.actuator(f"{n}_{j}").id for j in JOINT_NAMES] for n in names])
        self._act_flat = self._act.ravel()
        self._foot_geoms = np.array([m.geom(f"{n}_foot").id for n in names])
        self._foot_sites = np.array([m.site(f"{n}_foot").id for n in names])
        self._imu = _sensor_slice(m, ["imu_gyro", "imu_accel"])  # gyro (rad/s), then accelerometer (m/s²)
        self._imu_sum = np.zeros(6)
        self._imu_steps = 0
        self._touch = _sensor_slice(m, [f"{n}_touch" for n in names])
        self._found = _sensor_slice(m, [f"{n}_ground" for n in names])
        self._foot_velocity = _sensor_slice(m, [f"{n}_foot_velocity" for n in names])
        self._foot_spin = _sensor_slice(m, [f"{n}_foot_spin" for n in names])
        self._steps_data = np.zeros((max(1, round(config.timing.dt / self.timestep)), m.nsensordata))
        self._pins: list[tuple[int, Any]] = []
        self._gain = m.actuator_gainprm[:, 0].copy()
        self._bias = m.actuator_biasprm[:, :3].copy()
        self._foot_radius = config.sim.foot_radius * MM
        self.standing_height = float(-np.mean(config.start_positions[:, 2]) + config.sim.foot_radius)
        """mm: the body centre's height above the floor when standing on the start positions."""
        self._targets = np.full((6, 3), np.nan)
        self._limp = np.ones((6, 3), dtype=bool)
        self._dirty = False
        self._steps = 0
        self._until = 0.0
        self._sample_every = max(1, round(config.timing.dt / self.timestep))
        self._slip = np.zeros(6)
        self._contact = np.zeros(6, dtype=bool)
        self._rows = _Rows()
        self._heading = math.nan
        self._robot = None
        self._wall = 0.0
        self._wall_first: float | None = None
        self._wall_last = 0.0
        self.closed = False
        self.bus = SimBus(self, self.as_built)
        address = config.imu.address if config.imu.enabled else MPU6050_ADDRESS
        self.imu = self.bus.attach(FakeMPU6050(address, gyro_bias_dps=SIM_GYRO_BIAS_DPS, noise_seed=0))
        """The emulated MPU6050 ([imu] address, 0x68 by default, on the robot's bus), fed from the model's gyro and
        accelerometer, with a real chip's zero-rate offset and noise."""
        s, power = config.sim, self.as_built.power
        emf = battery if battery is not None else VoltageProfile.constant(power.cells * s.battery_cell_volts)
        self.battery = Battery(emf, self.clock, resistance=s.battery_resistance)
        self.battery.load_amps = s.battery_idle_amps
        self.power_sensor = attach_power_sensor(self.bus, power, self.battery.reading)
        """The emulated [power] sensor on the bus (None for sensor = "none")."""
        self._stream = None if record else StreamingSummary(self.standing_height)
        self._place_at_rest()
        self._sample()

    # -- set-up -----------------------------------------------------------------------------------------
    def _place_at_rest(self) -> None:
        mj, m, d = self._mj, self.model, self.data
        pose = self.as_built.safety.power_on_pose
        q = pose_joint_angles(self.as_built, pose)
        # The physical joint angle, in the window the servo's travel covers (a left q1 near π, not −π).
        q = np.stack([servo_degrees_to_joint(joint_to_servo_degrees(q[leg.index], leg), leg)
                      for leg in self.as_built.legs])
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        d.qpos[self._qadr] = q
        d.ctrl[self._act] = q
        self._targets = q.copy()
        mj.mj_kinematics(m, d)
        feet = d.site_xpos[self._foot_sites] / MM
        feet_low = float(np.min(feet[:, 2] - self.terrain.height(feet[:, 0], feet[:, 1]))) * MM - self._foot_radius
        half_x, half_y, bottom, _ = body_extent(self.config)
        under_body = float(np.max(self.terrain.height(np.array([-half_x, half_x, -half_x, half_x]),
                                                      np.array([-half_y, -half_y, half_y, half_y]))))
        lowest = min(feet_low - float(d.qpos[2]), (bottom - under_body) * MM)
        d.qpos[2] = -lowest + 0.5 * MM
        self._apply_limp(self._limp)
        mj.mj_forward(m, d)

    def attach(self, robot: Any) -> None:
        """Sample this controller's state, command and planned feet along with the physics (for `summary`)."""
        self._robot = robot

    # -- the servos -------------------------------------------------------------------------------------
    def targets_changed(self) -> None:
        """Called by the bus when the boards' outputs changed: decode them before the next physics step."""
        self._dirty = True

    @property
    def targets(self) -> NDArray:
        """(6, 3) joint targets (rad) decoded from the boards, NaN for a limp servo."""
        if self._dirty:
            self._decode()
        return self._targets.copy()

    def _decode(self) -> None:
        self._dirty = False
        targets = self.bus.decode_targets()
        limp = np.isnan(targets)
        if not np.array_equal(limp, self._limp):
            self._apply_limp(limp)
        self._targets = targets  # a new array each time: the record keeps it as it is
        self.data.ctrl[self._act_flat] = np.where(limp, 0.0, targets).ravel()

    def _apply_limp(self, limp: NDArray) -> None:
        """A limp servo has no position gain and no active damping (the gearbox's passive damping stays)."""
        self._limp = limp.copy()
        m = self.model
        for act, off in zip(self._act.ravel(), limp.ravel(), strict=True):
            m.actuator_gainprm[act, 0] = 0.0 if off else self._gain[act]
            m.actuator_biasprm[act, :3] = 0.0 if off else self._bias[act]
        if np.any(limp):
            self.data.ctrl[self._act[limp]] = 0.0

    # -- time -------------------------------------------------------------------------------------------
    def clock(self) -> float:
        """Simulated time in s."""
        return self._steps * self.timestep

    def advance(self, seconds: float) -> None:
        """Step the physics `seconds` of simulated time (whole physics steps) with the latest servo targets."""
        import time

        if self.closed:
            raise RuntimeError("the simulation is closed")
        if seconds < 0 or not math.isfinite(seconds):
            raise ValueError(f"advance() needs a finite, non-negative time in s, got {seconds!r}")
        wall0 = time.perf_counter()
        if self._wall_first is None:
            self._wall_first = wall0
        self._until = max(self._until, self.clock()) + seconds
        end = self._steps
        while (end + 0.5) * self.timestep <= self._until:
            end += 1
        if self._dirty and end > self._steps:
            self._decode()  # the boards change only between two calls (the controller's tick)
        mj_step, m, d = self._mj.mj_step, self.model, self.data
        every = self._sample_every
        while self._steps < end:
            k = min(end - self._steps, every - self._steps % every)  # up to the next sample
            rows = self._steps_data[:k]
            for i in range(k):
                mj_step(m, d)
                rows[i] = d.sensordata
            self._steps += k
            self._absorb(rows)
            if self._steps % every == 0:
                self._sample()
        self._wall_last = time.perf_counter()
        self._wall += self._wall_last - wall0

    def _absorb(self, rows: NDArray) -> None:
        """Book-keep physics steps from their sensor rows (k, nsensordata): the IMU sums, the feet's contact, slip.

        After mj_step the sensors are those of the state the step started from. Sums run step by step, in order
        (the same figures as adding one step at a time).
        """
        self._imu_sum = np.vstack((self._imu_sum, rows[:, self._imu])).sum(axis=0)
        self._imu_steps += len(rows)
        contact = rows[:, self._found] > 0.5  # (k, 6): a foot geom touches a ground geom
        self._contact = contact[-1]
        # Velocity of the sphere's lowest point (≈ the contact point), its centre's + ω × (0, 0, −r): rolling
        # is not slip.
        v, w, r = rows[:, self._foot_velocity], rows[:, self._foot_spin], self._foot_radius
        vx = v[:, 0::3] - r * w[:, 1::3]
        vy = v[:, 1::3] + r * w[:, 0::3]
        slip = np.where(contact, np.hypot(vx, vy), 0.0) * (self.timestep / MM)
        self._slip = np.vstack((self._slip, slip)).sum(axis=0)

    def _feed_sensors(self) -> None:
        """Hand the model's sensor readings to the emulated chips and pins (every control Δt).

        The IMU gets the mean over the physics steps since the last time, as the chip's low-pass filter and
        its sampling between two control ticks average it: rates whose integral is the tick's rotation.
        """
        d = self.data
        imu = self._imu_sum / self._imu_steps if self._imu_steps else d.sensordata[self._imu]
        self._imu_sum = np.zeros(6)
        self._imu_steps = 0
        self.imu.set_motion(imu[3:] / 9.81, np.degrees(imu[:3]))
        if self._pins:
            touch = d.sensordata[self._touch]
            for leg, pin in self._pins:
                if touch[leg] > TOUCH_THRESHOLD:
                    pin.drive_low()
                else:
                    pin.drive_high()

    def connect_contact_pins(self, pin_factory: Any, pins: Sequence[int | None]) -> None:
        """Drive these BCM pins of a gpiozero `MockFactory` from the feet's touch sensors.

        A foot pressing harder than TOUCH_THRESHOLD pulls its pin low (a pull-up
        switch to ground, pressed = low), as the robot's switches do. pins: one
        per leg (legs 1–6), None for a leg without a switch.
        """
        self._pins = [(leg, pin_factory.pin(pin)) for leg, pin in enumerate(pins) if pin is not None]
        self._feed_sensors()

    @property
    def touch_forces(self) -> NDArray:
        """(6,) N: each foot's touch sensor (normal force on the foot) now."""
        return self.data.sensordata[self._touch].copy()

    def _sample(self) -> None:
        mj, m, d = self._mj, self.model, self.data
        if self._stream is None:
            mj.mj_kinematics(m, d)  # the feet where the step left them (the streaming summary needs no feet)
        self._feed_sensors()
        qpos = d.qpos.copy()
        roll, pitch, heading = _rpy(qpos[3:7].tolist())
        if math.isfinite(self._heading):
            heading = wrap_angle(heading, self._heading)
        self._heading = heading
        torque = d.actuator_force[self._act]
        s = self.config.sim
        self.battery.load_amps = s.battery_idle_amps + s.battery_amps_per_nm * float(np.abs(torque).sum())
        battery = self.battery.reading()[0]
        robot = self._robot
        if self._stream is not None:
            self._stream.add(self._summary_sample(qpos, roll, pitch, heading, battery, robot))
            return
        # _contact, _slip and _targets are new arrays each time they change: kept as they are.
        rows = self._rows
        rows.t.append(self.clock())
        rows.rpy.append((roll, pitch, heading))
        rows.feet.append(d.site_xpos[self._foot_sites] / MM)
        rows.contact.append(self._contact)
        rows.slip.append(self._slip)
        rows.target.append(self._targets)
        rows.torque.append(torque)
        rows.battery.append(battery)
        rows.qpos.append(qpos)
        if robot is not None:
            rows.state.append(robot.state)
            rows.commanded.append(tuple(robot.limited.command.twist))
            rows.executed.append(tuple(robot.twist))
            rows.swing.append(robot.swing)
            rows.planned.append(robot.foot_positions)
            rows.pose.append(robot.pose.as_array())
            rows.pose_command.append(robot.limited.command.pose.as_array())
        else:
            rows.state.append("")
            rows.commanded.append((math.nan, math.nan))
            rows.executed.append((math.nan, math.nan))
            rows.swing.append([False] * 6)
            rows.planned.append(np.full((6, 3), np.nan))
            rows.pose.append(np.full(6, np.nan))
            rows.pose_command.append(np.full(6, np.nan))

    def _summary_sample(self, qpos: NDArray, roll: float, pitch: float, heading: float, battery: float,
                        robot: Any) -> _Sample:
        """This sample as the streaming summary takes it (the quantities `summarize` reads of a record row)."""
        px, py, pz = qpos[:3].tolist()
        err = (qpos[self._qadr] - self._targets).ravel()
        err = err[err == err]  # the servos with a target (NaN = limp)
        contact = self._contact.tolist()
        if robot is None:
            state, commanded, executed, walking, agree, posed = "", (math.nan, math.nan), (math.nan, math.nan), \
                False, 0, (0.0, 0.0)
        else:
            state = robot.state
            commanded, executed = tuple(robot.limited.command.twist), tuple(robot.twist)
            walking = state in (RobotState.WALKING, RobotState.STOPPING)
            agree = sum(c != s for c, s in zip(contact, robot.swing.tolist(), strict=True)) if walking else 0
            pose = robot.pose
            posed = tuple(a if math.isfinite(a) else 0.0 for a in (pose.roll, pose.pitch))
        return _Sample(self.clock(), px / MM, py / MM, pz / MM, roll, pitch, heading, sum(contact),
                       float(self._slip.sum()), float(err @ err), len(err), battery, state, float(commanded[0]),
                       float(commanded[1]), float(executed[0]), float(executed[1]), walking, agree, *posed)

    # -- read-outs --------------------------------------------------------------------------------------
    @property
    def body_position(self) -> NDArray:
        """(3,) mm the body centre in the world."""
        return self.data.qpos[:3] / MM

    @property
    def body_attitude(self) -> tuple[float, float, float]:
        """(roll, pitch, heading) rad of the body now (see SimRecord)."""
        return _rpy(self.data.qpos[3:7])

    def planar_pose(self) -> tuple[float, float, float]:
        """(x mm, y mm, heading rad) of the body in the world now (heading as in `body_attitude`)."""
        x, y, _ = self.body_position
        return float(x), float(y), float(self.body_attitude[2])

    def ground_truth(self, start: tuple[float, float, float]) -> Odometry:
        """Where the body really is relative to `start` (a `planar_pose`), as odometry in start's REP 103 frame.

        x forward and y left of the start pose (mm), heading counter-clockwise
        (rad, wrapped to ±π): what the controller's dead reckoning estimates.
        """
        x, y, heading = self.planar_pose()
        x0, y0, h0 = start
        dx, dy = x - x0, y - y0
        # The body's forward (its y axis) in the world is (−sin h0, cos h0); its left (−x) is (−cos h0, −sin h0).
        ahead = -math.sin(h0) * dx + math.cos(h0) * dy
        left = -math.cos(h0) * dx - math.sin(h0) * dy
        return Odometry(ahead, left, math.remainder(heading - h0, 2 * math.pi))

    @property
    def contacts(self) -> NDArray:
        """(6,) bool: which feet touch the floor (as of the last physics step)."""
        return self._contact.copy()

    @property
    def joint_angles(self) -> NDArray:
        """(6, 3) rad the simulated joints (a left q1 near π, in its servo's window)."""
        return self.data.qpos[self._qadr].copy()

    @property
    def foot_positions(self) -> NDArray:
        """(6, 3) mm the foot points in the world (after the last step's kinematics)."""
        self._mj.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._foot_sites] / MM

    @property
    def limp(self) -> NDArray:
        """(6, 3) bool: servos without a pulse."""
        if self._dirty:
            self._decode()
        return self._limp.copy()

    @property
    def record(self) -> SimRecord:
        """Everything sampled so far, as arrays (see SimRecord); RuntimeError for `record=False`."""
        if self._stream is not None:
            raise RuntimeError("this Simulation keeps no per-sample record (record=False): use summary() and "
                               "summary_text()")
        r = self._rows
        qpos = np.array(r.qpos)
        return SimRecord(
            t=np.array(r.t), body=qpos[:, :3] / MM, rpy=np.array(r.rpy), feet=np.array(r.feet),
            contact=np.array(r.contact, dtype=bool), slip=np.array(r.slip), q=qpos[:, self._qadr],
            target=np.array(r.target), torque=np.array(r.torque), battery=np.array(r.battery), qpos=qpos,
            state=np.array(r.state, dtype=object), commanded=np.array(r.commanded, dtype=float),
            executed=np.array(r.executed, dtype=float), swing=np.array(r.swing, dtype=bool),
            planned=np.array(r.planned, dtype=float), pose=np.array(r.pose, dtype=float).reshape(-1, 6),
            pose_command=np.array(r.pose_command, dtype=float).reshape(-1, 6))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second, from the first to the latest `advance` (controller included)."""
        if self._wall_first is None:
            return math.nan
        wall = self._wall_last - self._wall_first
        return self.clock() / wall if wall > 0 else math.inf

    @property
    def physics_real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second spent inside `advance` (physics only)."""
        return self.clock() / self._wall if self._wall > 0 else math.nan

    def summary(self, start: float | None = None, end: float | None = None) -> dict[str, Any]:
        """How the robot walked between `start` and `end` (s); by default while it stood or walked.

        Keys (mm, rad, s): duration, distance (net), path_length, forward and
        lateral (along / across the heading at the start), heading_change,
        yaw_rate and commanded_yaw_rate, radius (signed, + = left, from a
        least-squares circle fit of the body path) with radius_rms,
        drift (largest distance from the start point), mean_speed (along the
        heading) and commanded_speed, height_mean / height_std, max_roll /
        max_pitch (absolute) and roll_mean / pitch_mean (signed), foot_slip (total, all feet) and slip_speed (mean per foot in
        contact, mm/s), contact_agreement (fraction of samples where contact
        matches the planned stance), tracking_rms (joint error, rad), fell and
        fell_reason, battery_mean / battery_min (V at the pack's terminals), real_time_factor.
        """
        whole = start is None and end is None
        if self._stream is not None:
            if not whole:
                raise RuntimeError("a Simulation with record=False summarises only the whole run (and its command "
                                   "segments, in summary_text)")
            return self._stream.summary(real_time_factor=self.real_time_factor)
        return summarize(self.record, self.standing_height, start, end,
                         real_time_factor=self.real_time_factor if whole else math.nan)

    def summary_text(self, start: float | None = None, end: float | None = None, *, title: str = "simulation") -> str:
        """`summary` as a few human-readable lines; without a window, also one line per commanded segment."""
        if start is not None or end is not None:
            return format_summary(self.summary(start, end), title=title)
        if self._stream is not None:
            segments = self._stream.segment_summaries()
            dropped = self._stream.dropped_segments
        else:
            record = self.record  # built once: the segments are windows of it (linear in the run's length)
            segments = [(label, summarize(record, self.standing_height, a, b))
                        for label, a, b in command_segments(record)]
            dropped = 0
        moving = [label for label, _ in segments if label != "stop"]
        text = format_summary(self.summary(), title=title, fit=len(moving) + dropped <= 1)
        if segments:
            rows = [format_segment_line(figures, label) for label, figures in segments]
            more = f"    … {dropped} earlier segments not kept\n" if dropped else ""
            text += "\n  per command:\n" + more + "\n".join("    " + row for row in rows)
        return text

    def close(self) -> None:
        """Release the model; further `advance` calls raise."""
        self.closed = True
        self.bus.close()


FALL_TILT = 0.3
"""rad: a body rolled or pitched further than this from its commanded body pose has fallen (issue 6)."""


def summarize(record: SimRecord, standing_height: float, start: float | None = None, end: float | None = None,
              *, real_time_factor: float = math.nan) -> dict[str, Any]:
    """The gait figures of `Simulation.summary` over a record's samples between start and end (s).

    Without start and end: the samples where the attached robot stood or
    walked (all samples when no robot was attached). `standing_height` (mm)
    sets the fall threshold: the body centre below half of it has fallen.
    """
    idx = record.window(start, end)
    if start is None and end is None and len(idx):
        active = np.isin(record.state[idx], _ACTIVE_STATES)
        if active.any():
            first, last = np.flatnonzero(active)[[0, -1]]
            idx = idx[first:last + 1]
    out: dict[str, Any] = {"samples": len(idx), "real_time_factor": real_time_factor}
    if len(idx) < 2:
        return out
    t = record.t[idx]
    p = record.body[idx, :2]
    heading = record.rpy[idx, 2]
    duration = float(t[-1] - t[0])
    disp = p[-1] - p[0]
    h0 = heading[0]
    f0 = np.array([-math.sin(h0), math.cos(h0)])
    r0 = np.array([math.cos(h0), math.sin(h0)])
    steps = np.diff(p, axis=0)
    mid = 0.5 * (heading[1:] + heading[:-1])
    along = steps[:, 0] * -np.sin(mid) + steps[:, 1] * np.cos(mid)
    turn = float(heading[-1] - heading[0])
    mean_speed = float(along.sum() / duration) if duration > 0 else math.nan
    _, _, radius, radius_rms = fit_circle(p)
    sense = np.sign(mean_speed * turn) if mean_speed * turn != 0 else 1.0
    height = record.body[idx, 2]
    roll = np.abs(record.rpy[idx, 0])
    pitch = np.abs(record.rpy[idx, 1])
    slip = record.slip[idx[-1]] - record.slip[idx[0]]
    sample_dt = duration / (len(idx) - 1)
    contact_time = float(record.contact[idx].sum()) * sample_dt
    # A window's first sample closes the tick before it: its command belongs to the previous stretch.
    commanded = record.commanded[idx[1:]]
    executed = record.executed[idx[1:]]
    known = np.isfinite(commanded[:, 0])
    walking = np.isin(record.state[idx], (RobotState.WALKING, RobotState.STOPPING))
    if walking.any():
        planned_stance = ~record.swing[idx][walking]
        agreement = float(np.mean(record.contact[idx][walking] == planned_stance))
    else:
        agreement = math.nan
    err = record.q[idx] - record.target[idx]
    err = err[np.isfinite(err)]
    low = height < standing_height / 2
    # Tilted: against the body pose the controller executed (a commanded roll is not a fall).
    posed = np.nan_to_num(record.pose[idx, 3:5])
    tilted = (np.abs(record.rpy[idx, 0] - posed[:, 0]) > FALL_TILT) | (np.abs(record.rpy[idx, 1] - posed[:, 1]) > FALL_TILT)
    reason = ""
    if low.any():
        reason = f"body {height.min():.0f} mm above the floor at t = {t[np.argmax(low)]:.2f} s (standing: " \
                 f"{standing_height:.0f} mm)"
    elif tilted.any():
        k = int(np.argmax(tilted))
        reason = f"body tilted (roll {record.rpy[idx[k], 0]:+.2f}, pitch {record.rpy[idx[k], 1]:+.2f} rad) at t = {t[k]:.2f} s"
    out.update({
        "start": float(t[0]), "end": float(t[-1]), "duration": duration,
        "distance": float(np.hypot(*disp)), "path_length": float(np.hypot(steps[:, 0], steps[:, 1]).sum()),
        "forward": float(disp @ f0), "lateral": float(disp @ r0),
        "heading_change": turn, "yaw_rate": turn / duration if duration > 0 else math.nan,
        "radius": float(sense * radius) if math.isfinite(radius) else math.inf, "radius_rms": radius_rms,
        "drift": float(np.max(np.hypot(*(p - p[0]).T))),
        "mean_speed": mean_speed,
        "commanded_speed": float(np.mean(commanded[known, 0])) if known.any() else math.nan,
        "commanded_yaw_rate": float(np.mean(commanded[known, 1])) if known.any() else math.nan,
        "executed_speed": float(np.mean(executed[known, 0])) if known.any() else math.nan,
        "executed_yaw_rate": float(np.mean(executed[known, 1])) if known.any() else math.nan,
        "height_mean": float(height.mean()), "height_std": float(height.std()),
        "max_roll": float(roll.max()), "max_pitch": float(pitch.max()),
        "roll_mean": float(np.mean(record.rpy[idx, 0])), "pitch_mean": float(np.mean(record.rpy[idx, 1])),
        "foot_slip": float(slip.sum()), "slip_speed": float(slip.sum() / contact_time) if contact_time > 0 else 0.0,
        "contact_agreement": agreement,
        "tracking_rms": float(np.sqrt(np.mean(err**2))) if err.size else math.nan,
        "fell": bool(low.any() or tilted.any()), "fell_reason": reason,
        "battery_mean": float(record.battery[idx].mean()), "battery_min": float(record.battery[idx].min()),
    })
    return out


class _Window:
    """`summarize` of a run of samples, one sample at a time, in bounded memory (the twin of `summarize`).

    Sums, extremes and first events are kept exactly; the body path for the circle
    fit keeps every sample up to `POINTS` (41 s at Δt = 20 ms), then every second,
    fourth … (the fit of a longer stretch uses an evenly thinned path).
    `reference`: the window this one will be merged into (its start point counts
    for the drift).
    """

    POINTS = 2048

    def __init__(self, standing_height: float, reference: _Window | None = None) -> None:
        self.standing_height = standing_height
        self.n = 0
        self.origin = None if reference is None else reference.origin
        self.first_command: tuple[float, float] | None = None
        self.sums = dict.fromkeys(("path", "along", "z", "roll", "pitch", "contact", "agree", "walking", "err2",
                                   "errn", "battery", "cmd_v", "cmd_w", "exe_v", "exe_w", "cmd_n"), 0.0)
        self.z_sq = 0.0
        self.extremes = {"roll": 0.0, "pitch": 0.0, "drift": 0.0, "z_min": math.inf, "battery_min": math.inf}
        self.low: float | None = None
        self.tilted: tuple[float, float, float] | None = None
        self.first: tuple | None = None
        self.last: tuple | None = None
        self.points = array("d")  # x0, y0, x1, y1, … mm: grows with the window up to POINTS points, 16 bytes each
        self.stride = 1
        self._skip = 0

    def add(self, s: _Sample) -> None:
        if self.n == 0:
            self.first = s
            self.origin = self.origin or (s.x, s.y)
            self.first_command = (s.cmd_v, s.cmd_w)
        else:
            self._step(self.last, s)
            self._command(s)
        self.last = s
        self.n += 1
        sums, ext = self.sums, self.extremes
        sums["z"] += s.z
        self.z_sq += s.z * s.z
        sums["roll"] += s.roll
        sums["pitch"] += s.pitch
        ext["roll"] = max(ext["roll"], abs(s.roll))
        ext["pitch"] = max(ext["pitch"], abs(s.pitch))
        ext["z_min"] = min(ext["z_min"], s.z)
        ext["drift"] = max(ext["drift"], math.hypot(s.x - self.origin[0], s.y - self.origin[1]))
        sums["contact"] += s.contacts
        if s.walking:
            sums["walking"] += 1
            sums["agree"] += s.agree
        sums["err2"] += s.err2
        sums["errn"] += s.errn
        sums["battery"] += s.battery
        ext["battery_min"] = min(ext["battery_min"], s.battery)
        if self.low is None and s.z < self.standing_height / 2:
            self.low = s.t
        if self.tilted is None and (abs(s.roll - s.posed_roll) > FALL_TILT or abs(s.pitch - s.posed_pitch) > FALL_TILT):
            self.tilted = (s.t, s.roll, s.pitch)
        self._keep((s.x, s.y))

    def _step(self, a: _Sample, b: _Sample) -> None:
        dx, dy = b.x - a.x, b.y - a.y
        mid = 0.5 * (a.heading + b.heading)
        self.sums["path"] += math.hypot(dx, dy)
        self.sums["along"] += dx * -math.sin(mid) + dy * math.cos(mid)

    def _command(self, s: _Sample) -> None:
        if math.isfinite(s.cmd_v):  # a window's first sample closes the tick before it: its command is not counted
            sums = self.sums
            sums["cmd_v"] += s.cmd_v
            sums["cmd_w"] += s.cmd_w
            sums["exe_v"] += s.exe_v
            sums["exe_w"] += s.exe_w
            sums["cmd_n"] += 1

    def _keep(self, point: tuple[float, float]) -> None:
        if self._skip:
            self._skip -= 1
            return
        self.points.extend(point)
        self._skip = self.stride - 1
        if len(self.points) == 2 * self.POINTS:
            thinned = np.frombuffer(self.points, dtype=float).reshape(-1, 2)[::2]
            self.points = array("d", thinned.ravel().tolist())
            self.stride *= 2

    def merge(self, later: _Window) -> None:
        """Append a window that followed this one (made with reference=self)."""
        if later.n == 0:
            return
        self._step(self.last, later.first)
        self._command(later.first)
        for key, value in later.sums.items():
            self.sums[key] += value
        self.z_sq += later.z_sq
        for key in ("roll", "pitch", "drift"):
            self.extremes[key] = max(self.extremes[key], later.extremes[key])
        for key in ("z_min", "battery_min"):
            self.extremes[key] = min(self.extremes[key], later.extremes[key])
        self.low = self.low if self.low is not None else later.low
        self.tilted = self.tilted if self.tilted is not None else later.tilted
        self.n += later.n
        self.last = later.last
        for k in range(0, len(later.points), 2):
            self._keep(later.points[k:k + 2])

    def result(self, *, real_time_factor: float = math.nan) -> dict[str, Any]:
        """The same keys and values as `summarize` over these samples."""
        out: dict[str, Any] = {"samples": self.n, "real_time_factor": real_time_factor}
        if self.n < 2:
            return out
        a, b, sums, ext = self.first, self.last, self.sums, self.extremes
        duration = b.t - a.t
        disp = (b.x - a.x, b.y - a.y)
        h0 = a.heading
        turn = b.heading - a.heading
        mean_speed = sums["along"] / duration if duration > 0 else math.nan
        _, _, radius, radius_rms = fit_circle(np.frombuffer(self.points, dtype=float).reshape(-1, 2))
        sense = np.sign(mean_speed * turn) if mean_speed * turn != 0 else 1.0
        height_mean = sums["z"] / self.n
        contact_time = sums["contact"] * duration / (self.n - 1)
        slip = b.slip - a.slip
        n_cmd = sums["cmd_n"]
        reason = ""
        if self.low is not None:
            reason = f"body {ext['z_min']:.0f} mm above the floor at t = {self.low:.2f} s (standing: " \
                     f"{self.standing_height:.0f} mm)"
        elif self.tilted is not None:
            t, roll, pitch = self.tilted
            reason = f"body tilted (roll {roll:+.2f}, pitch {pitch:+.2f} rad) at t = {t:.2f} s"
        out.update({
            "start": a.t, "end": b.t, "duration": duration,
            "distance": math.hypot(*disp), "path_length": sums["path"],
            "forward": disp[0] * -math.sin(h0) + disp[1] * math.cos(h0),
            "lateral": disp[0] * math.cos(h0) + disp[1] * math.sin(h0),
            "heading_change": turn, "yaw_rate": turn / duration if duration > 0 else math.nan,
            "radius": float(sense * radius) if math.isfinite(radius) else math.inf, "radius_rms": radius_rms,
            "drift": ext["drift"],
            "mean_speed": mean_speed,
            "commanded_speed": sums["cmd_v"] / n_cmd if n_cmd else math.nan,
            "commanded_yaw_rate": sums["cmd_w"] / n_cmd if n_cmd else math.nan,
            "executed_speed": sums["exe_v"] / n_cmd if n_cmd else math.nan,
            "executed_yaw_rate": sums["exe_w"] / n_cmd if n_cmd else math.nan,
            "height_mean": height_mean, "height_std": math.sqrt(max(0.0, self.z_sq / self.n - height_mean**2)),
            "max_roll": ext["roll"], "max_pitch": ext["pitch"],
            "roll_mean": sums["roll"] / self.n, "pitch_mean": sums["pitch"] / self.n,
            "foot_slip": slip, "slip_speed": slip / contact_time if contact_time > 0 else 0.0,
            "contact_agreement": sums["agree"] / (6 * sums["walking"]) if sums["walking"] else math.nan,
            "tracking_rms": math.sqrt(sums["err2"] / sums["errn"]) if sums["errn"] else math.nan,
            "fell": self.low is not None or self.tilted is not None, "fell_reason": reason,
            "battery_mean": sums["battery"] / self.n, "battery_min": ext["battery_min"],
        })
        return out


class _Sample(NamedTuple):
    """What the streaming summary needs of one sample (mm, rad, s, V); see `SimRecord`."""

    t: float
    x: float
    y: float
    z: float
    roll: float
    pitch: float
    heading: float
    contacts: int
    slip: float
    err2: float
    errn: int
    battery: float
    state: str
    cmd_v: float
    cmd_w: float
    exe_v: float
    exe_w: float
    walking: bool
    agree: int
    posed_roll: float
    posed_pitch: float


class StreamingSummary:
    """The figures of `Simulation.summary_text` kept as the samples arrive, in bounded memory.

    The whole run's window (from the first to the last sample in which the robot
    stood or walked) and one window per command segment (`command_segments`);
    finished segments keep only their figures, the last `SEGMENTS` of them.
    """

    SEGMENTS = 200

    def __init__(self, standing_height: float) -> None:
        self.standing_height = standing_height
        self._before: _Window | None = _Window(standing_height)
        self._active: _Window | None = None
        self._tail: _Window | None = None
        self._segment: _Window | None = None
        self._segment_command: tuple[float, float] | None = None
        self.segments: deque[tuple[str, dict[str, Any]]] = deque(maxlen=self.SEGMENTS)
        self.dropped_segments = 0

    def add(self, s: _Sample) -> None:
        active = s.state in _ACTIVE_STATES
        if active:
            if self._active is None:
                self._before = None
                self._active = _Window(self.standing_height)
            elif self._tail is not None:
                self._active.merge(self._tail)
                self._tail = None
            self._active.add(s)
        elif self._active is not None:
            if self._tail is None:
                self._tail = _Window(self.standing_height, reference=self._active)
            self._tail.add(s)
        else:
            self._before.add(s)
        command = (s.cmd_v, s.cmd_w)
        in_segment = active and math.isfinite(s.cmd_v)
        if self._segment is not None and (not in_segment or command != self._segment_command):
            self._close_segment()
        if in_segment:
            if self._segment is None:
                self._segment = _Window(self.standing_height)
                self._segment_command = command
            self._segment.add(s)

    def _close_segment(self) -> None:
        window, self._segment = self._segment, None
        if window.last.t - window.first.t >= 0.5:
            if len(self.segments) == self.segments.maxlen:
                self.dropped_segments += 1
            self.segments.append((Command.from_twist(Twist(*self._segment_command)).describe(), window.result()))

    def summary(self, *, real_time_factor: float = math.nan) -> dict[str, Any]:
        window = self._active if self._active is not None else self._before
        return window.result(real_time_factor=real_time_factor)

    def segment_summaries(self) -> list[tuple[str, dict[str, Any]]]:
        """(label, figures) of the finished segments and of the one under way (if long enough)."""
        out = list(self.segments)
        w = self._segment
        if w is not None and w.last.t - w.first.t >= 0.5:
            out.append((Command.from_twist(Twist(*self._segment_command)).describe(), w.result()))
        return out


def _num(value: float, fmt: str) -> str:
    return "—" if value is None or not math.isfinite(value) else format(value, fmt)


def format_summary(s: dict[str, Any], *, title: str = "simulation", fit: bool = True) -> str:
    """A summary dict (see `Simulation.summary`) as text; fit=False: the run mixed commands, no single radius."""
    if "duration" not in s:
        return f"{title}: not enough samples for a summary"
    radius = s["radius"]
    if not fit:
        radius_text = "— (several commands: see below)"
    elif s["distance"] < 50.0:
        radius_text = "— (turned in place)" if abs(s["heading_change"]) >= 0.1 else "— (stood)"
    elif not math.isfinite(radius) or abs(s["heading_change"]) < 0.1:
        radius_text = "— (straight)"
    else:
        radius_text = f"{radius:+.0f} mm (fit rms {s['radius_rms']:.1f} mm)"
    rtf = s.get("real_time_factor", math.nan)
    lines = [
        f"{title}: {s['duration']:.1f} s simulated (t = {s['start']:.1f} … {s['end']:.1f} s)"
        + (f", {rtf:.1f}× real time" if rtf is not None and math.isfinite(rtf) else ""),
        f"  distance {s['distance']:.0f} mm net (path {s['path_length']:.0f} mm): forward {s['forward']:+.0f} mm, "
        f"lateral {s['lateral']:+.0f} mm; largest excursion from the start {s['drift']:.0f} mm",
        f"  heading change {s['heading_change']:+.3f} rad ({math.degrees(s['heading_change']):+.1f}°); "
        f"fitted radius {radius_text}",
        f"  mean speed {_num(s['mean_speed'], '+.1f')} mm/s vs commanded {_num(s['commanded_speed'], '+.1f')} mm/s; "
        f"yaw rate {_num(s['yaw_rate'], '+.3f')} rad/s vs commanded {_num(s['commanded_yaw_rate'], '+.3f')} rad/s",
        f"  body height {s['height_mean']:.1f} ± {s['height_std']:.1f} mm; roll {s['roll_mean']:+.3f} rad mean, "
        f"max |roll| {s['max_roll']:.3f} rad; pitch {s['pitch_mean']:+.3f} rad mean, max |pitch| {s['max_pitch']:.3f} rad",
        f"  foot slip {s['foot_slip']:.1f} mm in total ({s['slip_speed']:.2f} mm/s per foot on the ground); "
        f"contact matches the planned stance {_num(100 * s['contact_agreement'], '.0f')}% of the time; "
        f"joint tracking error {_num(math.degrees(s['tracking_rms']), '.2f')}° rms",
        f"  battery {s['battery_mean']:.2f} V on average, lowest {s['battery_min']:.2f} V (the sag under the "
        "servos' load)",
        f"  fell: {'YES — ' + s['fell_reason'] if s['fell'] else 'no'}",
    ]
    return "\n".join(lines)


def model_foot_points(sim: Simulation, q: NDArray) -> NDArray:
    """(6, 3) mm where the model puts the foot points for joint angles q (rad), in the body frame.

    Uses a scratch copy of the state with the body at the origin, unrotated;
    for checking the model against `leg_forward` + the mounts.
    """
    mj = sim._mj
    d = mj.MjData(sim.model)
    d.qpos[:] = 0.0
    d.qpos[3] = 1.0
    d.qpos[sim._qadr] = np.asarray(q, dtype=float)
    mj.mj_kinematics(sim.model, d)
    return d.site_xpos[sim._foot_sites] / MM


# -- lockstep runs: the controller and the physics, one control tick at a time ---------------------------


@dataclass(frozen=True)
class Segment:
    """A part of a scripted walk: a name, the command held (None = stop) and how long, s."""

    name: str
    command: Any
    duration: float


def step_lockstep(sim: Simulation, robot: Any, command: Any, seconds: float) -> None:
    """Run `robot.step(command)` and one control Δt of physics, for `seconds` of simulated time."""
    dt = robot.dt
    ticks = max(0, round(seconds / dt))
    for _ in range(ticks):
        robot.step(command)
        sim.advance(dt)


def stand_up(sim: Simulation, robot: Any, *, timeout: float = 20.0, settle: float = 0.5) -> float:
    """Start the robot (from its power-on pose) and run until it stands, plus `settle` s; returns the time, s."""
    sim.attach(robot)
    robot.start()
    dt = robot.dt
    deadline = sim.clock() + timeout
    while robot.state != RobotState.STANDING:
        if sim.clock() > deadline:
            raise RuntimeError(f"the robot did not stand up within {timeout:g} s (state {robot.state!r})")
        robot.step(None)
        sim.advance(dt)
    step_lockstep(sim, robot, None, settle)
    return sim.clock()


def run_segments(sim: Simulation, robot: Any, segments: Sequence[Segment]) -> list[tuple[str, float, float]]:
    """Hold each segment's command for its duration; returns (name, start s, end s) per segment."""
    windows = []
    for seg in segments:
        t0 = sim.clock()
        step_lockstep(sim, robot, seg.command, seg.duration)
        windows.append((seg.name, t0, sim.clock()))
    return windows


def command_segments(record: SimRecord, *, min_duration: float = 0.5) -> list[tuple[str, float, float]]:
    """(label, start s, end s) of each stretch with one commanded twist while the robot stood or walked."""
    active = np.isin(record.state, _ACTIVE_STATES) & np.isfinite(record.commanded[:, 0])
    out = []
    k, n = 0, len(record)
    while k < n:
        if not active[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and active[j + 1] and np.array_equal(record.commanded[j + 1], record.commanded[k]):
            j += 1
        if record.t[j] - record.t[k] >= min_duration:
            label = Command.from_twist(Twist(*record.commanded[k])).describe()
            out.append((label, float(record.t[k]), float(record.t[j])))
        k = j + 1
    return out


def format_segment_line(s: dict[str, Any], label: str) -> str:
    """One line: what a segment of the walk achieved against its command."""
    if "duration" not in s:
        return f"{label}: too short"
    radius = s["radius"]
    curved = math.isfinite(radius) and abs(s["heading_change"]) >= 0.1 and s["distance"] >= 50
    fit = f", fitted R {radius:+.0f} mm" if curved else ""
    return (f"{label:<22} {s['duration']:5.1f} s: forward {s['forward']:+6.0f} mm, lateral {s['lateral']:+5.0f} mm, "
            f"heading {s['heading_change']:+.3f} rad{fit}; speed {s['mean_speed']:+.1f} (cmd {s['commanded_speed']:+.1f}) mm/s, "
            f"yaw {s['yaw_rate']:+.3f} (cmd {s['commanded_yaw_rate']:+.3f}) rad/s, drift {s['drift']:.0f} mm"
            + (", FELL" if s["fell"] else ""))
