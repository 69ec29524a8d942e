"""Scans merged into one cloud of the scene (thesis section 5.3, equation 5.5, figure 5.6).

Each scan's points p_SQ (sensor frame S) go to the robot base frame B by the pose the robot
reports for its end effector E and the sensor mounting:

    p_BQ = X_BE X_ES p_SQ                                                  (5.5)

Then, in this order: the scans are concatenated (optionally after ICP between them, for what the
poses and the calibration leave misaligned); the points are averaged per voxel of side
`voxel_size_m` (every occupied voxel becomes the mean of its points, figure 5.6); the points near
the part's nominal surface are cut (the scene is the assembly without the part); statistical
outliers are removed; normals are estimated by PCA over the nearest neighbours and turned
towards the sensors that saw the points (each point keeps the mean unit direction to the sensor
origins of its scans, averaged with it in the voxel).

Pure numpy/scipy, except the optional ICP (Open3D, imported where it is used). Deterministic.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from scipy.spatial import cKDTree

from bestview_drake.errors import ReconstructionError
from bestview_drake.geometry.normals import estimate_normals, orient_normals
from bestview_drake.scenario.reconstruction import IcpConfig, ReconstructionConfig

_log = logging.getLogger(__name__)

#: A scan whose median point lies farther than this from the sensor is not in metres (a D400
#: measures up to 10 m).
MAX_PLAUSIBLE_RANGE_M = 20.0


@dataclass(frozen=True)
class SensorScan:
    """One scan as the sensor gives it, with the pose the robot reports.

    Fields:
        name: the scan's name (its file name, for messages and the poses CSV).
        p_SQ: (N, 3) points in the sensor (depth optical) frame S, metres, finite.
        X_BE: the end effector E (panda_link8) in the robot base B, as the robot reports it
            (forward kinematics of the executed joints).
    """

    name: str
    p_SQ: np.ndarray
    X_BE: RigidTransform


@dataclass(frozen=True)
class IcpCorrection:
    """What ICP did to one scan: X_corr (4x4, applied in B on the left), how far it moved the scan's
    centroid (m), ICP's fitness and inlier RMSE (m), and whether it was kept."""

    name: str
    X_corr: np.ndarray
    shift_m: float
    fitness: float
    rmse_m: float
    applied: bool


@dataclass(frozen=True)
class MergedCloud:
    """The reconstructed scene.

    Fields:
        p_BQ: (N, 3) points in the robot base B, metres.
        n_BQ: (N, 3) unit normals, facing the sensors that saw the points.
        points_per_scan: points of each scan used (after the depth cut), in scan order.
        points_merged: points of all scans before the voxel averaging.
        part_points_cut: voxel points cut near the part's nominal surface.
        outliers_removed: voxel points removed as outliers.
        icp: the ICP corrections (empty when ICP is off).
    """

    p_BQ: np.ndarray
    n_BQ: np.ndarray
    points_per_scan: list[int]
    points_merged: int
    part_points_cut: int
    outliers_removed: int
    icp: list[IcpCorrection] = field(default_factory=list)


def check_scan(p_SQ: np.ndarray, name: str, hint: str = "") -> np.ndarray:
    """The scan's points as an (N, 3) float array; a clear error when it is empty, malformed or not in metres.

    Args:
        p_SQ: the points in the sensor frame.
        name: the scan's name for the message.
        hint: what the user can do about millimetres (e.g. "pass --scan-units mm").
    """
    p_SQ = np.asarray(p_SQ, dtype=float)
    if p_SQ.ndim != 2 or p_SQ.shape[1] != 3:
        raise ReconstructionError(f"scan {name}: expected points of shape (N, 3), got {p_SQ.shape}")
    p_SQ = p_SQ[np.all(np.isfinite(p_SQ), axis=1)]
    if len(p_SQ) == 0:
        raise ReconstructionError(
            f"scan {name}: no points; expected a depth scan of the scene (was the sensor within range "
            "and pointed at it?)"
        )
    median_range = float(np.median(np.linalg.norm(p_SQ, axis=1)))
    if median_range > MAX_PLAUSIBLE_RANGE_M:
        raise ReconstructionError(
            f"scan {name}: its points lie {median_range:.4g} units from the sensor on median, beyond any "
            f"D400's range ({MAX_PLAUSIBLE_RANGE_M:g} m): it looks like millimetres; expected metres"
            + (f" ({hint})" if hint else "")
        )
    return p_SQ


def scan_in_base(scan: SensorScan, X_ES: RigidTransform, max_depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Equation 5.5 for one scan: (p_BQ (N, 3), p_BS (3,), the sensor origin), points beyond max_depth_m dropped."""
    p_SQ = check_scan(scan.p_SQ, scan.name)
    keep = (p_SQ[:, 2] > 0.0) & (p_SQ[:, 2] <= max_depth_m)
    if not np.any(keep):
        raise ReconstructionError(f"scan {scan.name}: no points within max_depth_m = {max_depth_m} m of the sensor")
    X_BS = (scan.X_BE @ X_ES).GetAsMatrix4()
    p_BQ = p_SQ[keep] @ X_BS[:3, :3].T + X_BS[:3, 3]
    return p_BQ, X_BS[:3, 3].copy()


def voxel_average(p: np.ndarray, voxel_m: float, *attributes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Averages points (and per-point attributes) per voxel of side voxel_m (figure 5.6).

    Args:
        p: (N, 3) points, metres.
        voxel_m: the voxel side, metres.
        attributes: arrays of shape (N, ...) averaged with the points.

    Returns:
        (p_avg (M, 3), *attributes_avg): one row per occupied voxel, ordered by voxel index.
    """
    p = np.asarray(p, dtype=float)
    if len(p) == 0:
        return (p.reshape(0, 3), *(np.asarray(a)[:0] for a in attributes))
    index = np.floor(p / voxel_m).astype(np.int64)
    index -= index.min(axis=0)
    extent = index.max(axis=0) + 1
    key = (index[:, 0] * extent[1] + index[:, 1]) * extent[2] + index[:, 2]
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)

    def mean(values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        flat = values.reshape(len(values), -1)
        sums = np.stack([np.bincount(inverse, weights=flat[:, j], minlength=len(counts))
                         for j in range(flat.shape[1])], axis=1)
        return (sums / counts[:, None]).reshape((len(counts), *values.shape[1:]))

    return (mean(p), *(mean(a) for a in attributes))


def statistical_inliers(p: np.ndarray, neighbors: int, std_ratio: float) -> np.ndarray:
    """Statistical outlier removal (Rusu et al. 2008, as Open3D's): (N,) bool, True for inliers.

    A point is an outlier when its mean distance to its `neighbors` nearest neighbours exceeds the
    mean of those distances over the cloud by `std_ratio` standard deviations.
    """
    if len(p) <= neighbors:
        return np.ones(len(p), dtype=bool)
    distances, _ = cKDTree(p).query(p, k=neighbors + 1)
    mean_distance = distances[:, 1:].mean(axis=1)
    return mean_distance <= mean_distance.mean() + std_ratio * mean_distance.std()


def near_surface(p: np.ndarray, p_surface: np.ndarray, distance_m: float) -> np.ndarray:
    """(N,) bool: the points p (N, 3) within distance_m of any of the surface samples p_surface (M, 3)."""
    if len(p) == 0 or len(p_surface) == 0:
        return np.zeros(len(p), dtype=bool)
    distances, _ = cKDTree(p_surface).query(p, k=1, distance_upper_bound=distance_m)
    return np.isfinite(distances)


def icp_refine(clouds: list[np.ndarray], names: list[str], config: IcpConfig, voxel_m: float,
               neighbors: int) -> list[IcpCorrection]:
    """Aligns each cloud (in B) in turn to the union of those before it; changes `clouds` in place.

    Point-to-plane ICP (Open3D) with a Tukey loss (k = max_distance_m / 3: partners beyond it, where
    the scans do not overlap, stop pulling) on voxel-averaged copies; the target's normals by PCA. A correction
    whose fitness is below `config.min_fitness` is refused (logged), the scan kept as it is.
    """
    import open3d as o3d

    corrections = []
    sample = max(voxel_m, config.max_distance_m / 4)
    target_points = voxel_average(clouds[0], sample)[0]
    for i in range(1, len(clouds)):
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target_points))
        target.normals = o3d.utility.Vector3dVector(estimate_normals(target_points, neighbors))
        source_points = voxel_average(clouds[i], sample)[0]
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source_points))
        result = o3d.pipelines.registration.registration_icp(
            source, target, config.max_distance_m, np.eye(4),
            o3d.pipelines.registration.TransformationEstimationPointToPlane(
                o3d.pipelines.registration.TukeyLoss(k=config.max_distance_m / 3)),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=config.iterations),
        )
        X = np.asarray(result.transformation)
        centroid = source_points.mean(axis=0)
        shift = float(np.linalg.norm(X[:3, :3] @ centroid + X[:3, 3] - centroid))
        applied = result.fitness >= config.min_fitness
        if applied:
            clouds[i] = clouds[i] @ X[:3, :3].T + X[:3, 3]
            source_points = source_points @ X[:3, :3].T + X[:3, 3]
        else:
            _log.warning("ICP: scan %s fits the others too little (fitness %.2f < %.2f); left as it is",
                         names[i], result.fitness, config.min_fitness)
        _log.info("ICP: scan %s fitness %.2f, RMSE %.2f mm, centroid moved %.2f mm%s", names[i], result.fitness,
                  1000 * result.inlier_rmse, 1000 * shift, "" if applied else " (refused)")
        corrections.append(IcpCorrection(names[i], X, shift, float(result.fitness), float(result.inlier_rmse),
                                         bool(applied)))
        target_points = voxel_average(np.vstack([target_points, source_points]), sample)[0]
    return corrections


def merge_scans(scans: list[SensorScan], X_ES: RigidTransform, config: ReconstructionConfig,
                p_B_part: np.ndarray | None = None) -> MergedCloud:
    """The scene cloud of the scans (see the module docstring).

    Args:
        scans: the scans with the robot's reported poses.
        X_ES: the sensor in the end effector: the calibrated transform when there is one.
        config: voxel size, depth cut, outliers, normals, part margin, ICP.
        p_B_part: (M, 3) samples of the part's nominal surface in B (spacing well under
            `part_margin_m`); points within `part_margin_m` of them are cut. None: no cut.

    Raises:
        ReconstructionError: no scans, or a scan with no points (in range).
    """
    if not scans:
        raise ReconstructionError("no scans to merge: expected at least one")
    clouds, views = [], []
    for scan in scans:
        p_BQ, p_BS = scan_in_base(scan, X_ES, config.max_depth_m)
        clouds.append(p_BQ)
        views.append(p_BS)
    counts = [len(c) for c in clouds]
    corrections = []
    if config.icp.enabled and len(clouds) > 1:
        corrections = icp_refine(clouds, [s.name for s in scans], config.icp, config.voxel_size_m,
                                 config.normal_neighbors)
        for i, correction in enumerate(corrections, start=1):
            if correction.applied:
                views[i] = correction.X_corr[:3, :3] @ views[i] + correction.X_corr[:3, 3]
    p = np.vstack(clouds)
    u = np.vstack([p_BS - c for p_BS, c in zip(views, clouds)])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    p_avg, u_avg = voxel_average(p, config.voxel_size_m, u)
    cut = 0
    if p_B_part is not None:
        near = near_surface(p_avg, p_B_part, config.part_margin_m)
        cut = int(near.sum())
        p_avg, u_avg = p_avg[~near], u_avg[~near]
    if len(p_avg) < 3:
        raise ReconstructionError(f"the scans hold {len(p_avg)} points after the cuts; expected a scene")
    inliers = statistical_inliers(p_avg, config.outlier_neighbors, config.outlier_std_ratio)
    p_avg, u_avg = p_avg[inliers], u_avg[inliers]
    normals = orient_normals(estimate_normals(p_avg, config.normal_neighbors), u_avg)
    _log.info("merged %d scans: %d points -> %d voxels of %.1f mm (%d cut near the part, %d outliers)",
              len(scans), len(p), len(p_avg), 1000 * config.voxel_size_m, cut, int((~inliers).sum()))
    return MergedCloud(p_avg, normals, counts, len(p), cut, int((~inliers).sum()), corrections)
