"""The pinhole intrinsics of a RealSense preset (`scenario.sensor.PRESETS`, thesis table 2.1)."""

from __future__ import annotations

import math
import numpy as np


def intrinsics(width: int, height: int, hfov_deg: float, vfov_deg: float) -> np.ndarray:
    """The 3x3 pinhole matrix K whose fields of view are hfov and vfov, principal point centred.

    fx = (width / 2) / tan(hfov / 2), fy = (height / 2) / tan(vfov / 2), in pixels.
    """
    fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
    fy = 0.5 * height / math.tan(math.radians(vfov_deg) / 2)
    return np.array([[fx, 0.0, (width - 1) / 2], [0.0, fy, (height - 1) / 2], [0.0, 0.0, 1.0]])
