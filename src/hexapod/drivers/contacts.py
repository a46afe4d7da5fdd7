"""Foot-contact switches: one GPIO input per leg, read through gpiozero, debounced in control ticks.

Each leg's switch sits on a BCM pin (None: that leg has no switch). By default
the input is pulled up and a pressed switch pulls it low (a switch to ground);
`pull` and `pressed` say otherwise for other wiring. The pin factory is passed
in, as gpiozero allows: tests and the simulation use gpiozero's own
`MockFactory`, the robot the default (lgpio on a Pi 5, RPi.GPIO elsewhere).

Debouncing counts ticks, never seconds: a touchdown is taken after
`touchdown_ticks` pressed readings in a row (default 1), a lift-off after
`liftoff_ticks` released ones (default 2), so a bouncing switch never drops a
stance foot for one tick.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from hexapod.pca9685 import HardwareError

__all__ = ["ContactSwitches", "Level", "Pull"]


class Pull(StrEnum):
    """The input's bias resistor."""

    UP = "up"
    DOWN = "down"
    NONE = "none"


class Level(StrEnum):
    """The pin level that means "pressed"."""

    LOW = "low"
    HIGH = "high"


class ContactSwitches:
    """The six legs' switches. `update()` once per control tick; `contact` is the debounced state.

    pins: six BCM pin numbers (legs 1–6 order) or None for a leg without a switch.
    names: the legs' names, for messages.
    """

    def __init__(self, pins: Sequence[int | None], names: Sequence[str], *, pull: Pull = Pull.UP,
                 pressed: Level = Level.LOW, pin_factory=None, touchdown_ticks: int = 1,
                 liftoff_ticks: int = 2) -> None:
        import gpiozero  # only robots with switches need it

        if len(pins) != len(names):
            raise ValueError("one pin (or None) per leg")
        if touchdown_ticks < 1 or liftoff_ticks < 1:
            raise ValueError("debounce counts are whole ticks ≥ 1")
        self.names = tuple(names)
        self.pins = tuple(pins)
        self.pressed_level = 0 if Level(pressed) is Level.LOW else 1
        self.touchdown_ticks = touchdown_ticks
        self.liftoff_ticks = liftoff_ticks
        pull_up = {Pull.UP: True, Pull.DOWN: False, Pull.NONE: None}[Pull(pull)]
        self._devices: list = []
        for name, pin in zip(self.names, self.pins, strict=True):
            if pin is None:
                self._devices.append(None)
                continue
            try:
                # With no bias resistor gpiozero wants the active state; the level is read raw either way.
                device = gpiozero.DigitalInputDevice(pin, pull_up=pull_up,
                                                     active_state=None if pull_up is not None else True,
                                                     pin_factory=pin_factory)
            except Exception as exc:  # gpiozero's pin errors have no common base below Exception
                self.close()
                raise HardwareError(f"contact switch of {name} on GPIO{pin}: {exc}") from None
            self._devices.append(device)
        n = len(self.names)
        self.present = np.array([d is not None for d in self._devices])
        self._pins = [d.pin if d is not None else None for d in self._devices]  # read directly, once a tick
        self._contact = [False] * n
        self.readings = [False] * n
        """The latest `update`'s raw readings, legs 1–6 (False for legs without a switch)."""
        self._run = [0] * n  # readings in a row that disagree with `contact`
        self.contact = _frozen(self._contact)
        """(6,) bool, read-only: the debounced state after the latest `update` (the same array while it holds)."""

    @property
    def raw(self) -> NDArray:
        """(6,) bool: the readings of the latest `update` (False for legs without a switch)."""
        return np.array(self.readings)

    def read_raw(self) -> NDArray:
        """(6,) bool: each switch pressed right now (False for legs without one)."""
        return np.array(self._read())

    def _read(self) -> list[bool]:
        level = self.pressed_level
        return [pin is not None and pin.state == level for pin in self._pins]

    def update(self) -> NDArray:
        """Read every switch once (one control tick) and return the debounced (6,) contact state (read-only)."""
        self.readings = raw = self._read()
        contact, run = self._contact, self._run
        if raw == contact and not any(run):  # every switch as it was: nothing to debounce
            return self.contact
        changed = False
        for i, pressed in enumerate(raw):
            if pressed == contact[i]:
                run[i] = 0
            elif run[i] + 1 >= (self.liftoff_ticks if contact[i] else self.touchdown_ticks):
                contact[i], run[i] = pressed, 0
                changed = True
            else:
                run[i] += 1
        if changed:
            self.contact = _frozen(contact)
        return self.contact

    def describe(self) -> list[str]:
        """One line per leg for `hexapod check`: pin and state."""
        lines = []
        for name, pin, device, raw in zip(self.names, self.pins, self._devices, self.read_raw(), strict=True):
            if device is None:
                lines.append(f"{name}: no switch")
            else:
                lines.append(f"{name}: GPIO{pin} {'pressed' if raw else 'released'}")
        return lines

    def close(self) -> None:
        for device in self._devices:
            if device is not None:
                device.close()
        self._devices = [None] * len(self._devices)
        self._pins = [None] * len(self._devices)


def _frozen(values: list[bool]) -> NDArray:
    """A read-only (n,) bool array of `values` (handed out tick after tick while the switches hold)."""
    array = np.array(values, dtype=bool)
    array.flags.writeable = False
    return array
