"""Rigid poses as (4, 4) arrays: rotation angles between poses and Drost's pose clustering."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """The angle (rad) of R_a^T R_b for (..., 3, 3) rotations, robust near 0 and pi."""
    R = np.swapaxes(R_a, -1, -2) @ R_b
    cosine = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cosine, -1.0, 1.0))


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
    centres: list[int] = []
    label = np.empty(len(X), dtype=np.int64)
    for i in range(len(X)):
        if centres:
            c = np.asarray(centres)
            near = (np.linalg.norm(X[c, :3, 3] - X[i, :3, 3], axis=1) < max_distance_m) & (
                rotation_angle(X[c, :3, :3], X[i, :3, :3]) < max_angle_rad)
            hits = np.flatnonzero(near)
            if len(hits):
                label[i] = hits[0]
                continue
        label[i] = len(centres)
        centres.append(i)
    total = np.bincount(label, weights, minlength=len(centres))
    size = np.bincount(label, minlength=len(centres))
    top = np.argsort(-total, kind="stable")[:keep]
    result = np.tile(np.eye(4), (len(top), 1, 1))
    for row, k in enumerate(top):
        members = np.flatnonzero(label == k)
        w = weights[members] + 1e-12
        result[row, :3, 3] = np.average(X[members, :3, 3], axis=0, weights=w)
        result[row, :3, :3] = Rotation.from_matrix(X[members, :3, :3]).mean(weights=w).as_matrix()
    return result, total[top], size[top]


def invert(X: np.ndarray) -> np.ndarray:
    """The inverse of a (4, 4) rigid transform."""
    result = np.eye(4)
    result[:3, :3] = X[:3, :3].T
    result[:3, 3] = -X[:3, :3].T @ X[:3, 3]
    return result


def apply(X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """X p for (N, 3) points."""
    return p @ X[:3, :3].T + X[:3, 3]
