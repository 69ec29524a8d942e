"""Rigid poses as (4, 4) arrays: inverse, applying one to points, pose errors, quaternions.

Pure numpy. A pose X_AB (4, 4) is the homogeneous transform of frame B in frame A (monogram
notation): p_AQ = X_AB p_BQ. Translations are metres, angles radians unless a name says `_deg`.

The quaternion layout is the files' (views.csv, robot_poses.csv, the verdict): [x, y, z, qx, qy,
qz, qw], a position in metres and a unit quaternion with qw >= 0 (the thesis's table 4.1,
equation 5.4). Here by scipy, for poses held as arrays; `geometry.transforms` has the same
layout for Drake RigidTransforms, by Drake's own quaternion (the two agree to 1e-15).

A pose error is (|p_a - p_b| in metres, the angle of R_a^T R_b in degrees), the BOP toolkit's
`te` and `re` (Hodan et al. 2016, "On evaluation of 6D object pose estimation").
"""

from __future__ import annotations

import numpy as np


def as_matrix(X) -> np.ndarray:
    """A pose as a (4, 4) float array: a Drake RigidTransform (`GetAsMatrix4`) or anything
    numpy reads as (4, 4)."""
    if hasattr(X, "GetAsMatrix4"):
        return X.GetAsMatrix4()
    return np.asarray(X, dtype=float)


def invert(X: np.ndarray) -> np.ndarray:
    """X_BA (4, 4) of a rigid X_AB (4, 4): R^T and -R^T p."""
    result = np.eye(4)
    result[:3, :3] = X[:3, :3].T
    result[:3, 3] = -X[:3, :3].T @ X[:3, 3]
    return result


def apply(X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """p_AQ (N, 3) = X_AB p_BQ for points p_BQ (N, 3) and a pose X_AB (4, 4)."""
    return p @ X[:3, :3].T + X[:3, 3]


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """The angle (radians, in [0, pi]) of R = R_a^T R_b for (..., 3, 3) rotations (broadcast).

    atan2(sin, cos) with sin = |vee(R - R^T)| / 2 and cos = (trace R - 1) / 2: exact near 0 (where
    arccos of the cosine alone loses half the digits: 1e-8 rad at best) and near pi."""
    R = np.swapaxes(R_a, -1, -2) @ R_b
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    sine = 0.5 * np.linalg.norm(vee, axis=-1)
    cosine = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(sine, cosine)


def rotation_error_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle of R_a^T R_b (equally of R_a R_b^T) for (3, 3) rotations, degrees in [0, 180]."""
    return float(np.degrees(rotation_angle(np.asarray(R_a, dtype=float), np.asarray(R_b, dtype=float))))


def pose_error(X_a, X_b) -> tuple[float, float]:
    """(|p_a - p_b| in metres, angle of R_a^T R_b in degrees) of two poses (4, 4) or RigidTransforms."""
    X_a, X_b = as_matrix(X_a), as_matrix(X_b)
    return float(np.linalg.norm(X_a[:3, 3] - X_b[:3, 3])), rotation_error_deg(X_a[:3, :3], X_b[:3, :3])


def rotation_angle_axis(R: np.ndarray) -> tuple[float, np.ndarray]:
    """(angle in radians in [0, pi], unit axis (3,)) of a (3, 3) rotation; the axis is z for the
    identity (angles under 1e-12 rad). By the rotation vector (scipy), exact near 0 and pi."""
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    return angle, (rotvec / angle if angle > 1e-12 else np.array([0.0, 0.0, 1.0]))


def pose_list(X: np.ndarray) -> list[float]:
    """[x, y, z, qx, qy, qz, qw] of a pose (4, 4): metres and a unit quaternion, qw >= 0 (scipy's)."""
    from scipy.spatial.transform import Rotation

    X = np.asarray(X, dtype=float)
    quat = Rotation.from_matrix(X[:3, :3]).as_quat()  # x, y, z, w
    if quat[3] < 0:
        quat = -quat
    return [float(v) for v in (*X[:3, 3], *quat)]


def pose_matrix(values) -> np.ndarray:
    """The pose (4, 4) of [x, y, z, qx, qy, qz, qw] (7,): metres and a quaternion (scipy
    normalises it; its norm must not be 0)."""
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.from_quat(values[3:7]).as_matrix()
    X[:3, 3] = values[:3]
    return X
