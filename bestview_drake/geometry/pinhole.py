"""The pinhole camera's back-projection: a depth image to camera-frame points."""

import numpy as np


def backproject(depth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """The points of a depth image in the camera frame C: p_CQ (N, 3), metres.

    Pixel (u, v) with depth z back-projects to ((u - cx) z / fx, (v - cy) z / fy, z), row by row
    (v, then u: the order of Drake's DepthImageToPointCloud; pixel centres at integers). Pixels
    without a return (z 0, NaN or infinite) are left out; the image is taken as rectified.

    Args:
        depth_m: (H, W) depth along z_C, metres.
        K: (3, 3) the pinhole matrix, pixels.
    """
    depth_m = np.asarray(depth_m)
    v, u = np.nonzero(np.isfinite(depth_m) & (depth_m > 0))
    z = depth_m[v, u].astype(float)
    return np.column_stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
