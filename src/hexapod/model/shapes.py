"""The robot's shapes, shared by the MuJoCo model and the URDF: the body plate, the link radii, the foot's mass.

Units: mm in the body frame (x right, y forward, z up).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["BODY_TOP", "FOOT_MASS_SHARE", "LINK_RADII", "body_extent"]

BODY_TOP = 25.0
"""mm above the mount plane: the plate with the electronics on top."""

LINK_RADII = (12.0, 10.0, 8.0)
"""mm, the coxa, femur and tibia links as capsules (the tibia's stays inside the foot sphere)."""

FOOT_MASS_SHARE = 0.1
"""The share of the tibia's mass in its foot sphere."""


def body_extent(origins: ArrayLike, sit_z: float, foot_radius: float) -> tuple[float, float, float, float]:
    """The body plate: half width (x), half length (y), bottom z and top z, mm in the body frame.

    origins: (6, 2) mm the legs' mount points. Its bottom is where the feet
    reach the floor in the sit pose (`sit_z`, feet of `foot_radius`), so a
    sitting robot rests on its body with its feet just touching.
    """
    origins = np.abs(np.asarray(origins, dtype=float))
    half_x = float(origins[:, 0].max()) + 10.0
    half_y = float(origins[:, 1].max()) + 25.0
    bottom = min(sit_z - foot_radius - 1.0, -10.0)
    top = max(BODY_TOP, bottom + 20.0)
    return half_x, half_y, bottom, top
