"""The robot: the structures of SPEC §9 and the state machine that ties gait, kinematics and servos together.

`Robot(config, bus)` owns the servo boards on `bus` (an smbus2.SMBus-like
object). `robot.step(command)` advances exactly one Δt and never sleeps; the
caller owns the clock (the real-time loop in loop.py, the simulation, tests).

States: "off" → start() → "standing-up" → "standing" ⇄ "walking" → "stopping"
→ "standing" …; sit() / shutdown() → "sitting-down" → "sitting" (sit) or
"off" (shutdown, servos released or held as configured); pose moves run in
"posing". A critical battery ([power], control/power.py) walks out and sits
down, then releases or holds the servos as [safety] on_exit says, and keeps
the robot from standing up until the pack is restored. Units: rad for joints, mm for feet (body frame: x right, y forward,
z up).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.control.power import BatteryStatus, PowerLevel, PowerMonitor, cap_command
from hexapod.drivers.pi_supply import ThrottledFlags
from hexapod.drivers.servo import ServoArray
from hexapod.gait import Command, GaitPlanner, JointIntegrator, Limited, Twist, unwrap_coxa
from hexapod.kinematics import SingularPoseError, UnreachableError, leg_forward, leg_to_body
from hexapod.model.poses import POSE_NAMES, named_pose

__all__ = ["POSE_NAMES", "STATES", "Leg", "Robot", "Servo", "TickReport", "pose_joint_angles"]

log = logging.getLogger(__name__)

STATES = ("off", "standing-up", "standing", "walking", "stopping", "sitting-down", "sitting", "posing")


@dataclass
class Servo:
    """One servo (SPEC §9): its board channel, limits and the last commanded servo angle (deg)."""

    board: str
    channel: int
    min: float
    max: float
    offset: float
    direction: int
    angle: float = math.nan


@dataclass
class Leg:
    """One leg (SPEC §9): where it is mounted, its three servos and its joint state (rad, mm)."""

    name: str
    index: int
    side: str
    mount: str
    board: str
    origin: NDArray
    start_position: NDArray
    start_q: NDArray
    servos: tuple[Servo, Servo, Servo]
    q: NDArray = field(default_factory=lambda: np.zeros(3))
    in_swing: bool = False


@dataclass(frozen=True)
class TickReport:
    """What one `Robot.step` did. Angles rad, positions mm (body frame), counts PCA9685.

    battery: the pack after the latest sample (None without a [power] sensor);
    pi_supply: the Pi firmware's throttled flags (None where there are none).
    """

    state: str
    command: Command
    executed: Command
    scale: float
    phase: float
    q: NDArray
    feet: NDArray
    counts: NDArray | None
    battery: BatteryStatus | None = None
    pi_supply: ThrottledFlags | None = None


def pose_joint_angles(config: RobotConfig, name: str) -> NDArray:
    """(6, 3) joint angles (rad) of the named pose `name` for this robot (see `named_pose`)."""
    return named_pose(name, start_positions=config.start_positions, origins=config.origins, geometry=config.geometry,
                      sit_z=config.poses.sit_z, transport_deg=config.poses.transport,
                      left=[leg.side == "left" for leg in config.legs], names=[leg.name for leg in config.legs])


class _Motion:
    """A smooth move between two joint configurations at a limited joint speed.

    Interpolates in joint space, or in foot space (IK each tick) when `feet`
    are given, so feet on the floor stay on their vertical line while the body
    rises or lowers. smoothstep timing: peak joint speed = 1.5·Δq/duration.
    """

    def __init__(self, robot: Robot, q_to: NDArray, joint_speed: float, *,
                 feet: tuple[NDArray, NDArray] | None = None) -> None:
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
        duration = 1.5 * largest / joint_speed if largest > 0 else 0.0
        self.ticks = max(1, math.ceil(duration / robot.dt))
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= self.ticks

    def next(self) -> NDArray:
        self.k = min(self.k + 1, self.ticks)
        x = self.k / self.ticks
        u = x * x * (3.0 - 2.0 * x)
        if self.feet is not None and self.k < self.ticks:
            a, b = self.feet
            q = self.robot.integrator.inverse(a + u * (b - a))
            return unwrap_coxa(q, self.q_from)
        return self.q_from + u * (self.q_to - self.q_from)


class Robot:
    """The hexapod: six legs, two PCA9685 boards, the tripod gait.

    Parameters: `config` a validated RobotConfig; `bus` an smbus2.SMBus-like
    object shared by all boards (and the [power] battery sensor); `servos` lets
    a caller pass a ready ServoArray.
    """

    def __init__(self, config: RobotConfig, bus, *, servos: ServoArray | None = None,
                 integration: str | None = None, responsiveness: str | None = None) -> None:
        self.config = config
        self.dt = config.timing.dt
        self.servos = servos if servos is not None else ServoArray(
            config, bus, retries=config.i2c.retries, health_interval=config.i2c.health_interval)
        self.planner = GaitPlanner.from_config(config, responsiveness=responsiveness)
        names = [leg.name for leg in config.legs]
        self.integrator = JointIntegrator(integration or config.timing.integration, config.geometry,
                                          config.origins, self.dt, leg_names=names)
        stand = pose_joint_angles(config, "stand")
        self.legs = [
            Leg(name=lc.name, index=lc.index, side=lc.side, mount=lc.name.split("_")[1], board=lc.board,
                origin=np.array([*lc.origin, 0.0]), start_position=np.array(lc.start), start_q=stand[lc.index],
                servos=tuple(Servo(lc.board, j.channel, j.min, j.max, j.offset, j.direction)
                             for j in lc.joints))
            for lc in config.legs
        ]
        self._stand_q = stand
        self._state = "off"
        self._motion: _Motion | None = None
        self._after_motion = "standing"
        self._pending: str | None = None
        self._shutdown = False
        self._last = Limited(Command.stop(), 1.0, ())
        self.faults = 0
        self.ticks = 0
        self.power = PowerMonitor(config.power, self.dt, bus, bus_number=config.i2c_bus, retries=config.i2c.retries)
        self._limp = False  # sitting with the servos released after a critical battery
        self._power_deadline: int | None = None  # tick by which a critical battery's sit must be done
        self.integrator.q = pose_joint_angles(config, config.safety.power_on_pose)

    # -- read-only state -------------------------------------------------------------------------------
    @property
    def state(self) -> str:
        return self._state

    @property
    def joint_angles(self) -> NDArray:
        """(6, 3) joint angles in rad, as last commanded."""
        return self.integrator.q.copy()

    @property
    def foot_positions(self) -> NDArray:
        """(6, 3) feet in the body frame (mm), by forward kinematics of the commanded joints."""
        return self.integrator.feet  # the same forward kinematics (config geometry and origins), in floats

    @property
    def phase(self) -> float:
        """Fraction 0 ≤ phase < 1 of the gait period."""
        return self.planner.phase

    @property
    def twist(self) -> Twist:
        """The twist being executed (forward mm/s, yaw rate rad/s)."""
        return self.planner.twist

    @property
    def limited(self) -> Limited:
        """The last command as the gait's limits let it through."""
        return self._last

    @property
    def is_off(self) -> bool:
        return self._state == "off"

    # -- requests --------------------------------------------------------------------------------------
    def start(self, q0: NDArray | None = None) -> None:
        """Initialise the boards and begin standing up from the configured power-on pose.

        The servos' real positions are unknown: the first pulses sent are those of
        the power-on pose ([safety] power_on_pose, "sit" by default), so a robot
        resting in that pose does not move; from there it stands up at
        [safety] joint_speed. `q0` (6, 3) rad overrides that start pose with joint
        angles known otherwise (read back from the boards, see bringup.py).
        """
        q0 = pose_joint_angles(self.config, self.config.safety.power_on_pose) if q0 is None else np.array(q0, dtype=float)
        self.power.begin()  # an absent battery sensor stops the start before any servo moves
        self.integrator.q = q0
        self.servos.begin(q0)  # the pulses are preloaded before the boards wake: no pulse of another pose
        self._write(q0)
        self._shutdown = False
        self._begin_move("stand", then="standing", state="standing-up")

    def stand(self) -> None:
        """Stand up (from sitting) — a no-op while standing or walking, refused while the battery is critical."""
        if self._state in ("sitting", "sitting-down") and self._power_allows("standing up"):
            self._begin_move("stand", then="standing", state="standing-up")

    def stop(self) -> None:
        """Walk out the current steps to a full stance (all six feet down at their start positions).

        Commands are ignored until the robot stands; after that they act again.
        """
        if self._state in ("walking", "stopping"):
            self._pending = self._pending or "stand"
            self.planner.set_command(Command.stop())
            self._state = "stopping"

    def sit(self) -> None:
        """Stop walking, then lower the body onto the floor and keep holding the servos."""
        self._request("sit")

    def shutdown(self) -> None:
        """Stop, sit down (if [safety] sit_on_exit) and release or hold the servos ([safety] on_exit).

        A request, carried out by the following `step` calls; `state` is "off" when done.
        """
        self._shutdown = True
        self._request("sit" if self.config.safety.sit_on_exit else "off")

    def move_to_pose(self, name: str) -> None:
        """Move to a named pose (see `pose_joint_angles`) at [safety] joint_speed; state "posing"."""
        pose_joint_angles(self.config, name)  # validate the name before anything moves
        if name not in ("sit", "transport") and not self._power_allows(f"moving to the {name} pose"):
            return
        if self._state in ("walking", "stopping"):
            self._pending = f"pose:{name}"
            self.stop()
            return
        self._pending = None
        self.planner.reset()
        then = {"stand": "standing", "sit": "sitting"}.get(name, "posing-done")
        self._begin_move(name, then=then, state="posing")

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
        self._state = "off"

    def _request(self, what: str) -> None:
        if self._state in ("walking", "stopping"):
            self._pending = what
            self.stop()
        elif self._state in ("standing", "posing", "standing-up", "sitting") or self._motion is not None:
            self._pending = None
            self._finish_request(what)
        elif self._state == "off":
            self._pending = None

    def _finish_request(self, what: str) -> None:
        if what == "sit":
            then = "off" if self._shutdown else "sitting"
            if self._state == "sitting":
                self._motion = None
                self._end_motion(then)
            else:
                self._begin_move("sit", then=then, state="sitting-down")
        elif what == "off":
            self._end_motion("off")
        elif what.startswith("pose:"):
            self.move_to_pose(what[5:])

    def _begin_move(self, pose: str, *, then: str, state: str) -> None:
        q_to = pose_joint_angles(self.config, pose)
        feet = None
        if pose in ("sit", "stand"):
            here = self.foot_positions
            there = leg_to_body(leg_forward(q_to, self.config.geometry), self.config.origins)
            # Feet on the floor (x, y at the start positions) move straight up or down.
            if np.allclose(here[:, :2], there[:, :2], atol=1.0):
                feet = (here, there)
        self._motion = _Motion(self, q_to, self.config.safety.joint_speed, feet=feet)
        self._limp = False
        self._after_motion = then
        self._state = state

    def _end_motion(self, then: str) -> None:
        self._motion = None
        if then == "off":
            if self.config.safety.on_exit == "release":
                self.servos.off()
            self._state = "off"
        elif then == "posing-done":
            self._state = "posing"
        else:
            self._state = then
            if then == "standing":
                self.planner.reset()
                self.integrator.q = self._stand_q.copy()
            elif then == "sitting" and self._power_deadline is not None:
                self._power_deadline = None
                if self.config.safety.on_exit == "release":
                    self.servos.off()
                    self._limp = True
                log.warning("battery critical: sitting, servos %s ([safety] on_exit)",
                            "released" if self._limp else "held")

    # -- the tick --------------------------------------------------------------------------------------
    def step(self, command: Command | None = None) -> TickReport:
        """Advance exactly one Δt: plan, integrate, write the servos. Never sleeps.

        `command` is what the operator wants now (None = stop); it acts while
        standing or walking and is ignored in the other states.
        """
        command = command if command is not None else Command.stop()
        self.ticks += 1
        self._watch_power()
        if self._state == "off":
            return self._report(command, None)
        if self._motion is not None:
            q = self.integrator.q = self._motion.next()
            counts = self._write(q)
            if self._motion.done:
                self._end_motion(self._after_motion)
            return self._report(command, counts)
        if self._state in ("sitting", "posing"):
            if self._limp:
                return self._report(command, None)
            counts = self._write(self.integrator.q)
            return self._report(command, counts)

        wanted = Command.stop() if self._pending is not None else command
        fraction = self.power.speed_fraction
        if fraction < 1.0:  # a low battery caps the speed
            wanted, cap = cap_command(wanted, self.config.gait.max_speed, self.config.gait.max_spin, fraction)
        self._last = self.planner.set_command(wanted)
        if fraction < 1.0 and cap < 1.0:
            self._last = self._last._replace(scale=self._last.scale * cap, reasons=(
                *self._last.reasons, f"battery low: speed capped at {100 * fraction:.0f}%"))
        step = self.planner.step()
        try:
            q = self.integrator.step(step)
            if not np.all(np.isfinite(q)):
                raise UnreachableError("joint integration produced a non-finite angle")
        except (UnreachableError, SingularPoseError) as exc:
            q = self._recover(step.positions, exc)
        if self.planner.active:
            self._state = "walking" if self.planner.walking and self._pending is None else "stopping"
        else:
            self._state = "standing"
        for leg in self.legs:
            leg.in_swing = bool(step.swing[leg.index])
        counts = self._write(q)
        if self._state == "standing" and self._pending is not None:
            what, self._pending = self._pending, None
            self._finish_request(what)
        return self._report(command, counts)

    def _watch_power(self) -> None:
        """Sample the battery and the Pi's flags (robot time); a critical battery starts the sit-down."""
        change = self.power.tick(self.ticks)
        if change is PowerLevel.CRITICAL and not self._shutdown and self._state != "off":
            self._power_deadline = self.ticks + math.ceil(self.config.safety.stop_timeout / self.dt)
            self._request("sit")
        if self._power_deadline is not None and self.ticks >= self._power_deadline:
            self._power_deadline = None
            log.error("battery critical: not sitting after [safety] stop_timeout = %.1f s: releasing the servos now",
                      self.config.safety.stop_timeout)
            self.release()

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
            self._pending = self._pending or "hold"
            return self.integrator.q

    def _write(self, q: NDArray) -> NDArray:
        counts = self.servos.write(q)
        for leg in self.legs:
            leg.q = q[leg.index].copy()
        self.servos.health_check()
        return counts

    def _report(self, command: Command, counts) -> TickReport:
        return TickReport(self._state, command, self._last.command, self._last.scale, self.planner.phase,
                          self.integrator.q.copy(), self.foot_positions, counts, self.power.battery,
                          self.power.pi_flags)

    def describe_joint(self, leg: int, joint: int) -> str:
        return f"{self.legs[leg].name} {JOINT_NAMES[joint]}"
