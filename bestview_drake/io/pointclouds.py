"""Point cloud files: `save_ply` (atomic) and `load_ply`, points in metres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d

from bestview_drake.errors import PointCloudError
from bestview_drake.io.atomic import atomic_path


def save_ply(path: str | Path, p_Q: np.ndarray, n_Q: np.ndarray | None = None) -> Path:
    """Writes points p_Q (N, 3) and optional normals n_Q (N, 3) to a binary PLY, atomically.

    The file is written beside its destination and renamed into place, so a crash never leaves
    a half-written PLY. Raises PointCloudError for a malformed array.
    """
    path = Path(path)
    p_Q = np.asarray(p_Q, dtype=float)
    if p_Q.ndim != 2 or p_Q.shape[1] != 3:
        raise PointCloudError(f"{path}: expected points of shape (N, 3), got {p_Q.shape}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_Q))
    if n_Q is not None:
        cloud.normals = o3d.utility.Vector3dVector(np.asarray(n_Q, dtype=float))
    with atomic_path(path, ".ply") as tmp:
        if not o3d.io.write_point_cloud(str(tmp), cloud, write_ascii=False):
            raise PointCloudError(f"{path}: open3d could not write the point cloud")
    return path


def load_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Reads a PLY point cloud: (p_Q (N, 3), n_Q (N, 3) or None). Empty or missing -> PointCloudError."""
    path = Path(path)
    if not path.is_file():
        raise PointCloudError(f"{path}: point cloud file not found")
    cloud = o3d.io.read_point_cloud(str(path))
    points = np.asarray(cloud.points)
    if len(points) == 0:
        raise PointCloudError(f"{path}: the point cloud is empty or not a PLY/PCD/XYZ file")
    return points, (np.asarray(cloud.normals) if cloud.has_normals() else None)
