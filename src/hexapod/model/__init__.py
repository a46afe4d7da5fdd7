"""The model layer: pure functions of numbers, no hardware and no robot description.

`hexapod.kinematics` (frames, leg FK/IK, Jacobian) sits beside this package in
the same layer; here are the servo calibration arithmetic, the named poses and
the small shared helpers (`smoothstep`, angle wrapping). docs/model.md states
every equation.
"""
