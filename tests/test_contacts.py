"""Foot-contact switches through gpiozero's own MockFactory: wiring, debouncing in ticks, errors."""

from __future__ import annotations

import pytest
from gpiozero.pins.mock import MockFactory

from hexapod.drivers.contacts import ContactSwitches, Level, Pull
from hexapod.pca9685 import HardwareError

NAMES = ("left_front", "left_middle", "left_rear", "right_front", "right_middle", "right_rear")
PINS = (17, 27, 22, 5, 6, None)


@pytest.fixture
def factory():
    f = MockFactory()
    yield f
    f.reset()


def test_pull_up_switches_read_pressed_when_the_pin_is_low(factory):
    switches = ContactSwitches(PINS, NAMES, pin_factory=factory)
    assert not switches.read_raw().any()
    factory.pin(17).drive_low()
    factory.pin(5).drive_low()
    assert switches.read_raw().tolist() == [True, False, False, True, False, False]
    assert switches.present.tolist() == [True] * 5 + [False]
    assert switches.describe()[0] == "left_front: GPIO17 pressed" and switches.describe()[5] == "right_rear: no switch"
    switches.close()


def test_a_normally_closed_switch_can_mean_pressed_high(factory):
    switches = ContactSwitches(PINS, NAMES, pull=Pull.DOWN, pressed=Level.HIGH, pin_factory=factory)
    factory.pin(27).drive_high()
    assert switches.read_raw().tolist() == [False, True, False, False, False, False]


def test_touchdown_takes_one_tick_and_lift_off_two(factory):
    switches = ContactSwitches(PINS, NAMES, pin_factory=factory)
    pin = factory.pin(17)
    pin.drive_low()
    assert switches.update()[0]  # touchdown: the first pressed tick
    pin.drive_high()
    assert switches.update()[0]  # one released tick: still down (a bounce)
    pin.drive_low()
    assert switches.update()[0]
    pin.drive_high()
    assert switches.update()[0]
    assert not switches.update()[0]  # two released ticks in a row: lifted off


def test_a_pin_in_use_is_a_hardware_error_naming_the_leg_and_pin(factory):
    with pytest.raises(HardwareError, match="contact switch of left_middle on GPIO17"):
        ContactSwitches((17, 17, None, None, None, None), NAMES, pin_factory=factory)
    ContactSwitches((17, None, None, None, None, None), NAMES, pin_factory=factory).close()  # the first one was released


def test_the_debounced_state_is_read_only_and_a_new_array_only_when_a_switch_changes(factory):
    switches = ContactSwitches(PINS, NAMES, pin_factory=factory)
    held = switches.update()
    assert switches.update() is held  # every switch as it was: the same array, nothing debounced
    with pytest.raises(ValueError, match="read-only"):
        held[0] = True  # no caller can change the state the next tick hands out
    factory.pin(17).drive_low()
    pressed = switches.update()
    assert pressed is not held and pressed.tolist() == [True] + [False] * 5 and not held[0]
