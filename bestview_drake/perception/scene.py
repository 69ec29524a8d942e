"""The scene cloud prepared for matching: cropped, voxelized, with normals, sampled for the pairs.

The cloud is voxelized at `scene_voxel_rel` x d (`voxel_down`, the voxel means, as Open3D's
voxel_down_sample), then normals are estimated on the voxelized cloud (`estimate_normals`: PCA of
the nearest 30 neighbours within `normal_radius_rel` x d, as Open3D's hybrid search, compiled with
numba) and turned towards the viewpoint, the sensor's position: a depth sensor sees only surfaces
that face it. Given normals are kept (averaged per voxel, normalized). Points with a non-finite
coordinate or normal are dropped, as depth images and Drake's `DepthImageToPointCloud` give NaN
for pixels without data.

The scan's depth noise (`noise.DepthNoise`) is the sensor preset's (`depth_sigma_1m_m`) or is
measured on the raw points (after the crop, before the voxel averaging); the scene keeps it for the
inlier tolerances, and the normals' radius grows with it (`noise.normal_radius_m`).

The optional region of interest (`Roi`) is for the offline planner: in simulation the nominal pose
of the part is known, so the scene can be cut to a sphere around the nominal part centre of radius
`roi_radius_rel` x d before matching. It makes matching faster and keeps the rest of the cell from
voting; a general scan (`bestview match`) is matched without it, unless a nominal pose is given
(`matcher.match_near`, the inspection case: its crop is `nominal.near_roi`).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.errors import PointCloudError
from bestview_drake.perception.grid import (MAX_GRID_CELLS, PointGrid, cell_grid, column_runs, kernel_threads,
                                            point_grid)
from bestview_drake.perception.noise import DepthNoise, inlier_distance_m, measure_noise, normal_radius_m
from bestview_drake.perception.sampling import thin_by_normals
from bestview_drake.scenario.matching import MatcherConfig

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
        noise: the scan's depth noise (preset or measured; sigma 0 = none known).
        grid_Q: p_CQ and n_CQ binned in cells of the inlier tolerance at the scene's farthest point
            (`grid.point_grid`): the score's nearest-point lookups (`score.surface_matches`); None
            when the box of p_CQ would need more than `grid.MAX_GRID_CELLS` of them (a whole
            scan): tree_Q answers then.
    """

    p_CQ: np.ndarray
    n_CQ: np.ndarray
    p_CS: np.ndarray
    n_CS: np.ndarray
    p_CV: np.ndarray
    tree_Q: cKDTree = field(repr=False, compare=False)
    noise: DepthNoise = DepthNoise()
    grid_Q: PointGrid | None = field(default=None, repr=False, compare=False)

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
                  config: MatcherConfig, roi: Roi | None = None, noise: DepthNoise | None = None) -> SceneCloud:
    """Crops, voxelizes and samples a scene cloud and estimates its normals.

    Args:
        p_CQ: (N, 3) scene points in the cloud frame C, metres; NaN rows are dropped.
        n_CQ: (N, 3) normals, or None to estimate them.
        p_CV: (3,) the viewpoint (sensor position) in C; normals are turned towards it.
        diameter_m: the model diameter d.
        config: the matcher settings.
        roi: optional crop (see the module docstring).
        noise: the scan's depth noise; default: `scan_noise` of the (cropped) raw points.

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
    noise = noise or scan_noise(p, p_CV, config)
    voxel_m = config.scene_voxel_rel * diameter_m
    p, n = voxel_down(p, n, voxel_m)
    if len(p) < MIN_SCENE_POINTS:
        return _empty(p_CV)
    if n is None:
        range_m = float(np.median(np.linalg.norm(p - p_CV, axis=1)))
        spacing_m = max(voxel_m, noise.spacing_1m_m * range_m)
        radius_m = normal_radius_m(noise, range_m, spacing_m, config.normal_radius_rel * diameter_m,
                                   config.normal_tilt_deg)
        # As many neighbours as the disc holds at that spacing (at least the usual 30).
        n = estimate_normals(p, radius_m, p_CV, max(30, int(math.ceil(math.pi * (radius_m / spacing_m) ** 2))))
    p_fine, n_fine = check_cloud(p, n)
    p_sampled, n_sampled = thin_by_normals(p_fine, n_fine, config.sampling_rel * diameter_m)
    grid = None
    if len(p_fine):
        range_m = float(np.max(np.linalg.norm(p_fine - p_CV, axis=1)))
        edge_m = float(inlier_distance_m(range_m, noise, config.score_distance_rel * diameter_m, config.noise_sigmas))
        # A crop's box holds a few hundred thousand such cells; a whole scan's would need larger
        # cells, each with many points: the KD-tree serves it better.
        if np.prod(np.floor((p_fine.max(axis=0) - p_fine.min(axis=0)) / edge_m) + 1) <= MAX_GRID_CELLS:
            grid = point_grid(p_fine, n_fine, edge_m)
    return SceneCloud(p_fine, n_fine, p_sampled, n_sampled, p_CV, cKDTree(p_fine), noise, grid)


def scan_noise(p_CQ: np.ndarray, p_CV: np.ndarray, config: MatcherConfig) -> DepthNoise:
    """The noise of a scan: the preset (config.depth_sigma_1m_m > 0), else measured on its finite
    raw points p_CQ (N, 3) (`noise.measure_noise`, seeded by config.seed); none when the tolerances
    ignore the noise (noise_sigmas 0) and the normals do too (normal_tilt_deg 0)."""
    if config.noise_sigmas <= 0 and config.normal_tilt_deg <= 0:
        return DepthNoise()
    measured = measure_noise(p_CQ, p_CV, seed=config.seed)
    if config.depth_sigma_1m_m > 0:
        return DepthNoise(config.depth_sigma_1m_m, "preset", measured.spacing_1m_m)
    return measured


def voxel_down(p: np.ndarray, n: np.ndarray | None, voxel_m: float) -> tuple[np.ndarray, np.ndarray | None]:
    """The mean point (and summed normal) of each occupied voxel, like Open3D's voxel_down_sample.

    Args:
        p: (N, 3) finite points, metres, N >= 1; n: (N, 3) normals or None.
        voxel_m: voxel edge; the grid starts half a voxel below the smallest coordinates.

    Returns:
        (M, 3) points in voxel order and (M, 3) normals (not normalized) or None.
    """
    cell = np.floor((p - (p.min(axis=0) - 0.5 * voxel_m)) / voxel_m).astype(np.int64)
    extent = cell.max(axis=0) + 1
    _, voxel, count = np.unique((cell[:, 0] * extent[1] + cell[:, 1]) * extent[2] + cell[:, 2],
                                return_inverse=True, return_counts=True)
    mean = np.stack([np.bincount(voxel, p[:, k], len(count)) for k in range(3)], axis=1) / count[:, None]
    if n is None:
        return mean, None
    return mean, np.stack([np.bincount(voxel, n[:, k], len(count)) for k in range(3)], axis=1)


def estimate_normals(p: np.ndarray, radius_m: float, p_CV: np.ndarray, max_neighbours: int = 30) -> np.ndarray:
    """Normals by PCA of the neighbours, turned towards the viewpoint (as Open3D's hybrid search).

    Args:
        p: (N, 3) points, metres, N >= 1.
        radius_m: neighbourhood radius.
        p_CV: (3,) the viewpoint.
        max_neighbours: the nearest this many within the radius (the point itself included).

    Returns:
        (N, 3) unit normals with n . (p_CV - p) >= 0; (0, 0, 0) for a point with fewer than 3
        neighbours (dropped by `check_cloud`).
    """
    grid = cell_grid(p, radius_m)
    p_sorted, p_CV = p[grid.order], np.asarray(p_CV, dtype=float)
    sorted_normals = np.zeros((len(p), 3))
    # The kernel releases the GIL: ranges of points run in threads, each writing its own rows.
    workers = max(1, min(kernel_threads(), len(p) // 4096))
    edges = np.linspace(0, len(p), workers + 1).astype(np.int64)
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(lambda k: _normals_kernel(edges[k], edges[k + 1], p_sorted, grid.arrays(), radius_m, p_CV,
                                                max_neighbours, sorted_normals), range(workers)))
    normals = np.empty((len(p), 3))
    normals[grid.order] = sorted_normals
    return normals


@numba.njit(cache=True, nogil=True)
def _normals_kernel(lo, hi, p, grid, radius_m, p_CV, max_neighbours, normals):
    """The PCA normals of the points lo:hi of p (N, 3), sorted by the cells of `grid` (edge
    radius_m), written to normals (N, 3) (left as they are for fewer than 3 neighbours).

    The normal is the eigenvector of the smallest eigenvalue of the neighbours' covariance, from
    the closed-form eigenvalues of a symmetric 3 x 3 matrix (Smith, "Eigenvalues of a symmetric
    3 x 3 matrix", CACM 1961) and the largest cross product of two rows of (C - lambda I), the
    method of Open3D's FastEigen3x3.
    """
    runs = np.empty((9, 2), np.int64)
    gap = np.empty(len(p))
    index = np.empty(len(p), np.int64)
    r2 = radius_m * radius_m
    cell = grid[0]
    n_runs = 0
    for i in range(lo, hi):
        if i == lo or cell[i, 0] != cell[i - 1, 0] or cell[i, 1] != cell[i - 1, 1] or cell[i, 2] != cell[i - 1, 2]:
            n_runs = column_runs(grid, i, runs)  # the same for all the points of a cell
        found = 0
        for run in range(n_runs):
            for j in range(runs[run, 0], runs[run, 1]):
                dd = (p[j, 0] - p[i, 0]) ** 2 + (p[j, 1] - p[i, 1]) ** 2 + (p[j, 2] - p[i, 2]) ** 2
                if dd <= r2:
                    gap[found], index[found] = dd, j
                    found += 1
        if found < 3:
            continue
        if found > max_neighbours:
            index[:max_neighbours] = index[:found][np.argsort(gap[:found])[:max_neighbours]]
            found = max_neighbours
        m0 = m1 = m2 = 0.0
        for k in range(found):
            j = index[k]
            m0 += p[j, 0]
            m1 += p[j, 1]
            m2 += p[j, 2]
        m0, m1, m2 = m0 / found, m1 / found, m2 / found
        c00 = c01 = c02 = c11 = c12 = c22 = 0.0
        for k in range(found):
            j = index[k]
            d0, d1, d2 = p[j, 0] - m0, p[j, 1] - m1, p[j, 2] - m2
            c00 += d0 * d0
            c01 += d0 * d1
            c02 += d0 * d2
            c11 += d1 * d1
            c12 += d1 * d2
            c22 += d2 * d2
        scale = max(abs(c00), abs(c01), abs(c02), abs(c11), abs(c12), abs(c22))
        if scale <= 0.0:
            continue
        c00, c01, c02, c11, c12, c22 = c00 / scale, c01 / scale, c02 / scale, c11 / scale, c12 / scale, c22 / scale
        off = c01 * c01 + c02 * c02 + c12 * c12
        q = (c00 + c11 + c22) / 3.0
        if off <= 0.0:
            smallest = min(c00, c11, c22)
        else:
            spread = math.sqrt(((c00 - q) ** 2 + (c11 - q) ** 2 + (c22 - q) ** 2 + 2.0 * off) / 6.0)
            b00, b11, b22 = (c00 - q) / spread, (c11 - q) / spread, (c22 - q) / spread
            b01, b02, b12 = c01 / spread, c02 / spread, c12 / spread
            half_det = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
                              + b02 * (b01 * b12 - b11 * b02))
            phi = math.acos(min(max(half_det, -1.0), 1.0)) / 3.0
            smallest = q + 2.0 * spread * math.cos(phi + 2.0 * math.pi / 3.0)
        # Rows of C - smallest I; the normal is along the largest cross product of two of them.
        a00, a11, a22 = c00 - smallest, c11 - smallest, c22 - smallest
        best, n0, n1, n2 = -1.0, 0.0, 0.0, 0.0
        for u0, u1, u2, v0, v1, v2 in ((a00, c01, c02, c01, a11, c12), (a00, c01, c02, c02, c12, a22),
                                       (c01, a11, c12, c02, c12, a22)):
            x0, x1, x2 = u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0
            length = x0 * x0 + x1 * x1 + x2 * x2
            if length > best:
                best, n0, n1, n2 = length, x0, x1, x2
        if best <= 0.0:
            continue
        length = math.sqrt(best)
        if n0 * (p_CV[0] - p[i, 0]) + n1 * (p_CV[1] - p[i, 1]) + n2 * (p_CV[2] - p[i, 2]) < 0:
            length = -length
        normals[i, 0], normals[i, 1], normals[i, 2] = n0 / length, n1 / length, n2 / length


def _empty(p_CV: np.ndarray) -> SceneCloud:
    none = np.zeros((0, 3))
    return SceneCloud(none, none, none, none, p_CV, cKDTree(none), DepthNoise())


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
