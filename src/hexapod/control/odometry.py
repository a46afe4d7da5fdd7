"""The odometry the robot reports: the executed twist along its arcs, turned by the gyro when an [imu] is ready.

`Odometer.step` runs on every tick the gait planner runs and returns the pose
of the `stance` frame (the body at its neutral pose over the feet) in the
`odom` frame, ROS REP 103: x forward and y left of the start pose (mm),
heading counter-clockwise (rad, not wrapped), at the end of this tick.

Two sources for the turn, one for the distance:

- **Without an IMU** (or while it calibrates, or after it failed) the pose
  is the executed twist (v, ω) dead-reckoned exactly along its arc each tick
  (`Odometry.advance`): what the gait commanded the feet to do. It cannot
  see the feet slip, and on turns they do (in the simulation R = −500 mm
  turns 3 % short of the executed twist: −11 ° per 360°, README "Odometry").
- **With the IMU ready** the heading is the gyro's: the bias-corrected rate
  about the earth's vertical (`vertical_rate`: body-axis rates projected on
  the up direction of the AHRS attitude, so a tilted body's turn is counted
  as a turn and its roll and pitch are not), integrated in robot time (Δt per
  tick), minus the change of the body pose's yaw (the gyro turns with the
  body, the stance frame does not turn when only the body yaws over the
  feet). The executed forward speed is integrated along the same exact arc,
  with that measured ω. Slip on a turn is seen; slip along the path is not.

Why the gyro and not the AHRS yaw: the filter's yaw is the same integral
(its accelerometer feedback is perpendicular to gravity, so it leaves yaw
alone), but wrapped to ±180°, restarted at every gyro calibration, and
passed through the library's start-up and rejection logic; integrating the
vertical rate here keeps the heading continuous, in robot time, per tick.

Timing: a sample read at tick k measured the motion of tick k − 1 (the
servos move after the write; the simulation averages the physics over that
tick). So the measured part of the pose runs one tick behind and is made up
to the end of this tick with this tick's executed twist, the same
prediction dead reckoning makes; without an IMU the result is bit for bit
the chain of `Odometry.advance` over the executed twists. The gyro turns the pose only on ticks that follow
a walking tick: standing, the feet are planted and the stance frame cannot
turn, so the gyro's rate there is what is left of its bias after the 2 s
calibration (in the simulation 0.017 °/s, the body settling while it was
measured; on a real chip also the offset's drift as it warms up). Standing
ticks measure that residual (a zero-velocity update, from BIAS_SETTLE_S
after a walk on, a mean over BIAS_WINDOW_S), and the walking ticks subtract it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import StrEnum

from hexapod.control.attitude import ImuStatus
from hexapod.gait import Odometry, Twist

__all__ = ["HeadingSource", "Odometer", "heading_source", "vertical_rate"]


class HeadingSource(StrEnum):
    """What turns the odometry."""

    GYRO = "gyro"
    """The IMU is ready: the gyro's rate about the vertical."""
    TWIST = "twist"
    """No IMU, calibrating or failed: the executed twist's yaw rate (dead reckoning)."""


def heading_source(imu: ImuStatus | None) -> HeadingSource:
    """The odometry's heading source for a tick whose IMU status is `imu` (`TickReport.imu`, None without one)."""
    return HeadingSource.GYRO if imu is ImuStatus.READY else HeadingSource.TWIST


def vertical_rate(orientation: Sequence[float], angular_velocity: Sequence[float]) -> float:
    """rad/s about the earth's vertical (+ = counter-clockwise from above) from body-axis rates (rad/s).

    orientation: (w, x, y, z), the unit quaternion taking body axes to the
    earth's (z up), as `ImuReading.orientation`; the earth's up in body axes
    is its rotation matrix's last row, and the vertical rate is ω·up.
    """
    w, x, y, z = orientation
    rate_x, rate_y, rate_z = angular_velocity
    return 2.0 * (x * z - w * y) * rate_x + 2.0 * (y * z + w * x) * rate_y + (1.0 - 2.0 * (x * x + y * y)) * rate_z


_new_pose = tuple.__new__  # an Odometry from its (x, y, heading) without the NamedTuple's Python-level __new__

BIAS_SETTLE_S = 0.5
"""s standing after a walk before the vertical rate counts as the gyro's residual bias (the body's sway settles)."""
BIAS_WINDOW_S = 10.0
"""s: the residual bias is the mean over the first this-many seconds standing, then a running mean of that span."""
BIAS_LIMIT = math.radians(1.0)
"""rad/s: a standing sample beyond this is the robot being turned (carried, pushed), not the bias: not used."""


class Odometer:
    """The stance frame's pose in `odom` (module docstring): dead reckoning, or the heading from the gyro.

    `step` once per tick the gait planner runs, with the tick's number: a
    gyro rate is applied to the previous tick only if that tick was stepped
    and walking. Standing ticks (after BIAS_SETTLE_S) measure what is left
    of the gyro's bias about the vertical (`vertical_bias`, a zero-velocity
    update: the planted feet do not turn), which the walking ticks then
    subtract — the chip's zero-rate offset drifts with its temperature
    after the calibration at start-up.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Back to the start pose (0, 0, 0) and no residual bias: `Robot.start` (the gyro is calibrated anew)."""
        self.pose = Odometry()
        """The latest pose, at the end of the last tick stepped."""
        self.gyro_ticks = 0
        """Ticks whose turn came from the gyro since the reset."""
        self.vertical_bias = 0.0
        """rad/s: the gyro's residual bias about the vertical, measured standing."""
        self.bias_samples = 0
        """Standing samples in `vertical_bias`."""
        # (x, y, heading, the heading's cos and sin) through the previous tick stepped, where the gyro turns from
        self._measured: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 1.0, 0.0)
        self._last: tuple[int, Twist, bool, float] | None = None  # (tick, twist, walking, body yaw) of that tick
        self._yaw_before = 0.0  # the body pose's yaw (rad) before that tick
        self._standing = 0.0  # s stood since the last walking tick
        self._arc: tuple = (None, None, None)  # (twist, Δt, `_arc_travel`) of the last tick's prediction

    def step(self, tick: int, twist: Twist, dt: float, *, walking: bool, pose_yaw: float = 0.0,
             yaw_rate: float | None = None) -> Odometry:
        """The pose at the end of tick `tick`, which executes `twist` (mm/s, rad/s) for `dt` s.

        walking: the gait is stepping this tick (the planner is active);
        pose_yaw: the body pose's executed yaw this tick (rad); yaw_rate: the
        vertical rate (rad/s, `vertical_rate`) read at the start of this tick,
        the turn of the previous tick — None without a ready IMU.
        """
        last, measured = self._last, None  # None: the last tick as it was predicted, by the executed twist
        if last is None:
            self._yaw_before = pose_yaw
        else:
            last_tick, last_twist, last_walking, last_yaw = last
            next_tick = last_tick == tick - 1
            if yaw_rate is not None and next_tick and math.isfinite(yaw_rate):
                turn = yaw_rate - (last_yaw - self._yaw_before) / dt  # the stance frame's, not the body's
                if last_walking:  # the last tick again: its executed forward speed along the measured turn
                    x, y, heading, c, s = self._measured
                    ahead, left, turned = _arc_travel(last_twist[0], turn - self.vertical_bias, dt)
                    measured = (x + c * ahead - s * left, y + s * ahead + c * left, heading + turned)
                    self.gyro_ticks += 1
                elif self._standing >= BIAS_SETTLE_S and abs(turn - self.vertical_bias) <= BIAS_LIMIT:
                    self.bias_samples += 1
                    span = min(self.bias_samples, max(1, round(BIAS_WINDOW_S / dt)))
                    self.vertical_bias += (turn - self.vertical_bias) / span
            self._yaw_before = last_yaw
            # s stood (stepped ticks in a row) since the last walking tick, by the end of the last tick
            self._standing = self._standing + dt if next_tick and not last_walking else 0.0
        x, y, heading = self.pose if measured is None else measured
        c, s = math.cos(heading), math.sin(heading)
        self._measured = (x, y, heading, c, s)
        self._last = (tick, twist, walking, pose_yaw)
        # This tick's prediction along the executed twist's arc: the same arc tick after tick while the twist holds.
        known, known_dt, arc = self._arc
        if (known is not twist and known != twist) or known_dt != dt:
            arc = _arc_travel(twist[0], twist[1], dt)
            self._arc = (twist, dt, arc)
        ahead, left, turned = arc
        self.pose = _new_pose(Odometry, (x + c * ahead - s * left, y + s * ahead + c * left, heading + turned))
        return self.pose


def _arc_travel(forward: float, yaw: float, t: float) -> tuple[float, float, float]:
    """(ahead, left, turn): holding (forward mm/s, yaw rad/s) for t s moves the body mm ahead and to the left of
    where it started (REP 103's x and y in its start frame) and turns it by rad — `Odometry.advance`'s arc, the same
    arithmetic (`arc_coefficients`' ey, −ex and θ), so dead reckoning is the chain of `Odometry.advance` bit for bit.
    """
    theta = yaw * t
    if -1e-4 < theta < 1e-4:
        t2 = theta * theta
        sinc, cosc = 1.0 - t2 / 6.0, theta / 2.0 - theta * t2 / 24.0
    else:
        sinc, cosc = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta
    distance = forward * t
    return distance * sinc, distance * cosc, theta
