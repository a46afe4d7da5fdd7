"""Input sources: what the daemon asks, once per control tick, for the command to act on.

Every source implements `InputSource`: ``poll()`` (the `Command` to act on now;
never blocks), ``pop_events()`` (the discrete `Request` values since the last
call: stand, sit, toggle-stand, hold, quit), ``connected`` and ``close()``.
`open_input(spec, config)` builds one from the ``--input`` option:

* ``gamepad`` — `hexapod.gamepad.Gamepad`, an SDL2 joystick through pygame;
* ``keyboard`` — `KeyboardInput`, raw keys from the controlling terminal (ssh);
* ``script:FILE`` — `ScriptInput`, a timeline of commands in TOML;
* ``none`` — `NullInput`, always stop.

Speeds are mm/s, yaw rates rad/s, radii mm (+ turns left), times s.
"""

from hexapod.inputs.base import EVENTS, INPUT_SPECS, Clock, InputError, InputSource, NullInput
from hexapod.inputs.keyboard import KeyboardInput
from hexapod.inputs.script import ScriptEntry, ScriptInput, load_script

__all__ = [
    "EVENTS",
    "INPUT_SPECS",
    "Clock",
    "InputError",
    "InputSource",
    "KeyboardInput",
    "NullInput",
    "ScriptEntry",
    "ScriptInput",
    "load_script",
]
