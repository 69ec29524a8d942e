"""The thesis's view model on a scenario: hidden point removal on the uniformly sampled cell.

`hpr_scan` is what `bestview sense --view-model hpr` scans: the scene and the part sampled every
2 mm (a point-cloud scene, a reconstruction, is used as its points), then the points the sensor
at X_WS keeps by `sensing.hpr.hpr_view` (the frustum and depth range of the scenario's camera,
hidden point removal with radius parameter 200).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.io.meshes import load_mesh
from bestview_drake.io.pointclouds import is_point_cloud_file, load_cloud
from bestview_drake.scenario import Scenario, pose
from bestview_drake.sensing.hpr import hpr_view, sample_surface_uniform
from bestview_drake.station.builder import camera_model

#: The sampling distance of the cell's meshes, metres (the thesis's uniform sampling, section 6.3).
SAMPLE_SPACING_M = 0.002
#: Katz, Tal and Basri's radius parameter (the spherical flip's radius, relative).
HPR_RADIUS = 200.0


def hpr_scan(scenario: Scenario, X_WS: RigidTransform) -> np.ndarray:
    """(N, 3) the points of the sampled scene and part (world frame, metres) that hidden point
    removal keeps for the sensor at X_WS."""
    source = Path(scenario.source)
    clouds = []
    for name, config, X in (("scene", scenario.scene, scenario.scene.X_WA),
                            ("part", scenario.part, scenario.part.X_WP)):
        if is_point_cloud_file(config.file):
            p_AQ, _ = load_cloud(Path(config.file), units=config.units, field=f"{name}.file", source=source)
        else:
            mesh = load_mesh(Path(config.file), units=config.units, field=f"{name}.file", source=source)
            p_AQ, _ = sample_surface_uniform(mesh, SAMPLE_SPACING_M, scenario.seed)
        clouds.append(pose(X).multiply(p_AQ.T).T)
    p_WQ = np.vstack(clouds)
    camera = camera_model(scenario)
    visible = hpr_view(p_WQ, X_WS, camera.K, camera.width, camera.height, HPR_RADIUS, camera.depth_min_m,
                       camera.depth_max_m)
    return p_WQ[visible]
