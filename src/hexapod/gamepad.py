"""The gamepad: an SDL2 joystick read through pygame, with hotplug and loss handling.

`Gamepad(config).poll()` is called once per control tick. It never blocks: it
pumps SDL's event queue, follows pads coming and going, and turns the sticks
into a `Command`:

* **Axes** are read as SDL's raw value −32768…32767 divided by 32767 and
  clamped to [−1, 1] (both ends are full deflection), optionally inverted,
  then passed through the deadzone: |a| ≤ deadzone reads 0, outside it the
  value is rescaled to ``sign(a)·(|a| − deadzone)/(1 − deadzone)`` so the
  output is continuous and still reaches ±1.
* **Speed** (``speed_axis``): v = a·max_speed mm/s, full forward = +max_speed.
* **Turn** (``turn_axis``, stick right = positive a = turning right):
  ``turn_mapping = "curvature"`` — κ = −a/min_radius (1/mm, + = left), radius
  = 1/κ, so the centre is straight ahead (radius = inf), the mapping is
  continuous in κ and full right is radius = −min_radius.
  ``"linear"`` — the thesis' mapping: |R| runs linearly from
  max_radius just outside the deadzone to min_radius at full deflection; the
  centre is straight (it jumps from inf to max_radius at the deadzone edge).
* **Spin** (``spin_axis``, stick right = clockwise): `Command.spin` at
  −a·max_spin rad/s. The spin stick acts only while the speed stick is in its
  deadzone; while walking it is ignored (an arc is steered with the turn stick).
* **Buttons**: ``stand_button`` pressed → `Request.TOGGLE_STAND`;
  ``stop_button`` pressed → stop, and walking stays stopped until the sticks
  have been back in neutral; ``deadman_button`` (≥ 0) must be held to move
  (releasing it stops; pressing it again moves at the sticks' position).
  The turn stick alone (speed stick centred) does not move the robot.
  ``gait_button`` (Y) pressed → the next gait of the robot's gait table
  (tripod → tetrapod → ripple → wave → the description's own → tripod …),
  starting from ``[gait] gait``; from the first press on every command names
  the chosen gait (`Command.gait`), and the robot switches when its feet allow.
* **Body pose** (`Command.pose`, see `BodyPose`): while ``pose_button`` (RB)
  is held the robot does not walk and the sticks set the pose, absolute and
  proportional to deflection: the speed and turn sticks (left stick) shift the
  body y and x by up to ±max_shift ([pose]), ``roll_axis`` rolls it (stick
  right = right side down) and ``pitch_axis`` pitches it (stick forward = nose
  down) by up to ±max_tilt. On release the pose holds and is carried into
  walking; walking waits until the sticks have been centred (no lurch from a
  stick still deflected). ``height_hat`` (the D-pad) up/down raises/lowers the
  body by ``height_step`` mm per press, within ±max_height; ``pose_reset_button``
  (Back) sets the whole pose back to neutral (the robot moves there at its
  [pose] rate limits). A stop, a lost pad and the stop button stop the walk
  but leave the pose as it is.

**Loss.** The pad counts as lost when SDL removes it (JOYDEVICEREMOVED) or,
while the command is not a stop, when no event at all has come from it for
``timeout`` s (some wireless receivers freeze with no removal: that looks like
a held stick). A lost pad gives a stop (the body pose holds) and ``connected``
is False. A
pad that appears again (or a frozen one that sends events again) is used
without a restart, but it only drives again once all three sticks have been
seen in neutral: no lurch on reconnect. The same neutral gate applies at
start-up.

SDL is set up for a headless machine: dummy video and audio drivers, no window,
no `pygame.init()` (which would start the mixer), no SDL signal handlers (SDL
would otherwise turn SIGTERM into a QUIT event and the daemon would never see
it). pygame 2.6.1 can raise SystemError from `pygame.event.get()` when a pad is
added and removed between two pumps (pygame issue #3634); the events of that
pump are lost, so the pads are re-enumerated.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import time
from collections.abc import Callable
from types import ModuleType
from typing import Any

from hexapod.config import ConfigError, GaitConfig, GamepadConfig, PoseConfig, RobotConfig
from hexapod.control.state import Request
from hexapod.gait import GAITS, Command
from hexapod.inputs.base import InputError
from hexapod.model.body_pose import BodyPose

__all__ = ["AxisValues", "Gamepad", "list_gamepads", "map_sticks", "setup_sdl", "shape_axis"]

log = logging.getLogger(__name__)

AxisValues = tuple[float, float, float]
"""Shaped (speed, turn, spin) stick values, each in [−1, 1]."""

_RAW_SCALE = 32768.0  # pygame's get_axis() returns SDL's Sint16 / 32768
_RAW_FULL = 32767.0


def setup_sdl() -> ModuleType:
    """Import pygame for headless joystick use and initialise only what is needed.

    Sets (unless already set) SDL_VIDEODRIVER=dummy, SDL_AUDIODRIVER=dummy,
    SDL_NO_SIGNAL_HANDLERS=1, SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS=1 and
    PYGAME_HIDE_SUPPORT_PROMPT before pygame is imported, then calls
    `pygame.display.init()` (the event queue needs it; no window is opened) and
    `pygame.joystick.init()`. Both are idempotent. Returns the pygame module.
    """
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("SDL_NO_SIGNAL_HANDLERS", "1")
    os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    # The same joystick back ends as under systemd (systemd/hexapod.service), so a pad reads the same
    # axis layout from a terminal as from the service: /dev/input via inotify, no udev netlink, no HIDAPI.
    os.environ.setdefault("SDL_JOYSTICK_DISABLE_UDEV", "1")
    os.environ.setdefault("SDL_JOYSTICK_HIDAPI", "0")
    try:
        import pygame
    except ImportError as exc:  # pragma: no cover - pygame is a dependency
        raise InputError(f"the gamepad needs pygame: {exc}") from exc
    pygame.display.init()
    pygame.joystick.init()
    return pygame


def shape_axis(value: float, deadzone: float, invert: bool = False) -> float:
    """One axis value → [−1, 1]: clamp, invert, deadzone with a continuous rescale."""
    a = max(-1.0, min(1.0, float(value)))
    if invert:
        a = -a
    magnitude = abs(a)
    if magnitude <= deadzone:
        return 0.0
    return math.copysign((magnitude - deadzone) / (1.0 - deadzone), a)


def map_sticks(speed: float, turn: float, spin: float, config: GamepadConfig, *,
               max_speed: float, max_spin: float) -> Command:
    """Shaped stick values (see `shape_axis`) → the command they ask for.

    speed: + = forward; turn: + = stick right (turn right); spin: + = stick right
    (clockwise). max_speed in mm/s, max_spin in rad/s. See the module docstring.
    """
    if speed != 0.0:
        v = speed * max_speed
        if turn == 0.0:
            return Command(speed=v)
        if config.turn_mapping == "curvature":
            radius = -config.min_radius / turn
        else:
            magnitude = config.max_radius - abs(turn) * (config.max_radius - config.min_radius)
            radius = -math.copysign(magnitude, turn)
        return Command(speed=v, radius=radius)
    if spin != 0.0:
        return Command.spin(-spin * max_spin)
    return Command.stop()


class Gamepad:
    """The first SDL joystick present, as an input source (see the module docstring).

    config: the robot description (its [gamepad] section and gait.max_speed /
    gait.max_spin, and [pose] for the pose mode), or a bare `GamepadConfig`
    with max_speed (mm/s) and max_spin (rad/s) given (default: the GaitConfig
    defaults; the pose limits then are the PoseConfig defaults).
    clock: monotonic time in seconds, used for the frozen-receiver timeout.
    """

    def __init__(self, config: RobotConfig | GamepadConfig, *, max_speed: float | None = None,
                 max_spin: float | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        if isinstance(config, RobotConfig):
            self._cfg = config.gamepad
            self._file = config.path
            self._gaits = list(config.gaits)
            self._gait_index = self._gaits.index(config.gait.gait)
            max_speed = config.gait.max_speed if max_speed is None else max_speed
            max_spin = config.gait.max_spin if max_spin is None else max_spin
            self._pose_limits = config.pose
        else:
            self._cfg = config
            self._file = "<gamepad config>"
            self._pose_limits = PoseConfig()
            self._gaits = list(GAITS)
            self._gait_index = 0
            max_speed = GaitConfig().max_speed if max_speed is None else max_speed
            max_spin = GaitConfig().max_spin if max_spin is None else max_spin
        if self._cfg.turn_mapping == "linear" and self._cfg.max_radius <= self._cfg.min_radius:
            raise ConfigError(f"{self._file}: gamepad.max_radius: must be above gamepad.min_radius "
                              f"({self._cfg.min_radius} mm) for the linear turn mapping, got {self._cfg.max_radius}")
        if self._cfg.deadzone >= 1.0:  # pragma: no cover - bounded by the config schema
            raise ConfigError(f"{self._file}: gamepad.deadzone: must be below 1")
        self._max_speed = float(max_speed)
        self._max_spin = float(max_spin)
        self._clock = clock
        self._pg = setup_sdl()
        self._pads: dict[int, Any] = {}  # instance id → pygame Joystick, every pad present
        self._active: int | None = None  # instance id of the pad that drives
        self._armed = False  # sticks seen in neutral since the pad (re)appeared or stop was pressed
        self._frozen = False
        self._walking = False
        self._pose = BodyPose()  # the operator's pose: held between pose-mode sessions and while walking
        self._posing = False  # the pose button was held at the last update
        self._hat_y = 0
        self._last_activity = clock()
        self._last_raw: tuple = ()
        self._events: list[Request] = []
        self._gait: str | None = None  # None until the gait button is first pressed: the robot keeps its own
        self._system_errors = 0
        self._closed = False
        self._enumerate(self._last_activity)

    # -- the InputSource protocol ------------------------------------------------

    @property
    def connected(self) -> bool:
        """True while a pad is present and not frozen."""
        return self._active is not None and not self._frozen

    @property
    def name(self) -> str | None:
        """The driving pad's name, or None."""
        pad = self._pads.get(self._active) if self._active is not None else None
        return pad.get_name() if pad is not None else None

    @property
    def pose(self) -> BodyPose:
        """The body pose the pad asks for (mm, rad)."""
        return self._pose

    def poll(self) -> Command:
        """Pump SDL's events and return the command to act on now (never blocks)."""
        if self._closed:
            return Command.stop(pose=self._pose)
        now = self._clock()
        for event in self._get_events(now):
            self._handle(event, now)
        command = self._update(now)
        self._walking = not command.is_stop
        return command if self._gait is None else dataclasses.replace(command, gait=self._gait)

    @property
    def gait(self) -> str | None:
        """The gait chosen with the gait button, or None before the first press."""
        return self._gait

    def pop_events(self) -> list[Request]:
        """Discrete requests since the last call: `Request.TOGGLE_STAND`, and `Request.QUIT` if SDL asked to quit."""
        events, self._events = self._events, []
        return events

    def close(self) -> None:
        """Close the pads. SDL's subsystems stay up: other users in the process may share them."""
        if self._closed:
            return
        self._closed = True
        for pad in self._pads.values():
            with contextlib.suppress(self._pg.error):
                pad.quit()
        self._pads.clear()
        self._active = None

    def __enter__(self) -> Gamepad:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- internals ---------------------------------------------------------------

    def _get_events(self, now: float) -> list:
        pg = self._pg
        try:
            return pg.event.get()
        except SystemError as exc:
            # pygame 2.6.1 (#3634): the events of this pump are gone; find out what changed.
            self._system_errors += 1
            cause = exc.__cause__ or exc
            if self._system_errors == 1:
                log.warning("pygame.event.get() raised SystemError (%r; pygame issue #3634); "
                            "re-enumerating joysticks", cause)
            else:
                log.debug("pygame.event.get() raised SystemError again (%r)", cause)
            self._enumerate(now)
            return []

    def _enumerate(self, now: float) -> None:
        """Rebuild the set of pads from SDL's device list (at start and after lost events)."""
        pg = self._pg
        present: dict[int, Any] = {}
        for index in range(pg.joystick.get_count()):
            try:
                pad = pg.joystick.Joystick(index)
                present[pad.get_instance_id()] = pad
            except pg.error as exc:
                log.debug("joystick %d vanished while opening it: %s", index, exc)
        for iid in list(self._pads):
            if iid not in present:
                self._remove(iid, "no longer listed by SDL", now)
        for iid, pad in present.items():
            if iid not in self._pads:
                self._add(iid, pad, now)

    def _add(self, iid: int, pad: Any, now: float) -> None:
        self._pads[iid] = pad
        if self._active is None:
            self._activate(iid, now)
        else:
            log.info("another joystick present, not used: %s (instance %d)", pad.get_name(), iid)

    def _activate(self, iid: int, now: float) -> None:
        pad = self._pads[iid]
        self._active = iid
        self._armed = False
        self._frozen = False
        self._last_activity = now
        self._last_raw = ()
        self._hat_y = 0
        cfg = self._cfg
        needed = max(cfg.speed_axis, cfg.turn_axis, cfg.spin_axis, cfg.roll_axis, cfg.pitch_axis)
        log.info("gamepad connected: %s (instance %d, %d axes, %d buttons); "
                 "walking starts once the sticks are centred", pad.get_name(), iid,
                 pad.get_numaxes(), pad.get_numbuttons())
        if needed >= pad.get_numaxes():
            log.error("gamepad %s has %d axes but [gamepad] uses axis %d: that axis reads 0",
                      pad.get_name(), pad.get_numaxes(), needed)
        buttons = [b for b in (cfg.stand_button, cfg.stop_button, cfg.deadman_button, cfg.gait_button, cfg.pose_button,
                               cfg.pose_reset_button) if b >= pad.get_numbuttons()]
        if buttons:
            log.error("gamepad %s has %d buttons; [gamepad] button(s) %s never read as pressed%s",
                      pad.get_name(), pad.get_numbuttons(), buttons,
                      " (the deadman button: it cannot walk)" if cfg.deadman_button in buttons else "")
        if cfg.height_hat >= pad.get_numhats():
            log.error("gamepad %s has %d hats; [gamepad] height_hat = %d never moves the body up or down",
                      pad.get_name(), pad.get_numhats(), cfg.height_hat)

    def _remove(self, iid: int, why: str, now: float) -> None:
        pad = self._pads.pop(iid, None)
        if iid != self._active:
            return
        self._active = None
        self._armed = False
        self._frozen = False
        name = pad.get_name() if pad is not None else "?"
        log.warning("gamepad lost: %s (%s); stopping", name, why)
        if self._pads:
            self._activate(next(iter(self._pads)), now)
        else:
            log.info("waiting for a gamepad")

    def _handle(self, event: Any, now: float) -> None:
        pg = self._pg
        kind = event.type
        if kind == pg.JOYDEVICEADDED:
            try:
                pad = pg.joystick.Joystick(event.device_index)
                iid = pad.get_instance_id()
            except pg.error as exc:
                log.debug("joystick %s could not be opened (%s); re-enumerating", event.device_index, exc)
                self._enumerate(now)
                return
            if iid not in self._pads:
                self._add(iid, pad, now)
            return
        if kind == pg.JOYDEVICEREMOVED:
            if event.instance_id in self._pads:
                self._remove(event.instance_id, "removed", now)
            return
        if kind == pg.QUIT:
            self._events.append(Request.QUIT)
            return
        if getattr(event, "instance_id", None) != self._active or self._active is None:
            return
        if kind not in (pg.JOYAXISMOTION, pg.JOYBUTTONDOWN, pg.JOYBUTTONUP, pg.JOYHATMOTION, pg.JOYBALLMOTION):
            return
        self._touch(now)
        if kind == pg.JOYBUTTONDOWN:
            if event.button == self._cfg.stand_button:
                self._events.append(Request.TOGGLE_STAND)
            if event.button == self._cfg.gait_button:
                self._gait_index = (self._gait_index + 1) % len(self._gaits)
                self._gait = self._gaits[self._gait_index]
                log.info("gamepad: gait %s", self._gait)
            if event.button == self._cfg.stop_button:
                if self._armed:
                    log.info("stop button: stopped until the sticks are centred")
                self._armed = False
            if event.button == self._cfg.pose_reset_button and not self._pose.is_neutral:
                log.info("pose reset: back to neutral")
                self._pose = BodyPose()

    def _touch(self, now: float) -> None:
        self._last_activity = now
        if self._frozen:
            self._frozen = False
            self._armed = False
            log.warning("gamepad %s sends input again; walking resumes once the sticks are centred", self.name)

    def _axis(self, pad: Any, axis: int) -> float:
        if axis >= pad.get_numaxes():
            return 0.0
        raw = round(pad.get_axis(axis) * _RAW_SCALE)
        return raw / _RAW_FULL

    def _button(self, pad: Any, button: int) -> bool:
        return 0 <= button < pad.get_numbuttons() and bool(pad.get_button(button))

    def _hat(self, pad: Any, hat: int) -> int:
        """The vertical position of a hat: +1 up, −1 down, 0 centred (or no such hat)."""
        if not 0 <= hat < pad.get_numhats():
            return 0
        return int(pad.get_hat(hat)[1])

    def _update(self, now: float) -> Command:
        stop = Command.stop(pose=self._pose)
        if self._active is None:
            return stop
        pad = self._pads[self._active]
        cfg = self._cfg
        raw = (self._axis(pad, cfg.speed_axis), self._axis(pad, cfg.turn_axis), self._axis(pad, cfg.spin_axis),
               self._button(pad, cfg.deadman_button), self._button(pad, cfg.stop_button),
               self._button(pad, cfg.pose_button), self._axis(pad, cfg.roll_axis), self._axis(pad, cfg.pitch_axis),
               self._hat(pad, cfg.height_hat))
        if raw != self._last_raw:
            # A change is activity even when its event was lost (SystemError); not at (re)connect.
            if self._last_raw:
                self._touch(now)
            self._last_raw = raw
        speed = shape_axis(raw[0], cfg.deadzone, cfg.invert_speed)
        turn = shape_axis(raw[1], cfg.deadzone, cfg.invert_turn)
        spin = shape_axis(raw[2], cfg.deadzone, cfg.invert_spin)
        if self._frozen:
            return stop
        self._height_press(raw[8])
        stop = Command.stop(pose=self._pose)
        if self._walking and now - self._last_activity >= cfg.timeout:
            self._frozen = True
            self._armed = False
            log.warning("gamepad %s: no input for %.2f s while walking (frozen receiver?); stopping",
                        pad.get_name(), now - self._last_activity)
            return stop
        if raw[4]:  # stop button held
            self._armed = False
            return stop
        if not self._armed:
            if speed == 0.0 and turn == 0.0 and spin == 0.0:
                self._armed = True
                log.debug("gamepad sticks centred: armed")
            return stop
        if cfg.deadman_button >= 0 and not raw[3]:
            return stop
        if raw[5]:  # pose mode: the sticks set the pose, nothing walks
            self._posing = True
            limits = self._pose_limits
            self._pose = self._pose.replace(
                x=turn * limits.max_shift, y=speed * limits.max_shift,
                roll=shape_axis(raw[6], cfg.deadzone, cfg.invert_roll) * limits.max_tilt,
                pitch=-shape_axis(raw[7], cfg.deadzone, cfg.invert_pitch) * limits.max_tilt)
            return Command.stop(pose=self._pose)
        if self._posing:  # just released: the pose holds; walking waits for centred sticks
            self._posing = False
            self._armed = False
            log.info("pose mode left at %s; walking resumes once the sticks are centred", self._pose.describe())
            return stop
        return map_sticks(speed, turn, spin, cfg, max_speed=self._max_speed,
                          max_spin=self._max_spin).with_pose(self._pose)

    def _height_press(self, hat_y: int) -> None:
        """A D-pad press up or down (a change to ±1) moves the pose's height one step, within ±max_height."""
        if hat_y != self._hat_y and hat_y != 0:
            limit = self._pose_limits.max_height
            z = max(-limit, min(limit, self._pose.z + hat_y * self._cfg.height_step))
            self._pose = self._pose.replace(z=z)
        self._hat_y = hat_y


def list_gamepads() -> list[str]:
    """One line per joystick SDL sees: index, name, GUID, axes/buttons/hats (for `hexapod check`)."""
    pg = setup_sdl()
    with contextlib.suppress(SystemError):  # pygame #3634; the pads are listed from SDL below
        pg.event.pump()
    lines = []
    for index in range(pg.joystick.get_count()):
        try:
            pad = pg.joystick.Joystick(index)
        except pg.error as exc:  # pragma: no cover - vanished meanwhile
            lines.append(f"{index}: cannot open: {exc}")
            continue
        lines.append(f"{index}: {pad.get_name()} (GUID {pad.get_guid()}): {pad.get_numaxes()} axes, "
                     f"{pad.get_numbuttons()} buttons, {pad.get_numhats()} hats")
    return lines
