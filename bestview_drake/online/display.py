"""Meshcat drawings of the inspection: the OctoMap's obstacles and the scans (no maths here)."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud

#: Clouds drawn with more points are thinned to this many (the page holds every point).
MAX_DRAWN_POINTS = 40000

OCCUPIED_COLOR = Rgba(0.55, 0.55, 0.55, 0.6)
OBSTACLE_COLOR = Rgba(0.9, 0.15, 0.1, 0.5)
SCAN_COLOR = Rgba(0.1, 0.6, 1.0, 1.0)


def show_obstacle_map(meshcat, obstacle_map) -> None:
    """The occupied voxel centres (grey points) and the obstacle boxes (red) under /inspection/octomap."""
    occupancy = obstacle_map.occupancy
    meshcat.Delete("/inspection/octomap")
    _points(meshcat, "/inspection/octomap/occupied", occupancy.voxel_centres(occupancy.occupied_voxels()),
            OCCUPIED_COLOR, occupancy.resolution_m / 2)
    for index, (lo, hi) in enumerate(zip(obstacle_map.lower_W, obstacle_map.upper_W)):
        path = f"/inspection/octomap/obstacles/box_{index}"
        meshcat.SetObject(path, Box(*(hi - lo)), OBSTACLE_COLOR)
        meshcat.SetTransform(path, RigidTransform((lo + hi) / 2))


def show_scan(meshcat, name: str, p_WQ: np.ndarray) -> None:
    """A scan's points under /inspection/scans/{name}."""
    _points(meshcat, f"/inspection/scans/{name}", p_WQ, SCAN_COLOR, 0.002)


def _points(meshcat, path: str, p_WQ: np.ndarray, color: Rgba, size: float) -> None:
    p_WQ = np.asarray(p_WQ, dtype=float).reshape(-1, 3)
    if len(p_WQ) > MAX_DRAWN_POINTS:
        p_WQ = p_WQ[:: int(np.ceil(len(p_WQ) / MAX_DRAWN_POINTS))]
    cloud = PointCloud(len(p_WQ))
    if len(p_WQ):
        cloud.mutable_xyzs()[:] = p_WQ.T
    meshcat.SetObject(path, cloud, point_size=size, rgba=color)
