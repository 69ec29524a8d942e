"""The thesis's view model: a uniformly sampled CAD surface cut by hidden point removal (sec. 4.4).

The thesis simulates what the sensor sees by sampling the scene's CAD model uniformly (section 6.3:
the vertices of an STL file are far denser on curved patches than on flat ones, so they are not a
sensor-like cloud) and deleting the points that are hidden from the viewpoint with the Hidden Point
Removal operator of Katz, Tal and Basri (2007). Section 4.4 notes that HPR ignores the sensor's
field of view; `hpr_view` adds the frustum and the depth range.
"""

import numpy as np
import trimesh
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError, MeshError, PointCloudError

# More points than this means the spacing or the mesh units are wrong.
MAX_SAMPLES = 10_000_000

# Table 6.1 of the thesis: the HPR sphere radius, metres.
THESIS_HPR_RADIUS_M = 200.0


def sample_surface_uniform(mesh: trimesh.Trimesh, spacing_m: float,
                           seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Samples the surface uniformly by area, about one point per spacing_m^2.

    Args:
        mesh: the surface, metres.
        spacing_m: mean point spacing, metres; count = ceil(area / spacing_m^2).
        seed: seed of the sampling.

    Returns:
        p_Q: (N, 3) points, in the mesh frame, metres.
        n_Q: (N, 3) unit normals of the faces the points lie on.
    """
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"sample_surface_uniform: expected a trimesh.Trimesh with faces, got "
                        f"{type(mesh).__name__} with {len(getattr(mesh, 'faces', []))} faces")
    if not (np.isfinite(spacing_m) and spacing_m > 0):
        raise BestviewError(f"spacing_m: expected a positive length in metres, got {spacing_m}")
    count = int(np.ceil(mesh.area / spacing_m**2))
    if count == 0:
        raise MeshError("sample_surface_uniform: the mesh has zero surface area")
    if count > MAX_SAMPLES:
        raise MeshError(
            f"sample_surface_uniform: area {mesh.area:.4g} m^2 at spacing {spacing_m} m gives "
            f"{count} points (more than {MAX_SAMPLES}); is the mesh in millimetres?")
    p_Q, face_index = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(p_Q, dtype=float), np.asarray(mesh.face_normals[face_index], dtype=float)


def _as_points(p: np.ndarray, where: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise PointCloudError(f"{where}: expected a non-empty (N, 3) point array, got {p.shape}")
    return p


def hidden_point_removal(p_WQ: np.ndarray, p_WC: np.ndarray, radius_m: float) -> np.ndarray:
    """Indices of the points visible from p_WC (Katz, Tal, Basri, "Direct visibility of point
    sets", SIGGRAPH 2007), with open3d's `PointCloud.hidden_point_removal`.

    Each point is flipped about a sphere of radius radius_m centred at the camera; the points whose
    image lies on the convex hull of the flipped set and the camera are visible. A larger radius
    gives fewer false negatives and more false positives (thesis figure 4.5); the thesis used
    200 m (table 6.1, `THESIS_HPR_RADIUS_M`). It should exceed the distance to every point.

    Args:
        p_WQ: (N, 3) points, metres, in any frame W.
        p_WC: (3,) camera position in W, metres.
        radius_m: sphere radius, metres.

    Returns:
        (M,) sorted int64 indices into p_WQ.
    """
    import open3d as o3d

    p_WQ = _as_points(p_WQ, "hidden_point_removal")
    p_WC = np.asarray(p_WC, dtype=float).reshape(-1)
    if p_WC.shape != (3,):
        raise BestviewError(f"hidden_point_removal: expected p_WC of shape (3,), got {p_WC.shape}")
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise BestviewError(f"radius_m: expected a positive radius in metres, got {radius_m}")
    if len(p_WQ) < 4:
        raise PointCloudError(
            f"hidden_point_removal: needs at least 4 points for a convex hull, got {len(p_WQ)}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_WQ))
    try:
        _, visible = cloud.hidden_point_removal(p_WC, radius_m)
    except RuntimeError as e:
        raise PointCloudError(f"hidden_point_removal: the convex hull failed ({e}); are the "
                              f"{len(p_WQ)} points degenerate?") from e
    return np.sort(np.asarray(visible, dtype=np.int64))


def in_view(p_WQ: np.ndarray, X_WC: RigidTransform, K: np.ndarray, width: int, height: int,
            depth_min_m: float, depth_max_m: float) -> np.ndarray:
    """Mask of the points inside the camera's frustum and depth range.

    Args:
        p_WQ: (N, 3) points in W, metres.
        X_WC: camera pose; C has z forward, x right, y down (Drake's camera frame).
        K: (3, 3) intrinsics; pixel centres lie at integer (u, v), as in Drake's CameraInfo.
        width, height: image size, pixels.
        depth_min_m, depth_max_m: depth range along C's z, metres.

    Returns:
        (N,) boolean mask.
    """
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise BestviewError(f"intrinsics K: expected a 3x3 matrix, got shape {K.shape}")
    if not (width > 0 and height > 0):
        raise BestviewError(f"image size: expected positive width and height, got {width}x{height}")
    if not 0 < depth_min_m < depth_max_m:
        raise BestviewError(f"depth range: expected 0 < depth_min_m < depth_max_m, got "
                            f"{depth_min_m} and {depth_max_m}")
    p_CQ = X_WC.inverse().multiply(_as_points(p_WQ, "in_view").T)  # (3, N)
    z = p_CQ[2]
    in_depth = (z >= depth_min_m) & (z <= depth_max_m)
    z_safe = np.where(in_depth, z, 1.0)
    u = K[0, 0] * p_CQ[0] / z_safe + K[0, 2]
    v = K[1, 1] * p_CQ[1] / z_safe + K[1, 2]
    return in_depth & (u >= -0.5) & (u < width - 0.5) & (v >= -0.5) & (v < height - 0.5)


def hpr_view(p_WQ: np.ndarray, X_WC: RigidTransform, K: np.ndarray, width: int, height: int,
             radius_m: float, depth_min_m: float, depth_max_m: float) -> np.ndarray:
    """Indices of the points a camera at X_WC sees: HPR, then the frustum and the depth range.

    Args:
        p_WQ: (N, 3) points in W, metres.
        X_WC: camera pose; C has z forward, x right, y down.
        K: (3, 3) intrinsics.
        width, height: image size, pixels.
        radius_m: HPR sphere radius, metres (see `hidden_point_removal`).
        depth_min_m, depth_max_m: depth range along C's z, metres.

    Returns:
        (M,) sorted int64 indices into p_WQ.
    """
    seen = in_view(p_WQ, X_WC, K, width, height, depth_min_m, depth_max_m)
    visible = hidden_point_removal(p_WQ, X_WC.translation(), radius_m)
    return visible[seen[visible]]
