"""Drost's pose clustering of (4, 4) poses. The pose toolbox (inverse, apply, rotation angles) is
`geometry.poses`."""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.spatial.transform import Rotation


def cluster_poses(X: np.ndarray, weights: np.ndarray, max_distance_m: float, max_angle_rad: float,
                  keep: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy pose clustering (Drost et al. 2010 section 3.5; Vidal et al. 2018 section 3.4).

    Poses are taken by decreasing weight; each joins the first cluster whose first (heaviest)
    pose is within both thresholds, or starts a new one. A cluster's pose is the weighted mean of
    its members (translations averaged, rotations by the quaternion mean of scipy).

    Args:
        X: (H, 4, 4) poses.
        weights: (H,) votes.
        max_distance_m: translation threshold.
        max_angle_rad: rotation threshold.
        keep: the number of clusters returned, heaviest first.

    Returns:
        X_clusters (K, 4, 4), weight (K,) summed votes and size (K,) members, K <= keep.
    """
    order = np.argsort(-weights, kind="stable")
    X, weights = X[order], weights[order]
    label = _greedy_labels(np.ascontiguousarray(X[:, :3, 3]), np.ascontiguousarray(X[:, :3, :3]),
                           float(max_distance_m), math.cos(max_angle_rad))
    n_clusters = int(label.max()) + 1 if len(label) else 0
    total = np.bincount(label, weights, minlength=n_clusters)
    size = np.bincount(label, minlength=n_clusters)
    top = np.argsort(-total, kind="stable")[:keep]
    result = np.tile(np.eye(4), (len(top), 1, 1))
    for row, k in enumerate(top):
        members = np.flatnonzero(label == k)
        w = weights[members] + 1e-12
        result[row, :3, 3] = np.average(X[members, :3, 3], axis=0, weights=w)
        result[row, :3, :3] = Rotation.from_matrix(X[members, :3, :3]).mean(weights=w).as_matrix()
    return result, total[top], size[top]


@numba.njit(cache=True)
def _greedy_labels(p, R, max_distance_m, min_cosine):
    """Drost's greedy clustering of poses sorted by weight: (H,) cluster labels, numbered in order.

    A pose joins the first cluster whose first pose is closer than max_distance_m (p: (H, 3)
    translations, m) and whose relative rotation (R: (H, 3, 3)) has (trace - 1) / 2 above
    min_cosine, the cosine of the angle threshold; else it starts a cluster.
    """
    label = np.empty(len(p), np.int64)
    centres = np.empty(len(p), np.int64)
    n_centres = 0
    limit = max_distance_m * max_distance_m
    for i in range(len(p)):
        label[i] = n_centres
        for c in range(n_centres):
            j = centres[c]
            gap = (p[i, 0] - p[j, 0]) ** 2 + (p[i, 1] - p[j, 1]) ** 2 + (p[i, 2] - p[j, 2]) ** 2
            if gap >= limit:
                continue
            trace = 0.0
            for a in range(3):
                for b in range(3):
                    trace += R[i, a, b] * R[j, a, b]
            if (trace - 1.0) / 2.0 > min_cosine:
                label[i] = c
                break
        if label[i] == n_centres:
            centres[n_centres] = i
            n_centres += 1
    return label
