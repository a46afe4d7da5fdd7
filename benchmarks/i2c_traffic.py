"""I2C traffic per tick: messages and wire bytes, from the emulator's record of every message.

Three situations: a full update (all 18 servos change at once), a typical
walking tick (walking the benchmark arc), and a standing-still tick. Health
reads (MODE1 of each board, every [ServoArray] health_interval s) are counted
apart from the writes. The servos' health clock is driven by the tick count
(k·Δt), so the figures are deterministic.

Wire bytes count the address byte and every byte after it (FakeBus's
`wire_bytes`). Time on the wire at a bus clock f: each byte is 9 clocks
(8 bits + ACK) and each message adds a START (or repeated START) and, per
transfer, a STOP — about 1 clock each.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from common import ARC, default_config, stand_up
from hexapod.drivers.servo import ServoArray
from hexapod.emulators.pca9685 import FakeBus, Transaction
from hexapod.robot import Robot

BUS_CLOCKS_HZ = (100_000, 400_000)


class TickClock:
    """A monotonic clock that advances by Δt per tick (s): the health checks run on tick time."""

    def __init__(self, dt: float) -> None:
        self.dt = dt
        self.ticks = 0

    def __call__(self) -> float:
        return self.ticks * self.dt

    def tick(self) -> None:
        self.ticks += 1


def wire_time_us(transactions: list[Transaction], bus_hz: float) -> float:
    """µs the bus needs to clock these messages out: 9 clocks a byte, 1 per START and per STOP."""
    clocks = sum(9 * t.wire_bytes + 1 for t in transactions) + len({t.seq for t in transactions})
    return clocks / bus_hz * 1e6


def summarize(transactions: list[Transaction]) -> dict[str, Any]:
    """Counts of a group of messages: all, writes, reads (a transfer with a read in it, pointer write
    included, is a read), wire bytes, transfers (STOPs) and the time on the wire."""
    read_seqs = {t.seq for t in transactions if t.read}
    writes = [t for t in transactions if t.seq not in read_seqs]
    reads = [t for t in transactions if t.seq in read_seqs]
    out = {
        "messages": len(transactions),
        "wire_bytes": sum(t.wire_bytes for t in transactions),
        "transfers": len({t.seq for t in transactions}),
        "write_messages": len(writes),
        "write_bytes": sum(t.wire_bytes for t in writes),
        "read_messages": len(reads),
        "read_bytes": sum(t.wire_bytes for t in reads),
    }
    for hz in BUS_CLOCKS_HZ:
        out[f"wire_time_us_{hz // 1000}khz"] = wire_time_us(transactions, hz)
    return out


def per_tick(bus: FakeBus, robot: Robot, clock: TickClock, command, ticks: int) -> dict[str, Any]:
    """Step `ticks` times; distribution of write/read messages and bytes per tick."""
    writes, write_bytes, reads, read_bytes, total_bytes = [], [], [], [], []
    checks = robot.servos.health_checks
    for _ in range(ticks):
        clock.tick()
        first = len(bus.transactions)
        robot.step(command)
        s = summarize(bus.transactions[first:])
        writes.append(s["write_messages"])
        write_bytes.append(s["write_bytes"])
        reads.append(s["read_messages"])
        read_bytes.append(s["read_bytes"])
        total_bytes.append(s["wire_bytes"])
    w, wb = np.array(writes), np.array(write_bytes)
    seconds = ticks * clock.dt
    return {
        "ticks": ticks,
        "write_messages_per_tick": {"mean": float(w.mean()), "median": float(np.median(w)), "max": int(w.max())},
        "write_bytes_per_tick": {"mean": float(wb.mean()), "median": float(np.median(wb)), "max": int(wb.max())},
        "ticks_with_writes": int(np.count_nonzero(w)),
        "health_checks": robot.servos.health_checks - checks,
        "health_read_messages": int(np.sum(reads)),
        "health_read_bytes": int(np.sum(read_bytes)),
        "health_read_messages_per_s": float(np.sum(reads)) / seconds,
        "health_read_bytes_per_s": float(np.sum(read_bytes)) / seconds,
        "wire_bytes_per_s": float(np.sum(total_bytes)) / seconds,
        "bus_load_100khz": float(np.sum(total_bytes)) * 9 / seconds / 100_000,
    }


def run(ticks: int) -> dict[str, Any]:
    """Full update, walking and standing figures (see the module docstring)."""
    config = default_config()
    dt = config.timing.dt
    bus = FakeBus(record=True)
    clock = TickClock(dt)
    servos = ServoArray(config, bus, clock=clock)
    robot = Robot(config, bus, servos=servos)
    stand_up(robot, after_tick=clock.tick)

    # A full update: every joint moves, so all 18 channels differ from what the boards hold.
    q = robot.joint_angles + 0.05
    first = len(bus.transactions)
    counts_before = servos.counts
    servos.write(q)
    full = summarize(bus.transactions[first:])
    full["channels_changed"] = int(np.count_nonzero(servos.counts != counts_before))
    servos.write(robot.joint_angles)  # back where the robot is

    # Nothing changed: the same angles again.
    first = len(bus.transactions)
    servos.write(robot.joint_angles)
    unchanged = summarize(bus.transactions[first:])

    period = round(config.timing.gait_period / dt)
    for _ in range(period):  # from standing into a steady walk
        clock.tick()
        robot.step(ARC)
    walking = per_tick(bus, robot, clock, ARC, ticks)
    walking["command"] = ARC.describe()
    walking["state"] = robot.state

    for _ in range(5 * period):  # walk out the stop
        clock.tick()
        robot.step(None)
        if robot.state == "standing":
            break
    standing = per_tick(bus, robot, clock, None, ticks)
    standing["state"] = robot.state
    return {
        "full_update": full,
        "unchanged_write": unchanged,
        "walking_tick": walking,
        "standing_tick": standing,
        "health_interval_s": servos.health_interval,
        "dt_s": dt,
    }
