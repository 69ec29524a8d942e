"""AprilTag detection and the tag's pose in the camera frame.

The tag is found and decoded with OpenCV's ArUco detector (`DICT_APRILTAG_36h11`). Its four
corners are then refined on the black square's edges (`refine_corners`): each edge is located
with subpixel precision along its normal at many points, a line is fitted to them, and the corners
are the lines' intersections, as the AprilTag detector does (Olson, "AprilTag: A robust and
flexible visual fiducial system", ICRA 2011). On rendered and on warped synthetic images this
is within a few hundredths of a pixel where cv2.aruco's own refinements are off by up to 0.5 to
1 px. Optional Gaussian pixel noise is added to the corners (the simulated detector error), and
the pose X_CT (tag frame T in the colour camera frame C) comes from them by `cv2.solvePnP` with
`SOLVEPNP_IPPE_SQUARE` (Collins and Bartoli, "Infinitesimal Plane-Based Pose Estimation", IJCV
2014).

Pixel coordinates are OpenCV's: x right, y down, the centre of the top-left pixel at (0, 0).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.calibration.target import aruco_dictionary, tag_corners
from bestview_drake.hardware.interfaces import CameraIntrinsics  # the camera's, shared with the hardware seam

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TagDetection:
    """One detected tag.

    Fields:
        corners_px: (4, 2) corners of the black square in the image (noise included), pixels,
            in the order top-left, top-right, bottom-right, bottom-left of the printed tag.
        X_CT: pose of the tag frame T in the camera frame C, from the corners.
        reprojection_rms_px: RMS distance between the corners and X_CT's projection of them.
    """

    corners_px: np.ndarray
    X_CT: RigidTransform
    reprojection_rms_px: float


def to_gray(image: np.ndarray) -> np.ndarray:
    """A (H, W) uint8 grey image of a (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA uint8 image."""
    import cv2

    image = np.asarray(image)
    if image.ndim == 2:
        return np.ascontiguousarray(image, dtype=np.uint8)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        return cv2.cvtColor(np.ascontiguousarray(image[:, :, :3], dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    raise ValueError(f"expected a grey, RGB or RGBA image, got shape {image.shape}")


def detect_corners(image: np.ndarray, tag_id: int) -> np.ndarray | None:
    """The (4, 2) corners of tag `tag_id` in the image, pixels, or None when it is not seen once.

    Args:
        image: (H, W) grey, (H, W, 3) RGB or (H, W, 4) RGBA, uint8.
        tag_id: the tag36h11 id to look for; other tags are ignored.
    """
    import cv2

    gray = to_gray(image)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
    detector = cv2.aruco.ArucoDetector(aruco_dictionary(), params)
    corners, ids, _ = detector.detectMarkers(gray)
    if ids is None:
        return None
    found = [c.reshape(4, 2) for c, i in zip(corners, ids.ravel()) if i == tag_id]
    if len(found) != 1:
        if found:
            _log.warning("tag %d seen %d times in one image: ambiguous, not used", tag_id, len(found))
        return None
    return refine_corners(gray, found[0].astype(float))


def refine_corners(gray: np.ndarray, corners_px: np.ndarray, samples: int = 40) -> np.ndarray:
    """The (4, 2) corners of a dark quadrilateral on a light ground, refined on its edges.

    Along each edge (corner k to k + 1), at `samples` points between 12 % and 88 % of its length,
    the intensity profile across the edge (bilinear, 0.25 px steps over +-w, w = 0.3 of a cell
    clipped to [1.5, 4] px) is cut at the middle of its darkest and lightest values; a line is
    fitted to the crossings (total least squares) and consecutive lines are intersected. An edge
    with fewer than 5 clean crossings, or a corner that moves more than 3 px, keeps the input.

    Args:
        gray: (H, W) grey image.
        corners_px: (4, 2) initial corners, pixels, in order around the quadrilateral.
    """
    from scipy.ndimage import map_coordinates

    g = np.asarray(gray, dtype=np.float64)
    c = np.asarray(corners_px, dtype=float)
    side_px = np.mean([np.linalg.norm(c[(k + 1) % 4] - c[k]) for k in range(4)])
    half_width = float(np.clip(0.3 * side_px / 8, 1.5, 4.0))
    offsets = np.arange(-half_width, half_width + 1e-9, 0.25)
    lines = []
    for k in range(4):
        a, b = c[k], c[(k + 1) % 4]
        length = np.linalg.norm(b - a)
        d = (b - a) / length
        n = np.array([-d[1], d[0]])
        t = np.linspace(0.12, 0.88, samples) * length
        points = a + t[:, None, None] * d + offsets[None, :, None] * n  # (samples, offsets, 2) x, y
        profiles = map_coordinates(g, [points[..., 1], points[..., 0]], order=1, mode="nearest")
        crossings = []
        for m, profile in enumerate(profiles):
            lo, hi = profile.min(), profile.max()
            if hi - lo < 20.0:
                continue
            above = profile > 0.5 * (lo + hi)
            steps = np.nonzero(above[1:] != above[:-1])[0]
            if len(steps) != 1:
                continue
            i = steps[0]
            f = (0.5 * (lo + hi) - profile[i]) / (profile[i + 1] - profile[i])
            crossings.append(a + t[m] * d + (offsets[i] + f * (offsets[i + 1] - offsets[i])) * n)
        if len(crossings) < 5:
            return c
        crossings = np.array(crossings)
        mean = crossings.mean(axis=0)
        direction = np.linalg.svd(crossings - mean)[2][0]
        normal = np.array([-direction[1], direction[0]])
        lines.append((normal, normal @ mean))
    refined = np.array([
        np.linalg.solve(np.array([lines[k - 1][0], lines[k][0]]), np.array([lines[k - 1][1], lines[k][1]]))
        for k in range(4)
    ])
    return c if np.max(np.linalg.norm(refined - c, axis=1)) > 3.0 else refined


def estimate_tag_pose(corners_px: np.ndarray, intrinsics: CameraIntrinsics,
                      size_m: float) -> tuple[RigidTransform, float]:
    """X_CT and the reprojection RMS (pixels) from the (4, 2) corners of a tag of side size_m (m).

    solvePnP with SOLVEPNP_IPPE_SQUARE; the corners in cv2.aruco's order (see target.tag_corners).
    """
    import cv2

    p_TQ = tag_corners(size_m)
    corners = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(p_TQ, corners, intrinsics.K, intrinsics.distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        raise ValueError("solvePnP failed on the tag's corners")
    R_CT, _ = cv2.Rodrigues(rvec)
    X_CT = RigidTransform(RotationMatrix(_orthonormal(R_CT)), tvec.ravel())
    projected, _ = cv2.projectPoints(p_TQ, rvec, tvec, intrinsics.K, intrinsics.distortion)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(4, 2) - corners.reshape(4, 2)) ** 2, axis=1))))
    return X_CT, rms


def detect_tag(
    image: np.ndarray,
    intrinsics: CameraIntrinsics,
    tag_id: int,
    size_m: float,
    pixel_noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
) -> TagDetection | None:
    """Finds the tag, adds pixel noise to its corners and estimates X_CT; None when not seen.

    Args:
        image: the colour image, (H, W, 3|4) RGB(A) or (H, W) grey, uint8.
        intrinsics: the colour camera's.
        tag_id, size_m: the tag36h11 id and the side of its black square (m).
        pixel_noise_px: standard deviation of the noise on each corner coordinate, pixels.
        rng: the noise's generator (needed when pixel_noise_px > 0).
    """
    corners = detect_corners(image, tag_id)
    if corners is None:
        return None
    if pixel_noise_px > 0:
        if rng is None:
            raise ValueError("detect_tag: pixel_noise_px > 0 needs an rng")
        corners = corners + rng.normal(0.0, pixel_noise_px, size=corners.shape)
    X_CT, rms = estimate_tag_pose(corners, intrinsics, size_m)
    return TagDetection(corners, X_CT, rms)


def project(p_CQ: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """(N, 2) pixels of (N, 3) points in the camera frame (metres), with distortion."""
    import cv2

    uv, _ = cv2.projectPoints(np.asarray(p_CQ, dtype=np.float64), np.zeros(3), np.zeros(3), intrinsics.K,
                              intrinsics.distortion)
    return uv.reshape(-1, 2)


def _orthonormal(R: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(R)
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
