"""The nominal search's vote mask (perception/nominal.py): each accumulator cell allowed exactly
when the pose it votes for, X_CP = T_s^-1 R_x(alpha) T_m, is within the limits of the nominal or
of a twin, checked against that definition evaluated directly (numpy, pose by pose)."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from bestview_drake.perception.nominal import _vote_mask


def _direct(p_S, R_S, p_M, R_M, p_O, R_twin, c_twin, n_alpha, offset, max_distance, max_angle):
    alpha = (np.arange(n_alpha) + offset) * 2 * np.pi / n_alpha
    c, s = np.cos(alpha), np.sin(alpha)
    R_x = np.zeros((n_alpha, 3, 3))
    R_x[:, 0, 0] = 1
    R_x[:, 1, 1], R_x[:, 1, 2], R_x[:, 2, 1], R_x[:, 2, 2] = c, -s, s, c
    mask = np.zeros((len(p_S), len(p_M) * n_alpha), np.uint8)
    for r in range(len(p_S)):
        for m in range(len(p_M)):
            R = np.transpose(R_S[r]) @ R_x @ R_M[m]  # (n_alpha, 3, 3): the votes' rotations
            centre = p_S[r] + R @ (p_O - p_M[m])
            ok = np.zeros(n_alpha, bool)
            for R_t, c_t in zip(R_twin, c_twin):
                angle = np.arccos(np.clip((np.einsum("ij,aij->a", R_t, R) - 1) / 2, -1, 1))
                ok |= (angle <= max_angle + 1e-9) & (np.linalg.norm(centre - c_t, axis=1) <= max_distance + 1e-12)
            mask[r, m * n_alpha:(m + 1) * n_alpha] = ok
    return mask


def test_the_mask_is_the_definition():
    rng = np.random.default_rng(7)
    n_ref, n_model, n_alpha = 40, 60, 30
    # a part about 4 cm across and its twin (a half turn about z), the scene near the nominal
    p_M = rng.uniform(-0.02, 0.02, (n_model, 3))
    p_O = np.array([0.001, -0.002, 0.003])
    R_M = Rotation.random(n_model, random_state=1).as_matrix()
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("xyz", [10, -20, 30], degrees=True).as_matrix()
    X[:3, 3] = [0.01, 0.0, 0.5]
    half = np.eye(4)
    half[:3, :3] = Rotation.from_euler("z", 180, degrees=True).as_matrix()
    twins = np.stack([X, X @ half])
    p_S = (X[:3, :3] @ p_M[rng.integers(0, n_model, n_ref)].T).T + X[:3, 3] + rng.normal(0, 0.004, (n_ref, 3))
    R_S = Rotation.random(n_ref, random_state=2).as_matrix()
    R_twin = np.ascontiguousarray(twins[:, :3, :3])
    c_twin = np.ascontiguousarray(twins[:, :3, :3] @ p_O + twins[:, :3, 3])
    t_twin = np.ascontiguousarray(twins[:, :3, 3])
    for max_distance, max_angle_deg in ((0.03, 30.0), (0.01, 60.0), (0.05, 10.0)):
        max_angle = math.radians(max_angle_deg)
        fast = _vote_mask(p_S, R_S, p_M, R_M, p_O, R_twin, c_twin, t_twin, n_alpha, 0.5, max_distance, max_angle)
        slow = _direct(p_S, R_S, p_M, R_M, p_O, R_twin, c_twin, n_alpha, 0.5, max_distance, max_angle)
        assert 20 <= slow.sum() and slow.mean() < 0.5  # the case allows some cells, not all
        assert np.count_nonzero(fast != slow) <= 1e-4 * slow.size  # only cells on a limit, by rounding
