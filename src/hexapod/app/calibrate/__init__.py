"""`hexapod calibrate`: guided servo calibration in a terminal (works over ssh, no display needed).

Four layers, each usable on its own:

* the arithmetic — `hexapod.model.calibration`: `reference_offset`,
  `flipped_offset`, `oscillator_from_pulse`, `oscillator_from_frequency`;
* `store` — `Calibration` (the editable numbers: per servo offset,
  direction, min, max; per board oscillator_hz) and `save_calibration`
  (writes them into the robot description with tomlkit, keeping every comment
  and the layout, after a backup, validated with `load_config` before the
  file is replaced);
* `session` — `CalibrationSession`: one selected servo, jogging, the
  calibration actions, over a `ServoArray` on any `SMBusLike` bus;
* `tui` — `CalibrationTUI`, the plain-ANSI terminal front end, with raw keys
  from `hexapod.inputs.terminal`; and `command.calibrate`, the command itself.

The reference pose (`pose_joint_angles(config, "zero")`): coxa perpendicular to
the body side (q1 = 0 on the right legs, 180° on the left), femur horizontal
(q2 = 0), tibia vertical (q3 = 90°). With the joint physically there at servo
angle α, the offset is  offset = α − direction·q_ref  (degrees), i.e.
α = offset + direction·q holds at the reference.

Safety: every servo starts released (all channels full OFF). A servo is driven
only once the user moves it; the first move sends it to its reference angle
under the current calibration (α_ref = offset + direction·q_ref, kept within
[min, max]), which for a fresh description is mid-travel. Calibrate with the
body on a stand, legs free. Quitting releases every servo.

Units: servo angles α and joint angles in the UI in degrees, pulse widths µs,
oscillator and PWM frequencies Hz, counts of the PCA9685's 4096-count frame.
"""

from hexapod.app.calibrate.command import calibrate
from hexapod.app.calibrate.session import CalibrationSession, ServoStatus
from hexapod.app.calibrate.store import Calibration, SaveResult, ServoCalibration, save_calibration
from hexapod.app.calibrate.tui import BINDINGS, HELP, CalibrationTUI, Terminal, parse_measurement
from hexapod.model.calibration import (
    REFERENCE_DESCRIPTION,
    CalibrationError,
    flipped_offset,
    oscillator_from_frequency,
    oscillator_from_pulse,
    reference_offset,
)

__all__ = [
    "BINDINGS",
    "HELP",
    "REFERENCE_DESCRIPTION",
    "Calibration",
    "CalibrationError",
    "CalibrationSession",
    "CalibrationTUI",
    "SaveResult",
    "ServoCalibration",
    "ServoStatus",
    "Terminal",
    "calibrate",
    "flipped_offset",
    "oscillator_from_frequency",
    "oscillator_from_pulse",
    "parse_measurement",
    "reference_offset",
    "save_calibration",
]
