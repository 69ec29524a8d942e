"""Viewpoint geometry: equations 4.3 to 4.6."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.geometry.transforms import xyz_quat
from bestview_drake.geometry.viewpoints import (
    SphereLimits,
    denormalize,
    end_effector_pose,
    normalize,
    sensor_pose,
    sphere_grid,
    wrap_angle,
)

p_WC = np.array([0.5, 0.1, 0.2])


def test_phi_zero_is_above_the_centre_looking_down():
    X_WS = sensor_pose(0.0, np.deg2rad(30.0), p_WC, 0.5)
    np.testing.assert_allclose(X_WS.translation(), p_WC + [0, 0, 0.5], atol=1e-12)
    R = X_WS.rotation().matrix()
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)  # optical axis straight down
    np.testing.assert_allclose(R[:, 0], [np.cos(np.deg2rad(30)), np.sin(np.deg2rad(30)), 0], atol=1e-12)


@pytest.mark.parametrize("phi_deg, theta_deg", [(5, -150), (45, 0), (90, 120), (60, -75)])
def test_optical_axis_points_at_the_centre_and_x_along_e_phi(phi_deg, theta_deg):
    phi, theta = np.deg2rad(phi_deg), np.deg2rad(theta_deg)
    X_WS = sensor_pose(phi, theta, p_WC, 0.7)
    R = X_WS.rotation().matrix()
    to_centre = p_WC - X_WS.translation()
    assert np.linalg.norm(to_centre) == pytest.approx(0.7)
    np.testing.assert_allclose(R[:, 2], to_centre / 0.7, atol=1e-12)
    e_phi = [np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), -np.sin(phi)]
    np.testing.assert_allclose(R[:, 0], e_phi, atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_matches_the_thesis_rotation_about_e_theta():
    # Equation 4.3: the sphere frame (x=e_r, y=e_theta, z=e_phi) turned by -90 deg about e_theta.
    phi, theta = np.deg2rad(40), np.deg2rad(70)
    e_r = np.array([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)])
    e_phi = np.array([np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), -np.sin(phi)])
    u, g = -np.cross(e_r, e_phi), -np.pi / 2  # the axis that makes (e_r, u, e_phi) right-handed
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    R_rot = np.eye(3) * np.cos(g) + np.sin(g) * K + (1 - np.cos(g)) * np.outer(u, u)
    R_sphere = np.column_stack([e_r, u, e_phi])
    R_thesis = R_rot @ R_sphere
    R = sensor_pose(phi, theta, p_WC, 0.5).rotation().matrix()
    np.testing.assert_allclose(R, R_thesis, atol=1e-12)


def test_roll_turns_about_the_optical_axis():
    X0 = sensor_pose(0.6, 0.3, p_WC, 0.5)
    X1 = sensor_pose(0.6, 0.3, p_WC, 0.5, roll=np.deg2rad(90))
    np.testing.assert_allclose(X1.translation(), X0.translation())
    np.testing.assert_allclose(X1.rotation().matrix()[:, 2], X0.rotation().matrix()[:, 2], atol=1e-12)
    np.testing.assert_allclose(X1.rotation().matrix()[:, 0], X0.rotation().matrix()[:, 1], atol=1e-12)


def test_end_effector_pose_is_equation_4_6():
    X_WS = sensor_pose(0.8, -1.0, p_WC, 0.5)
    X_ES = RigidTransform(RotationMatrix.MakeZRotation(0.3), [-0.02, 0.0, 0.05285])
    X_WE = end_effector_pose(X_WS, X_ES)
    np.testing.assert_allclose((X_WE @ X_ES).GetAsMatrix4(), X_WS.GetAsMatrix4(), atol=1e-12)
    # The default mounting has no rotation: E is S shifted back along its own axes.
    X_WE0 = end_effector_pose(X_WS, RigidTransform([-0.02, 0.0, 0.05285]))
    np.testing.assert_allclose(
        X_WE0.translation(), X_WS.translation() - X_WS.rotation().matrix() @ [-0.02, 0, 0.05285]
    )


def test_denormalize_round_trip_and_corners():
    limits = SphereLimits()
    phi, theta = denormalize(0.0, 1.0, limits)
    assert np.rad2deg(phi) == pytest.approx(5.0) and np.rad2deg(theta) == pytest.approx(150.0)
    phi, theta = denormalize(0.25, 0.5, limits)
    assert np.rad2deg(phi) == pytest.approx(5 + 0.25 * 85) and theta == pytest.approx(0.0)
    assert normalize(phi, theta, limits) == pytest.approx((0.25, 0.5))
    with pytest.raises(ValueError):
        denormalize(1.2, 0.0, limits)


def test_quaternion_output_and_grid():
    X = sensor_pose(0.0, 0.0, p_WC, 0.5)
    xyzq = xyz_quat(X)
    assert np.linalg.norm(xyzq[3:]) == pytest.approx(1.0)
    # phi = 0, theta = 0: x_S = +x_W, z_S = -z_W, so R = diag(1, -1, -1): 180 deg about x.
    assert abs(xyzq[3]) == pytest.approx(1.0)
    grid = sphere_grid(SphereLimits(), 20, 20)
    assert grid.shape == (400, 2)
    assert np.rad2deg(grid[:, 0]).min() == pytest.approx(5) and np.rad2deg(grid[:, 1]).max() == pytest.approx(150)
    assert np.rad2deg(wrap_angle(np.deg2rad(244))) == pytest.approx(-116)
