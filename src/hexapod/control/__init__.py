"""The control layer (with `hexapod.gait` and `hexapod.robot` beside it): the fixed-Δt loop."""
