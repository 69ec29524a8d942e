"""Normals of a point cloud: PCA over each point's nearest neighbours, turned towards the sensors.

Pure numpy/scipy. Points and normals are (N, 3) arrays in one frame, metres and unit vectors.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.errors import PointCloudError


def estimate_normals(p: np.ndarray, neighbors: int, chunk: int = 50000) -> np.ndarray:
    """PCA normals: (N, 3) unit eigenvectors of the smallest eigenvalue of each point's neighbourhood."""
    p = np.asarray(p, dtype=float)
    k = min(neighbors, len(p))
    if k < 3:
        raise PointCloudError(f"estimate_normals: expected at least 3 points, got {len(p)}")
    _, index = cKDTree(p).query(p, k=k)
    normals = np.empty_like(p)
    for start in range(0, len(p), chunk):
        local = p[index[start:start + chunk]]
        local = local - local.mean(axis=1, keepdims=True)
        covariance = np.einsum("nki,nkj->nij", local, local)
        _, vectors = np.linalg.eigh(covariance)
        normals[start:start + chunk] = vectors[:, :, 0]
    return normals


def orient_normals(n: np.ndarray, u_view: np.ndarray) -> np.ndarray:
    """The normals n (N, 3) flipped where they point away from the viewing directions u_view (N, 3)."""
    flip = np.einsum("ij,ij->i", n, u_view) < 0.0
    return np.where(flip[:, None], -n, n)
