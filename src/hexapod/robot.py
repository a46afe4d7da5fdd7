"""The robot: the state machine that ties gait, kinematics and servos together.

`Robot(config, bus)` owns the servo boards on `bus` (an `SMBusLike`: smbus2.SMBus,
FakeBus, SimBus). `robot.step(command)` advances exactly one Δt and never sleeps; the
caller owns the clock (the real-time loop in loop.py, the simulation, tests).
The robot keeps its own time, ticks × Δt (`Robot.time`): everything timed
inside the controller (the boards' health checks) counts it, so a robot
stepped faster or slower than real time behaves the same.

States (`RobotState`): OFF → start() → STANDING_UP → STANDING ⇄ WALKING →
STOPPING → STANDING …; sit() / shutdown() → SITTING_DOWN → SITTING (sit) or
OFF (shutdown, servos released or held as configured); pose moves run in
POSING. Discrete requests arrive as `Request` values (`Robot.request`).
A critical battery ([power], control/power.py) walks out and sits down, then
releases or holds the servos as [safety] on_exit says, and keeps the robot
from standing up until the pack is restored; at warn the speed is capped.
Units: rad for joints, mm for feet (body frame: x right, y forward, z up).

Sensors, each off unless the description enables it: the foot-contact
switches ([contacts], through gpiozero on the injected `pin_factory`) let the
feet find the ground (`hexapod.control.ground`); the MPU6050 ([imu], on the
same bus as the boards) gives the body's tilt (`hexapod.control.attitude`),
which the levelling ([levelling], `hexapod.control.levelling`) corrects and
which stops the robot safely when it tips beyond [imu] stop_tilt_deg or falls.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.control.attitude import Attitude, ImuReading, ImuStatus, Tilt
from hexapod.control.ground import FootState, GroundFinder
from hexapod.control.levelling import Levelling
from hexapod.control.odometry import Odometer, vertical_rate
from hexapod.control.pose import PoseLimiter
from hexapod.control.power import BatteryStatus, PowerLevel, PowerMonitor, cap_command
from hexapod.control.state import Action, Request, RobotState
from hexapod.drivers.contacts import ContactSwitches, Level, Pull
from hexapod.drivers.mpu6050 import MPU6050
from hexapod.drivers.pi_supply import ThrottledFlags
from hexapod.drivers.servo import ServoArray
from hexapod.gait import GROUP_A, GROUP_B, Command, GaitPlanner, JointIntegrator, Limited, Odometry, Twist, unwrap_coxa
from hexapod.kinematics import SingularPoseError, UnreachableError, leg_forward, leg_to_body
from hexapod.model.body_pose import NEUTRAL_POSE, BodyPose
from hexapod.model.numeric import smoothstep
from hexapod.model.poses import POSE_NAMES, named_pose
from hexapod.model.support import stability_margin
from hexapod.pca9685 import HardwareError, SMBusLike

__all__ = ["POSE_NAMES", "Request", "Robot", "RobotState", "RobotStateError", "TickReport", "pose_joint_angles"]

log = logging.getLogger(__name__)


class RobotStateError(RuntimeError):
    """A request the robot cannot carry out in its current state (e.g. a pose move before `start()`)."""


FALL_G = 0.3
"""g: a specific force below this is free fall."""
FALL_TICKS = 3
"""Ticks of free fall in a row that are a fall."""


class TickReport:
    """What one `Robot.step` did (an immutable value). Angles rad, positions mm (body frame), counts PCA9685.

    twist: the twist this tick executed (forward mm/s, yaw rate rad/s): `executed`
    ramped by the acceleration limits; zero outside standing / walking / stopping.
    odometry: the stance frame's pose at the end of this tick since `start()`
    — (x mm, y mm, heading rad) in the odom frame, REP 103 (x forward, y left
    of the start pose, heading counter-clockwise, not wrapped). Without an
    [imu] (or while it calibrates, or after it failed) it is the executed
    twist dead-reckoned along its arcs; with the IMU ready, the heading is the
    bias-corrected gyro's rate about the vertical integrated in robot time,
    and the executed forward speed is integrated along it (the feet's slip
    on turns is seen). `hexapod.control.odometry` says why and how.
    gait: the gait walked (its name); stance_count: the feet down as planned;
    stability_margin: mm from the body centre's projection to the nearest edge
    of the support polygon of those feet, negative outside (NaN when off); both
    on the level floor, with the body where its pose puts it over the feet.
    pose: the body pose executed (mm, rad), on its way to the command's within
    the [pose] limits; pose_scale: the factor in [0, 1] the workspace shrank
    the (clamped) commanded pose by (1 = not at all).
    battery: the pack after the latest sample (None without a [power] sensor);
    pi_supply: the Pi firmware's throttled flags (None where there are none).

    The sensors (None where the description has none): contacts (6,) bool,
    the debounced switches; ground, each foot's `FootState`; imu, the IMU's
    `ImuStatus`; tilt, the measured (roll, pitch) rad (+ roll = right side
    down, + pitch = nose up); levelling, the correction (roll, pitch) rad the
    levelling adds to the commanded pose; imu_reading, this tick's sample and
    the filter's full attitude (quaternion, rad/s, m/s², body axes; None while
    calibrating or failed), for the bridges.

    Every field is an attribute; `feet` and `stability_margin` are worked out when first read (by the bridges,
    on their threads), from what the tick left for them.
    """

    __slots__ = ("_feet", "_feet_of", "_margin", "_margin_of", "battery", "command", "contacts", "counts",
                 "executed", "gait", "ground", "imu", "imu_reading", "levelling", "odometry", "phase", "pi_supply",
                 "pose", "pose_scale", "q", "scale", "stance_count", "state", "tilt", "twist")

    def __init__(self, state: RobotState, command: Command, executed: Command, scale: float, phase: float,
                 q: NDArray, feet: NDArray | Callable[[], NDArray], counts: NDArray | None, twist: Twist,
                 odometry: Odometry, gait: str = "tripod", stance_count: int = 6,
                 stability_margin: float | Callable[[], float] = math.nan, pose: BodyPose = NEUTRAL_POSE,
                 pose_scale: float = 1.0, battery: BatteryStatus | None = None,
                 pi_supply: ThrottledFlags | None = None, contacts: NDArray | None = None,
                 ground: tuple[FootState, ...] | None = None, imu: ImuStatus | None = None,
                 tilt: Tilt | None = None, levelling: Tilt | None = None,
                 imu_reading: ImuReading | None = None) -> None:
        """`feet` and `stability_margin` may be given as functions of no arguments that work them out."""
        self.state, self.command, self.executed, self.scale, self.phase = state, command, executed, scale, phase
        self.q, self.counts, self.twist, self.odometry, self.gait = q, counts, twist, odometry, gait
        self.stance_count, self.pose, self.pose_scale, self.battery = stance_count, pose, pose_scale, battery
        self.pi_supply, self.contacts, self.ground, self.imu = pi_supply, contacts, ground, imu
        self.tilt, self.levelling, self.imu_reading = tilt, levelling, imu_reading
        self._feet, self._feet_of = (None, feet) if callable(feet) else (feet, None)
        self._margin, self._margin_of = (None, stability_margin) if callable(stability_margin) else (
            stability_margin, None)

    @property
    def feet(self) -> NDArray:
        if self._feet is None:
            self._feet = self._feet_of()
        return self._feet

    @property
    def stability_margin(self) -> float:
        if self._margin is None:
            self._margin = self._margin_of()
        return self._margin

    def __repr__(self) -> str:
        return f"TickReport(state={self.state}, phase={self.phase:.3f}, executed={self.executed.describe()})"


_STILL = Twist(0.0, 0.0)
_STOP = Command.stop()

HOME_TOLERANCE = 5.0
"""mm: a foot this close to its start x, y moves straight to the standing (or sitting) pose, not in a step.
Joint angles read back from the boards are quantised to a count (≈ 0.66°, ≈ 1.5 mm at the foot)."""


def pose_joint_angles(config: RobotConfig, name: str) -> NDArray:
    """(6, 3) joint angles (rad) of the named pose `name` for this robot (see `named_pose`)."""
    return named_pose(name, start_positions=config.start_positions, origins=config.origins, geometry=config.geometry,
                      sit_z=config.poses.sit_z, transport_deg=config.poses.transport,
                      left=[leg.side == "left" for leg in config.legs], names=[leg.name for leg in config.legs])


_LEVELLING_STATES = (RobotState.STANDING, RobotState.WALKING, RobotState.STOPPING)


class _Motion:
    """A smooth move between two joint configurations at a limited joint speed.

    Interpolates in joint space, or in foot space (IK each tick) when `feet`
    are given, so feet on the floor stay on their vertical line while the body
    rises or lowers. smoothstep timing: peak joint speed = 1.5·Δq/duration; in
    foot space also peak horizontal foot speed ≤ `foot_speed` (mm/s).
    """

    def __init__(self, robot: Robot, q_to: NDArray, joint_speed: float, *,
                 feet: tuple[NDArray, NDArray] | None = None, foot_speed: float = math.inf) -> None:
        self.robot = robot
        self.q_from = robot.joint_angles.copy()
        self.q_to = unwrap_coxa(q_to, self.q_from)
        self.feet = feet
        if feet is None:
            largest = float(np.max(np.abs(self.q_to - self.q_from)))
        else:
            # The joints do not move linearly along a straight foot path: bound dq/du by sampling it.
            u = np.linspace(0.0, 1.0, 41)
            a, b = feet
            path = np.array([robot.integrator.inverse(a + x * (b - a)) for x in u])
            largest = float(np.max(np.abs(np.diff(path, axis=0)))) * (len(u) - 1) * 1.02
            largest = max(largest, float(np.max(np.hypot(*(b - a)[:, :2].T))) * joint_speed / foot_speed)
        duration = 1.5 * largest / joint_speed if largest > 0 else 0.0
        self.ticks = max(1, math.ceil(duration / robot.dt))
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= self.ticks

    def next(self) -> NDArray:
        self.k = min(self.k + 1, self.ticks)
        u = smoothstep(self.k / self.ticks)
        if self.feet is not None and self.k < self.ticks:
            a, b = self.feet
            q = self.robot.integrator.inverse(a + u * (b - a))
            return unwrap_coxa(q, self.q_from)
        return self.q_from + u * (self.q_to - self.q_from)


class Robot:
    """The hexapod: six legs, two PCA9685 boards, the tripod gait.

    Parameters: `config` a validated RobotConfig; `bus` the `SMBusLike` shared
    by all boards (the [power] battery sensor and the IMU); `pin_factory` the
    gpiozero pin factory of the contact switches (None: gpiozero's default,
    the Pi's GPIO; tests and the simulation pass a `MockFactory`); `servos`
    lets a caller pass a ready ServoArray. HardwareError when a contact
    switch's pin cannot be opened.
    """

    def __init__(self, config: RobotConfig, bus: SMBusLike, *, pin_factory: Any = None,
                 servos: ServoArray | None = None, integration: str | None = None,
                 responsiveness: str | None = None) -> None:
        self.config = config
        self.dt = config.timing.dt
        self.servos = servos if servos is not None else ServoArray(
            config, bus, retries=config.i2c.retries, health_interval=config.i2c.health_interval,
            lost_after=config.i2c.lost_after)
        self.planner = GaitPlanner.from_config(config, responsiveness=responsiveness)
        self.pose_limiter = PoseLimiter.from_config(config, self.planner)
        self.pose_offset = NEUTRAL_POSE
        """Added to every commanded pose before the limits (a levelling controller's correction), mm and rad."""
        names = [leg.name for leg in config.legs]
        self.integrator = JointIntegrator(integration or config.timing.integration, config.geometry,
                                          config.origins, self.dt, leg_names=names,
                                          max_foot_speed=config.gait.max_foot_speed)
        self._stand_q = pose_joint_angles(config, "stand")
        self._state = RobotState.OFF
        self._motion: _Motion | None = None
        self._stages: list[NDArray] | None = None
        """Foot positions still to pass through on a staged stand-up (see `start`), or None."""
        self._after_motion = RobotState.STANDING
        self._pending: Request | None = None
        self._shutdown = False
        self._last = Limited(Command.stop(), 1.0, ())
        self._swing: list[bool] = [False] * 6
        self._stance: tuple[list, list[bool]] | None = None
        """The tick's planned feet as rows (mm, neutral frame) and its swing mask, for the report's stability margin."""
        self._start_rows = config.start_positions.tolist()
        self._at_start = (self._start_rows, [False] * 6)
        self._standing_margin = stability_margin(self._start_rows)  # mm, all six feet at their start
        self.faults = 0
        self.ticks = 0
        self.odometer = Odometer()
        """The odometry: dead reckoning of the executed twist, its turn from the gyro when the IMU is ready."""
        self._tick_twist = Twist(0.0, 0.0)
        self.power = PowerMonitor(config.power, self.dt, bus, bus_number=config.i2c_bus, retries=config.i2c.retries)
        self._limp = False  # sitting with the servos released after a critical battery
        self._power_deadline: int | None = None  # the tick by which a critical battery's sit must be done
        self.integrator.q = pose_joint_angles(config, config.safety.power_on_pose)
        self.fault: str | None = None
        """Why the robot stopped itself (a tilt beyond [imu] stop_tilt_deg, a fall), else None."""
        self.contacts: ContactSwitches | None = None
        self.ground: GroundFinder | None = None
        if config.contacts.enabled:
            self.contacts = ContactSwitches([leg.contact_pin for leg in config.legs], names,
                                            pull=Pull(config.contacts.pull), pressed=Level(config.contacts.pressed),
                                            pin_factory=pin_factory)
            self.ground = GroundFinder(config.start_positions, names, swing_ticks=self.planner.schedule.swing_ticks,
                                       dt=self.dt, step_height=config.gait.step_height,
                                       step_depth=config.contacts.step_depth, height_rate=config.contacts.height_rate,
                                       present=self.contacts.present)
            # Each searching foot goes down by the swing's own ticks: at three schedule ticks per Δt it would
            # overshoot the ground the debounce is still confirming, so with switches the steps home keep the rhythm.
            self.planner.settle_pace = 1
        self.imu = MPU6050(bus, config.imu.address, axes=config.imu.axes,
                           bus_number=config.i2c_bus) if config.imu.enabled else None
        self.attitude: Attitude | None = None
        self.levelling = Levelling(config.levelling, self.dt) if config.levelling.enabled else None
        self._free_fall = 0
        self._stop_tilt = math.radians(config.imu.stop_tilt_deg)  # rad: a tilt beyond it stops the robot
        self._contact_state: NDArray | None = None
        self._ground_halt = False  # the feet found no ground: walking waits for a stop command
        self._offset_memo: tuple[BodyPose, BodyPose, BodyPose] | None = None
        self._level_offset = NEUTRAL_POSE

    # -- read-only state -------------------------------------------------------------------------------
    @property
    def state(self) -> RobotState:
        return self._state

    @property
    def time(self) -> float:
        """Robot time in s: ticks stepped × Δt. The controller's own timers (health checks) count this."""
        return self.ticks * self.dt

    @property
    def joint_angles(self) -> NDArray:
        """(6, 3) joint angles in rad, as last commanded."""
        return self.integrator.q.copy()

    @property
    def foot_positions(self) -> NDArray:
        """(6, 3) feet in the body frame (mm), by forward kinematics of the commanded joints."""
        return self.integrator.feet  # the same forward kinematics (config geometry and origins), in floats

    @property
    def swing(self) -> NDArray:
        """(6,) bool: the legs in swing during the last walking tick (all False before the first step)."""
        return np.array(self._swing, dtype=bool)

    @property
    def phase(self) -> float:
        """Fraction 0 ≤ phase < 1 of the gait period."""
        return self.planner.phase

    @property
    def twist(self) -> Twist:
        """The twist being executed (forward mm/s, yaw rate rad/s)."""
        return self.planner.twist

    @property
    def pose(self) -> BodyPose:
        """The body pose being executed over the feet (mm, rad; neutral in the staged moves)."""
        return self.pose_limiter.pose

    @property
    def odometry(self) -> Odometry:
        """The stance frame's pose since `start()` (odom frame, REP 103; mm, mm, rad): `hexapod.control.odometry`."""
        return self.odometer.pose

    @property
    def limited(self) -> Limited:
        """The last command as the gait's limits let it through."""
        return self._last

    @property
    def is_off(self) -> bool:
        return self._state is RobotState.OFF

    # -- requests --------------------------------------------------------------------------------------
    def start(self, q0: NDArray | None = None) -> None:
        """Initialise the boards and begin standing up from the configured power-on pose.

        Where the servos are: the boards are read back first. A board still driving
        its servos (after a crash, a SIGKILL or a watchdog kill the PCA9685s keep
        their last pulses) gives their angles, and the robot starts from there:
        the first pulses sent are the ones the boards already hold, lifted feet
        are lowered onto the ground, each tripod steps home (lift, across, down),
        and the body rises or lowers to the standing height — feet on the ground
        stay where they are, every move at [safety] joint_speed and no foot
        faster than [gait] max_foot_speed. Servos whose position cannot be
        known (released, board asleep or just powered on) are assumed in the
        power-on pose ([safety] power_on_pose, "sit" by default), so a robot
        resting in that pose does not move, and from there it stands up with
        its feet moving straight down. `q0` (6, 3) rad overrides the start pose
        with joint angles known otherwise (see bringup.py).

        Only from OFF: anywhere else the servos are already driven, and starting
        again would snap them to the start pose, so the request is ignored (with a
        warning).
        """
        if self._state is not RobotState.OFF:
            log.warning("start() ignored: the robot is already running (state %s)", self._state)
            return
        self.power.begin()  # an absent battery sensor stops the start before any servo moves (or is read)
        held = False
        if q0 is None:
            q0, held = self._start_pose()
        q0 = np.array(q0, dtype=float)
        self.integrator.q = q0
        self.odometer.reset()
        self.fault = None
        self.servos.begin(q0, now=self.time)  # the pulses are preloaded before the boards wake: no other pose
        if self.imu is not None:
            self.imu.begin()
            if self.attitude is None:
                self.attitude = Attitude(self.imu, self.dt,
                                         calibration_ticks=math.ceil(self.config.imu.calibration_time / self.dt - 1e-9))
            self.attitude.recalibrate()  # while sitting still, before standing up
        self._write(q0)
        self._shutdown = False
        if held:
            self._stand_up_from_held()
        else:
            self._begin_move("stand", then=RobotState.STANDING, state=RobotState.STANDING_UP)

    def _start_pose(self) -> tuple[NDArray, bool]:
        """(6, 3) rad where the servos are — read back where the boards hold them, else the power-on pose — and
        whether any was read back."""
        power_on = pose_joint_angles(self.config, self.config.safety.power_on_pose)
        try:
            held = self.servos.held_joint_angles()
        except HardwareError as exc:  # begin() will say clearly what is wrong with the board
            log.warning("start: could not read the boards back (%s); assuming the power-on pose", exc)
            return power_on, False
        known = np.isfinite(held)
        if not known.any():
            return power_on, False
        log.info("start: %d of %d servos are still driven by the boards; starting from there%s", known.sum(),
                 known.size, "" if known.all() else f" (the others assumed in the power-on pose "
                 f"'{self.config.safety.power_on_pose}')")
        return np.where(known, unwrap_coxa(held, power_on), power_on), True

    def _stand_up_from_held(self) -> None:
        """Stand up from a held pose (see `start`): feet to the ground, each tripod home, then up or down."""
        here = self.foot_positions
        if np.allclose(here[:, :2], self.config.start_positions[:, :2], atol=HOME_TOLERANCE):
            self._begin_move("stand", then=RobotState.STANDING, state=RobotState.STANDING_UP)
            return
        try:
            stages = self._steps_home(here)
        except (UnreachableError, SingularPoseError) as exc:
            log.warning("start: the feet cannot step home from the held pose (%s); moving the joints to the standing "
                        "pose instead", exc)
            self._begin_move("stand", then=RobotState.STANDING, state=RobotState.STANDING_UP)
            return
        self._state = RobotState.STANDING_UP
        self._after_motion = RobotState.STANDING
        self._stages = stages
        self._next_stage()

    def _steps_home(self, feet: NDArray) -> list[NDArray]:
        """The foot positions (6, 3) mm to pass through from `feet` to the start x, y: lifted feet lowered onto
        the lowest one's level (one already near its start x, y put down there), then each tripod lifted by
        [gait] step_height, carried home and put down. UnreachableError when a leg cannot follow."""
        start = self.config.start_positions
        ground = float(feet[:, 2].min())
        stages = []
        here = feet.copy()
        # A foot in the air near its start x, y is carried there first, instead of sliding the last millimetres.
        near = [i for i in range(len(here)) if here[i, 2] > ground + 0.5
                and 0.0 < math.hypot(*(here[i, :2] - start[i, :2])) <= HOME_TOLERANCE]
        if near:
            here[near, :2] = start[near, :2]
            stages.append(here.copy())
        here[:, 2] = ground
        if np.max(np.abs(here - feet)) > 0.5:
            stages.append(here)
        for group in (GROUP_A, GROUP_B):
            legs = [i for i in group if math.hypot(*(here[i, :2] - start[i, :2])) > HOME_TOLERANCE]
            if not legs:
                continue
            for change in ("up", "across", "down"):
                here = here.copy()
                if change == "up":
                    here[legs, 2] = ground + self.config.gait.step_height
                elif change == "across":
                    here[legs, :2] = start[legs, :2]
                else:
                    here[legs, 2] = ground
                stages.append(here)
        before = feet
        for stage in stages:  # the whole way must be reachable before anything moves
            for u in (0.25, 0.5, 0.75, 1.0):
                self.integrator.inverse(before + u * (stage - before))
            before = stage
        return stages

    def _next_stage(self) -> None:
        """Begin the next move of a staged stand-up; after the last, the rise (or descent) to standing height."""
        if not self._stages:
            self._stages = None
            self._begin_move("stand", then=RobotState.STANDING, state=RobotState.STANDING_UP)
            return
        target = self._stages.pop(0)
        self._motion = _Motion(self, self.integrator.inverse(target), self.config.safety.joint_speed,
                               feet=(self.foot_positions, target), foot_speed=self.config.gait.max_foot_speed)

    def request(self, request: Request) -> None:
        """Carry out a discrete request from an input source or a caller.

        STAND, SIT, POSE and HOLD are `stand()`, `sit()`, `move_to_pose()` and
        `hold()`; TOGGLE_STAND sits down unless sitting (or on the way down), in
        which case it stands up; QUIT is `shutdown()`.
        """
        match request.action:
            case Action.STAND:
                self.stand()
            case Action.SIT:
                self.sit()
            case Action.TOGGLE_STAND:
                if self._state in (RobotState.SITTING, RobotState.SITTING_DOWN):
                    self.stand()
                else:
                    self.sit()
            case Action.POSE:
                self.move_to_pose(request.pose)
            case Action.HOLD:
                self.hold()
            case Action.QUIT:
                self.shutdown()

    def stand(self) -> None:
        """Stand up (from sitting) — a no-op while standing or walking, and once a shutdown was asked for;
        refused while the battery is critical."""
        if self._refused_after_shutdown(Request.STAND):
            return
        if self._state in (RobotState.SITTING, RobotState.SITTING_DOWN) and self._power_allows("standing up"):
            self._begin_move("stand", then=RobotState.STANDING, state=RobotState.STANDING_UP)

    def stop(self) -> None:
        """Walk out the current steps to a full stance (all six feet down at their start positions).

        Commands are ignored until the robot stands; after that they act again.
        """
        if not self._refused_after_shutdown("stop"):
            self._walk_out()

    def _walk_out(self) -> None:
        if self._state in (RobotState.WALKING, RobotState.STOPPING):
            self._pending = self._pending or Request.STAND
            self.planner.set_command(Command.stop())
            self._state = RobotState.STOPPING

    def hold(self) -> None:
        """Stop walking (the steps are walked out, as by `stop`) and hold the stance; otherwise a no-op.

        A pending sit, pose or shutdown is dropped in favour of the hold.
        """
        if self._state in (RobotState.WALKING, RobotState.STOPPING) and not self._shutdown \
                and self._power_deadline is None:  # a critical battery's sit-down is not dropped
            self._pending = Request.HOLD
            self._walk_out()

    def sit(self) -> None:
        """Stop walking, then lower the body onto the floor and keep holding the servos."""
        if not self._refused_after_shutdown(Request.SIT):
            self._request(Request.SIT)

    def shutdown(self) -> None:
        """Stop, sit down (if [safety] sit_on_exit) and release or hold the servos ([safety] on_exit).

        A request, carried out by the following `step` calls; `state` is OFF when done.
        Final: once asked for, every later request (stand, sit, stop, hold, poses, a
        second shutdown) is ignored until the robot is off; then only `start()` acts.
        """
        if self._refused_after_shutdown(Request.QUIT):
            return
        self._shutdown = True
        self._request(Request.QUIT)

    def move_to_pose(self, name: str) -> None:
        """Move to a named pose (see `pose_joint_angles`) at [safety] joint_speed; state POSING.

        RobotStateError while the robot is OFF (`start()` first: the servos are not
        driven yet); ignored once a shutdown was asked for.
        """
        pose_joint_angles(self.config, name)  # validate the name before anything moves
        if self._refused_after_shutdown(Request.to_pose(name)):
            return
        if self._state is RobotState.OFF:
            raise RobotStateError(f"cannot move to pose {name!r} while the robot is off: call start() first")
        if name not in ("sit", "transport") and not self._power_allows(f"moving to the {name} pose"):
            return
        self._move_to(name)

    def _move_to(self, name: str) -> None:
        if self._state in (RobotState.WALKING, RobotState.STOPPING):
            self._pending = Request.to_pose(name)
            self._walk_out()
            return
        if self._state is RobotState.STANDING and not self.pose.is_neutral:
            self._pending = Request.to_pose(name)  # the body pose returns to neutral first (see step)
            return
        self._pending = None
        self.planner.reset()
        self.pose_limiter.reset()
        then = {"stand": RobotState.STANDING, "sit": RobotState.SITTING}.get(name, RobotState.POSING)
        self._begin_move(name, then=then, state=RobotState.POSING)

    def _power_allows(self, what: str) -> bool:
        if self.power.stand_allowed:
            return True
        p = self.config.power
        log.warning("%s refused: the battery is critical (%s); it needs %.2f V for %.1f s", what,
                    self.power.battery.describe(), p.pack_restore, p.hold)
        return False

    def release(self) -> None:
        """Every channel full OFF now: the servos go limp."""
        self.servos.off()
        self._state = RobotState.OFF

    def _refused_after_shutdown(self, request: Request | str) -> bool:
        """True (and logged) while a shutdown is under way: it is final."""
        if self._shutdown and self._state is not RobotState.OFF:
            log.info("%s request ignored: shutting down", request)
            return True
        return False

    def _request(self, request: Request) -> None:
        """SIT or QUIT: at once where the robot stands still or moves a pose, after the steps when walking.

        Standing with the body posed, the request waits until the pose is back at neutral (see `step`).
        """
        if self._state in (RobotState.WALKING, RobotState.STOPPING):
            self._pending = request
            self._walk_out()
        elif self._state is RobotState.STANDING and not self.pose.is_neutral:
            self._pending = request
        elif self._state in (RobotState.STANDING, RobotState.POSING, RobotState.STANDING_UP,
                             RobotState.SITTING) or self._motion is not None:
            self._pending = None
            self._finish_request(request)
        elif self._state is RobotState.OFF:
            self._pending = None

    def _finish_request(self, request: Request) -> None:
        """What a request left pending by a walk does once the robot stands."""
        match request.action:
            case Action.SIT:
                self._sit_down(then=RobotState.OFF if self._shutdown else RobotState.SITTING)
            case Action.QUIT:
                if self.config.safety.sit_on_exit:
                    self._sit_down(then=RobotState.OFF)
                else:
                    self._end_motion(RobotState.OFF)
            case Action.POSE:
                self._move_to(request.pose)
            case Action.STAND | Action.HOLD:
                pass  # a walk stopped for these ends standing, where the robot now is
            case _:
                raise ValueError(f"request {request} cannot be left pending")

    def _sit_down(self, *, then: RobotState) -> None:
        if self._state is RobotState.SITTING:
            self._motion = None
            self._end_motion(then)
        else:
            self._begin_move("sit", then=then, state=RobotState.SITTING_DOWN)

    def _begin_move(self, pose: str, *, then: RobotState, state: RobotState) -> None:
        q_to = pose_joint_angles(self.config, pose)
        feet = None
        if pose in ("sit", "stand"):
            here = self.foot_positions
            there = leg_to_body(leg_forward(q_to, self.config.geometry), self.config.origins)
            # Feet on the floor (x, y at the start positions) move straight up or down.
            if np.allclose(here[:, :2], there[:, :2], atol=HOME_TOLERANCE):
                feet = (here, there)
        self._motion = _Motion(self, q_to, self.config.safety.joint_speed, feet=feet,
                               foot_speed=self.config.gait.max_foot_speed)
        self._stages = None
        self._limp = False
        self._after_motion = then
        self._state = state
        if self.ground is not None:
            self.ground.reset()

    def _end_motion(self, then: RobotState) -> None:
        self._motion = None
        self._state = then
        if then is RobotState.OFF:
            if self.config.safety.on_exit == "release":
                self.servos.off()
        elif then is RobotState.STANDING:
            self.planner.reset()
            self.pose_limiter.reset()
            self.integrator.q = self._stand_q.copy()
        elif then is RobotState.SITTING and self._power_deadline is not None:
            self._power_deadline = None
            if self.config.safety.on_exit == "release":
                self.servos.off()
                self._limp = True
            log.warning("battery critical: sitting, servos %s ([safety] on_exit)", "released" if self._limp else "held")

    # -- the tick --------------------------------------------------------------------------------------
    def step(self, command: Command | None = None) -> TickReport:
        """Advance exactly one Δt: plan, integrate, write the servos. Never sleeps.

        `command` is what the operator wants now (None = stop); it acts while
        standing or walking and is ignored in the other states.
        """
        command = command if command is not None else _STOP
        if command.gait is not None and command.gait not in self.planner.gaits:
            log.error("unknown gait %r ignored; known: %s", command.gait, ", ".join(self.planner.gaits))
            command = dataclasses.replace(command, gait=None)
        self.ticks += 1
        self._tick_twist = _STILL
        self._stance = None
        self._watch_power()
        if self._state is RobotState.OFF:
            return self._report(command, None)
        contacts, tilt = self._read_sensors()
        if self._state is RobotState.OFF:  # the sensors stopped it
            return self._report(command, None)
        if self.levelling is not None:
            self._level(tilt, command)
        if self._motion is not None and self._state is RobotState.STANDING_UP and self._calibrating:
            return self._report(command, self._write(self.integrator.q))  # sit still while the gyro bias is measured
        if self._motion is not None:
            q = self.integrator.q = self._motion.next()
            counts = self._write(q)
            if self._motion.done:
                if self._stages is not None:
                    self._next_stage()
                else:
                    self._end_motion(self._after_motion)
            return self._report(command, counts)
        if self._state in (RobotState.SITTING, RobotState.POSING):
            if self._limp:
                return self._report(command, None)
            counts = self._write(self.integrator.q)
            return self._report(command, counts)

        if self._ground_halt:
            if command.is_stop:
                self._ground_halt = False
            else:  # the walk stopped for want of ground resumes only after the operator let go
                command = dataclasses.replace(command, speed=0.0, radius=math.inf, turn_rate=None)
        wanted = _STOP if self._pending is not None else command
        fraction = self.power.speed_fraction
        if fraction < 1.0:  # a low battery caps the speed
            wanted, cap = cap_command(wanted, self.config.gait.max_speed, self.config.gait.max_spin, fraction)
        before, pose = self._limit_pose(command, wanted)
        neutral = pose.is_neutral
        self._last = self.planner.set_command(wanted, pose=None if neutral else pose)
        if fraction < 1.0 and cap < 1.0:
            self._last = self._last._replace(scale=self._last.scale * cap, reasons=(
                *self._last.reasons, f"battery low: speed capped at {100 * fraction:.0f}%"))
        step = self.planner.step()
        self._tick_twist = step.twist
        reading = None if self.attitude is None else self.attitude.reading
        self.odometer.step(self.ticks, step.twist, self.dt, walking=self.planner.active,
                           pose_yaw=self.pose_limiter.pose.yaw,
                           yaw_rate=None if reading is None else vertical_rate(reading.orientation,
                                                                               reading.angular_velocity))
        if self.ground is not None:  # the feet where the ground lets them go, still in the neutral frame
            step = self.ground.step(step, contacts, self.contacts.readings)
            if self.ground.stop_reason is not None:
                log.error("%s: stopping the walk (it goes on after a stop command)", self.ground.stop_reason)
                self.ground.clear_stop()
                self._ground_halt = True
                self.hold()
        # The planned stance feet, in the neutral (level) frame; not stepping, every foot is at its start (unless
        # the feet found the ground elsewhere).
        self._stance = (step.position_rows, step.swing_list) if self.planner.active or self.ground is not None \
            else self._at_start
        posed = not (neutral and before.is_neutral)
        if posed:  # the planned feet into the posed body frame (its step's twist becomes (0, 0): see in_body)
            pose = self.pose_limiter.secure(step.position_rows)
            step = step.in_body(before, pose)
        try:
            # Standing, a pose change moves every foot in the body frame: exact inverse kinematics, as the
            # staged moves do (Jacobian increments would accumulate with no period-end reset to clear them).
            q = self.integrator.reset(step.positions) if posed and not self.planner.active else self.integrator.step(step)
            if not math.isfinite(sum(q.ravel().tolist())):  # any NaN or ±inf, in floats
                raise UnreachableError("joint integration produced a non-finite angle")
        except (UnreachableError, SingularPoseError) as exc:
            q = self._recover(step.positions, exc)
        if self.planner.active:
            walking = self.planner.walking and self._pending is None
            self._state = RobotState.WALKING if walking else RobotState.STOPPING
        else:
            self._state = RobotState.STANDING
        self._swing = step.swing_list
        counts = self._write(q)
        if self._state is RobotState.STANDING and self._pending is not None and (
                self.pose.is_neutral or not self._levelling_first()):
            request, self._pending = self._pending, None
            self._finish_request(request)
        return self._report(command, counts)

    def _watch_power(self) -> None:
        """Sample the battery and the Pi's flags (robot time); a critical battery starts the sit-down."""
        change = self.power.tick(self.ticks)
        if change is PowerLevel.CRITICAL and not self._shutdown and self._state is not RobotState.OFF:
            self._power_deadline = self.ticks + math.ceil(self.config.safety.stop_timeout / self.dt)
            self._request(Request.SIT)
        if self._power_deadline is not None and self.ticks >= self._power_deadline:
            self._power_deadline = None
            log.error("battery critical: not sitting after [safety] stop_timeout = %.1f s: releasing the servos now",
                      self.config.safety.stop_timeout)
            self.release()

    # -- the sensors -----------------------------------------------------------------------------------
    def _level(self, tilt: Tilt | None, command: Command) -> None:
        """The levelling's correction for this tick, as the body pose's offset (off in the staged moves)."""
        active = self._motion is None and self._state in _LEVELLING_STATES and not self._levelling_first()
        pose = command.pose
        correction = self.levelling.step(tilt, (pose.roll, pose.pitch), active=active)
        if correction != (self.pose_offset.roll, self.pose_offset.pitch) or not (
                self.pose_offset is NEUTRAL_POSE or self.pose_offset is self._level_offset):
            self.pose_offset = NEUTRAL_POSE if correction == (0.0, 0.0) else BodyPose(roll=correction.roll,
                                                                                      pitch=correction.pitch)
            self._level_offset = self.pose_offset  # kept while the correction holds (e.g. at its limit)

    @property
    def _calibrating(self) -> bool:
        return self.attitude is not None and self.attitude.status is ImuStatus.CALIBRATING

    def _read_sensors(self) -> tuple[NDArray | None, Tilt | None]:
        """This tick's debounced switches and measured tilt; a tilt beyond the limit or a fall stops the robot."""
        contacts = self.contacts.update() if self.contacts is not None else None
        self._contact_state = contacts
        if self.attitude is None:
            return contacts, None
        tilt = self.attitude.update()
        if tilt is not None:
            limit = self._stop_tilt
            if abs(tilt.roll) > limit or abs(tilt.pitch) > limit:
                self._safe_stop(f"the body tilted to roll {math.degrees(tilt.roll):+.0f}°, pitch "
                                f"{math.degrees(tilt.pitch):+.0f}° (beyond imu.stop_tilt_deg = "
                                f"{self.config.imu.stop_tilt_deg:g}°)")
            self._free_fall = self._free_fall + 1 if math.hypot(*self.attitude.accel) < FALL_G else 0
            if self._free_fall >= FALL_TICKS:
                self._safe_stop(f"free fall ({FALL_TICKS} ticks below {FALL_G:g} g)")
        return contacts, tilt

    def _safe_stop(self, reason: str) -> None:
        """Stop at once: the servos released or held as [safety] on_exit says; `fault` says why."""
        self.fault = reason
        log.error("safety stop: %s; servos %s", reason,
                  "released" if self.config.safety.on_exit == "release" else "held")
        self._motion = None
        self._pending = None
        self.planner.reset()
        self._end_motion(RobotState.OFF)

    def _limit_pose(self, command: Command, wanted: Command) -> tuple[BodyPose, BodyPose]:
        """(pose at the tick's start, pose for its end). The target is the operator's pose (plus `pose_offset`),
        neutral while a staged move (sit, shutdown, a named pose) waits for it."""
        before = self.pose_limiter.pose
        if self._levelling_first():
            target = NEUTRAL_POSE
        else:
            target = command.pose if self.pose_offset.is_neutral else self._offset_pose(command.pose)
        walking = self.planner.active or not wanted.is_stop
        limited = self.pose_limiter.step(target, walking=walking, twist=self.planner.twist,
                                         positions=self.planner.position_rows)
        return before, limited.pose

    def _offset_pose(self, pose: BodyPose) -> BodyPose:
        """`pose` + `pose_offset`, the sum remembered while neither changes (a held pose, a settled correction)."""
        memo = self._offset_memo
        if memo is None or (memo[0] is not pose and memo[0] != pose) or memo[1] is not self.pose_offset:
            memo = self._offset_memo = (pose, self.pose_offset, pose + self.pose_offset)
        return memo[2]

    def _levelling_first(self) -> bool:
        """A staged move is pending: the body pose goes back to neutral before it starts."""
        return self._pending is not None and self._pending.action in (Action.SIT, Action.QUIT, Action.POSE)

    def _recover(self, planned: NDArray, exc: Exception) -> NDArray:
        """A tick the Jacobian could not take: fall back to inverse kinematics, else hold and stop."""
        self.faults += 1
        try:
            q = self.integrator.reset(planned)
            log.warning("integration fault (%s); re-seeded the joints from inverse kinematics", exc)
            return q
        except UnreachableError as exc2:
            log.error("planned feet unreachable (%s): holding the joints and stopping", exc2)
            self.planner.set_command(Command.stop())
            self._pending = self._pending or Request.HOLD
            return self.integrator.q

    def _write(self, q: NDArray) -> NDArray:
        counts = self.servos.write(q)
        self.servos.health_check(self.time)
        return counts

    def _report(self, command: Command, counts) -> TickReport:
        integrator = self.integrator
        q = integrator.q
        if q.flags.writeable or not isinstance(q.base, bytes):  # (the integrator's own joints are immutable)
            q = q.copy()
        pose = self.pose_limiter.pose

        def feet() -> NDArray:  # worked out when read: forward kinematics of this tick's joints
            return integrator.feet_for(q)

        if self._state is RobotState.OFF:
            stance, margin = 0, math.nan
        elif (down := self._stance) is None:  # not walking: all six feet are taken to be down where they are
            stance = 6

            def margin() -> float:
                return stability_margin(pose.feet_in_neutral(feet()).tolist(), (pose.x, pose.y))
        elif down is self._at_start and pose.x == 0.0 and pose.y == 0.0:
            stance, margin = 6, self._standing_margin
        else:
            rows, swing = down
            stance = swing.count(False)

            def margin() -> float:
                return stability_margin([row for row, lifted in zip(rows, swing, strict=True) if not lifted],
                                        (pose.x, pose.y))
        attitude = self.attitude
        return TickReport(self._state, command, self._last.command, self._last.scale, self.planner.phase, q, feet,
                          counts, self._tick_twist, self.odometer.pose, self.planner.gait.name, stance, margin, pose,
                          self.pose_limiter.last.scale, self.power.battery, self.power.pi_flags,
                          contacts=self._contact_state,
                          ground=None if self.ground is None else tuple(self.ground.state),
                          imu=None if attitude is None else attitude.status,
                          tilt=None if attitude is None else attitude.tilt,
                          levelling=None if self.levelling is None else self.levelling.correction,
                          imu_reading=None if attitude is None else attitude.reading)

    def describe_joint(self, leg: int, joint: int) -> str:
        """"left_front coxa": the leg's name and the joint's."""
        return f"{self.config.legs[leg].name} {JOINT_NAMES[joint]}"
