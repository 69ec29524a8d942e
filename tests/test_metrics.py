"""Pose errors: ADD, ADI, rotation and translation error, MSSD (BOP's definitions)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bestview_drake.perception.metrics import add, adi, mssd, rotation_error_deg, translation_error

# The 8 corners of a 0.2 x 0.1 x 0.04 m box centred on its frame.
CORNERS = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.05, 0.05) for z in (-0.02, 0.02)])


def _pose(axis_angle=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = Rotation.from_rotvec(axis_angle).as_matrix()
    X[:3, 3] = t
    return X


def test_a_translation_moves_every_point_alike():
    X_gt, X_est = _pose(t=(0.1, 0.2, 0.3)), _pose(t=(0.103, 0.204, 0.3))
    assert add(X_est, X_gt, CORNERS) == pytest.approx(0.005)
    assert mssd(X_est, X_gt, CORNERS) == pytest.approx(0.005)
    assert translation_error(X_est[:3, 3], X_gt[:3, 3]) == pytest.approx(0.005)
    assert rotation_error_deg(X_est[:3, :3], X_gt[:3, :3]) == pytest.approx(0.0, abs=1e-6)


def test_a_rotation_about_the_centre():
    X_est = _pose((0.0, 0.0, np.pi))  # the box turned half a turn about z
    assert rotation_error_deg(X_est[:3, :3], np.eye(3)) == pytest.approx(180.0)
    distances = np.linalg.norm(CORNERS[:, :2] * 2, axis=1)
    assert add(X_est, np.eye(4), CORNERS) == pytest.approx(distances.mean())
    assert mssd(X_est, np.eye(4), CORNERS) == pytest.approx(distances.max())
    # The box maps onto itself: ADI and the symmetry-aware MSSD see no error.
    assert adi(X_est, np.eye(4), CORNERS) == pytest.approx(0.0, abs=1e-12)
    assert mssd(X_est, np.eye(4), CORNERS, [np.eye(4), _pose((0.0, 0.0, np.pi))]) == pytest.approx(0.0, abs=1e-12)


def test_rotation_error_of_a_small_turn():
    R = Rotation.from_rotvec(np.radians(0.3) * np.array([1.0, 2.0, 2.0]) / 3.0).as_matrix()
    assert rotation_error_deg(R, np.eye(3)) == pytest.approx(0.3, rel=1e-6)


def test_adi_measures_from_the_true_points_as_bop_toolkit_does():
    # bop_toolkit_lib/pose_error.py: adi = mean over the ground-truth points of the distance to
    # the nearest estimated point (cKDTree(pts_est).query(pts_gt)). On this elongated cloud and
    # turn, the other direction (each estimated point to the nearest true one) differs by 5 %.
    from scipy.spatial import cKDTree

    p_PM = np.random.default_rng(0).normal(size=(50, 3)) * [0.05, 0.02, 0.01]
    X_est = _pose((0.2, 0.5, 0.1), (0.01, 0.0, 0.005))
    p_est, p_gt = p_PM @ X_est[:3, :3].T + X_est[:3, 3], p_PM
    bop_toolkit = cKDTree(p_est).query(p_gt, k=1)[0].mean()
    reversed_direction = cKDTree(p_gt).query(p_est, k=1)[0].mean()
    assert adi(X_est, np.eye(4), p_PM) == pytest.approx(bop_toolkit, rel=1e-12)
    assert abs(bop_toolkit - reversed_direction) > 0.03 * bop_toolkit
