"""Which model points a viewpoint sees: from a depth image, or from a scene cloud as a z-buffer.

`visible_in_depth` is exact for a rendered or sensed depth image with known intrinsics (Drake's
camera convention: z forward, x right, y down, pixel centres at integer (u, v)). `visible_from`
needs only a cloud: the scene points and the model's front-facing points are splatted into a
z-buffer of square pixels of `pixel_m` at the model's distance, seen from the viewpoint, and a
model point is visible when nothing lies more than `tolerance_m` in front of it in its pixel.
Points facing away from the viewpoint are never visible. `seen_through` uses the same z-buffers:
the model points in front of the rest of the model whose pixel's scene points all lie more than
`tolerance_m` behind them (the sensor saw through the part: it is not there).
"""

from __future__ import annotations

import numba
import numpy as np


def visible_in_depth(p_CM: np.ndarray, n_CM: np.ndarray, depth_m: np.ndarray, K: np.ndarray,
                     tolerance_m: float) -> np.ndarray:
    """Mask of the model points a depth image sees.

    Args:
        p_CM, n_CM: (M, 3) model points and unit normals in the camera frame C, metres.
        depth_m: (H, W) depth along z, metres; 0 or non-finite = no data.
        K: (3, 3) intrinsics.
        tolerance_m: how far a point may be from the measured depth.

    Returns:
        (M,) bool: facing the camera, inside the image, and within tolerance_m of the depth there.
    """
    height, width = depth_m.shape
    z = p_CM[:, 2]
    front = np.einsum("ij,ij->i", n_CM, -p_CM) > 0
    ahead = z > 1e-6
    z_safe = np.where(ahead, z, 1.0)
    u = np.rint(K[0, 0] * p_CM[:, 0] / z_safe + K[0, 2]).astype(np.int64)
    v = np.rint(K[1, 1] * p_CM[:, 1] / z_safe + K[1, 2]).astype(np.int64)
    inside = ahead & (u >= 0) & (u < width) & (v >= 0) & (v < height)
    measured = np.zeros(len(z))
    measured[inside] = depth_m[v[inside], u[inside]]
    return front & inside & np.isfinite(measured) & (measured > 0) & (np.abs(measured - z) <= tolerance_m)


def visible_from(p_CM: np.ndarray, n_CM: np.ndarray, p_CQ: np.ndarray, p_CV: np.ndarray, pixel_m: float,
                 tolerance_m: float, occluder_m: float | None = None) -> np.ndarray:
    """Mask of the model points the viewpoint sees, with the scene cloud as occluder.

    Args:
        p_CM, n_CM: (M, 3) model points and unit normals, in the cloud frame C.
        p_CQ: (N, 3) scene points in C.
        p_CV: (3,) the viewpoint in C.
        pixel_m: z-buffer pixel size at the model's distance; about twice the point spacing, so
            that surfaces have no holes.
        tolerance_m: depth tolerance.
        occluder_m: a scene point hides a model point only when it lies more than this in front
            of it (default tolerance_m); larger: only what is clearly not the part's own surface
            moved a little occludes (the view the nominal pose would give, whatever the part did).

    Returns:
        (M,) bool.
    """
    return visible_in(depth_buffers(p_CM, n_CM, p_CQ, p_CV, pixel_m), tolerance_m, occluder_m)


def seen_through(p_CM: np.ndarray, n_CM: np.ndarray, p_CQ: np.ndarray, p_CV: np.ndarray, pixel_m: float,
                 tolerance_m: float, behind_m: float | None = None, spread_m: float = 0.0) -> np.ndarray:
    """Mask of the model points the sensor saw through: in front of the rest of the model (within
    tolerance_m), and the scene's nearest point in their pixel lies more than behind_m (default
    tolerance_m) behind them.

    A part at that pose would have hidden what the sensor measured there, so it is not there (the
    free-space test of hypothesis verification). With spread_m > 0 the scene's nearest point is
    taken over the pixels within spread_m sideways (a minimum filter): a point is seen through
    only if no surface within spread_m of it could have been what the sensor saw, so that a pose
    moved by up to spread_m, whose edges uncover slivers of what lies behind, is not ruled out by
    them. Other arguments as `visible_from`.
    """
    buffers = _zbuffers(p_CM, n_CM, p_CQ, p_CV, pixel_m, int(np.ceil(spread_m / pixel_m)))
    return through_in(buffers, tolerance_m, behind_m)


def depth_buffers(p_CM: np.ndarray, n_CM: np.ndarray, p_CQ: np.ndarray, p_CV: np.ndarray, pixel_m: float) -> tuple:
    """The z-buffers of the model points at one pose (arguments as `visible_from`), for a caller that
    asks `visible_in` and `through_in` of them (one splat for both): (front, z_m, z_model,
    z_scene), (M,) each, as `_zbuffers`."""
    return _zbuffers(p_CM, n_CM, p_CQ, p_CV, pixel_m)


def visible_in(buffers: tuple, tolerance_m: float, occluder_m: float | None = None) -> np.ndarray:
    """`visible_from` of the z-buffers `depth_buffers` gave: (M,) bool."""
    front, z_m, z_model, z_scene = buffers
    occluder_m = tolerance_m if occluder_m is None else occluder_m
    return front & (z_m <= z_model + tolerance_m) & (z_m <= z_scene + occluder_m)


def through_in(buffers: tuple, tolerance_m: float, behind_m: float | None = None) -> np.ndarray:
    """`seen_through` (no spread) of the z-buffers `depth_buffers` gave: (M,) bool."""
    front, z_m, z_model, z_scene = buffers
    behind_m = tolerance_m if behind_m is None else behind_m
    return front & (z_m <= z_model + tolerance_m) & np.isfinite(z_scene) & (z_scene > z_m + behind_m)


def _zbuffers(p_CM: np.ndarray, n_CM: np.ndarray, p_CQ: np.ndarray, p_CV: np.ndarray, pixel_m: float,
              spread_px: int = 0):
    """The front-facing model points (M,) bool, their depths z_m (M,), and in their pixels the nearest
    front-facing model depth and the nearest scene depth (M,) (inf: none; with spread_px > 0 the
    nearest within that many pixels), seen from p_CV."""
    front = np.einsum("ij,ij->i", n_CM, p_CV - p_CM) > 0
    none = np.full(len(p_CM), np.inf)
    if not front.any():
        return front, none, none, none
    project = _projector(p_CM, p_CV, pixel_m)
    u_m, v_m, z_m = project(p_CM)
    front &= np.isfinite(z_m)
    if not front.any():
        return front, z_m, none, none
    half = int(max(np.abs(u_m[front]).max(), np.abs(v_m[front]).max())) + 2
    u_q, v_q, z_q = project(p_CQ)
    occluders = np.isfinite(z_q) & (np.abs(u_q) < half) & (np.abs(v_q) < half)
    size = 2 * half
    scene = np.full(size * size, np.inf)
    model = np.full(size * size, np.inf)
    pixel_M = np.where(front, (v_m + half) * size + u_m + half, 0)
    _splat_min(scene, (v_q[occluders] + half) * size + u_q[occluders] + half, z_q[occluders])
    _splat_min(model, pixel_M[front], z_m[front])
    if spread_px > 0:
        from scipy.ndimage import minimum_filter

        y, x = np.mgrid[-spread_px:spread_px + 1, -spread_px:spread_px + 1]
        scene = minimum_filter(scene.reshape(size, size), footprint=x**2 + y**2 <= spread_px**2, mode="nearest").ravel()
    return front, z_m, model[pixel_M], scene[pixel_M]


@numba.njit(cache=True, nogil=True)
def _splat_min(buffer, index, value):
    """buffer[index[i]] = min(buffer[index[i]], value[i]) for every i (np.minimum.at, compiled)."""
    for i in range(len(index)):
        if value[i] < buffer[index[i]]:
            buffer[index[i]] = value[i]


def silhouette_edges(p_CM: np.ndarray, n_CM: np.ndarray, p_CQ: np.ndarray, p_CV: np.ndarray, pixel_m: float,
                     tolerance_m: float, jump_m: float, continuous_m: float | None = None) -> tuple[int, int]:
    """The model's silhouette at a pose against the scene's depth edges: (supported, contradicted).

    The model's front-facing points and the scene are splatted into z-buffers of square pixels of
    pixel_m (as `visible_from`). A silhouette pixel is a model pixel with a 4-neighbour outside
    the model; it is tested when the scene there is not more than tolerance_m in front of the
    model (not hidden by an occluder). Beyond it, the scene's nearest depth in the outside pixels
    one and two steps away (outward along each free 4-neighbour direction): a part really there
    ends at a depth edge, so that depth is more than jump_m behind the model's edge, or there is
    no data (a shadow, or nothing in the crop): supported; the scan's surface going on within
    continuous_m (default tolerance_m: the noise) of the model's edge depth is a silhouette drawn
    on a continuous surface: contradicted; a step between the two, or a scene point in front
    beyond it (another object's edge), says nothing.

    Args:
        p_CM, n_CM: (M, 3) model points and unit normals in C; p_CQ (N, 3) the scene; p_CV (3,) the viewpoint.
        pixel_m: z-buffer pixel size at the model's distance.
        tolerance_m: depth tolerance of the occlusion test.
        jump_m: the smallest depth step that is an edge.
        continuous_m: the largest depth step that is no edge (default tolerance_m).

    Returns:
        (supported, contradicted) silhouette pixel counts.
    """
    continuous_m = tolerance_m if continuous_m is None else continuous_m
    front = np.einsum("ij,ij->i", n_CM, p_CV - p_CM) > 0
    if not front.any() or not len(p_CQ):
        return 0, 0
    project = _projector(p_CM, p_CV, pixel_m)
    u_m, v_m, z_m = project(p_CM[front])
    ok = np.isfinite(z_m)
    u_m, v_m, z_m = u_m[ok], v_m[ok], z_m[ok]
    if not len(z_m):
        return 0, 0
    half = int(max(np.abs(u_m).max(), np.abs(v_m).max())) + 4
    size = 2 * half
    u_q, v_q, z_q = project(p_CQ)
    inside = np.isfinite(z_q) & (np.abs(u_q) < half) & (np.abs(v_q) < half)
    scene = np.full((size, size), np.inf)
    model = np.full((size, size), np.inf)
    np.minimum.at(scene, (v_q[inside] + half, u_q[inside] + half), z_q[inside])
    np.minimum.at(model, (v_m + half, u_m + half), z_m)
    mask = np.isfinite(model)
    tested = mask & ~(scene < model - tolerance_m)
    best = np.full((size, size), -1)  # per silhouette pixel: 1 supported, 0 contradicted, -1 neither
    for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        out1 = ~np.roll(mask, (-dv, -du), axis=(0, 1))
        out2 = ~np.roll(mask, (-2 * dv, -2 * du), axis=(0, 1))
        edge = tested & out1
        if not edge.any():
            continue
        beyond = np.minimum(np.roll(scene, (-dv, -du), axis=(0, 1)),
                            np.where(out2, np.roll(scene, (-2 * dv, -2 * du), axis=(0, 1)), np.inf))
        with np.errstate(invalid="ignore"):  # inf - inf outside the model: not an edge anyway
            jump = beyond - model
        good = edge & (jump > jump_m)
        bad = edge & (np.abs(jump) <= continuous_m)
        best = np.where(good, 1, np.where(bad & (best < 1), 0, best))
    supported = int((best == 1).sum())
    contradicted = int((best == 0).sum())
    return supported, contradicted


def _projector(p_CM: np.ndarray, p_CV: np.ndarray, pixel_m: float):
    """The pinhole projection `_zbuffers` uses: a function of (K, 3) points -> pixel columns, rows
    (K,) int and depths (K,) (inf behind the viewpoint), the axis through the model's centroid."""
    axis = p_CM.mean(axis=0) - p_CV
    distance = np.linalg.norm(axis)
    z_axis = axis / distance
    helper = np.array([1.0, 0.0, 0.0]) if abs(z_axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x_axis = np.cross(helper, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    R_VC = np.stack([x_axis, np.cross(z_axis, x_axis), z_axis])
    focal = distance / pixel_m

    def project(p: np.ndarray):
        q = (p - p_CV) @ R_VC.T
        ahead = q[:, 2] > 1e-6
        z = np.where(ahead, q[:, 2], np.inf)
        zs = np.where(ahead, q[:, 2], 1.0)
        return np.floor(focal * q[:, 0] / zs).astype(np.int64), np.floor(focal * q[:, 1] / zs).astype(np.int64), z

    return project
