"""The power policy: watch the pack and the Pi's supply, warn, slow down, sit down before anything browns out.

Every [power] sample_rate-th of a second of robot time (ticks × Δt: 10 Hz,
every 5th tick at Δt = 20 ms) the battery sensor is read. Readings that are
not a voltage — NaN, below 0, above cells × 4.35 V, a bus error — are sensor
faults and never enter the average. The thresholds (per cell, × cells for
the pack) are compared with the moving average over [power] average (1 s);
the level changes only after the average stayed beyond a threshold for
[power] hold (5 s), so a 300 ms sag while the legs push does nothing:

    OK ── average < warn for hold ──▶ WARN (speed capped at warn_speed)
    OK, WARN ── average < critical for hold ──▶ CRITICAL (walk out, sit down, release or hold)
    WARN, CRITICAL ── average ≥ restore for hold ──▶ OK (full speed, standing up allowed)

A sensor with no valid reading for `hold` counts as WARN: the robot cannot
see its pack, so it walks slowly. The Pi's throttled flags are read once a
second of robot time; changes are logged, an absent file is said once.
`PowerMonitor` ties the sensor, the policy and the flags together for the
robot; the robot carries out what the level asks.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import Any

from hexapod.config import PowerConfig
from hexapod.drivers.ads1115 import NotReady
from hexapod.drivers.pi_supply import ThrottledFlags, read_throttled_file
from hexapod.drivers.power_sensor import PowerReading, PowerSensor, open_power_sensor
from hexapod.gait import Command
from hexapod.pca9685 import HardwareError

__all__ = ["BatteryPolicy", "BatteryStatus", "PiSupplyWatch", "PowerLevel", "PowerMonitor", "cap_command"]

log = logging.getLogger(__name__)


class PowerLevel(Enum):
    """How the pack is doing, after averaging and the hold time."""

    OK = "ok"
    WARN = "warn"
    CRITICAL = "critical"


@dataclass(frozen=True)
class BatteryStatus:
    """The battery as the policy sees it after a sample.

    volts: V, the latest valid reading (NaN before the first). average: V, the
    moving average the thresholds are compared with. amps: A (None: the sensor
    measures none); saturated: beyond the sensor's range. level: PowerLevel.
    fault: why the latest sample was not a voltage (None when it was).
    samples: valid readings so far.
    """

    volts: float
    average: float
    cells: int
    amps: float | None
    saturated: bool
    level: PowerLevel
    fault: str | None
    samples: int

    @property
    def cell_volts(self) -> float:
        """V per cell of the average."""
        return self.average / self.cells

    def describe(self) -> str:
        """'11.42 V (3.81 V/cell), 2.3 A' — plus the level and a fault when there is one."""
        if self.samples == 0:
            text = "no reading yet"
        else:
            text = f"{self.average:.2f} V ({self.cell_volts:.2f} V/cell)"
            if self.amps is not None:
                text += f", {'≥ ' if self.saturated else ''}{self.amps:.1f} A"
        if self.level is not PowerLevel.OK:
            text += f" {self.level.name}"
        if self.fault:
            text += f" [sensor fault: {self.fault}]"
        return text


def cap_command(command: Command, max_speed: float, max_spin: float, fraction: float) -> tuple[Command, float]:
    """The command scaled (speed and yaw rate together: the radius is kept) into fraction × the limits.

    Returns (command, scale ≤ 1); its gait and body pose are kept. Units: mm/s and rad/s.
    """
    forward, yaw = command.twist
    scale = 1.0
    if abs(forward) > fraction * max_speed:
        scale = fraction * max_speed / abs(forward)
    if abs(yaw) > fraction * max_spin:
        scale = min(scale, fraction * max_spin / abs(yaw))
    if scale >= 1.0:
        return command, 1.0
    if command.turn_rate is not None:
        return dataclasses.replace(command, turn_rate=command.turn_rate * scale), scale
    return dataclasses.replace(command, speed=command.speed * scale), scale


class BatteryPolicy:
    """The state machine of the module docstring, fed one sample at a time (so it counts robot time).

    `sample_period` is the time between samples in s (whole ticks of Δt).
    """

    def __init__(self, power: PowerConfig, sample_period: float) -> None:
        self.power = power
        self.window = max(1, round(power.average / sample_period))
        self.hold = max(1, round(power.hold / sample_period))
        self._values: deque[float] = deque(maxlen=self.window)
        self._below_warn = 0
        self._below_critical = 0
        self._above_restore = 0
        self._blind = 0
        self.level = PowerLevel.OK
        self.status = BatteryStatus(math.nan, math.nan, power.cells, None, False, PowerLevel.OK, None, 0)
        self.faults = 0
        """Samples that were not a voltage."""
        self._warned_saturation = False

    def impossible(self, reading: PowerReading) -> str | None:
        """Why a reading cannot be the pack's voltage, or None when it can."""
        v = reading.volts
        if not math.isfinite(v) or v < 0 or v > self.power.pack_max + 1e-9:
            return (f"impossible reading {v:.2f} V (a {self.power.cells}-cell pack reads 0…"
                    f"{self.power.pack_max:.2f} V)")
        return None

    def sample(self, reading: PowerReading | None, error: str | None = None) -> PowerLevel | None:
        """One sample: a reading, or None with the error that prevented it. Returns the new level when it changed."""
        fault = error if reading is None else self.impossible(reading)
        previous = self.level
        status = self.status
        if fault is not None:
            self.faults += 1
            self._blind += 1
            if status.fault is None:
                log.warning("battery sensor fault: %s; it is not counted as a voltage", fault)
            if self._blind >= self.hold and self.level is PowerLevel.OK:
                self.level = PowerLevel.WARN
                self._above_restore = 0  # back to OK only after `hold` of good readings
                log.warning("battery: no valid reading for %.1f s: speed capped at %.0f%% until it reads again",
                            self.power.hold, 100 * self.power.warn_speed)
            self.status = BatteryStatus(status.volts, status.average, status.cells, status.amps, status.saturated,
                                        self.level, fault, status.samples)
            return self.level if self.level is not previous else None
        assert reading is not None
        if status.fault is not None:
            log.info("battery sensor reads again (%.2f V)", reading.volts)
        self._blind = 0
        self._values.append(reading.volts)
        average = sum(self._values) / len(self._values)
        p = self.power
        self._below_warn = self._below_warn + 1 if average < p.pack_warn else 0
        self._below_critical = self._below_critical + 1 if average < p.pack_critical else 0
        self._above_restore = self._above_restore + 1 if average >= p.pack_restore else 0
        if self.level is not PowerLevel.CRITICAL and self._below_critical >= self.hold:
            self.level = PowerLevel.CRITICAL
            log.error("battery CRITICAL: %.2f V (%.2f V/cell) below %.2f V for %.1f s: walking out and sitting "
                      "down; standing up again needs %.2f V for %.1f s", average, average / p.cells,
                      p.pack_critical, p.hold, p.pack_restore, p.hold)
        elif self.level is PowerLevel.OK and self._below_warn >= self.hold:
            self.level = PowerLevel.WARN
            log.warning("battery low: %.2f V (%.2f V/cell) below %.2f V for %.1f s: speed capped at %.0f%%",
                        average, average / p.cells, p.pack_warn, p.hold, 100 * p.warn_speed)
        elif self.level is not PowerLevel.OK and self._above_restore >= self.hold:
            self.level = PowerLevel.OK
            log.info("battery restored: %.2f V at or above %.2f V for %.1f s: full speed, standing up allowed",
                     average, p.pack_restore, p.hold)
        if reading.saturated and not self._warned_saturation:
            self._warned_saturation = True
            log.warning("battery sensor: the current is beyond its range (%.1f A or more): use a smaller shunt",
                        reading.amps or 0.0)
        self.status = BatteryStatus(reading.volts, average, p.cells, reading.amps, reading.saturated, self.level,
                                    None, status.samples + 1)
        return self.level if self.level is not previous else None


class PiSupplyWatch:
    """The firmware's throttled flags from `path`, read when asked; says once when there are none."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.flags: ThrottledFlags | None = None
        self.available = bool(path)
        self._said_error = False

    def sample(self) -> ThrottledFlags | None:
        """Read the flags; log what changed. None (and no more reads) where the file does not exist."""
        if not self.available:
            return None
        try:
            flags = read_throttled_file(self.path)
        except (OSError, ValueError) as exc:
            if not self._said_error:
                self._said_error = True
                log.warning("Pi supply: cannot read %s (%s)", self.path, exc)
            return self.flags
        if flags is None:
            self.available = False
            log.info("Pi supply: %s does not exist (not a Raspberry Pi?): its under-voltage flags are not watched",
                     self.path)
            return None
        old = self.flags
        if old is None or flags.value != old.value:
            if flags.under_voltage or flags.throttled:
                log.warning("Pi supply: %s (throttled flags 0x%X)", flags.describe(), flags.value)
            elif old is not None and (old.under_voltage or old.throttled):
                log.info("Pi supply: back to normal (throttled flags 0x%X: %s)", flags.value, flags.describe())
            elif not flags.ok:
                log.info("Pi supply: %s (throttled flags 0x%X)", flags.describe(), flags.value)
        self.flags = flags
        return flags


class PowerMonitor:
    """The battery sensor on the robot's bus, the policy and the Pi's flags, sampled in robot time.

    `sensor` overrides the driver built from [power] (None there: no battery
    is watched). Call `begin()` before the first `tick`; HardwareError when the
    sensor does not answer.
    """

    def __init__(self, power: PowerConfig, dt: float, bus: Any, *, bus_number: int | None = None, retries: int = 3,
                 sensor: PowerSensor | None = None) -> None:
        self.power = power
        self.sensor = sensor if sensor is not None else open_power_sensor(power, bus, bus_number=bus_number,
                                                                           retries=retries)
        self.every = max(1, round(1.0 / (power.sample_rate * dt)))
        """Ticks between battery samples."""
        self.policy = BatteryPolicy(power, self.every * dt) if self.sensor is not None else None
        self.pi = PiSupplyWatch(power.throttled_path)
        self.pi_every = max(1, round(1.0 / dt))
        self._begun = False

    @property
    def level(self) -> PowerLevel:
        return self.policy.level if self.policy is not None else PowerLevel.OK

    @property
    def battery(self) -> BatteryStatus | None:
        return self.policy.status if self.policy is not None else None

    @property
    def pi_flags(self) -> ThrottledFlags | None:
        return self.pi.flags

    @property
    def stand_allowed(self) -> bool:
        """False from CRITICAL until the pack is restored."""
        return self.level is not PowerLevel.CRITICAL

    @property
    def speed_fraction(self) -> float:
        """Of [gait] max_speed / max_spin the commands may use now."""
        return self.power.warn_speed if self.level is PowerLevel.WARN else 1.0

    def begin(self) -> None:
        """Configure the sensor and take the first readings (battery and Pi flags)."""
        if self.sensor is not None:
            self.sensor.begin()
        self._begun = True
        self.pi.sample()

    def tick(self, tick: int) -> PowerLevel | None:
        """Called every control tick with the robot's tick count; returns the new level when it changed."""
        if not self._begun:
            return None
        if tick % self.pi_every == 0:
            self.pi.sample()
        if self.policy is None or tick % self.every:
            return None
        try:
            reading = self.sensor.read()
        except (OSError, HardwareError, NotReady) as exc:
            return self.policy.sample(None, str(exc))
        return self.policy.sample(reading)
