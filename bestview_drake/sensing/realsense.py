"""Intel RealSense D400 presets (thesis table 2.1) and the pinhole intrinsics they imply."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RealSensePreset:
    """The depth stream of one RealSense model, from table 2.1 of the thesis.

    Fields:
        width, height: depth image size in pixels.
        hfov_deg, vfov_deg: horizontal and vertical field of view in degrees.
        baseline_m: distance between the two IR imagers' optical centres (B), metres.
        depth_min_m, depth_max_m: measurement range, metres.
        housing_model: the SDFormat file in models/ of the camera housing.
    """

    width: int
    height: int
    hfov_deg: float
    vfov_deg: float
    baseline_m: float
    depth_min_m: float
    depth_max_m: float
    housing_model: str


PRESETS: dict[str, RealSensePreset] = {
    "D415": RealSensePreset(1280, 720, 69.4, 42.5, 0.055, 0.3, 10.0, "realsense_d415.sdf"),
    "D435": RealSensePreset(1280, 720, 91.2, 65.5, 0.050, 0.2, 10.0, "realsense_d435.sdf"),
}


def intrinsics(width: int, height: int, hfov_deg: float, vfov_deg: float) -> np.ndarray:
    """The 3x3 pinhole matrix K whose fields of view are hfov and vfov, principal point centred.

    fx = (width / 2) / tan(hfov / 2), fy = (height / 2) / tan(vfov / 2), in pixels.
    """
    fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2)
    fy = 0.5 * height / math.tan(math.radians(vfov_deg) / 2)
    return np.array([[fx, 0.0, (width - 1) / 2], [0.0, fy, (height - 1) / 2], [0.0, 0.0, 1.0]])
