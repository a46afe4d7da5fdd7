"""The time a tick spends in the emulators, to subtract from the tick's (no hexapod imports: `tick_compare`
loads this file into a baseline's tree too, so that both sides of a comparison are timed the same way)."""

from __future__ import annotations

import time
from typing import Any

__all__ = ["BUS_METHODS", "EmulatorClock"]


class EmulatorClock:
    """The time a tick spends inside the emulators' own code, to subtract from the tick's.

    `wrap(obj, name)` replaces the bound method `name` on that instance (a FakeBus's i2c_rdwr, a MockPin's
    _get_state, …) by one that adds the time (time.perf_counter_ns) between entering and leaving the real
    method to `ns`. Only the emulator's call is inside the bracket: the wrapper's own call overhead stays in
    the tick's time, so the subtraction never flatters the controller by more than one clock read per call.
    """

    def __init__(self) -> None:
        self.ns = 0
        self.calls = 0

    def wrap(self, obj: Any, name: str) -> None:
        inner = getattr(obj, name)
        clock = time.perf_counter_ns

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                self.ns += clock() - t0
                self.calls += 1

        setattr(obj, name, timed)

    def take(self) -> int:
        """ns spent in the emulators since the last take."""
        ns, self.ns = self.ns, 0
        return ns


BUS_METHODS = ("i2c_rdwr", "read_i2c_block_data", "read_byte_data", "write_byte_data", "write_i2c_block_data")
"""The FakeBus entry points a tick can call (the servo blocks, the IMU burst, the boards' health reads)."""
