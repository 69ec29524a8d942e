"""The OctoMap of the cell (thesis section 5.4), with octomap-python, the library the thesis used.

Each depth cloud is inserted with its sensor origin, so OctoMap marks the voxel of every point
occupied and clears the voxels along the ray from the origin to it (Hornung et al., "OctoMap: an
efficient probabilistic 3D mapping framework based on octrees", Autonomous Robots 2013). Before
insertion the cloud is cut as the thesis's parameters say: every k-th point (sampling number),
points up to the maximum sample depth along the optical axis. As in MoveIt, space that no ray has
reached counts as free: the map knows only what the sensor saw.

Voxels are addressed by integer indices i (3,): voxel i spans [i, i + 1) x resolution in the
world frame W, centre (i + 1/2) x resolution, the layout of OctoMap's keys. Pruned leaves (a
node whose eight children agree) are expanded into their voxels.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.io.atomic import atomic_path
from bestview_drake.scenario.inspection import OctomapConfig

_log = logging.getLogger(__name__)


def cut_cloud(p_WQ: np.ndarray, X_WS: RigidTransform, subsample: int, max_depth_m: float) -> np.ndarray:
    """The points an OctoMap update uses: every `subsample`-th finite point of p_WQ (N, 3) whose
    depth along the optical axis z_S of the sensor pose X_WS is at most max_depth_m (metres)."""
    p_WQ = np.asarray(p_WQ, dtype=float).reshape(-1, 3)
    p_WQ = p_WQ[np.all(np.isfinite(p_WQ), axis=1)][::max(int(subsample), 1)]
    z_W = X_WS.rotation().matrix()[:, 2]
    depth = (p_WQ - X_WS.translation()) @ z_W
    return np.ascontiguousarray(p_WQ[depth <= max_depth_m])


class OccupancyMap:
    """An OctoMap OcTree of the cell, built from depth clouds with their sensor poses.

    Args:
        config: the resolution (occupied voxel size), sampling number and maximum depth.
    """

    def __init__(self, config: OctomapConfig):
        import octomap  # octomap-python; only the online inspection needs it

        self._config = config
        self._tree = octomap.OcTree(float(config.resolution_m))
        self._seen_from: dict[tuple[int, int, int], np.ndarray] = {}
        self.clouds = 0
        self.points = 0

    @property
    def resolution_m(self) -> float:
        """The side of a voxel, metres."""
        return float(self._config.resolution_m)

    def insert(self, p_WQ: np.ndarray, X_WS: RigidTransform) -> int:
        """Inserts a cloud p_WQ (N, 3, world frame, metres) seen from the sensor pose X_WS.

        Returns:
            The number of points inserted (after the cut, `cut_cloud`).
        """
        points = cut_cloud(p_WQ, X_WS, self._config.subsample, self._config.max_depth_m)
        if len(points):
            origin = np.asarray(X_WS.translation(), dtype=np.float64)
            self._tree.insertPointCloud(points, origin, maxrange=-1.0, lazy_eval=False, discretize=True)
            for voxel in map(tuple, np.unique(np.floor(points / self.resolution_m).astype(np.int64), axis=0)):
                self._seen_from.setdefault(voxel, origin)
        self.clouds += 1
        self.points += len(points)
        _log.debug("octomap: cloud %d, %d points inserted", self.clouds, len(points))
        return len(points)

    def occupied_voxels(self) -> np.ndarray:
        """(N, 3) integer indices of the occupied voxels, pruned leaves expanded, sorted."""
        res = self.resolution_m
        blocks = []
        for leaf in self._tree.begin_leafs():
            if not self._tree.isNodeOccupied(leaf):
                continue
            size = leaf.getSize()
            centre = np.asarray(leaf.getCoordinate(), dtype=float)
            n = max(int(round(size / res)), 1)
            lower = np.round((centre - size / 2.0) / res).astype(np.int64)
            if n == 1:
                blocks.append(lower[None])
            else:
                steps = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
                blocks.append(lower + steps)
        if not blocks:
            return np.zeros((0, 3), dtype=np.int64)
        return np.unique(np.concatenate(blocks), axis=0)

    def first_seen_from(self, index: np.ndarray) -> np.ndarray:
        """(N, 3) the sensor origin of the first cloud with a point in each voxel (NaN if none), metres."""
        nan = np.full(3, np.nan)
        return np.array([self._seen_from.get(tuple(v), nan) for v in np.asarray(index).reshape(-1, 3)]).reshape(-1, 3)

    def observed(self, lower: np.ndarray, shape) -> np.ndarray:
        """Which voxels of the block lower + [0, shape) (integer indices) the map has observed,
        free or occupied: a bool array of that shape (unobserved space is unknown)."""
        res = self.resolution_m
        lower = np.asarray(lower, dtype=np.int64)
        upper = lower + np.asarray(shape, dtype=np.int64)
        grid = np.zeros(tuple(int(n) for n in shape), dtype=bool)
        for leaf in self._tree.begin_leafs():
            size = leaf.getSize()
            centre = np.asarray(leaf.getCoordinate(), dtype=float)
            lo = np.round((centre - size / 2.0) / res).astype(np.int64)
            a = np.maximum(lo, lower)
            b = np.minimum(lo + max(int(round(size / res)), 1), upper)
            if np.all(b > a):
                a, b = a - lower, b - lower
                grid[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = True
        return grid

    def voxel_centres(self, index: np.ndarray) -> np.ndarray:
        """The centres (N, 3), metres, of voxel indices (N, 3)."""
        return (np.asarray(index, dtype=float) + 0.5) * self.resolution_m

    def write(self, path: str | Path) -> Path:
        """Writes the tree as an OctoMap binary file (.bt, `octovis` reads it), atomically."""
        with atomic_path(path, ".bt") as tmp:
            self._tree.writeBinary(str(tmp).encode())
        return Path(path)


def fill_shadows(occupancy: OccupancyMap, index: np.ndarray, depth_m: float) -> np.ndarray:
    """The voxels index (N, 3) with the unknown space up to depth_m behind each of them.

    A depth sensor sees the faces of an obstacle that look at it; the inside and the back stay
    unknown to the map, and a planner that takes unknown space for free (as MoveIt does) may graze
    the unseen side. Each voxel is extended along the ray it was first seen on (from that cloud's
    sensor origin), away from the sensor, through unobserved voxels only: the column stops at the
    first voxel a ray has cleared. Voxels without a recorded ray are kept as they are.

    Returns:
        (M, 3) integer indices, M >= N, the input voxels included, sorted.
    """
    index = np.asarray(index, dtype=np.int64).reshape(-1, 3)
    res = occupancy.resolution_m
    steps = int(np.ceil(2.0 * depth_m / res))
    origins = occupancy.first_seen_from(index)
    has_ray = np.all(np.isfinite(origins), axis=1)
    if steps <= 0 or not has_ray.any():
        return np.unique(index, axis=0) if len(index) else index
    centres = occupancy.voxel_centres(index[has_ray])
    direction = centres - origins[has_ray]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    t = res / 2.0 * np.arange(1, steps + 1)
    samples = np.floor((centres[:, None, :] + t[None, :, None] * direction[:, None, :]) / res).astype(np.int64)
    lower = np.minimum(samples.reshape(-1, 3).min(axis=0), index.min(axis=0))
    upper = np.maximum(samples.reshape(-1, 3).max(axis=0), index.max(axis=0)) + 1
    observed = occupancy.observed(lower, upper - lower)
    local = samples - lower
    unknown = ~observed[local[..., 0], local[..., 1], local[..., 2]]
    own = np.all(samples == index[has_ray][:, None, :], axis=2)  # samples still in the seen voxel
    keep = np.cumprod(unknown | own, axis=1).astype(bool)
    return np.unique(np.concatenate([index, samples[keep]]), axis=0)
