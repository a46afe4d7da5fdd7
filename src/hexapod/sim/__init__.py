"""The simulation layer: a MuJoCo model of the robot driven by the bytes the boards would get (extra `sim`).

`hexapod.sim.simulation` holds the model generation, `SimBus` and the walk
summary; mujoco itself is imported only when a `Simulation` is built.
"""

from hexapod.sim.simulation import (
    KGCM_TO_NM,
    TOUCH_THRESHOLD,
    Segment,
    SimBus,
    SimRecord,
    Simulation,
    Terrain,
    TerrainKind,
    body_extent,
    build_mjcf,
    command_segments,
    fit_circle,
    format_segment_line,
    format_summary,
    model_foot_points,
    run_segments,
    stand_up,
    step_lockstep,
    summarize,
)

__all__ = [
    "KGCM_TO_NM",
    "TOUCH_THRESHOLD",
    "Segment",
    "SimBus",
    "SimRecord",
    "Simulation",
    "Terrain",
    "TerrainKind",
    "body_extent",
    "build_mjcf",
    "command_segments",
    "fit_circle",
    "format_segment_line",
    "format_summary",
    "model_foot_points",
    "run_segments",
    "stand_up",
    "step_lockstep",
    "summarize",
]
