"""The gamepad through the real SDL: a virtual joystick attached with ctypes on pygame's own libSDL2.

No mocked pygame: SDL_JoystickAttachVirtual creates a device that SDL (and so
pygame) enumerates, reports with JOYDEVICEADDED/REMOVED and reads after each
pump, exactly like a USB pad. Only one test wraps pygame.event.get to force the
SystemError once; another provokes the real pygame 2.6.1 bug (#3634).

The virtual pad's raw layout: axes 0/1 left stick, 2/3 right stick, 4/5 the
triggers (resting at −1); the tests configure speed = axis 1, turn = axis 0,
spin = axis 2.
"""

from __future__ import annotations

import ctypes
import dataclasses
import logging
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hexapod.app.backend import open_input
from hexapod.config import ConfigError, RobotConfig
from hexapod.control.state import Request
from hexapod.gait import Command
from hexapod.gamepad import Gamepad, list_gamepads, setup_sdl
from hexapod.inputs import InputSource

SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1
FULL = 32767
SPEED, TURN, SPIN = 1, 0, 2
STAND, STOP, DEADMAN = 7, 1, 4
PITCH = 3  # the virtual pad's right stick vertical; its horizontal (2) is the spin and the roll axis
POSE, POSE_RESET = 5, 6  # RB, Back
HAT_UP, HAT_DOWN = 1, 4


class Clock:
    """A hand-driven monotonic clock, s."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class SDL:
    """pygame's bundled libSDL2 through ctypes, with the virtual-joystick calls typed."""

    def __init__(self, pygame) -> None:
        loaded = sorted({line.split()[-1] for line in Path("/proc/self/maps").read_text().splitlines()
                         if "/libSDL2-" in line})
        bundled = sorted(str(p) for p in (Path(pygame.__file__).parent.parent / "pygame.libs").glob("libSDL2-*.so*"))
        assert len(loaded) == 1, f"expected exactly one libSDL2 mapped into the process, found {loaded}"
        assert loaded[0] in bundled, f"pygame uses {loaded[0]}, not its bundled {bundled}"
        self.path = loaded[0]
        lib = ctypes.CDLL(self.path, mode=ctypes.RTLD_GLOBAL)
        c_int, c_void_p = ctypes.c_int, ctypes.c_void_p
        signatures = {
            "SDL_JoystickAttachVirtual": ([c_int, c_int, c_int, c_int], c_int),
            "SDL_JoystickDetachVirtual": ([c_int], c_int),
            "SDL_JoystickIsVirtual": ([c_int], c_int),
            "SDL_JoystickOpen": ([c_int], c_void_p),
            "SDL_JoystickClose": ([c_void_p], None),
            "SDL_JoystickInstanceID": ([c_void_p], ctypes.c_int32),
            "SDL_JoystickGetDeviceInstanceID": ([c_int], ctypes.c_int32),
            "SDL_NumJoysticks": ([], c_int),
            "SDL_JoystickSetVirtualAxis": ([c_void_p, c_int, ctypes.c_int16], c_int),
            "SDL_JoystickSetVirtualButton": ([c_void_p, c_int, ctypes.c_uint8], c_int),
            "SDL_JoystickSetVirtualHat": ([c_void_p, c_int, ctypes.c_uint8], c_int),
            "SDL_GetError": ([], ctypes.c_char_p),
        }
        for name, (args, res) in signatures.items():
            fn = getattr(lib, name)
            fn.argtypes, fn.restype = args, res
        self.lib = lib

    def check(self, result: int, what: str) -> int:
        assert result >= 0, f"{what} failed: {self.lib.SDL_GetError().decode()}"
        return result


class VirtualPad:
    """One SDL virtual game controller (6 axes, 17 buttons, one hat: the D-pad), held open so it can be driven."""

    def __init__(self, sdl: SDL) -> None:
        self.sdl = sdl
        index = sdl.check(sdl.lib.SDL_JoystickAttachVirtual(SDL_JOYSTICK_TYPE_GAMECONTROLLER, 6, 17, 1),
                          "SDL_JoystickAttachVirtual")
        assert sdl.lib.SDL_JoystickIsVirtual(index)
        self.handle = sdl.lib.SDL_JoystickOpen(index)
        assert self.handle, sdl.lib.SDL_GetError().decode()
        self.instance_id = sdl.lib.SDL_JoystickInstanceID(self.handle)
        self.attached = True

    def axis(self, axis: int, value: int) -> None:
        self.sdl.check(self.sdl.lib.SDL_JoystickSetVirtualAxis(self.handle, axis, value), "SetVirtualAxis")

    def button(self, button: int, pressed: bool) -> None:
        self.sdl.check(self.sdl.lib.SDL_JoystickSetVirtualButton(self.handle, button, int(pressed)),
                       "SetVirtualButton")

    def hat(self, value: int) -> None:
        """The D-pad: SDL_HAT_CENTERED 0, UP 1, DOWN 4."""
        self.sdl.check(self.sdl.lib.SDL_JoystickSetVirtualHat(self.handle, 0, value), "SetVirtualHat")

    def centre(self) -> None:
        for axis in (0, 1, 2, 3):
            self.axis(axis, 0)

    def detach(self) -> None:
        if not self.attached:
            return
        self.attached = False
        lib = self.sdl.lib
        lib.SDL_JoystickClose(self.handle)
        for index in range(lib.SDL_NumJoysticks()):
            if lib.SDL_JoystickGetDeviceInstanceID(index) == self.instance_id:
                self.sdl.check(lib.SDL_JoystickDetachVirtual(index), "SDL_JoystickDetachVirtual")
                return
        raise AssertionError(f"virtual pad instance {self.instance_id} not found")


@pytest.fixture(scope="module")
def pygame_sdl():
    pygame = setup_sdl()
    yield pygame, SDL(pygame)
    pygame.joystick.quit()
    pygame.display.quit()


def pygame_version() -> str:
    from importlib.metadata import version

    return version("pygame")


def drain(pygame) -> None:
    try:
        pygame.event.get()
    except SystemError:
        pygame.event.get()


@pytest.fixture()
def sdl(pygame_sdl):
    pygame, lib = pygame_sdl
    pads: list[VirtualPad] = []

    def attach() -> VirtualPad:
        pad = VirtualPad(lib)
        pads.append(pad)
        return pad

    drain(pygame)
    assert pygame.joystick.get_count() == 0, "a virtual pad leaked from an earlier test"
    yield attach
    for pad in pads:
        pad.detach()
    drain(pygame)


@pytest.fixture()
def clock() -> Clock:
    return Clock()


def make_config(config: RobotConfig, **gamepad) -> RobotConfig:
    base = dict(speed_axis=SPEED, turn_axis=TURN, spin_axis=SPIN, invert_speed=True, invert_turn=False,
                invert_spin=False, deadzone=0.1, min_radius=150.0, stand_button=STAND, stop_button=STOP,
                deadman_button=-1, timeout=1.0, roll_axis=SPIN, pitch_axis=PITCH, invert_roll=False,
                invert_pitch=True, pose_button=POSE, pose_reset_button=POSE_RESET, height_hat=0, height_step=10.0)
    base.update(gamepad)
    return config.replace(gamepad=dataclasses.replace(config.gamepad, **base))


@pytest.fixture()
def pad_and_gamepad(sdl, config, clock):
    """An attached virtual pad and an armed Gamepad (sticks seen centred)."""
    created = []

    def make(**gamepad):
        pad = sdl()
        gp = Gamepad(make_config(config, **gamepad), clock=clock)
        created.append(gp)
        assert gp.poll().is_stop
        assert gp.connected
        return pad, gp

    yield make
    for gp in created:
        gp.close()


def expected_shape(raw: int, deadzone: float, invert: bool) -> float:
    """The documented mapping, restated: raw/32767, clamp, invert, deadzone rescale."""
    a = max(-1.0, min(1.0, raw / 32767))
    a = -a if invert else a
    if abs(a) <= deadzone:
        return 0.0
    return math.copysign((abs(a) - deadzone) / (1 - deadzone), a)


def test_ctypes_drives_the_same_sdl_pygame_uses(pygame_sdl, sdl):
    pygame, lib = pygame_sdl
    version = (ctypes.c_uint8 * 3)()
    lib.lib.SDL_GetVersion(version)
    assert tuple(version) == pygame.get_sdl_version(linked=True)
    pad = sdl()
    drain(pygame)
    assert pygame.joystick.get_count() == 1
    assert pygame.joystick.Joystick(0).get_instance_id() == pad.instance_id


def test_is_an_input_source_and_open_input_builds_it(sdl, config, clock):
    sdl()
    gp = open_input("gamepad", make_config(config), clock=clock)
    try:
        assert isinstance(gp, Gamepad)
        assert isinstance(gp, InputSource)
        gp.poll()
        assert gp.connected
        assert gp.name
        assert gp.pop_events() == []
    finally:
        gp.close()
    assert gp.poll().is_stop


def test_list_gamepads_names_the_virtual_pad(sdl):
    sdl()
    (line,) = list_gamepads()
    assert "6 axes" in line and "17 buttons" in line


def test_no_pad_means_stop_and_not_connected(sdl, config, clock):
    gp = Gamepad(make_config(config), clock=clock)
    try:
        assert gp.poll() == Command.stop()
        assert not gp.connected
    finally:
        gp.close()


def test_speed_is_linear_outside_the_deadzone_and_clamped(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad()
    max_speed = config.gait.max_speed
    for raw in (-FULL - 1, -FULL, -24000, -16384, -4000, -3276, 0, 3000, 3400, 16384, FULL):
        pad.axis(SPEED, raw)
        command = gp.poll()
        expected = expected_shape(raw, 0.1, invert=True) * max_speed
        assert command.speed == pytest.approx(expected, abs=1e-9), raw
        assert command.twist.yaw_rate == 0.0
        if expected == 0.0:
            assert command.is_stop
    pad.axis(SPEED, -FULL - 1)  # −32768 reads −1.00003 from SDL: clamped to full deflection
    assert gp.poll().speed == pytest.approx(max_speed)
    pad.axis(SPEED, FULL)
    assert gp.poll().speed == pytest.approx(-max_speed)
    # Continuity at the deadzone edge: just outside it the speed is near zero, not a jump.
    pad.axis(SPEED, -round(0.101 * FULL))
    assert 0 < gp.poll().speed < 0.01 * max_speed


def test_invert_flag_flips_the_speed_axis(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad(invert_speed=False)
    pad.axis(SPEED, -16384)
    assert gp.poll().speed == pytest.approx(expected_shape(-16384, 0.1, False) * config.gait.max_speed)
    assert gp.poll().speed < 0


def test_turn_by_curvature_right_is_negative_radius(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad(min_radius=200.0)
    pad.axis(SPEED, -FULL)
    assert math.isinf(gp.poll().radius)
    pad.axis(TURN, FULL)  # full right
    command = gp.poll()
    assert command.radius == pytest.approx(-200.0)
    assert command.twist.yaw_rate < 0  # forward and to the right: clockwise
    pad.axis(TURN, -FULL - 1)  # full left
    assert gp.poll().radius == pytest.approx(200.0)
    pad.axis(TURN, 12000)
    expected = -200.0 / expected_shape(12000, 0.1, False)
    assert gp.poll().radius == pytest.approx(expected)
    pad.axis(TURN, 3000)  # inside the deadzone: straight
    assert math.isinf(gp.poll().radius)
    # Curvature is continuous through the centre: a tiny deflection is a huge radius.
    pad.axis(TURN, round(0.1005 * FULL))
    assert gp.poll().radius < -1e5


def test_invert_turn_swaps_the_direction(pad_and_gamepad):
    pad, gp = pad_and_gamepad(invert_turn=True)
    pad.axis(SPEED, -FULL)
    pad.axis(TURN, FULL)
    assert gp.poll().radius == pytest.approx(150.0)


def test_linear_radius_mapping(pad_and_gamepad):
    pad, gp = pad_and_gamepad(turn_mapping="linear", min_radius=150.0, max_radius=2000.0)
    pad.axis(SPEED, -FULL)
    pad.axis(TURN, FULL)
    assert gp.poll().radius == pytest.approx(-150.0)
    pad.axis(TURN, -16384)
    a = abs(expected_shape(-16384, 0.1, False))
    assert gp.poll().radius == pytest.approx(2000.0 - a * (2000.0 - 150.0))
    pad.axis(TURN, 0)
    assert math.isinf(gp.poll().radius)


def test_linear_mapping_needs_max_above_min_radius(sdl, config, clock):
    with pytest.raises(ConfigError, match=r"gamepad\.max_radius"):
        Gamepad(make_config(config, turn_mapping="linear", min_radius=300.0, max_radius=200.0), clock=clock)


def test_spin_when_the_speed_stick_is_neutral(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad()
    pad.axis(SPIN, FULL)  # right stick to the right: clockwise
    command = gp.poll()
    assert command.twist == pytest.approx((0.0, -config.gait.max_spin))
    pad.axis(SPIN, -16384)
    assert gp.poll().twist.yaw_rate == pytest.approx(-expected_shape(-16384, 0.1, False) * config.gait.max_spin)
    pad.axis(SPIN, 0)
    assert gp.poll().is_stop
    pad.axis(SPIN, -FULL)
    pad.axis(SPEED, -16384)  # walking: the spin stick is ignored
    command = gp.poll()
    assert command.turn_rate is None and command.twist.yaw_rate == 0.0 and command.speed > 0


def test_invert_spin(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad(invert_spin=True)
    pad.axis(SPIN, FULL)
    assert gp.poll().twist.yaw_rate == pytest.approx(config.gait.max_spin)


def test_turn_stick_alone_does_not_move(pad_and_gamepad):
    pad, gp = pad_and_gamepad()
    pad.axis(TURN, FULL)
    assert gp.poll().is_stop


def test_stand_button_gives_one_toggle_per_press(pad_and_gamepad):
    pad, gp = pad_and_gamepad()
    pad.button(STAND, True)
    gp.poll()
    gp.poll()
    assert gp.pop_events() == [Request.TOGGLE_STAND]
    assert gp.pop_events() == []
    pad.button(STAND, False)
    gp.poll()
    pad.button(STAND, True)
    gp.poll()
    assert gp.pop_events() == [Request.TOGGLE_STAND]


def test_stop_button_stops_until_the_sticks_are_centred(pad_and_gamepad):
    pad, gp = pad_and_gamepad()
    pad.axis(SPEED, -FULL)
    assert not gp.poll().is_stop
    pad.button(STOP, True)
    assert gp.poll().is_stop
    pad.button(STOP, False)
    assert gp.poll().is_stop  # stick still held
    pad.axis(SPEED, 0)
    assert gp.poll().is_stop
    pad.axis(SPEED, -FULL)
    assert not gp.poll().is_stop


def test_deadman_must_be_held(pad_and_gamepad):
    pad, gp = pad_and_gamepad(deadman_button=DEADMAN)
    pad.axis(SPEED, -FULL)
    assert gp.poll().is_stop
    pad.button(DEADMAN, True)
    assert gp.poll().speed > 0
    pad.axis(SPEED, 0)
    pad.axis(SPIN, FULL)
    assert gp.poll().twist.yaw_rate < 0
    pad.button(DEADMAN, False)
    assert gp.poll().is_stop
    assert gp.connected


def test_waits_for_neutral_at_start(sdl, config, clock):
    pad = sdl()
    pad.axis(SPEED, -FULL)  # stick held while the daemon starts
    gp = Gamepad(make_config(config), clock=clock)
    try:
        for _ in range(3):
            assert gp.poll().is_stop
        assert gp.connected
        pad.axis(SPEED, 0)
        assert gp.poll().is_stop
        pad.axis(SPEED, -FULL)
        assert gp.poll().speed == pytest.approx(config.gait.max_speed)
    finally:
        gp.close()


def test_hotplug_after_start(sdl, config, clock, caplog):
    gp = Gamepad(make_config(config), clock=clock)
    try:
        assert not gp.connected
        with caplog.at_level(logging.INFO, logger="hexapod.gamepad"):
            pad = sdl()
            gp.poll()
        assert gp.connected
        assert sum("gamepad connected" in r.message for r in caplog.records) == 1
        pad.axis(SPEED, -FULL)
        assert gp.poll().speed > 0
    finally:
        gp.close()


def test_detach_while_walking_then_reattach_needs_neutral(pad_and_gamepad, sdl, config, caplog):
    pad, gp = pad_and_gamepad()
    pad.axis(SPEED, -FULL)
    pad.axis(TURN, 16000)
    assert gp.poll().speed > 0
    with caplog.at_level(logging.INFO, logger="hexapod.gamepad"):
        pad.detach()
        for _ in range(5):
            assert gp.poll() == Command.stop()
            assert not gp.connected
        lost = [r for r in caplog.records if "gamepad lost" in r.message]
        assert len(lost) == 1 and lost[0].levelno == logging.WARNING
        # The pad comes back with the stick still pushed: no lurch.
        pad2 = sdl()
        pad2.axis(SPEED, -FULL)
        pad2.axis(TURN, 16000)
        for _ in range(3):
            assert gp.poll().is_stop
        assert gp.connected
    pad2.axis(SPEED, 0)
    pad2.axis(TURN, 0)
    assert gp.poll().is_stop
    pad2.axis(SPEED, -FULL)
    assert gp.poll().speed == pytest.approx(config.gait.max_speed)


def test_frozen_receiver_times_out_while_walking(pad_and_gamepad, clock, caplog):
    pad, gp = pad_and_gamepad(timeout=0.5)
    pad.axis(SPEED, -FULL)
    assert gp.poll().speed > 0
    clock.t += 0.45
    assert gp.poll().speed > 0  # no event for 0.45 s: still within the timeout
    with caplog.at_level(logging.WARNING, logger="hexapod.gamepad"):
        clock.t += 0.1
        assert gp.poll().is_stop
        assert not gp.connected
        for _ in range(3):
            clock.t += 0.02
            assert gp.poll().is_stop
        assert sum("no input" in r.message for r in caplog.records) == 1
        # The receiver wakes up with the stick still held: connected, but stopped until neutral.
        pad.axis(SPEED, -30000)
        assert gp.poll().is_stop
        assert gp.connected
    pad.axis(SPEED, 0)
    gp.poll()
    pad.axis(SPEED, -FULL)
    assert gp.poll().speed > 0


def test_no_timeout_while_standing_still(pad_and_gamepad, clock):
    pad, gp = pad_and_gamepad(timeout=0.5)
    clock.t += 60.0
    assert gp.poll().is_stop
    assert gp.connected
    pad.axis(SPEED, -FULL)
    assert gp.poll().speed > 0


def test_events_keep_a_held_stick_alive(pad_and_gamepad, clock):
    pad, gp = pad_and_gamepad(timeout=0.5)
    pad.axis(SPEED, -FULL)
    for i in range(50):  # 2 s of walking with a (slightly jittering) second axis
        clock.t += 0.04
        pad.axis(3, 200 * (i % 2))
        assert gp.poll().speed > 0, i
    assert gp.connected


def test_survives_system_error_from_event_get(pad_and_gamepad, pygame_sdl, config, monkeypatch, caplog):
    pygame, _ = pygame_sdl
    pad, gp = pad_and_gamepad()
    real_get = pygame.event.get
    calls = []

    def get_raising_once(*args, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            real_get(*args, **kwargs)  # the pump happens and its events are lost, as in the real bug
            raise SystemError("<built-in function get> returned a result with an exception set")
        return real_get(*args, **kwargs)

    monkeypatch.setattr(pygame.event, "get", get_raising_once)
    pad.axis(SPEED, -FULL)
    with caplog.at_level(logging.WARNING, logger="hexapod.gamepad"):
        command = gp.poll()
    assert len(calls) == 1
    assert command.speed == pytest.approx(config.gait.max_speed)  # the pad is still read after the error
    assert gp.connected
    assert any("SystemError" in r.message for r in caplog.records)
    pad.axis(SPEED, 0)
    assert gp.poll().is_stop
    assert len(calls) == 2


def system_error_seen(caplog) -> bool:
    return any("SystemError" in r.message for r in caplog.records)


BUGGY_PYGAME = pygame_version() == "2.6.1"


def test_real_pygame_bug_3634_pad_added_and_removed_between_pumps(pad_and_gamepad, sdl, caplog):
    pad, gp = pad_and_gamepad()
    pad.axis(SPEED, -FULL)
    assert gp.poll().speed > 0
    # A second pad appears and vanishes before the next pump: pygame 2.6.1 raises SystemError.
    flicker = sdl()
    flicker.detach()
    with caplog.at_level(logging.WARNING, logger="hexapod.gamepad"):
        command = gp.poll()
    assert system_error_seen(caplog) == BUGGY_PYGAME
    assert command.speed > 0
    assert gp.connected
    pad.axis(SPEED, 0)
    assert gp.poll().is_stop


def test_removal_lost_in_a_system_error_is_found_by_re_enumerating(pad_and_gamepad, sdl, caplog):
    pad, gp = pad_and_gamepad()
    pad.axis(SPEED, -FULL)
    assert gp.poll().speed > 0
    pad.detach()
    flicker = sdl()
    flicker.detach()
    with caplog.at_level(logging.WARNING, logger="hexapod.gamepad"):
        assert gp.poll().is_stop
    assert system_error_seen(caplog) == BUGGY_PYGAME
    assert not gp.connected


def test_bare_gamepad_config_with_explicit_limits(sdl, config, clock):
    pad = sdl()
    gp = Gamepad(make_config(config).gamepad, max_speed=50.0, max_spin=1.5, clock=clock)
    try:
        gp.poll()
        pad.axis(SPEED, -FULL)
        assert gp.poll().speed == pytest.approx(50.0)
        pad.axis(SPEED, 0)
        pad.axis(SPIN, -FULL - 1)
        assert gp.poll().twist.yaw_rate == pytest.approx(1.5)
    finally:
        gp.close()


def test_headless_setup_keeps_sigterm_and_hides_the_banner():
    # SDL's own signal handlers would turn SIGTERM into a QUIT event and the process would live on.
    code = ("import os, signal, time\n"
            "from hexapod.gamepad import setup_sdl\n"
            "setup_sdl()\n"
            "print('ready', flush=True)\n"
            "os.kill(os.getpid(), signal.SIGTERM)\n"
            "time.sleep(2)\n"
            "print('survived SIGTERM', flush=True)\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("SDL_", "PYGAME_"))}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30, env=env)
    assert result.returncode == -signal.SIGTERM, result.stderr
    assert result.stdout == "ready\n"  # no pygame banner, no survival


def test_robot_driven_by_the_pad_stops_with_all_feet_down_when_the_pad_is_lost(pad_and_gamepad, config, clock):
    """The whole chain: virtual pad → Gamepad → Robot → emulated boards; unplugging it mid-walk ends in a stance."""
    from hexapod.emulators.pca9685 import FakeBus
    from hexapod.robot import Robot

    pad, gp = pad_and_gamepad()
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    robot = Robot(config, bus)
    robot.start()
    for _ in range(300):
        clock.t += config.timing.dt
        robot.step(gp.poll())
        if robot.state == "standing":
            break
    for k in range(90):  # full forward, with a hand's small tremor now and then
        if k % 10 == 0:
            pad.axis(SPEED, -FULL + (k // 10 % 2) * 30)
        clock.t += config.timing.dt
        robot.step(gp.poll())
    assert robot.state == "walking" and robot.twist.forward == pytest.approx(config.gait.max_speed, rel=0.01)
    pad.detach()
    for _ in range(300):
        clock.t += config.timing.dt
        robot.step(gp.poll())
        if robot.state == "standing":
            break
    assert robot.state == "standing" and not gp.connected
    np.testing.assert_allclose(robot.foot_positions, config.start_positions, atol=1e-6)
    decoded = bus.decode_joint_angles(config)
    assert np.all(np.isfinite(decoded))  # still holding the stance: powered, feet down


GAIT = 3  # Y


def test_y_cycles_the_gaits_from_the_default_and_every_command_names_it(pad_and_gamepad, config, caplog):
    caplog.set_level(logging.INFO, logger="hexapod.gamepad")
    pad, gp = pad_and_gamepad()
    assert gp.poll() == Command.stop() and gp.gait is None  # before the first press the robot keeps its own
    chosen = []
    for _ in range(5):
        pad.button(GAIT, True)
        gp.poll()
        pad.button(GAIT, False)
        chosen.append(gp.poll().gait)
    assert chosen == ["tetrapod", "ripple", "wave", "tripod", "tetrapod"]
    pad.axis(SPEED, -FULL)
    command = gp.poll()
    assert command.gait == "tetrapod" and command.speed == pytest.approx(config.gait.max_speed)
    assert gp.pop_events() == []  # a gait is part of the command, not a request
    assert "gamepad: gait wave" in caplog.text


# -- the body pose -------------------------------------------------------------------------------------------

def test_pose_mode_sticks_set_the_pose_and_nothing_walks(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad()
    limits = config.pose
    pad.button(POSE, True)
    pad.axis(SPEED, -FULL)  # left stick forward: shift forward
    pad.axis(TURN, 16384)  # half right: shift right
    pad.axis(SPIN, FULL)  # right stick right: right side down
    pad.axis(PITCH, -16384)  # right stick half forward: nose down
    command = gp.poll()
    assert command.is_stop  # walking commands are zero in pose mode
    half = expected_shape(16384, 0.1, False)
    assert command.pose.y == pytest.approx(limits.max_shift)
    assert command.pose.x == pytest.approx(half * limits.max_shift)
    assert command.pose.roll == pytest.approx(limits.max_tilt)
    assert command.pose.pitch == pytest.approx(-half * limits.max_tilt)
    assert command.pose.z == 0.0 and command.pose.yaw == 0.0
    pad.axis(SPIN, -FULL - 1)  # absolute: the stick's position now, not an accumulation
    pad.axis(PITCH, 0)
    command = gp.poll()
    assert command.pose.roll == pytest.approx(-limits.max_tilt) and command.pose.pitch == 0.0


def test_pose_holds_on_release_and_walking_waits_for_centred_sticks(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad()
    pad.button(POSE, True)
    pad.axis(TURN, -FULL)  # shift left
    pad.axis(SPEED, FULL)  # and back
    held = gp.poll().pose
    assert held.x == pytest.approx(-config.pose.max_shift) and held.y == pytest.approx(-config.pose.max_shift)
    pad.button(POSE, False)  # released with the stick still deflected: no walking off backwards
    for _ in range(3):
        command = gp.poll()
        assert command.is_stop and command.pose == held
    pad.axis(TURN, 0)
    pad.axis(SPEED, 0)
    assert gp.poll().pose == held  # centred: the pose stays
    pad.axis(SPEED, -FULL)
    command = gp.poll()
    assert command.speed == pytest.approx(config.gait.max_speed) and command.pose == held  # carried into walking


def test_dpad_moves_the_height_one_step_per_press_within_the_limit(pad_and_gamepad, config):
    pad, gp = pad_and_gamepad()
    for expected in (10.0, 20.0):
        pad.hat(HAT_UP)
        assert gp.poll().pose.z == pytest.approx(expected)
        assert gp.poll().pose.z == pytest.approx(expected)  # held down: one press, one step
        pad.hat(0)
        gp.poll()
    for _ in range(8):
        pad.hat(HAT_DOWN)
        gp.poll()
        pad.hat(0)
        gp.poll()
    assert gp.poll().pose.z == pytest.approx(-config.pose.max_height)  # 20 − 80 mm, held at −40
    pad.axis(SPEED, -FULL)
    command = gp.poll()
    assert command.speed > 0 and command.pose.z == pytest.approx(-config.pose.max_height)  # walking lowered


def test_back_returns_the_pose_to_neutral(pad_and_gamepad):
    pad, gp = pad_and_gamepad()
    pad.hat(HAT_UP)
    pad.button(POSE, True)
    pad.axis(SPIN, FULL)
    assert not gp.poll().pose.is_neutral
    pad.button(POSE, False)
    pad.axis(SPIN, 0)
    pad.hat(0)
    gp.poll()
    pad.button(POSE_RESET, True)
    assert gp.poll().pose.is_neutral
    pad.button(POSE_RESET, False)
    assert gp.poll().pose.is_neutral


def test_stop_button_and_a_lost_pad_keep_the_pose(pad_and_gamepad, sdl):
    pad, gp = pad_and_gamepad()
    pad.hat(HAT_UP)
    gp.poll()
    pad.axis(SPEED, -FULL)
    assert gp.poll().speed > 0
    pad.button(STOP, True)
    command = gp.poll()
    assert command.is_stop and command.pose.z == pytest.approx(10.0)
    pad.detach()
    command = gp.poll()
    assert not gp.connected and command.is_stop and command.pose.z == pytest.approx(10.0)


def test_robot_follows_the_pads_pose_and_sits_level(pad_and_gamepad, config, clock):
    """Virtual pad → Gamepad → Robot → emulated boards: RB + right stick tilts the body; Start sits it down level."""
    from hexapod.emulators.pca9685 import FakeBus
    from hexapod.robot import Robot

    pad, gp = pad_and_gamepad()
    bus = FakeBus(addresses=[b.address for b in config.boards.values()])
    robot = Robot(config, bus)
    robot.start()

    def tick(n: int = 1):
        for _ in range(n):
            clock.t += config.timing.dt
            for request in gp.pop_events():
                robot.request(request)
            robot.step(gp.poll())

    while robot.state != "standing":
        tick()
    pad.button(POSE, True)
    pad.axis(SPIN, FULL)  # full roll: right side down
    tick(40)  # 0.8 s, more than the 0.5 s 15° takes at 30°/s
    assert robot.pose.roll == pytest.approx(config.pose.max_tilt)
    feet = robot.pose.feet_in_neutral(robot.foot_positions)
    np.testing.assert_allclose(feet, config.start_positions, atol=1e-6)  # the feet stayed where they stood
    pad.button(POSE, False)
    pad.axis(SPIN, 0)
    pad.button(STAND, True)  # Start: sit down
    tick()
    assert robot.state == "standing"  # the pose goes back to neutral first
    tick(40)
    assert robot.state == "sitting-down" and robot.pose.is_neutral
