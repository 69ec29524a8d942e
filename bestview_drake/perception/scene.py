"""The scene cloud prepared for matching: cropped, voxelized, with normals, sampled for the pairs.

Normals are estimated with Open3D (PCA of the neighbours within `normal_radius_rel` x d) and turned
towards the viewpoint, the sensor's position: a depth sensor sees only surfaces that face it. Given
normals are kept (normalized). Points with a non-finite coordinate or normal are dropped, as depth
images and Drake's `DepthImageToPointCloud` give NaN for pixels without data.

The optional region of interest (`Roi`) is for the offline planner: in simulation the nominal pose
of the part is known, so the scene can be cut to a sphere around the nominal part centre of radius
`roi_radius_rel` x d before matching. It makes matching faster and keeps the rest of the cell from
voting; a general scan (`bestview match`) is matched without it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from bestview_drake.errors import PointCloudError
from bestview_drake.perception.config import MatcherConfig
from bestview_drake.perception.sampling import thin_by_normals

#: Fewer scene points than this cannot hold a match: the result is an empty match, score 0.
MIN_SCENE_POINTS = 10


@dataclass(frozen=True)
class Roi:
    """A sphere that crops the scene: centre p_CO (3,) in the cloud frame C and radius, metres."""

    p_CO: np.ndarray
    radius_m: float


@dataclass(frozen=True)
class SceneCloud:
    """A scene ready for matching, in the cloud frame C.

    Fields:
        p_CQ, n_CQ: (N, 3) points (voxelized at `scene_voxel_rel` x d) and unit normals facing
            the viewpoint: ICP and the score use them.
        p_CS, n_CS: (S, 3) the same sampled at `sampling_rel` x d (normal-aware): the pairs.
        p_CV: (3,) the viewpoint.
        tree_Q: KD-tree of p_CQ, built once for the refinement and the scores.
    """

    p_CQ: np.ndarray
    n_CQ: np.ndarray
    p_CS: np.ndarray
    n_CS: np.ndarray
    p_CV: np.ndarray
    tree_Q: cKDTree = field(repr=False, compare=False)

    @property
    def empty(self) -> bool:
        """Whether too few points are left to match."""
        return len(self.p_CS) < MIN_SCENE_POINTS


def check_cloud(p_CQ: np.ndarray, n_CQ: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Checks the shapes of a cloud and drops the rows with a non-finite point or normal.

    Args:
        p_CQ: (N, 3) points; N may be 0.
        n_CQ: (N, 3) normals or None.

    Returns:
        The finite rows as float64 arrays, normals normalized (rows of zero length dropped).

    Raises:
        PointCloudError: a wrong shape.
    """
    p = np.asarray(p_CQ, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise PointCloudError(f"scene cloud: expected points of shape (N, 3), got {p.shape}")
    keep = np.all(np.isfinite(p), axis=1)
    if n_CQ is None:
        return p[keep], None
    n = np.asarray(n_CQ, dtype=float)
    if n.shape != p.shape:
        raise PointCloudError(f"scene cloud: expected normals of shape {p.shape}, got {n.shape}")
    length = np.linalg.norm(n, axis=1)
    keep &= np.isfinite(length) & (length > 1e-9)
    return p[keep], n[keep] / length[keep, None]


def prepare_scene(p_CQ: np.ndarray, n_CQ: np.ndarray | None, p_CV: np.ndarray, diameter_m: float,
                  config: MatcherConfig, roi: Roi | None = None) -> SceneCloud:
    """Crops, voxelizes and samples a scene cloud and estimates its normals.

    Args:
        p_CQ: (N, 3) scene points in the cloud frame C, metres; NaN rows are dropped.
        n_CQ: (N, 3) normals, or None to estimate them.
        p_CV: (3,) the viewpoint (sensor position) in C; normals are turned towards it.
        diameter_m: the model diameter d.
        config: the matcher settings.
        roi: optional crop (see the module docstring).

    Returns:
        The prepared scene; `empty` when fewer than MIN_SCENE_POINTS points remain.
    """
    p_CV = np.asarray(p_CV, dtype=float).reshape(3)
    if roi is not None:  # crop first: one pass over the whole scan instead of a copy of it
        _check_shapes(p_CQ, n_CQ)
        inside = _in_sphere(np.asarray(p_CQ, dtype=float), np.asarray(roi.p_CO, dtype=float).reshape(3),
                            float(roi.radius_m))
        p_CQ, n_CQ = np.asarray(p_CQ)[inside], None if n_CQ is None else np.asarray(n_CQ)[inside]
    p, n = check_cloud(p_CQ, n_CQ)
    if len(p) < MIN_SCENE_POINTS:
        return _empty(p_CV)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    if n is not None:
        cloud.normals = o3d.utility.Vector3dVector(n)
    cloud = cloud.voxel_down_sample(config.scene_voxel_rel * diameter_m)
    if len(cloud.points) < MIN_SCENE_POINTS:
        return _empty(p_CV)
    if n is None:
        cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(config.normal_radius_rel * diameter_m, 30))
        cloud.orient_normals_towards_camera_location(p_CV)
    p_fine, n_fine = check_cloud(np.asarray(cloud.points), np.asarray(cloud.normals))
    p_sampled, n_sampled = thin_by_normals(p_fine, n_fine, config.sampling_rel * diameter_m)
    return SceneCloud(p_fine, n_fine, p_sampled, n_sampled, p_CV, cKDTree(p_fine))


def _empty(p_CV: np.ndarray) -> SceneCloud:
    none = np.zeros((0, 3))
    return SceneCloud(none, none, none, none, p_CV, cKDTree(none))


def _check_shapes(p_CQ: np.ndarray, n_CQ: np.ndarray | None) -> None:
    shape = np.shape(p_CQ)
    if len(shape) != 2 or shape[1] != 3:
        raise PointCloudError(f"scene cloud: expected points of shape (N, 3), got {shape}")
    if n_CQ is not None and np.shape(n_CQ) != shape:
        raise PointCloudError(f"scene cloud: expected normals of shape {shape}, got {np.shape(n_CQ)}")


@numba.njit(cache=True)
def _in_sphere(p, p_CO, radius_m):
    """Mask (N,) of the points p (N, 3) within radius_m of p_CO (3,); False for a NaN point."""
    inside = np.zeros(len(p), np.bool_)
    for i in range(len(p)):
        gap = (p[i, 0] - p_CO[0]) ** 2 + (p[i, 1] - p_CO[1]) ** 2 + (p[i, 2] - p_CO[2]) ** 2
        inside[i] = gap <= radius_m * radius_m
    return inside
