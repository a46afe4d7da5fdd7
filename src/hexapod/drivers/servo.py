"""`ServoArray`: the 18 servos on their PCA9685 boards, through the calibration mapping.

The arithmetic (q → α → µs → counts) is `hexapod.model.servo_mapping`
(docs/model.md, "Servo mapping").
"""

from __future__ import annotations

import errno
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from smbus2 import i2c_msg

from hexapod.config import JOINT_NAMES, RobotConfig
from hexapod.model.numeric import wrap_angle
from hexapod.model.servo_mapping import (
    COUNTS_PER_PERIOD,
    counts_to_pulse_us,
    pulse_us_to_counts,
    pulse_us_to_servo_degrees,
    servo_degrees_to_joint,
    servo_degrees_to_pulse_us,
)
from hexapod.pca9685 import (
    PCA9685,
    HardwareError,
    Readback,
    SMBusLike,
    actual_frequency,
    bus_supports_i2c,
    call_with_retries,
    open_i2c_bus,
    retry_after,
)

__all__ = ["ServoArray", "known_joint_angles"]

log = logging.getLogger(__name__)


_DEGREES_PER_RADIAN = 180.0 / math.pi  # the factor math.degrees multiplies by
_PAYLOAD = slice(1, None)  # a block's bytes after its register byte


# -- the 18 servos -------------------------------------------------------------------------------


class _AffineLine:
    """The servo mapping q → counts (docs/model.md, "Servo mapping") as one straight line per servo and turn.

    While α = offset + direction·(degrees(q) − 360°·n) stays inside [min, max]
    (n: the whole turns the wrap takes off q), the unrounded counts are
    base(n) + gain·q, with gain (counts/rad) and base (counts) worked out
    once from the calibration; the counts are their round() (half to even).
    The tick takes only unrounded counts inside each servo's window
    [low, high] — [min, max] less a margin far wider than the line's rounding
    error (≈ 1e-13 counts), and within one turn and the 12-bit counter — so
    that there the exact mapping would not clamp or wrap otherwise either.
    Arrays are (6, 3), servo by servo.
    """

    MARGIN = 1e-6
    """counts (≈ 1e-6 · 1.3°): how far inside its window a servo must be to be taken on the line."""

    def __init__(self, offset: NDArray, direction: NDArray, lo: NDArray, hi: NDArray, frequency: NDArray,
                 pulse_line: tuple[float, float, float]) -> None:
        p0, per_degree, k = pulse_line
        self.counts_per_us = frequency * k
        self.min_pulse_us, self.us_per_degree = p0, per_degree
        self.gain = direction * (_DEGREES_PER_RADIAN * per_degree) * self.counts_per_us
        self._at_zero = (p0 + offset * per_degree) * self.counts_per_us  # base(0)
        self._per_turn = direction * (360.0 * per_degree) * self.counts_per_us  # base(n) = base(0) − n · this
        middle, half = (lo + hi) / 2, np.minimum((hi - lo) / 2, 179.0)  # a window never spans a whole turn
        low = (p0 + (middle - half) * per_degree) * self.counts_per_us + self.MARGIN
        high = (p0 + (middle + half) * per_degree) * self.counts_per_us - self.MARGIN
        self.low = np.maximum(low, self.MARGIN - 0.5)
        """(6, 3) counts: the lower end of each servo's window."""
        self.high = np.minimum(high, COUNTS_PER_PERIOD - 0.5 - self.MARGIN)
        """(6, 3) counts: the upper end."""

    def base(self, turns: NDArray) -> NDArray:
        """(6, 3) counts at q = 0 on each servo's line for its turn."""
        return self._at_zero - turns * self._per_turn

    def servo_degrees(self, unrounded: NDArray) -> NDArray:
        """(6, 3) servo angles α (deg) for unrounded counts on the line."""
        return (unrounded / self.counts_per_us - self.min_pulse_us) / self.us_per_degree


def known_joint_angles(config: RobotConfig, readback: dict[str, Readback]) -> NDArray:
    """(6, 3) joint angles (rad) the servos are held at per the boards' registers (`PCA9685.read_back`, by board
    name); NaN where not known (board not running, channel off, or not one of this description's servo pulses)."""
    q = np.full((len(config.legs), 3), np.nan)
    for leg in config.legs:
        rb = readback[leg.board]
        if not rb.running:
            continue
        b = config.boards[leg.board]
        frequency = actual_frequency(b.oscillator_hz, rb.prescale)
        for j, joint in enumerate(leg.joints):
            counts = rb.counts[joint.channel]
            if counts is None:
                continue
            alpha = float(pulse_us_to_servo_degrees(counts_to_pulse_us(counts, frequency), config.pwm))
            if -1.0 <= alpha <= config.pwm.travel_deg + 1.0:  # anything else is not one of our servo pulses
                q[leg.index, j] = float(servo_degrees_to_joint(np.full(3, alpha), leg)[j])
    return q


class ServoArray:
    """The robot's servos on its PCA9685 boards: (6, 3) joint angles in, PWM counts out.

    One `PCA9685` per `config.boards` entry, on the same `bus` (any `SMBusLike`:
    an smbus2.SMBus, a `FakeBus`, the simulation's `SimBus`). For each servo
    (docs/model.md, "Servo mapping"): α = joint_to_servo_degrees(q) clamped to
    [min, max]; pulse = min_pulse_us + α/travel_deg·(max − min); counts =
    round(pulse · f_actual · 4096 / 10⁶) with f_actual the frequency its
    board's prescale really gives for that board's oscillator.

    Every write sends, per board, one auto-increment block over the channels
    that changed, and the blocks of all boards go in ONE `bus.i2c_rdwr` call so
    that they latch at the same STOP: a full 18-servo update on two boards is
    2 messages, 76 bytes on the wire. `health_check()` belongs in the control
    loop: at most every `health_interval` s (sooner after a retried bus error)
    it reads each board's MODE1 and re-initialises a board that reset itself,
    restoring the latest commanded counts. `clock` (monotonic s) and `sleep`
    can be injected for tests.

    Bus faults. Every transfer is retried `retries` times at once. Without
    `lost_after` a transfer that still fails raises HardwareError (bring-up,
    calibration: a person is watching). With `lost_after` (s, on the health
    check's clock — the robot passes its own time) a failed transfer or health
    read is a suspicion, not a verdict: servo writes are idempotent, so the
    board's channels are simply re-sent and its MODE1 re-read on the next tick;
    only a board without a single successful transfer for `lost_after` s
    raises HardwareError (from `health_check`), and `begin`/`off` try a board
    `PERSIST` times before giving up on it.
    """

    PERSIST = 10
    """Attempts (each with its own retries) at initialising or switching off a board before it counts as gone."""

    def __init__(self, config: RobotConfig, bus: SMBusLike, *, retries: int = 3, retry_delay: float = 0.0005,
                 health_interval: float = 0.5, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], Any] = time.sleep, lost_after: float | None = None) -> None:
        self.config = config
        self.bus = bus
        self.health_interval = float(health_interval)
        self.retries = retries
        self.retry_delay = retry_delay
        self._clock = clock
        self._sleep = sleep
        self._boards: dict[str, PCA9685] = {
            name: PCA9685(bus, board.address, board.oscillator_hz, config.pwm.frequency, name=name,
                          bus_number=config.i2c_bus, retries=retries, retry_delay=retry_delay, sleep=sleep,
                          on_suspect=self._unquiet)
            for name, board in config.boards.items()
        }
        self._board_list = list(self._boards.values())
        self._combined = bus_supports_i2c(bus)
        """Whether all boards' blocks can share one i2c_rdwr (False on an SMBus-only adapter)."""
        legs = config.legs
        shape = self._shape = (len(legs), 3)
        self._leg_names = tuple(leg.name for leg in legs)
        self._leg_boards = tuple(leg.board for leg in legs)
        self.channels = np.array([[j.channel for j in leg.joints] for leg in legs], dtype=np.int64)
        """(6, 3) channel of each servo on its leg's board."""
        self._offset = np.array([[j.offset for j in leg.joints] for leg in legs], dtype=float)
        self._direction = np.array([[j.direction for j in leg.joints] for leg in legs], dtype=float)
        self._lo = np.array([[j.min for j in leg.joints] for leg in legs], dtype=float)
        self._hi = np.array([[j.max for j in leg.joints] for leg in legs], dtype=float)
        self._centre = self._direction * ((self._lo + self._hi) / 2 - self._offset)
        self._frequency = np.array([[self._boards[leg.board].actual_frequency] * 3 for leg in legs])
        self._slots = {name: [(leg.index, j, joint.channel) for leg in legs if leg.board == name
                              for j, joint in enumerate(leg.joints)] for name in self._boards}
        # The same constants as plain floats, servo by servo in q.ravel() order, for write()'s exact float path (see
        # _write_floats), and each board with its channels and the flat servo index feeding each.
        self._servo_flat = list(zip(*(a.ravel().tolist() for a in (self._centre, self._offset, self._direction,
                                                                   self._lo, self._hi, self._frequency)), strict=True))
        pwm = config.pwm
        self._pulse_line = (pwm.min_pulse_us, (pwm.max_pulse_us - pwm.min_pulse_us) / pwm.travel_deg,
                            COUNTS_PER_PERIOD / 1e6)
        self._board_slots = [(board, tuple(channel for _, _, channel in self._slots[name]),
                              tuple(3 * i + j for i, j, _ in self._slots[name])) for name, board in self._boards.items()]
        self._registers = bytearray(4 * len(self._servo_flat))
        """The tick's channel registers servo by servo in q.ravel() order: ON_L, ON_H (0), OFF_L, OFF_H."""
        self._off_words = np.ndarray(shape, "<u2", self._registers, offset=2, strides=(12, 4))
        """(6, 3) view of the OFF words in `_registers`: assigning counts writes the tick's registers."""
        view = memoryview(self._registers)
        self._runs: list[tuple[Callable[..., i2c_msg | None], slice, memoryview, PCA9685, slice]] = []
        """Per board whose servos are flat indices i … i + n − 1 on consecutive channels (the usual wiring): its
        stage_run, those channels (`run_registers`), their part of `_registers` and that part's slice."""
        self._scattered: list[tuple[PCA9685, tuple[int, ...], tuple[int, ...]]] = []
        """Per board wired otherwise: its channels and the flat index of the servo on each."""
        image_bits = 8 * len(self._registers)
        self._run_bits: list[int] = []
        """Per board of `_runs`: its servos' bits in int.from_bytes(_registers) (big endian: servo 0 highest)."""
        self._channel_of_servo = [(self._boards[self._leg_boards[k // 3]], int(channel))
                                  for k, channel in enumerate(self.channels.ravel().tolist())]
        """(board, channel) of each servo, flat index."""
        for board, channels, indices in self._board_slots:
            n = len(channels)
            if channels and channels == tuple(range(channels[0], channels[0] + n)) and \
                    indices == tuple(range(indices[0], indices[0] + n)):
                at = slice(4 * indices[0], 4 * (indices[0] + n))
                self._runs.append((board.stage_run, board.run_registers(channels[0], n), view[at], board, at))
                self._run_bits.append(((1 << 32 * n) - 1) << image_bits - 32 * (indices[0] + n))
            else:
                self._scattered.append((board, channels, indices))
        self._run_count = len(self._run_bits)
        self._servo_of_bit = tuple((image_bits - n) // 32 for n in range(image_bits + 1))
        """The servo (flat index) whose registers hold bit n − 1 of int.from_bytes(_registers) (n: a bit_length)."""
        self._blocks: list[list[tuple[bytearray, i2c_msg, slice] | None]] = [[None] * len(self._servo_flat)
                                                                             for _ in self._servo_flat]
        """The usual tick's blocks by first and last servo (flat indices, one board's): the board's kept block
        (`PCA9685.kept_block`) and the servos' slice of `_registers`."""
        self._tick_held: int | None = None
        """The usual tick's state (None: not known; then every board stages its own run): int.from_bytes of the
        `_registers` the boards hold, while each holds all its other channels as commanded too."""
        self._behind = False
        """The usual tick staged and sent the runs itself: the boards learn what at `_sync`."""
        self._line = _AffineLine(self._offset, self._direction, self._lo, self._hi, self._frequency, self._pulse_line)
        self._turns = np.zeros(shape)
        """Whole turns (360°) the wrap takes off each servo's q: the turn the tick's affine line is for."""
        self._base = self._line.base(self._turns)
        self._gain, self._low, self._high = self._line.gain, self._line.low, self._line.high
        """The line's (see _AffineLine), for the tick."""
        self._counts = np.full(shape, -1, dtype=np.int64)
        """(6, 3) counts last commanded (−1: full OFF); also handed out by write(): replaced, never changed."""
        self._alpha_array = np.full(shape, np.nan)
        self._alpha_flat: list[float] | None = None  # the tick's servo angles, not yet made an array
        self._alpha_counts: NDArray | None = None  # or (first, when set) the tick's unrounded counts they come from
        self._clamped = np.zeros(shape, dtype=bool)
        self._any_clamped = False  # = self._clamped.any(), kept with it for the tick's float path
        self._clamp_counts = np.zeros(shape, dtype=np.int64)
        self._clamp_episodes = np.zeros(shape, dtype=np.int64)
        self._begun = False
        self._last_health = -math.inf
        self.health_checks = 0
        self.lost_after = lost_after
        self.failed_transfers = 0
        """Transfers (writes, health reads) that failed even after their retries, so far."""
        self._last_ok: dict[PCA9685, float] = {}
        """Per board, when (s, health-check clock) a transfer to it last succeeded."""
        self._ok: set[PCA9685] = set()
        """The boards a transfer succeeded with since the last health check."""
        self._all_ok = False
        """The usual tick's write went through (every board: as if all were in `_ok`)."""
        self._all_ok_at: float | None = None
        """When (s) the usual tick's health check last found `_all_ok`: every board's `_last_ok` is that since,
        until `_stamp_all_ok` writes it in."""
        self._failed: dict[str, HardwareError] = {}
        self._failing: dict[str, int] = {}
        """Transfers failed after their retries since the board's last success, per board that has some."""
        self._noted: set[str] = set()
        self._summary = (math.nan, 0)
        """(s, failed_transfers) at the last NACK-storm summary; the next is due at _summary_due (s)."""
        self._summary_due = -math.inf
        self._quiet_until = -math.inf
        """Until when (s) the usual tick's health check has nothing to account for (−∞: something failed, or not
        known yet; always −∞ without lost_after); `_check_health` works it out."""

    @property
    def _alpha(self) -> NDArray:
        """(6, 3) servo angles α (deg) last commanded (NaN where off); built from the tick's floats when asked."""
        if self._alpha_counts is not None:
            self._alpha_array = self._line.servo_degrees(self._alpha_counts)
            self._alpha_counts = self._alpha_flat = None
        elif self._alpha_flat is not None:
            self._alpha_array = np.array(self._alpha_flat).reshape(self._offset.shape)
            self._alpha_flat = None
        return self._alpha_array

    @_alpha.setter
    def _alpha(self, value: NDArray) -> None:
        self._alpha_array = value
        self._alpha_flat = self._alpha_counts = None

    @classmethod
    def from_config(cls, config: RobotConfig, bus: SMBusLike | None = None, **kwargs: Any) -> ServoArray:
        """A ServoArray on `bus`, or on the real /dev/i2c-N of config.i2c_bus when bus is None."""
        if bus is None:
            bus = open_i2c_bus(config.i2c_bus)
        return cls(config, bus, **kwargs)

    # -- state -----------------------------------------------------------------------------

    @property
    def counts(self) -> NDArray[np.int64]:
        """(6, 3) counts last commanded per servo (−1: full OFF / never commanded)."""
        return self._counts.copy()

    @property
    def servo_degrees(self) -> NDArray:
        """(6, 3) servo angles α (deg) last commanded, after the clamp (NaN where off)."""
        return self._alpha.copy()

    @property
    def commanded_joint_angles(self) -> NDArray:
        """(6, 3) joint angles q (rad) the clamped servo angles stand for (NaN where off)."""
        return np.radians((self._alpha - self._offset) * self._direction)

    @property
    def pulses_us(self) -> NDArray:
        """(6, 3) µs the commanded counts give at each board's actual frequency (NaN where off)."""
        return np.where(self._counts >= 0, counts_to_pulse_us(self._counts, self._frequency), np.nan)

    @property
    def clamped(self) -> NDArray[np.bool_]:
        """(6, 3) whether the last command of each servo was clamped to its [min, max]."""
        return self._clamped.copy()

    @property
    def clamp_counts(self) -> NDArray[np.int64]:
        """(6, 3) number of writes in which each servo was clamped."""
        return self._clamp_counts.copy()

    @property
    def clamp_episodes(self) -> NDArray[np.int64]:
        """(6, 3) number of times each servo entered clamping (each logged once)."""
        return self._clamp_episodes.copy()

    @property
    def frequencies(self) -> NDArray:
        """(6, 3) Hz: the actual PWM frequency of each servo's board."""
        return self._frequency.copy()

    @property
    def recoveries(self) -> int:
        """Boards re-initialised by health checks so far."""
        return sum(board.recoveries for board in self._boards.values())

    @property
    def bus_errors(self) -> int:
        """Bus errors that were retried successfully so far."""
        return sum(board.errors for board in self._boards.values())

    def channel_of(self, leg: int | str, joint: int | str) -> tuple[str, int]:
        """(board name, channel) of a servo."""
        i, j = self._leg_index(leg), self._joint_index(joint)
        return self._leg_boards[i], int(self.channels[i, j])

    # -- the mapping -------------------------------------------------------------------------

    def servo_degrees_for(self, q: ArrayLike) -> NDArray:
        """(6, 3) servo angles α (deg, not clamped) for joint angles q (rad): joint_to_servo_degrees, all legs."""
        q_deg = np.degrees(self._check(q, "joint angle"))
        wrapped = wrap_angle(q_deg, self._centre, 360.0)
        return self._offset + self._direction * wrapped

    def counts_for_degrees(self, alpha: ArrayLike) -> NDArray[np.int64]:
        """(6, 3) counts for servo angles α (deg), clamped to each servo's [min, max]; nothing is sent."""
        limited = np.clip(self._check(alpha, "servo angle"), self._lo, self._hi)
        return pulse_us_to_counts(servo_degrees_to_pulse_us(limited, self.config.pwm), self._frequency)

    def _check(self, values: ArrayLike, what: str) -> NDArray:
        array = np.asarray(values, dtype=float)
        if array.shape != self._offset.shape:
            raise ValueError(f"{what}s must have shape {self._offset.shape} (legs × q1 q2 q3), got {array.shape}")
        bad = ~np.isfinite(array)
        if bad.any():
            i, j = (int(v) for v in np.argwhere(bad)[0])
            more = f" (and {int(bad.sum()) - 1} more)" if bad.sum() > 1 else ""
            raise ValueError(f"{what} q{j + 1} ({JOINT_NAMES[j]}) of leg {self._leg_names[i]} is {array[i, j]}"
                             f"{more}: nothing was written")
        return array

    def _leg_index(self, leg: int | str) -> int:
        if isinstance(leg, str):
            if leg not in self._leg_names:
                raise ValueError(f"unknown leg {leg!r}; legs: {', '.join(self._leg_names)}")
            return self._leg_names.index(leg)
        if not 0 <= leg < len(self._leg_names):
            raise ValueError(f"leg index must be 0…{len(self._leg_names) - 1}, got {leg!r}")
        return int(leg)

    @staticmethod
    def _joint_index(joint: int | str) -> int:
        if isinstance(joint, str):
            if joint not in JOINT_NAMES:
                raise ValueError(f"unknown joint {joint!r}; joints: {', '.join(JOINT_NAMES)}")
            return JOINT_NAMES.index(joint)
        if not 0 <= joint < 3:
            raise ValueError(f"joint index must be 0…2 (q1 coxa, q2 femur, q3 tibia), got {joint!r}")
        return int(joint)

    def _limit(self, alpha: NDArray, mask: NDArray[np.bool_] | None = None) -> NDArray:
        """Clamp α to [min, max], counting clamps and logging each servo once when it starts clamping."""
        limited = np.clip(alpha, self._lo, self._hi)
        clamped = limited != alpha
        if mask is not None:
            clamped = np.where(mask, clamped, self._clamped)
            counted = clamped & mask
        else:
            counted = clamped
        self._clamp_counts += counted
        entering = clamped & ~self._clamped
        if entering.any():
            self._clamp_episodes += entering
            for i, j in np.argwhere(entering):
                board, channel = self.channel_of(int(i), int(j))
                log.warning("servo %s q%d (%s, board %s channel %d) clamped: needs %.1f°, limited to %.1f° "
                            "(range [%g, %g]); further clamps of this servo are counted, not logged, until it is "
                            "back in range", self._leg_names[i], j + 1, JOINT_NAMES[j], board, channel,
                            alpha[i, j], limited[i, j], self._lo[i, j], self._hi[i, j])
        leaving = self._clamped & ~clamped
        for i, j in np.argwhere(leaving):
            log.debug("servo %s q%d back within its range", self._leg_names[i], j + 1)
        self._clamped = clamped
        self._any_clamped = bool(clamped.any())
        return limited

    # -- output ------------------------------------------------------------------------------

    def held_joint_angles(self) -> NDArray:
        """(6, 3) joint angles (rad) the boards are driving now, read back from their registers (nothing is
        written); NaN where not known — a board asleep, just powered on or set up otherwise, a channel off.

        The PCA9685 keeps driving its last pulses after a program exits (a crash, a
        SIGKILL, a watchdog kill), so a new start can begin where the servos are.
        """
        return known_joint_angles(self.config, {name: board.read_back() for name, board in self._boards.items()})

    def begin(self, q: ArrayLike | None = None, *, now: float | None = None) -> None:
        """Initialise every board; with q, the first pulses are already q's (preloaded before the wake-up).

        Without q every channel starts full OFF (servos limp). `now` (s) starts the
        health-check interval on the caller's clock (the robot's time; default `clock`).
        """
        self._take_boards()
        if q is not None:
            alpha = self._limit(self.servo_degrees_for(q))
            self._stage_counts(alpha, command_only=True)
        for board in self._boards.values():
            self._persist(board, board.begin)
        self._begun = True
        self._last_health = self._clock() if now is None else now
        self._last_ok = dict.fromkeys(self._board_list, self._last_health)
        self._ok.clear()
        self._all_ok, self._all_ok_at = False, None
        self._failed.clear()

    def _persist(self, board: PCA9685, action: Callable[[], Any]) -> None:
        """`action` on `board`, tried up to PERSIST times when bus faults are tolerated (see the class docstring)."""
        attempts = self.PERSIST if self.lost_after is not None else 1
        for attempt in range(1, attempts + 1):
            try:
                action()
                return
            except HardwareError as exc:
                if attempt == attempts:
                    raise
                log.warning("%s (attempt %d of %d; trying again)", exc, attempt, attempts)

    def write(self, q: ArrayLike) -> NDArray[np.int64]:
        """Drive the servos to joint angles q (rad, (6, 3)); returns the (6, 3) counts commanded.

        NaN/inf anywhere raises ValueError naming leg and joint, and nothing is written.

        The control tick's path: every servo on its affine line (`_AffineLine`) in a
        few numpy calls, when all 18 lie strictly inside their windows (no clamp, no
        wrap to another turn, finite). Anything else, before any state changed, goes
        the exact float path, then the numpy one (the clamp bookkeeping).
        """
        if (self._begun and not self._any_clamped  # servos leaving their clamp: _limit logs it
                and type(q) is np.ndarray and q.shape == self._shape and q.dtype.char == "d"):
            unrounded = q * self._gain
            unrounded += self._base
            # inside every window: clamping to them changes nothing (fmax/fmin drop a NaN: it changes it)
            if np.fmin(np.fmax(unrounded, self._low), self._high).tobytes() == unrounded.tobytes():
                counts = np.rint(unrounded).astype(np.int64)  # rint rounds half to even, as Python's round
                self._alpha_counts = unrounded
                self._counts = counts
                self._stage_runs(counts)
                return counts
        counts = self._write_floats(q)
        if counts is not None:
            return counts
        return self._write_alpha(self.servo_degrees_for(q))

    def _write_floats(self, q: ArrayLike) -> NDArray[np.int64] | None:
        """write() servo by servo in plain floats, exactly as servo_degrees_for, _limit and pulse_us_to_counts
        (tests/test_twins.py compares them), for what the affine line leaves: a servo near the end of its window or
        on another turn (whose line it then takes). None, before any state changed, for anything but a plain
        in-range write (the numpy path then does the clamp bookkeeping)."""
        if not self._begun or self._any_clamped:
            return None
        array = q if type(q) is np.ndarray else np.asarray(q, dtype=float)
        if array.shape != self._offset.shape:
            return None
        values = array.ravel().tolist()
        p0, per_degree, k = self._pulse_line
        alphas, table, turns = [], [], []
        for value, (centre, offset, direction, lo, hi, frequency) in zip(values, self._servo_flat, strict=True):
            # wrap_angle(math.degrees(value), centre, 360.0), written out (math.degrees is value · (180/π))
            shifted = value * _DEGREES_PER_RADIAN - centre + 180.0
            alpha = offset + direction * (centre + shifted % 360.0 - 180.0)
            if not lo <= alpha <= hi:  # clamped (_limit counts and logs it), or NaN/inf
                if not math.isfinite(value):
                    self._check(q, "joint angle")  # raises ValueError naming the leg and joint
                return None
            counts = round((p0 + alpha * per_degree) * frequency * k)
            if not 0 <= counts < COUNTS_PER_PERIOD:
                return None
            alphas.append(alpha)
            table.append(counts)
            turns.append(shifted // 360.0)
        if turns != self._turns.ravel().tolist():
            self._turns = np.array(turns).reshape(self._offset.shape)
            self._base = self._line.base(self._turns)
        self._alpha_flat, self._alpha_counts = alphas, None
        counts = self._counts = np.array(table, dtype=np.int64).reshape(self._offset.shape)
        self._stage_runs(counts)
        return counts

    def _stage_runs(self, counts: NDArray[np.int64]) -> None:
        """Stage the tick's (6, 3) counts (checked: 0…4095) on every board and send the blocks together.

        The usual tick (`_tick_held` known) does the boards' staging itself: one XOR of
        the runs' registers against what the boards hold gives every board's span, sent
        from the board's kept block; the boards' own state follows at `_sync`.
        """
        self._off_words[...] = counts
        held = self._tick_held
        if held is not None:
            registers = self._registers
            bits = int.from_bytes(registers)
            changed = bits ^ held
            if not changed:
                return
            self._behind = True
            blocks, servo_of_bit = self._blocks, self._servo_of_bit
            messages = []
            for mask in self._run_bits:
                if part := changed & mask:  # the board's highest and lowest bit that differ: its span
                    first, last = servo_of_bit[part.bit_length()], servo_of_bit[(part & -part).bit_length()]
                    buffer, msg, at = blocks[first][last] or self._block(first, last)
                    buffer[_PAYLOAD] = registers[at]
                    messages.append(msg)
            if len(messages) == self._run_count:  # (more than one: see where _tick_held is set)
                try:
                    self.bus.i2c_rdwr(*messages)
                except OSError as exc:  # the boards take this tick over (the same blocks): its retries, its bookkeeping
                    self._take_boards()
                    self._send_again(*self._stage_boards(counts), exc)
                    return
                self._tick_held = bits
                self._all_ok = True
                return
            self._take_boards()  # some boards without a block: as the boards would send
        boards, messages = self._stage_boards(counts)
        if messages:
            self._send(boards, messages)
        if self._combined and self._run_count > 1 and not self._scattered and \
                all(board.settled for board in self._board_list):
            self._tick_held = int.from_bytes(self._registers)

    def _stage_boards(self, counts: NDArray[np.int64]) -> tuple[list[PCA9685], list[i2c_msg]]:
        """Every board stages its servos' channels (`_registers`, `counts`): the boards with a block, the blocks."""
        boards, messages = [], []
        for stage_run, run, registers, board, _ in self._runs:
            msg = stage_run(run, registers)
            if msg is not None:
                boards.append(board)
                messages.append(msg)
        for board, channels, indices in self._scattered:
            table = counts.ravel().tolist()
            msg = board.stage_checked(channels, [table[i] for i in indices])
            if msg is not None:
                boards.append(board)
                messages.append(msg)
        return boards, messages

    def _block(self, first: int, last: int) -> tuple[bytearray, i2c_msg, slice]:
        """The usual tick's block of servos first … last (flat indices, one board's), made on first use."""
        board, channel = self._channel_of_servo[first]
        buffer, msg, _ = board.kept_block(channel, channel + last - first)
        block = self._blocks[first][last] = buffer, msg, slice(4 * first, 4 * last + 4)
        return block

    def _sync(self) -> None:
        """Bring the boards' own state up to the usual tick's (what it staged and sent for them)."""
        if self._behind:
            held = self._tick_held.to_bytes(len(self._registers))
            for _, run, registers, board, at in self._runs:
                board.sync_run(run, registers, held[at])
            self._behind = False

    def _take_boards(self) -> None:
        """`_sync`, and the usual tick's state is not known any more: every board stages its own run until it is."""
        self._sync()
        self._tick_held = None

    @property
    def boards(self) -> dict[str, PCA9685]:
        """The `PCA9685` of each board, by name (up to date with the servo array: it stages the next tick anew)."""
        self._take_boards()
        return self._boards

    def write_degrees(self, alpha: ArrayLike) -> NDArray[np.int64]:
        """Drive the servos to servo angles α (deg, (6, 3)), clamped to each servo's range; returns the counts."""
        return self._write_alpha(self._check(alpha, "servo angle"))

    def _write_alpha(self, alpha: NDArray) -> NDArray[np.int64]:
        self._require_begun()
        limited = self._limit(alpha)
        self._stage_counts(limited)
        return self._counts.copy()

    def _stage_counts(self, limited: NDArray, command_only: bool = False) -> None:
        counts = pulse_us_to_counts(servo_degrees_to_pulse_us(limited, self.config.pwm), self._frequency)
        self._alpha = limited
        self._counts = counts
        self._stage_table(counts.tolist(), command_only)

    def _stage_table(self, table: list[list[int]], command_only: bool = False) -> None:
        """Stage (6, 3) counts as nested lists on every board, then send the blocks together."""
        self._take_boards()
        boards, messages = [], []
        for name, board in self._boards.items():
            update = {channel: table[i][j] for i, j, channel in self._slots[name]}
            if command_only:
                board.command(update)
            elif (msg := board.stage(update)) is not None:
                boards.append(board)
                messages.append(msg)
        if messages:
            self._send(boards, messages)

    def set_servo_degrees(self, leg: int | str, joint: int | str, degrees: float) -> int:
        """Move one servo to α degrees (clamped to its range), leaving the others; returns its counts.

        For calibration: costs one 6-byte message (address, register, 4 bytes).
        """
        self._require_begun()
        i, j = self._leg_index(leg), self._joint_index(joint)
        if not math.isfinite(degrees):
            raise ValueError(f"servo angle of leg {self._leg_names[i]} q{j + 1} ({JOINT_NAMES[j]}) is {degrees}: "
                             "nothing was written")
        mask = np.zeros_like(self._clamped)
        mask[i, j] = True
        limited = self._limit(np.where(mask, float(degrees), self._lo), mask)
        counts = int(pulse_us_to_counts(servo_degrees_to_pulse_us(limited[i, j], self.config.pwm),
                                        self._frequency[i, j]))
        self._set_channel(i, j, counts, limited[i, j])
        return counts

    def release_servo(self, leg: int | str, joint: int | str) -> None:
        """Switch one servo's channel full OFF (limp, e.g. to move it by hand while calibrating)."""
        self._require_begun()
        i, j = self._leg_index(leg), self._joint_index(joint)
        self._clamped[i, j] = False
        self._any_clamped = bool(self._clamped.any())
        self._set_channel(i, j, None, math.nan)

    def _set_channel(self, i: int, j: int, counts: int | None, alpha: float) -> None:
        self._take_boards()
        board = self._boards[self._leg_boards[i]]
        msg = board.stage({int(self.channels[i, j]): counts})
        if msg is not None:
            self._send([board], [msg])
        self._counts = self._counts.copy()  # (the array write() handed out stays as it was)
        self._counts[i, j] = -1 if counts is None else counts
        self._alpha[i, j] = alpha

    def _send(self, boards: list[PCA9685], messages: list[i2c_msg]) -> None:
        """The staged blocks of `boards` (one each, in `messages`): in one i2c_rdwr where the bus allows."""
        if len(messages) > 1 and self._combined:
            try:
                self.bus.i2c_rdwr(*messages)
            except OSError as exc:
                self._send_again(boards, messages, exc)
                return
            for board in boards:
                board.confirm()
            self._ok.update(boards)
        else:
            for board, msg in zip(boards, messages, strict=True):
                self._transfer(board, msg)

    def _send_again(self, boards: list[PCA9685], messages: list[i2c_msg], exc: OSError) -> None:
        """`_send`'s combined transfer failed at once with `exc`: its retries, and each board on its own if they
        fail too."""
        try:
            _, failures = retry_after(exc, self.bus.i2c_rdwr, messages, self.retries, self._sleep, self.retry_delay)
        except OSError as last:
            if last.errno == errno.EOPNOTSUPP:
                self._combined = False  # each board falls back to SMBus blocks on its own
            log.debug("writing boards %s together failed ([Errno %s] %s); writing each on its own to find "
                      "the one at fault", ", ".join(b.name for b in boards), last.errno, last.strerror)
            for board, msg in zip(boards, messages, strict=True):
                self._transfer(board, msg)  # a board that keeps failing is named (raised or suspected)
            return
        self._unquiet()
        for board in boards:
            board.errors += failures
            board.suspect = True
            board.confirm()
        log.debug("writing boards %s needed %d retr%s", ", ".join(b.name for b in boards),
                  failures, "y" if failures == 1 else "ies")
        self._ok.update(boards)

    def _transfer(self, board: PCA9685, msg: i2c_msg) -> None:
        """One board's block; a persistent failure raises, or (with lost_after) leaves it to be re-sent."""
        try:
            board.transfer([msg])
        except HardwareError as exc:
            if self.lost_after is None:
                raise
            self._suspect(board, exc)
            return
        board.confirm()
        self._ok.add(board)

    def _suspect(self, board: PCA9685, exc: HardwareError) -> None:
        """A transfer to `board` failed even after its retries: re-send and re-check it next tick."""
        self.failed_transfers += 1
        self._failed[board.name] = exc
        board.suspect = True
        self._failing[board.name] = self._failing.get(board.name, 0) + 1
        self._unquiet()

    def _unquiet(self) -> None:
        """A board is suspect or a transfer failed: the next health check looks at every board."""
        self._quiet_until = -math.inf

    def hold(self) -> None:
        """Keep the servos where they are: nothing to send, the PCA9685s repeat the last pulses by themselves."""

    def off(self) -> None:
        """Every channel of every board full OFF (servos limp), all boards at the same STOP where possible.

        Every board is tried even if one fails; the first failure is raised afterwards.
        """
        self._take_boards()
        boards = [board for board in self._boards.values() if board.begun]
        failure: HardwareError | None = None
        try:
            if len(boards) > 1 and self._combined:
                call_with_retries(self.bus.i2c_rdwr, [b.off_message() for b in boards], self.retries,
                                  self._sleep, self.retry_delay)
                for board in boards:
                    board.confirm_off()
                boards = []
        except OSError as exc:
            log.warning("switching boards off together failed ([Errno %s] %s); one by one", exc.errno, exc.strerror)
        for board in boards:
            try:
                self._persist(board, board.off)
            except HardwareError as exc:
                failure = failure or exc
        self._counts = np.full(self._shape, -1, dtype=np.int64)
        self._alpha[:] = np.nan
        self._clamped[:] = False
        self._any_clamped = False
        if failure is not None:
            raise failure

    def sleep(self) -> None:
        """Put every board to sleep (oscillators off, no pulses); `wake()` resumes the same pulses."""
        self._require_begun()
        for board in self._boards.values():
            board.sleep()

    def wake(self) -> None:
        """Wake every board after `sleep()`, resuming the pulses they held."""
        self._require_begun()
        for board in self._boards.values():
            board.wake()

    def health_check(self, now: float | None = None) -> bool:
        """Call every tick: at most every `health_interval` s (at once after a retried bus error) read MODE1.

        `now` (s) is the caller's clock: the robot passes its own time (ticks × Δt),
        so the interval counts control time in simulation, tests and replays as on
        the robot; without it, `clock`. Each board found reset (brown-out) is
        re-initialised with the latest commanded counts. Returns False when a
        board had to be recovered.
        """
        if not self._begun:
            return True
        if now is None:
            now = self._clock()
        if now - self._last_health < self.health_interval and now < self._quiet_until:
            # the usual tick: no read due, nothing suspect, the boards written went through, nothing to report
            if self._all_ok:
                self._all_ok, self._all_ok_at = False, now
            if self._ok:
                self._stamp_all_ok()
                last_ok = self._last_ok
                for board in self._ok:
                    last_ok[board] = now
                self._ok.clear()
            return True
        return self._check_health(now)

    def _stamp_all_ok(self) -> None:
        """Write `_all_ok_at` into every board's `_last_ok`."""
        if self._all_ok_at is not None:
            self._last_ok = dict.fromkeys(self._board_list, self._all_ok_at)
            self._all_ok_at = None

    def _check_health(self, now: float) -> bool:
        """`health_check` beyond the usual tick: the reads when due, the bookkeeping of failures."""
        self._stamp_all_ok()
        if self._all_ok:
            self._ok.update(self._board_list)
            self._all_ok = False
        fine = True
        due = now - self._last_health >= self.health_interval
        if not due:
            for board in self._board_list:
                if board.suspect:
                    due = True
                    break
        if due:
            self._last_health = now
            self.health_checks += 1
            for board in self._board_list:
                fine = self._read_health(board) and fine
        if self.lost_after is not None:
            ok = self._ok
            if self._failed or self._noted or self._failing or now >= self._summary_due:
                self._account(now)
            elif ok:
                self._last_ok.update(dict.fromkeys(ok, now))
                ok.clear()
            if not (self._failed or self._noted or self._failing or any(b.suspect for b in self._board_list)):
                self._quiet_until = self._summary_due
        return fine

    def _read_health(self, board: PCA9685) -> bool:
        try:
            fine = board.health_check(self._sync)  # a board found reset is restored from its own state
        except HardwareError as exc:  # a read that failed even after its retries
            if self.lost_after is None:
                raise
            self._suspect(board, exc)
            return True
        self._ok.add(board)
        if not fine:
            self._tick_held = None
        return fine

    NOTE_AFTER = 0.5
    """s without a successful transfer before a board's trouble is logged (shorter faults are only counted)."""
    SUMMARY_EVERY = 60.0
    """s between the log lines that count the failed (and re-sent) transfers of a NACK storm."""

    def _account(self, now: float) -> None:
        """Note this tick's successes; HardwareError for a board without one for lost_after s (robot time)."""
        ok = self._ok
        if self._failed or self._noted:
            self._account_boards(now)
        else:  # nothing failed this tick, nothing to report
            for board in ok:
                self._last_ok[board] = now
                self._failing.pop(board.name, None)
        if now >= self._summary_due:
            since, count = self._summary
            if self.failed_transfers > count:
                log.warning("%d transfers failed even after their retries in the last %.0f s (each was re-sent on "
                            "the next tick)", self.failed_transfers - count, now - since)
            self._summary = (now, self.failed_transfers)
            self._summary_due = now + self.SUMMARY_EVERY
        ok.clear()
        self._failed.clear()

    def _account_boards(self, now: float) -> None:
        """`_account` board by board: some transfer failed, or a board's trouble was logged."""
        for name, board in self._boards.items():
            silent = now - self._last_ok[board]
            if board in self._ok:
                if name in self._noted:
                    log.warning("%s answers again after %.2f s", board.label, silent)
                    self._noted.discard(name)
                self._failing.pop(name, None)
                self._last_ok[board] = now
            elif name in self._failed:
                exc = self._failed[name]
                if silent >= self.lost_after:
                    raise HardwareError(f"{board.label}: gone — no transfer succeeded for {silent:.2f} s "
                                        f"({self._failing[name]} failed after their retries); the last: {exc}",
                                        board=name, address=board.address, bus_number=board.bus_number,
                                        errno=exc.errno) from exc
                if silent >= self.NOTE_AFTER and name not in self._noted:
                    self._noted.add(name)
                    log.warning("%s: no transfer has succeeded for %.2f s (the last: %s); retrying every tick, "
                                "giving up after [i2c] lost_after = %g s", board.label, silent,
                                str(exc).splitlines()[0], self.lost_after)

    def _require_begun(self) -> None:
        if not self._begun:
            raise RuntimeError("ServoArray: call begin() first")
