"""The robot description: `config/robot.toml` read into typed, validated objects.

`load_config(path)` parses the TOML file with `tomllib` and checks all of it;
every problem raises `ConfigError` whose message names the file, the key
(dotted, e.g. ``legs.left_front.joints[2].channel``) and what is wrong.
Nothing here touches hardware.

Units: mm, s, rad (rad/s), degrees only where a servo's angle is meant
(offsets, min/max), µs for pulse widths, Hz for frequencies.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import tomllib
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, get_type_hints

import numpy as np

from hexapod.kinematics import LegGeometry, UnreachableError, body_to_leg, in_workspace, leg_inverse
from hexapod.model.axes import AXES_DEFAULT, parse_axes
from hexapod.model.gaits import BUILTIN_GAITS, MIN_STANCE, Anchor, Gait, tick_stance_counts
from hexapod.model.servo_mapping import joint_to_servo_degrees

__all__ = [
    "LEG_NAMES",
    "MAX_CELL_VOLTS",
    "POWER_SENSORS",
    "SENSOR_DEFAULT_ADDRESS",
    "BoardConfig",
    "ConfigError",
    "ContactsConfig",
    "DividerConfig",
    "FoxgloveConfig",
    "GaitConfig",
    "GamepadConfig",
    "I2cConfig",
    "ImuConfig",
    "JointConfig",
    "LegConfig",
    "LevellingConfig",
    "PoseConfig",
    "PosesConfig",
    "PowerConfig",
    "PwmConfig",
    "RobotConfig",
    "SafetyConfig",
    "SimConfig",
    "TimingConfig",
    "TomlReader",
    "default_config_path",
    "find_config",
    "load_config",
    "parse_config",
    "read_toml",
    "setting",
]

LEG_NAMES = ("left_front", "left_middle", "left_rear", "right_front", "right_middle", "right_rear")
"""Leg keys in order: index 0…5 are the thesis' legs 1…6."""

JOINT_NAMES = ("coxa", "femur", "tibia")

POWER_SENSORS = ("none", "ina219", "ina226", "ads1115")
"""[power] sensor choices."""

SENSOR_DEFAULT_ADDRESS = {"ina219": 0x40, "ina226": 0x40, "ads1115": 0x48}
"""The address each battery sensor answers with its address pins at GND (the datasheets' default)."""

SENSOR_MAX_BUS_VOLTS = {"ina219": 26.0, "ina226": 36.0}
"""V, the highest bus (common-mode) voltage each INA's datasheet allows."""

ADS1115_MAX_FULL_SCALE = 6.144
"""V, the ADS1115's widest input range (PGA ±6.144 V)."""

MAX_CELL_VOLTS = 4.35
"""V, a full high-voltage LiPo cell: a pack reading above cells × this is not a voltage but a sensor fault."""

_ALLCALL_ADDRESS = 0x70  # every PCA9685 answers it at power-on (MODE1.ALLCALL) and after a brown-out


class ConfigError(ValueError):
    """A robot description that cannot be used; the message names file and key."""


def setting(default: Any = dataclasses.MISSING, doc: str = "", *, positive: bool = False, nonnegative: bool = False,
            choices: tuple | None = None, lo: float | None = None, hi: float | None = None) -> Any:
    """A dataclass field that is a key of a TOML table, checked by `TomlReader`.

    default: the value when the key is absent (none: the key is required);
    doc: what it is, with its unit; the checks: positive, nonnegative, one of
    `choices`, at least `lo`, at most `hi`.
    """
    return field(default=default, metadata={"doc": doc, "positive": positive, "nonnegative": nonnegative,
                                            "choices": choices, "lo": lo, "hi": hi})


@dataclass(frozen=True)
class TimingConfig:
    """[timing]: the fixed control period and the gait period."""

    dt: float = setting(0.02, "s, control period Δt", lo=0.001, hi=0.1)
    gait_period: float = setting(1.2, "s, gait period T (two phases of T/2)", lo=0.1, hi=60.0)
    responsiveness: str = setting("tick", "when a new command acts", choices=("tick", "period"))
    integration: str = setting("jacobian", "joint integration mode", choices=("jacobian", "exact"))

    @property
    def half_period_ticks(self) -> int:
        """Ticks per phase; Δt must divide T/2 (checked by load_config)."""
        return round(self.gait_period / 2 / self.dt)


@dataclass(frozen=True)
class GaitConfig:
    """[gait]: the gait walked by default, stride shape and the limits the planner enforces."""

    gait: str = setting("tripod", "the gait walked at start-up: a built-in one or one of [gaits.NAME]")
    step_height: float = setting(30.0, "mm, swing height h", nonnegative=True)
    max_speed: float = setting(120.0, "mm/s, body-centre speed", positive=True, hi=10_000.0)
    max_foot_speed: float = setting(200.0, "mm/s, fastest foot relative to the body", positive=True, hi=10_000.0)
    max_spin: float = setting(0.6, "rad/s, yaw rate", positive=True, hi=20.0)
    max_acceleration: float = setting(250.0, "mm/s², rate limit on body speed (tick mode)", positive=True,
                                      hi=100_000.0)
    max_yaw_acceleration: float = setting(2.0, "rad/s², rate limit on yaw rate (tick mode)", positive=True, hi=1_000.0)
    workspace_margin: float = setting(10.0, "mm kept from the edge of a leg's workspace", nonnegative=True)


@dataclass(frozen=True)
class PoseConfig:
    """[pose]: how fast and how far the body pose may move (the limits of `hexapod.control.pose`)."""

    max_linear_rate: float = setting(40.0, "mm/s, fastest shift or height change of the body", positive=True)
    max_angular_rate: float = setting(math.radians(30.0), "rad/s, fastest roll, pitch or yaw change", positive=True)
    max_shift: float = setting(40.0, "mm, largest |x| and |y| shift", nonnegative=True)
    max_height: float = setting(40.0, "mm, largest |z| (raise or lower)", nonnegative=True)
    max_tilt: float = setting(math.radians(15.0), "rad, largest |roll| and |pitch|", nonnegative=True, hi=math.pi / 2)
    max_yaw: float = setting(math.radians(20.0), "rad, largest |yaw|", nonnegative=True, hi=math.pi / 2)
    walking_fraction: float = setting(0.5, "share of the absolute limits allowed while walking", lo=0.0, hi=1.0)
    workspace_margin: float = setting(10.0, "mm every foot keeps from the edge of its workspace under the pose",
                                      nonnegative=True)


@dataclass(frozen=True)
class JointConfig:
    """One servo: its channel and its calibration (docs/model.md, "Servo mapping")."""

    channel: int = setting(0, "PCA9685 channel 0–15", lo=0, hi=15)
    offset: float = setting(135.0, "deg, servo angle at q = 0")
    direction: int = setting(1, "+1 or −1", choices=(1, -1))
    min: float = setting(0.0, "deg, lowest servo angle allowed")
    max: float = setting(270.0, "deg, highest servo angle allowed")


@dataclass(frozen=True)
class LegConfig:
    """[legs.NAME]: mount point, start foot position, board and the three servos."""

    name: str
    index: int
    origin: tuple[float, float]
    start: tuple[float, float, float]
    board: str
    joints: tuple[JointConfig, JointConfig, JointConfig]
    contact_pin: int | None = None
    """BCM pin of the leg's foot-contact switch ([contacts]); None: no switch."""

    @property
    def side(self) -> str:
        return self.name.split("_")[0]


@dataclass(frozen=True)
class BoardConfig:
    """[boards.NAME]: one PCA9685."""

    name: str = ""
    address: int = setting(0x40, "7-bit I2C address", lo=0x03, hi=0x77)
    oscillator_hz: float = setting(25_000_000.0, "Hz, measured internal oscillator", lo=20e6, hi=30e6)


@dataclass(frozen=True)
class I2cConfig:
    """[i2c]: the bus both boards share and how bus faults are handled."""

    bus: int = setting(1, "/dev/i2c-N", lo=0, hi=255)
    retries: int = setting(3, "times a NACKed (errno 121/5) transfer is retried within the tick", lo=0, hi=20)
    health_interval: float = setting(0.5, "s between MODE1 reads that detect a board reset by a brown-out",
                                lo=0.02, hi=1.0)
    lost_after: float = setting(3.0, "s of robot time without a single successful transfer before a board counts as "
                                "gone (servos released, exit 1); shorter faults are retried tick by tick",
                                lo=0.1, hi=60.0)


@dataclass(frozen=True)
class PwmConfig:
    """[pwm]: the servo pulse convention, shared by all servos."""

    frequency: float = setting(50.0, "Hz, PWM frame rate", lo=24.0, hi=400.0)
    min_pulse_us: float = setting(500.0, "µs at 0°", positive=True)
    max_pulse_us: float = setting(2500.0, "µs at travel_deg", positive=True)
    travel_deg: float = setting(270.0, "deg, servo travel", positive=True)


@dataclass(frozen=True)
class PosesConfig:
    """[poses]: named poses besides the start (standing) pose."""

    sit_z: float = setting(-30.0, "mm, foot z below the body when sitting (body resting on the floor)")
    transport: tuple[float, float] = setting((-70.0, 150.0), "deg, femur and tibia angles q2, q3 for packing")


@dataclass(frozen=True)
class SafetyConfig:
    """[safety]: start-up, shut-down and loss-of-input behaviour."""

    joint_speed: float = setting(1.0, "rad/s, fastest joint motion when standing up, sitting, posing", lo=0.05,
                                 hi=20.0)
    power_on_pose: str = setting("sit", "pose the robot is assumed to be in when started",
                            choices=("sit", "transport", "stand"))
    sit_on_exit: bool = setting(True, "sit down before exiting")
    on_exit: str = setting("release", "servos after exit: full OFF or keep holding", choices=("release", "hold"))
    stop_timeout: float = setting(8.0, "s, most time a stop on a signal may take", positive=True, hi=600.0)


@dataclass(frozen=True)
class GamepadConfig:
    """[gamepad]: axis and button mapping; defaults fit an Xbox 360 pad on Linux."""

    speed_axis: int = setting(1, "axis for forward/backward", lo=0, hi=31)
    invert_speed: bool = setting(True, "stick forward reads negative on most pads")
    turn_axis: int = setting(0, "axis for turning on an arc", lo=0, hi=31)
    invert_turn: bool = setting(False, "flip so that the stick to the right reads positive (turn right)")
    spin_axis: int = setting(3, "axis for turning in place", lo=0, hi=31)
    invert_spin: bool = setting(False, "flip so that the stick to the right reads positive (spin clockwise)")
    deadzone: float = setting(0.12, "fraction of full deflection ignored around centre", lo=0.0, hi=0.9)
    min_radius: float = setting(150.0, "mm, tightest arc at full turn deflection", lo=1.0, hi=1e6)
    max_radius: float = setting(2000.0, "mm, widest arc (linear mapping only)", lo=1.0, hi=1e8)
    turn_mapping: str = setting("curvature", "curvature κ = a/min_radius, or the thesis' linear radius",
                           choices=("curvature", "linear"))
    stand_button: int = setting(7, "toggles stand/sit (Start)", lo=-1, hi=63)
    deadman_button: int = setting(-1, "hold to walk; −1 = none", lo=-1, hi=63)
    stop_button: int = setting(1, "immediate stop (B)", lo=-1, hi=63)
    gait_button: int = setting(3, "next gait of the robot's gait table, cycling (Y); −1 = none", lo=-1, hi=63)
    pose_button: int = setting(5, "hold for pose mode (RB): the sticks shift and tilt the body; −1 = none",
                               lo=-1, hi=63)
    pose_reset_button: int = setting(6, "body pose back to neutral (Back); −1 = none", lo=-1, hi=63)
    roll_axis: int = setting(3, "pose mode: roll, stick right = right side down (right stick horizontal)", lo=0, hi=31)
    invert_roll: bool = setting(False, "flip so that the stick to the right reads positive")
    pitch_axis: int = setting(4, "pose mode: pitch, stick forward = nose down (right stick vertical)", lo=0, hi=31)
    invert_pitch: bool = setting(True, "flip so that the stick forward reads positive (most pads read it negative)")
    height_hat: int = setting(0, "hat (D-pad) whose up/down raises/lowers the body; −1 = none", lo=-1, hi=15)
    height_step: float = setting(10.0, "mm the body rises or lowers per D-pad press", positive=True)
    timeout: float = setting(2.0, "s without any event from the pad while walking → treated as lost (frozen receiver)",
                        positive=True, hi=60.0)


@dataclass(frozen=True)
class WebConfig:
    """[web]: the phone page of `hexapod run --web`."""

    token: str = setting("", "access token of the page and its WebSocket; empty: a new random one at every start")


@dataclass(frozen=True)
class SimConfig:
    """[sim]: the MuJoCo model's physical parameters."""

    body_mass: float = setting(1.5, "kg", positive=True)
    coxa_mass: float = setting(0.06, "kg, coxa link with its servo", positive=True)
    femur_mass: float = setting(0.07, "kg", positive=True)
    tibia_mass: float = setting(0.05, "kg", positive=True)
    coxa_torque: float = setting(20.0, "kg·cm, stall torque of the q1 servos", positive=True)
    femur_torque: float = setting(40.0, "kg·cm, q2 servos", positive=True)
    tibia_torque: float = setting(40.0, "kg·cm, q3 servos", positive=True)
    servo_kp: float = setting(60.0, "N·m/rad, position gain: a 40 kg·cm servo reaches stall torque ≈ 4° off target",
                              positive=True)
    servo_damping: float = setting(0.5, "N·m·s/rad", nonnegative=True)
    servo_armature: float = setting(0.003, "kg·m², the motor's inertia seen through the gearbox", nonnegative=True)
    joint_damping: float = setting(0.02, "N·m·s/rad, passive gearbox damping (also of a limp servo)", nonnegative=True)
    foot_friction: float = setting(1.0, "sliding friction coefficient (TPU on floor)", positive=True)
    floor_friction: float = setting(0.8, "floor friction; a contact uses the larger of foot and floor", positive=True)
    foot_radius: float = setting(12.0, "mm", positive=True)
    timestep: float = setting(0.002, "s, physics step; must divide [timing] dt", lo=1e-5, hi=0.1)
    battery_cell_volts: float = setting(3.9, "V per cell, the simulated pack's open-circuit voltage ([power] cells "
                                        "of them)", lo=0.0, hi=MAX_CELL_VOLTS)
    battery_resistance: float = setting(0.08, "Ω, the simulated pack's internal resistance plus its wiring",
                                        nonnegative=True)
    battery_amps_per_nm: float = setting(1.0, "A drawn from the pack per N·m of servo torque (|τ| of all servos "
                                         "summed)", nonnegative=True)
    battery_idle_amps: float = setting(0.5, "A drawn with every servo limp (Pi, boards, servo electronics)",
                                       nonnegative=True)


@dataclass(frozen=True)
class DividerConfig:
    """[power] divider: the resistor divider between the pack and an ADS1115 input."""

    ratio: float = setting(doc="pack volts per volt at the pin: (R_top + R_bottom) / R_bottom", lo=1.0)
    channel: int = setting(0, "ADS1115 input AIN0–AIN3, measured against GND", lo=0, hi=3)


@dataclass(frozen=True)
class PowerConfig:
    """[power]: the battery sensor and what the robot does when the pack runs low (README, Power).

    Thresholds are per cell (V); the pack's are cells × these. Timing counts
    robot time: a sample every round(1 / (sample_rate · Δt)) ticks.
    """

    sensor: str = setting("none", "battery sensor chip", choices=POWER_SENSORS)
    address: int = setting(0x40, "7-bit I2C address (default: the chip's, INA 0x40, ADS1115 0x48)", lo=0x03, hi=0x77)
    shunt_ohms: float = setting(0.1, "Ω, the INA's shunt (modules ship with 0.1 Ω: an INA219 saturates at 3.2 A)",
                                positive=True)
    divider: DividerConfig | None = None
    """ADS1115: its input and the divider ratio (an inline table)."""
    cells: int = setting(3, "LiPo cells in series", lo=1, hi=12)
    warn: float = setting(3.5, "V per cell: below it (averaged, for `hold` s) the speed is capped", lo=0.0,
                          hi=MAX_CELL_VOLTS)
    critical: float = setting(3.3, "V per cell: below it the robot walks out, sits down and releases", lo=0.0,
                              hi=MAX_CELL_VOLTS)
    restore: float = setting(3.6, "V per cell: above it (for `hold` s) full speed and standing up are allowed again",
                             lo=0.0, hi=MAX_CELL_VOLTS)
    sample_rate: float = setting(10.0, "Hz, battery readings per second of robot time", lo=0.1, hi=1000.0)
    average: float = setting(1.0, "s, the moving average the thresholds are compared with", positive=True)
    hold: float = setting(5.0, "s the average must stay beyond a threshold before the robot acts", nonnegative=True)
    warn_speed: float = setting(0.5, "fraction of [gait] max_speed and max_spin allowed at warn", lo=0.05, hi=1.0)
    throttled_path: str = setting("/sys/devices/platform/soc/soc:firmware/get_throttled",
                                  "the Raspberry Pi firmware's throttled flags (hex); \"\" = do not watch")

    @property
    def enabled(self) -> bool:
        return self.sensor != "none"

    @property
    def pack_warn(self) -> float:
        """V, the pack's warn threshold."""
        return self.cells * self.warn

    @property
    def pack_critical(self) -> float:
        return self.cells * self.critical

    @property
    def pack_restore(self) -> float:
        return self.cells * self.restore

    @property
    def pack_max(self) -> float:
        """V: readings above this are physically impossible for `cells` cells (a sensor fault)."""
        return self.cells * MAX_CELL_VOLTS


@dataclass(frozen=True)
class FoxgloveConfig:
    """[foxglove]: the Foxglove live view (`hexapod run --foxglove`)."""

    teleop: bool = setting(True, "accept Twist on /cmd_vel from Foxglove's Teleop panel (false: watch only)")
    token: str = setting("", "access token of a server reachable beyond localhost (ws://HOST:PORT/?token=…); "
                             "empty: a new random one at every start")


@dataclass(frozen=True)
class ContactsConfig:
    """[contacts]: a foot-contact switch per leg (its pin is [legs.NAME] contact_pin), and feet that find the ground."""

    enabled: bool = setting(False, "read the switches; swinging feet search for the ground and stop on it")
    pull: str = setting("up", "the inputs' bias resistor", choices=("up", "down", "none"))
    pressed: str = setting("low", "the pin level of a pressed switch", choices=("low", "high"))
    step_depth: float = setting(30.0, "mm below its nominal touchdown height a swinging foot searches for the ground",
                                nonnegative=True, hi=40.0)
    height_rate: float = setting(20.0, "mm/s, fastest the body's height and tilt follow the stance feet", positive=True)


@dataclass(frozen=True)
class ImuConfig:
    """[imu]: the MPU6050 on the robot's I2C bus, for the body's attitude."""

    enabled: bool = setting(False, "read the IMU every tick")
    address: int = setting(0x68, "7-bit I2C address: 0x68 with AD0 low, 0x69 high", lo=0x03, hi=0x77)
    axes: tuple[str, str, str] = setting(AXES_DEFAULT, "the body axis each chip axis x, y, z points along, "
                                         "e.g. [\"y\", \"-x\", \"z\"] for a chip turned 90° to the left")
    calibration_time: float = setting(2.0, "s standing still, before standing up, over which the gyro bias is estimated",
                                      positive=True, hi=30.0)
    stop_tilt_deg: float = setting(30.0, "deg of measured roll or pitch beyond which the robot stops ([safety] on_exit)",
                                   positive=True, hi=90.0)


@dataclass(frozen=True)
class LevellingConfig:
    """[levelling]: the PI controller that keeps the body level through the body pose (needs [imu])."""

    enabled: bool = setting(False, "level the body on slopes")
    kp: float = setting(0.3, "proportional gain (deg of correction per deg of tilt error)", nonnegative=True)
    ki: float = setting(2.0, "1/s, integral gain", nonnegative=True)
    deadband_deg: float = setting(0.5, "deg of tilt error ignored", nonnegative=True, hi=10.0)
    max_correction_deg: float = setting(12.0, "deg, largest roll or pitch correction", positive=True, hi=45.0)
    max_rate_deg: float = setting(20.0, "deg/s, fastest change of the correction", positive=True)


@dataclass(frozen=True)
class RobotConfig:
    """The whole robot description."""

    path: str
    timing: TimingConfig
    gait: GaitConfig
    geometry: LegGeometry
    legs: tuple[LegConfig, ...]
    i2c: I2cConfig
    boards: dict[str, BoardConfig]
    pwm: PwmConfig
    poses: PosesConfig
    safety: SafetyConfig
    gamepad: GamepadConfig
    sim: SimConfig
    foxglove: FoxgloveConfig
    web: WebConfig
    gaits: Mapping[str, Gait] = field(default_factory=lambda: BUILTIN_GAITS)
    """Every gait this robot can walk, by name: the built-in ones, then [gaits.NAME] in file order."""
    pose: PoseConfig = PoseConfig()
    power: PowerConfig = PowerConfig()
    contacts: ContactsConfig = ContactsConfig()
    imu: ImuConfig = ImuConfig()
    levelling: LevellingConfig = LevellingConfig()

    @property
    def i2c_bus(self) -> int:
        """The I2C bus number N of /dev/i2c-N."""
        return self.i2c.bus

    @property
    def origins(self) -> np.ndarray:
        """(6, 2) mount points T_i in the body frame, mm."""
        return np.array([leg.origin for leg in self.legs], dtype=float)

    @property
    def start_positions(self) -> np.ndarray:
        """(6, 3) foot start positions in the body frame, mm."""
        return np.array([leg.start for leg in self.legs], dtype=float)

    def replace(self, **changes) -> RobotConfig:
        return dataclasses.replace(self, **changes)

    def with_gait(self, gait: Gait) -> RobotConfig:
        """This robot walking `gait` by default, added to its gait table (e.g. `THESIS_TRIPOD`, the thesis exactly)."""
        gaits = types.MappingProxyType({**self.gaits, gait.name: gait})
        return dataclasses.replace(self, gaits=gaits, gait=dataclasses.replace(self.gait, gait=gait.name))


def default_config_path() -> Path:
    """The packaged default robot description."""
    return Path(str(resources.files("hexapod") / "data" / "robot.toml"))


def find_config(explicit: str | os.PathLike | None = None) -> Path:
    """Search order: explicit path, $HEXAPOD_CONFIG, /etc/hexapod/robot.toml, the packaged default."""
    if explicit:
        return Path(explicit)
    env = os.environ.get("HEXAPOD_CONFIG")
    if env:
        return Path(env)
    system = Path("/etc/hexapod/robot.toml")
    if system.is_file():
        return system
    return default_config_path()


def load_config(path: str | os.PathLike | None = None) -> RobotConfig:
    """Read and validate a robot description (default: `find_config()`)."""
    path = Path(path) if path is not None else find_config()
    _, data = read_toml(path, "the robot description")
    return parse_config(data, str(path))


def read_toml(path: str | os.PathLike, what: str) -> tuple[str, dict]:
    """The text and the parsed TOML of a file; ConfigError naming the file when it cannot be read or parsed."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        hint = " (it looks like UTF-16)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise ConfigError(f"{path}: line {line}: not UTF-8 text{hint}: byte 0x{raw[exc.start]:02X} at offset "
                          f"{exc.start}; save {what} as UTF-8") from None
    try:
        return text, tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer too long to convert
        raise ConfigError(f"{path}: not valid TOML: {str(exc)[:200]}") from exc
    except RecursionError:
        raise ConfigError(f"{path}: not usable TOML: arrays or tables nested too deeply") from None


MAX_MAGNITUDE = 1e9
"""No number in a robot description or a script is larger than this (mm, Hz, s …): beyond it arithmetic
would overflow."""

MAX_LENGTH = 5000.0
"""mm: the longest leg segment accepted."""


def _short(value: Any, limit: int = 60) -> str:
    """repr(value), cut to `limit` characters (a malformed file may hold megabytes in one value)."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):  # deeply nested, or an int too long to print
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit - 1] + "…"


class TomlReader:
    """Checks a parsed TOML document key by key; every error is a ConfigError naming the file and the key.

    The one validator of the project's TOML files (the robot description, the
    command scripts): tables become frozen dataclasses whose fields declare
    their checks with `setting`. Keys are dotted paths (``legs.left_front.joints[2].channel``).
    """

    def __init__(self, file: str) -> None:
        self.file = file

    def error(self, key: str, what: str) -> ConfigError:
        return ConfigError(f"{self.file}: {key}: {what}")

    def table(self, data: dict, key: str, *, required: bool = True) -> dict:
        value = data.get(key.rsplit(".", 1)[-1]) if "." not in key else data
        if value is None:
            if required:
                raise self.error(key, "missing section")
            return {}
        if not isinstance(value, dict):
            raise self.error(key, f"must be a table, got {type(value).__name__}")
        return value

    def tables(self, data: dict, key: str, hint: str) -> list[dict]:
        """The array of tables ``[[key]]`` (at least one); `hint` says what to add when it is missing."""
        value = data.get(key)
        if value is None:
            raise self.error(key, f"missing: {hint}")
        if not isinstance(value, list) or not value or not all(isinstance(e, dict) for e in value):
            raise self.error(key, f"must be a non-empty array of tables ([[{key}]] … )")
        return value

    def number(self, value: Any, key: str) -> float:
        """A finite int or float within ±MAX_MAGNITUDE, as a float."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, got {_short(value)}")
        if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:  # float(value) could overflow
            raise self.error(key, f"must be within ±{MAX_MAGNITUDE:g}, got {_short(value)}")
        if not math.isfinite(value):
            raise self.error(key, f"must be finite, got {value!r}")
        if abs(value) > MAX_MAGNITUDE:
            raise self.error(key, f"must be within ±{MAX_MAGNITUDE:g}, got {value!r}")
        return float(value)

    def vector(self, value: Any, key: str, length: int) -> tuple[float, ...]:
        if not isinstance(value, list) or len(value) != length:
            raise self.error(key, f"must be a list of {length} numbers, got {_short(value)}")
        return tuple(self.number(v, f"{key}[{i}]") for i, v in enumerate(value))

    def strings(self, value: Any, key: str, length: int) -> tuple[str, ...]:
        if not isinstance(value, list) or len(value) != length or not all(isinstance(v, str) for v in value):
            raise self.error(key, f"must be a list of {length} strings, got {value!r}")
        return tuple(value)

    def unknown(self, table: dict, allowed, key: str) -> None:
        for name in table:
            if name not in allowed:
                close = difflib.get_close_matches(name, list(allowed), n=1)
                hint = f"; did you mean '{close[0]}'?" if close else f"; known keys: {', '.join(allowed)}"
                raise self.error(f"{key}.{name}" if key else name, f"unknown key{hint}")

    def dataclass(self, cls, table: dict, key: str, *, skip: tuple[str, ...] = (), **extra):
        """`cls` built from `table`: unknown keys refused, required keys present, each value checked (`setting`)."""
        hints = get_type_hints(cls)
        fields = [f for f in dataclasses.fields(cls) if f.name not in skip and f.name not in extra]
        self.unknown(table, [f.name for f in fields], key)
        values: dict[str, Any] = dict(extra)
        for f in fields:
            k = f"{key}.{f.name}"
            if f.name not in table:
                if f.default is dataclasses.MISSING:
                    doc = f.metadata.get("doc")
                    raise self.error(k, "missing key" + (f" ({doc})" if doc else ""))
                continue
            values[f.name] = self.value(table[f.name], hints[f.name], k, f.metadata)
        return cls(**values)

    def value(self, raw: Any, hint, key: str, meta) -> Any:
        if isinstance(hint, types.UnionType) and type(None) in hint.__args__:  # X | None: TOML has no None
            (hint,) = (arg for arg in hint.__args__ if arg is not type(None))
        if hint is bool:
            if not isinstance(raw, bool):
                raise self.error(key, f"must be true or false, got {_short(raw)}")
            value = raw
        elif hint is int:
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise self.error(key, f"must be an integer, got {_short(raw)}")
            value = raw
        elif hint is float:
            value = self.number(raw, key)
        elif hint is str:
            if not isinstance(raw, str):
                raise self.error(key, f"must be a string, got {_short(raw)}")
            value = raw
        elif getattr(hint, "__origin__", None) is tuple and all(arg is str for arg in hint.__args__):
            value = self.strings(raw, key, len(hint.__args__))
        elif getattr(hint, "__origin__", None) is tuple:
            value = self.vector(raw, key, len(hint.__args__))
        else:  # pragma: no cover - schema error
            raise TypeError(hint)
        if meta.get("choices") is not None and value not in meta["choices"]:
            raise self.error(key, f"must be one of {', '.join(map(repr, meta['choices']))}, got {_short(raw)}")
        if meta.get("positive") and value <= 0:
            raise self.error(key, f"must be positive, got {_short(raw)}")
        if meta.get("nonnegative") and value < 0:
            raise self.error(key, f"must not be negative, got {_short(raw)}")
        if meta.get("lo") is not None and value < meta["lo"]:
            raise self.error(key, f"must be at least {meta['lo']}, got {_short(raw)}")
        if meta.get("hi") is not None and value > meta["hi"]:
            raise self.error(key, f"must be at most {meta['hi']}, got {_short(raw)}")
        return value


_TOP_KEYS = ("timing", "gait", "gaits", "pose", "geometry", "legs", "i2c", "boards", "pwm", "poses", "safety", "gamepad",
             "sim", "foxglove", "power", "web", "contacts", "imu", "levelling")
_LEG_KEYS = ("origin", "start", "board", "joints")
_LEG_OPTIONAL = ("contact_pin",)
_BCM_PINS = (0, 27)


def parse_config(data: dict, file: str = "<robot description>") -> RobotConfig:
    """Validate an already-parsed TOML document (see `load_config`).

    First each key on its own (types, ranges: `TomlReader`), then, in
    `_check_relations`, everything that relates keys to each other.
    """
    rd = TomlReader(file)
    rd.unknown(data, _TOP_KEYS, "")

    def section(name, cls, required=False):
        return rd.dataclass(cls, rd.table(data, name, required=required), name)

    timing = section("timing", TimingConfig, required=True)
    gait = section("gait", GaitConfig)
    geometry_table = rd.table(data, "geometry", required=True)
    rd.unknown(geometry_table, JOINT_NAMES, "geometry")
    lengths = {}
    for name in JOINT_NAMES:
        if name not in geometry_table:
            raise rd.error(f"geometry.{name}", "missing key")
        value = rd.number(geometry_table[name], f"geometry.{name}")
        if value <= 0 or value > MAX_LENGTH:
            raise rd.error(f"geometry.{name}", f"must be a positive length in mm, at most {MAX_LENGTH:g}, got {value!r}")
        lengths[name] = value
    geometry = LegGeometry(**lengths)

    i2c = section("i2c", I2cConfig)

    boards_table = rd.table(data, "boards", required=True)
    boards: dict[str, BoardConfig] = {}
    for name, table in boards_table.items():
        if not isinstance(table, dict):
            raise rd.error(f"boards.{name}", "must be a table")
        boards[name] = rd.dataclass(BoardConfig, table, f"boards.{name}", name=name)
    if not boards:
        raise rd.error("boards", "no boards defined")

    pwm = section("pwm", PwmConfig)

    legs_table = rd.table(data, "legs", required=True)
    rd.unknown(legs_table, LEG_NAMES, "legs")
    legs = []
    for index, name in enumerate(LEG_NAMES):
        key = f"legs.{name}"
        if name not in legs_table:
            raise rd.error(key, "missing leg")
        table = legs_table[name]
        if not isinstance(table, dict):
            raise rd.error(key, "must be a table")
        rd.unknown(table, _LEG_KEYS + _LEG_OPTIONAL, key)
        for k in _LEG_KEYS:
            if k not in table:
                raise rd.error(f"{key}.{k}", "missing key")
        origin = rd.vector(table["origin"], f"{key}.origin", 2)
        start = rd.vector(table["start"], f"{key}.start", 3)
        board = rd.value(table["board"], str, f"{key}.board", {})
        joints_raw = table["joints"]
        if not isinstance(joints_raw, list) or len(joints_raw) != 3:
            raise rd.error(f"{key}.joints", "must be a list of 3 tables (coxa q1, femur q2, tibia q3)")
        joints = []
        for j, raw in enumerate(joints_raw):
            jkey = f"{key}.joints[{j}]"
            if not isinstance(raw, dict):
                raise rd.error(jkey, "must be a table { channel = …, offset = …, direction = …, min = …, max = … }")
            if "channel" not in raw:
                raise rd.error(f"{jkey}.channel", "missing key")
            joints.append(rd.dataclass(JointConfig, raw, jkey))
        pin = None
        if "contact_pin" in table:
            pin = rd.value(table["contact_pin"], int, f"{key}.contact_pin",
                           {"lo": _BCM_PINS[0], "hi": _BCM_PINS[1]})
        legs.append(LegConfig(name=name, index=index, origin=origin, start=start, board=board, joints=tuple(joints),
                              contact_pin=pin))

    config = RobotConfig(
        path=file, timing=timing, gait=gait, geometry=geometry, legs=tuple(legs), i2c=i2c,
        boards=boards, pwm=pwm, poses=section("poses", PosesConfig), safety=section("safety", SafetyConfig),
        gamepad=section("gamepad", GamepadConfig), sim=section("sim", SimConfig),
        foxglove=section("foxglove", FoxgloveConfig), web=section("web", WebConfig),
        gaits=_parse_gaits(rd, data.get("gaits")), pose=section("pose", PoseConfig),
        power=_parse_power(rd, rd.table(data, "power", required=False)),
        contacts=section("contacts", ContactsConfig), imu=section("imu", ImuConfig),
        levelling=section("levelling", LevellingConfig),
    )
    _check_relations(config, rd)
    _check_tokens(config, rd)
    return config


def _check_relations(config: RobotConfig, rd: TomlReader) -> None:
    """Every check that relates keys to each other, in one place (each key on its own is already valid)."""
    by_address: dict[int, str] = {}
    for board in config.boards.values():
        if board.address in by_address:
            raise rd.error(f"boards.{board.name}.address",
                           f"0x{board.address:02X} is already used by board '{by_address[board.address]}'")
        if board.address == _ALLCALL_ADDRESS:
            raise rd.error(f"boards.{board.name}.address", "0x70 is the PCA9685 ALLCALL address")
        by_address[board.address] = board.name
    pwm = config.pwm
    if pwm.min_pulse_us >= pwm.max_pulse_us:
        raise rd.error("pwm.min_pulse_us", f"must be below pwm.max_pulse_us ({pwm.max_pulse_us}), got {pwm.min_pulse_us}")
    if pwm.max_pulse_us >= 1e6 / pwm.frequency:
        raise rd.error("pwm.max_pulse_us", f"{pwm.max_pulse_us} µs does not fit in one {pwm.frequency} Hz frame")
    used: dict[tuple[str, int], str] = {}
    for leg in config.legs:
        key = f"legs.{leg.name}"
        if leg.board not in config.boards:
            raise rd.error(f"{key}.board", f"unknown board {leg.board!r}; defined: {', '.join(config.boards)}")
        for j, joint in enumerate(leg.joints):
            jkey = f"{key}.joints[{j}]"
            if joint.min >= joint.max:
                raise rd.error(f"{jkey}.min", f"must be below max ({joint.max}), got {joint.min}")
            if joint.min < 0 or joint.max > pwm.travel_deg:
                raise rd.error(f"{jkey}.max" if joint.max > pwm.travel_deg else f"{jkey}.min",
                               f"[min, max] = [{joint.min}, {joint.max}] must lie within the servo travel 0…{pwm.travel_deg}°")
            slot = (leg.board, joint.channel)
            if slot in used:
                raise rd.error(f"{jkey}.channel",
                               f"channel {joint.channel} of board '{leg.board}' is already used by {used[slot]}")
            used[slot] = jkey
    _check_timing(config, rd)
    _check_gaits(config, rd)
    _check_poses(config, rd)
    _check_walkable(config, rd)
    _check_power(config, rd)
    _check_sensors(config, rd)


_I2C_PINS = {2: "SDA", 3: "SCL"}  # GPIO2/3 carry /dev/i2c-1 on a Raspberry Pi


def _check_sensors(config: RobotConfig, rd: TomlReader) -> None:
    """The IMU's address against the boards', its axes; the contact pins; levelling needs the IMU."""
    imu = config.imu
    try:
        parse_axes(imu.axes)
    except ValueError as exc:
        raise rd.error("imu.axes", str(exc)) from None
    if imu.enabled:
        for board in config.boards.values():
            if board.address == imu.address:
                raise rd.error("imu.address", f"0x{imu.address:02X} is the address of PCA9685 board '{board.name}': "
                               "give the IMU 0x68 or 0x69 (AD0) and the boards others")
        if imu.address == 0x70:
            raise rd.error("imu.address", "0x70 is the PCA9685 ALLCALL address")
        if config.power.enabled and config.power.address == imu.address:
            raise rd.error("imu.address", f"0x{imu.address:02X} is also the [power] sensor's address (power.address)")
    if config.levelling.enabled and not imu.enabled:
        raise rd.error("levelling.enabled", "levelling needs the IMU: set [imu] enabled = true")
    pins: dict[int, str] = {}
    for leg in config.legs:
        key = f"legs.{leg.name}.contact_pin"
        if leg.contact_pin is None:
            if config.contacts.enabled:
                raise rd.error(key, "missing key: [contacts] is enabled, so every leg needs the BCM pin of its switch")
            continue
        if leg.contact_pin in pins:
            raise rd.error(key, f"GPIO{leg.contact_pin} is already the switch of {pins[leg.contact_pin]}")
        if leg.contact_pin in _I2C_PINS and config.i2c.bus == 1:
            raise rd.error(key, f"GPIO{leg.contact_pin} is {_I2C_PINS[leg.contact_pin]} of the I2C bus 1")
        pins[leg.contact_pin] = leg.name


def _parse_power(rd: TomlReader, table: dict) -> PowerConfig:
    """[power] key by key; an absent address is the chosen chip's default."""
    power = rd.dataclass(PowerConfig, {k: v for k, v in table.items() if k != "divider"}, "power", skip=("divider",))
    if "divider" in table:
        if not isinstance(table["divider"], dict):
            raise rd.error("power.divider", "must be a table, e.g. divider = { channel = 0, ratio = 4.0 }")
        power = dataclasses.replace(power, divider=rd.dataclass(DividerConfig, table["divider"], "power.divider"))
    if power.enabled and "address" not in table:
        power = dataclasses.replace(power, address=SENSOR_DEFAULT_ADDRESS[power.sensor])
    return power


def _check_power(config: RobotConfig, rd: TomlReader) -> None:
    """A sensor address nobody else answers, thresholds in order, a sensor that can measure the pack."""
    power = config.power
    if not power.enabled:
        return
    chip = power.sensor.upper()
    default = f" (the {chip}'s default)" if power.address == SENSOR_DEFAULT_ADDRESS[power.sensor] else ""
    for board in config.boards.values():
        if board.address == power.address:
            raise rd.error("power.address", f"0x{power.address:02X}{default} is also board '{board.name}''s address "
                           f"(boards.{board.name}.address): two chips cannot share an address; strap the sensor's "
                           "address pins to another one and set power.address")
    if power.address == _ALLCALL_ADDRESS:
        raise rd.error("power.address", "0x70 is the ALLCALL address every PCA9685 board answers at power-on and "
                       "after a brown-out (boards.*): choose another sensor address")
    if not power.critical < power.warn < power.restore:
        raise rd.error("power.warn", f"the thresholds must rise critical < warn < restore, got critical "
                       f"{power.critical}, warn {power.warn}, restore {power.restore} V per cell")
    full = power.pack_max
    if power.sensor in SENSOR_MAX_BUS_VOLTS and full > SENSOR_MAX_BUS_VOLTS[power.sensor]:
        raise rd.error("power.cells", f"{power.cells} cells reach {full:.2f} V, beyond the {chip}'s "
                       f"{SENSOR_MAX_BUS_VOLTS[power.sensor]:g} V bus input")
    if power.sensor == "ads1115":
        if power.divider is None:
            raise rd.error("power.divider", "the ADS1115 measures the pack through a resistor divider: give its "
                           "input and ratio, e.g. divider = { channel = 0, ratio = 4.0 } for 30 kΩ over 10 kΩ")
        at_pin = full / power.divider.ratio
        if at_pin > ADS1115_MAX_FULL_SCALE:
            raise rd.error("power.divider.ratio", f"a full {power.cells}-cell pack ({full:.2f} V) puts {at_pin:.2f} V "
                           f"on the pin, beyond the ADS1115's ±{ADS1115_MAX_FULL_SCALE} V range (and its supply): "
                           f"use a ratio of at least {full / 3.3:.2f}")
    if power.sample_rate * config.timing.dt > 1.0:
        raise rd.error("power.sample_rate", f"{power.sample_rate:g} Hz is faster than the control loop "
                       f"(Δt = {config.timing.dt:g} s)")


def _check_timing(config: RobotConfig, rd: TomlReader) -> None:
    half = config.timing.gait_period / 2
    ticks = half / config.timing.dt
    if abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks):
        raise rd.error("timing.dt", f"Δt = {config.timing.dt} s must divide the phase T/2 = {half} s "
                       f"into whole ticks (T/2 / Δt = {ticks:.3f}); e.g. dt = {half / max(1, round(ticks)):.4g}")
    if round(ticks) < 2:
        raise rd.error("timing.gait_period", f"a phase T/2 = {half} s needs at least 2 ticks of Δt = {config.timing.dt} s")
    steps = config.timing.dt / config.sim.timestep
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps) or round(steps) < 1:
        raise rd.error("sim.timestep", f"{config.sim.timestep:g} s must divide [timing] dt = {config.timing.dt:g} s "
                       "into whole physics steps")


@dataclass(frozen=True)
class _GaitKeys:
    """[gaits.NAME]: a gait of the robot's own (see `hexapod.model.gaits.Gait`)."""

    duty: float = setting(doc="β, the fraction of the cycle a foot is in stance, in (0, 1)")
    phase: tuple[float, float, float, float, float, float] = setting(doc="each leg's lift-off phase φ in [0, 1), legs 1–6")
    anchor: str = setting(Anchor.CENTRE.value, "where home lies on the stride", choices=tuple(a.value for a in Anchor))


def _parse_gaits(rd: TomlReader, table: Any) -> Mapping[str, Gait]:
    """[gaits.NAME] duty = β, phase = [φ1 … φ6], anchor = "centre" | "start": the built-in gaits plus these."""
    gaits = dict(BUILTIN_GAITS)
    if table is None:
        return types.MappingProxyType(gaits)
    if not isinstance(table, dict):
        raise rd.error("gaits", f"must be a table of [gaits.NAME] tables, got {type(table).__name__}")
    for name, raw in table.items():
        key = f"gaits.{name}"
        if name in BUILTIN_GAITS:
            raise rd.error(key, f"'{name}' is a built-in gait ({', '.join(BUILTIN_GAITS)}); give yours another name")
        if not isinstance(raw, dict):
            raise rd.error(key, "must be a table { duty = β, phase = [φ of legs 1–6] }")
        keys = rd.dataclass(_GaitKeys, raw, key)
        if not 0.0 < keys.duty < 1.0:
            raise rd.error(f"{key}.duty", f"the duty factor β (fraction of the cycle in stance) must lie in (0, 1), "
                           f"got {keys.duty!r}")
        for i, p in enumerate(keys.phase):
            if not 0.0 <= p < 1.0:
                raise rd.error(f"{key}.phase[{i}]", f"leg {i + 1}'s lift-off phase must lie in [0, 1), got {p!r}")
        try:
            gaits[name] = Gait(name, keys.duty, keys.phase, Anchor(keys.anchor))
        except ValueError as exc:
            raise rd.error(f"{key}.phase", str(exc)) from None
    return types.MappingProxyType(gaits)


def _check_gaits(config: RobotConfig, rd: TomlReader) -> None:
    if config.gait.gait not in config.gaits:
        raise rd.error("gait.gait", f"unknown gait {config.gait.gait!r}; known: {', '.join(config.gaits)}")
    swing_ticks = config.timing.half_period_ticks
    for gait in config.gaits.values():
        counts = tick_stance_counts(gait, swing_ticks)
        if min(counts) < MIN_STANCE:
            k = counts.index(min(counts))
            raise rd.error(f"gaits.{gait.name}.phase",
                           f"on the control grid (swing = {swing_ticks} ticks of Δt = {config.timing.dt} s) only "
                           f"{min(counts)} feet are down in tick {k} of the cycle; at least {MIN_STANCE} must be")


def _check_poses(config: RobotConfig, rd: TomlReader) -> None:
    start = config.start_positions
    for leg in config.legs:
        key = f"legs.{leg.name}.start"
        try:
            q = leg_inverse(body_to_leg(np.array(leg.start), np.array(leg.origin)), config.geometry,
                            )
        except UnreachableError as exc:
            raise rd.error(key, f"start position is unreachable: {exc}") from None
        if q[2] < SINGULAR_KNEE:
            raise rd.error(key, "start position leaves the leg (almost) straight: a singular pose")
        if q[2] > math.pi - SINGULAR_KNEE:
            raise rd.error(key, "start position folds the knee (almost) flat, tibia onto femur: a singular pose")
        r = math.hypot(leg.start[0] - leg.origin[0], leg.start[1] - leg.origin[1])
        if r <= config.geometry.coxa / 2:
            raise rd.error(key, f"the foot is {r:.4g} mm from the coxa axis (at most coxa/2 = "
                           f"{config.geometry.coxa / 2:g} mm): near that singularity the coxa angle is undefined")
        sit = np.array([leg.start[0], leg.start[1], config.poses.sit_z])
        try:
            leg_inverse(body_to_leg(sit, np.array(leg.origin)), config.geometry)
        except UnreachableError as exc:
            raise rd.error("poses.sit_z", f"the sitting pose of {leg.name} is unreachable: {exc}") from None
        degrees = joint_to_servo_degrees(q, leg)
        for j, (joint, alpha) in enumerate(zip(leg.joints, degrees, strict=True)):
            if not joint.min <= alpha <= joint.max:
                raise rd.error(f"legs.{leg.name}.joints[{j}]",
                               f"the start pose needs servo angle {alpha:.1f}° ({JOINT_NAMES[j]}), outside "
                               f"[min, max] = [{joint.min}, {joint.max}]: fix offset/direction or the start position")
    del start


SINGULAR_KNEE = 0.05
"""rad: a standing knee angle q3 closer than this to 0 (straight) or π (folded) is a singular pose."""


def _stride_points(config: RobotConfig) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(what, (n, 6, 3) feet on the ground, (m, 6, 3) lifted feet) of the widest strides the limits allow.

    Straight at ±gait.max_speed and spinning at ±gait.max_spin (each first scaled
    to gait.max_foot_speed), over a phase T/2: every foot goes from its start to
    one phase's motion ahead (swing) or behind (stance), and halfway it is lifted
    by gait.step_height. Straight lines and spins about the body centre in closed
    form (docs/model.md, "Arcs", "Limits"); arcs are scaled down by the gait at run time.
    """
    start = config.start_positions
    half = config.timing.gait_period / 2
    g = config.gait
    speed = min(g.max_speed, g.max_foot_speed)
    spin = min(g.max_spin, g.max_foot_speed / float(np.max(np.hypot(start[:, 0], start[:, 1]))))
    out = []
    for what, move in ((f"walking straight at {speed:g} mm/s", lambda t: _shifted(start, speed * t)),
                       (f"turning in place at {spin:.3g} rad/s", lambda t: _rotated(start, spin * t))):
        ground = np.array([move(sign * f * half) for sign in (1.0, -1.0) for f in (0.5, 1.0)])
        lifted = np.array([move(sign * 0.5 * half) for sign in (1.0, -1.0)])
        lifted[..., 2] += g.step_height
        out.append((what, ground, lifted))
    return out


def _shifted(points: np.ndarray, dy: float) -> np.ndarray:
    out = points.copy()
    out[:, 1] += dy
    return out


def _rotated(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    out = points.copy()
    out[:, 0], out[:, 1] = c * points[:, 0] - s * points[:, 1], s * points[:, 0] + c * points[:, 1]
    return out


def _check_walkable(config: RobotConfig, rd: TomlReader) -> None:
    """The standing pose and the widest strides and lifts stay gait.workspace_margin inside every leg's reach."""
    margin = config.gait.workspace_margin
    origins = config.origins
    inside = in_workspace(body_to_leg(config.start_positions, origins), config.geometry, margin)
    for leg in config.legs:
        if not inside[leg.index]:
            raise rd.error(f"legs.{leg.name}.start", f"the standing foot is less than gait.workspace_margin = {margin:g} "
                           "mm from the edge of the leg's reach (femur + tibia, |femur − tibia|, coxa/2 from the "
                           "coxa axis): it could not step; move it towards the middle of the reach")
    for what, ground, lifted in _stride_points(config):
        ground_ok = np.all(in_workspace(body_to_leg(ground, origins), config.geometry, margin), axis=0)
        lifted_ok = np.all(in_workspace(body_to_leg(lifted, origins), config.geometry, margin), axis=0)
        for leg in config.legs:
            if not ground_ok[leg.index]:
                raise rd.error(f"legs.{leg.name}.start", f"{what} (gait.max_speed, gait.max_spin) the stride leaves "
                               f"the leg's reach (less than gait.workspace_margin = {margin:g} mm to spare): move "
                               "the start position towards the middle of the reach, or lower the limits")
            if not lifted_ok[leg.index]:
                raise rd.error("gait.step_height", f"{config.gait.step_height:g} mm: lifted that high while "
                               f"{what}, the foot of {leg.name} leaves the leg's reach (less than "
                               f"gait.workspace_margin = {margin:g} mm to spare)")


_TOKEN_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-._~")


def _check_tokens(config: RobotConfig, rd: TomlReader) -> None:
    """[web] token and [foxglove] token go into URLs: URL-safe characters, at least 12, or empty."""
    for key, token in (("web.token", config.web.token), ("foxglove.token", config.foxglove.token)):
        if token and (len(token) < 12 or not set(token) <= _TOKEN_CHARS):
            raise rd.error(key, "must be at least 12 characters of A–Z, a–z, 0–9, '-', '.', '_' or '~' "
                           "(it goes into a URL), or empty for a new random token at every start")
