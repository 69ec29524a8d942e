"""Tests of the uniform surface sampling and of hidden point removal (thesis section 4.4)."""

import numpy as np
import pytest
import trimesh
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.errors import MeshError, PointCloudError
from bestview_drake.sensing.hpr import (
    THESIS_HPR_RADIUS_M, hidden_point_removal, hpr_view, sample_surface_uniform)

# A D415 depth stream at 1280x720.
W, H = 1280, 720
FX = 924.2
K = np.array([[FX, 0.0, 640.0], [0.0, FX, 360.0], [0.0, 0.0, 1.0]])


def test_sampling_is_uniform_and_seeded():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    p_Q, n_Q = sample_surface_uniform(box, spacing_m=0.02, seed=1)
    assert p_Q.shape == n_Q.shape == (15000, 3)  # 6 m^2 / (0.02 m)^2.
    np.testing.assert_allclose(np.abs(p_Q).max(axis=1), 0.5, atol=1e-12)  # On the surface.
    np.testing.assert_allclose(np.linalg.norm(n_Q, axis=1), 1.0)
    # Area-weighted: each face (1/6 of the area) gets about 2500 points.
    per_face = np.array([np.sum(n_Q @ axis > 0.99) for axis in np.vstack([np.eye(3), -np.eye(3)])])
    assert np.all(np.abs(per_face - 2500) < 5 * np.sqrt(2500))
    np.testing.assert_array_equal(p_Q, sample_surface_uniform(box, 0.02, seed=1)[0])


def test_sampling_rejects_an_empty_mesh():
    with pytest.raises(MeshError, match="faces"):
        sample_surface_uniform(trimesh.Trimesh(), spacing_m=0.01, seed=0)


def test_hpr_of_a_sphere_keeps_the_near_half():
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    p_WQ, n_WQ = sample_surface_uniform(sphere, spacing_m=0.02, seed=0)
    p_WC = np.array([0.0, 0.0, 10.0])
    visible = hidden_point_removal(p_WQ, p_WC, THESIS_HPR_RADIUS_M)
    fraction = len(visible) / len(p_WQ)
    assert 0.40 < fraction < 0.60
    assert fraction == pytest.approx((1 - 1 / 10) / 2, abs=0.02)  # The cap seen from 10 radii.
    facing = np.einsum("ij,ij->i", n_WQ[visible], p_WC - p_WQ[visible]) > 0
    assert facing.mean() >= 0.98


def test_hpr_of_a_box_hides_the_far_face():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    p_WQ, n_WQ = sample_surface_uniform(box, spacing_m=0.02, seed=1)
    visible = hidden_point_removal(p_WQ, [5.0, 0.2, 0.1], THESIS_HPR_RADIUS_M)
    assert np.count_nonzero(n_WQ[visible, 0] < -0.99) == 0  # Nothing of the -x face.
    near_face = n_WQ[:, 0] > 0.99
    assert np.count_nonzero(near_face[visible]) / np.count_nonzero(near_face) > 0.99


def test_hpr_rejects_an_empty_cloud():
    with pytest.raises(PointCloudError, match="non-empty"):
        hidden_point_removal(np.zeros((0, 3)), np.zeros(3), 1.0)


def test_hpr_view_keeps_the_frustum_in_front():
    # A 2 m x 2 m grid (2 cm pitch) on z = 0 and a copy 1 m above a camera that looks down from
    # z = 1 m.
    g = np.linspace(-1.0, 1.0, 101)
    x, y = np.meshgrid(g, g)
    below = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    above = below + [0.0, 0.0, 2.0]
    p_WQ = np.vstack([below, above])
    X_WC = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, 1.0])  # C's z = -W's z.

    # HPR alone ignores the field of view: both grids are in plain sight.
    assert len(hidden_point_removal(p_WQ, X_WC.translation(), THESIS_HPR_RADIUS_M)) == len(p_WQ)

    seen = hpr_view(p_WQ, X_WC, K, W, H, THESIS_HPR_RADIUS_M, 0.3, 10.0)
    assert np.all(seen < len(below))  # Nothing behind the camera.
    # The footprint at 1 m is (1280 / FX) x (720 / FX) m^2, one point per (2 cm)^2.
    footprint_m2 = (W / FX) * (H / FX)
    assert len(seen) == pytest.approx(footprint_m2 / 0.02**2, rel=0.02)
    assert np.abs(p_WQ[seen, 0]).max() <= 640.5 / FX and np.abs(p_WQ[seen, 1]).max() <= 360.5 / FX
    # A depth range that ends before the floor sees nothing.
    assert len(hpr_view(p_WQ, X_WC, K, W, H, THESIS_HPR_RADIUS_M, 0.3, 0.9)) == 0
