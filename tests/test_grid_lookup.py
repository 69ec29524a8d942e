"""The compiled lookups of the matcher against their references: nearest points on a cell grid
against a KD-tree, the compiled point-to-plane ICP against Open3D's, the noise's patch fits against
the numpy least squares."""

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from bestview_drake.perception import grid
from bestview_drake.perception.grid import nearest_within, point_grid
from bestview_drake.perception.noise import _ray_fit_rms
from bestview_drake.perception.refine import _icp_kernel


def _sphere(rng: np.random.Generator, count: int, radius_m: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return radius_m * n, n


def test_nearest_within_is_the_kd_trees_nearest_within_each_radius():
    rng = np.random.default_rng(3)
    p, n = _sphere(rng, 4000)
    # Queries near the surface, inside, and far outside the grid's box; radii from 0 to 5 cells.
    q = np.concatenate([p[:500] + rng.normal(scale=0.003, size=(500, 3)), rng.uniform(-0.2, 0.2, (500, 3))])
    radius = rng.uniform(0.0, 0.01, len(q))
    radius[:10] = 0.0
    lookup = point_grid(p, n, 0.002)
    nearest = nearest_within(lookup, q, radius)
    gap, expected = cKDTree(p).query(q)
    within = gap <= radius
    assert np.array_equal(nearest >= 0, within)
    assert np.array_equal(nearest[within], expected[within])
    assert 200 < within.sum() < 900  # both outcomes are tested
    assert np.array_equal(lookup.n[np.argsort(lookup.order)], n)  # the normals travel with their points


def test_a_box_too_large_for_the_cells_gets_larger_cells_and_the_same_answers(monkeypatch):
    rng = np.random.default_rng(4)
    p, n = _sphere(rng, 2000)
    monkeypatch.setattr(grid, "MAX_GRID_CELLS", 1000)
    lookup = point_grid(p, n, 0.001)
    assert lookup.edge_m > 0.001 and np.prod(lookup.extent) <= 2000
    q = p[:300] + rng.normal(scale=0.004, size=(300, 3))
    nearest = nearest_within(lookup, q, 0.005)
    gap, expected = cKDTree(p).query(q)
    assert np.array_equal(nearest, np.where(gap <= 0.005, expected, -1))


def test_the_compiled_icp_moves_as_open3ds_point_to_plane_icp_with_a_tukey_kernel():
    rng = np.random.default_rng(5)
    p, n = _sphere(rng, 3000)
    p[:, 2] *= 0.6  # an ellipsoid: no free rotation
    n[:, 2] /= 0.6
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    X = np.eye(4)
    X[:3, :3] = Rotation.from_rotvec([0.03, -0.02, 0.04]).as_matrix()
    X[:3, 3] = [0.002, -0.001, 0.0015]
    source = (p[::3] - X[:3, 3]) @ X[:3, :3] + rng.normal(scale=2e-4, size=(1000, 3))  # X^-1 p, noisy
    distance = 0.01
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    target.normals = o3d.utility.Vector3dVector(n)
    registration = o3d.pipelines.registration
    expected = registration.registration_icp(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source)), target, distance, np.eye(4),
        registration.TransformationEstimationPointToPlane(registration.TukeyLoss(k=distance)),
        registration.ICPConvergenceCriteria(max_iteration=15)).transformation
    lookup = point_grid(p, n, 0.003)
    found = _icp_kernel(np.ascontiguousarray(source), lookup.arrays(), lookup.n, distance, 15)
    assert np.allclose(found, expected, atol=1e-7)
    assert np.linalg.norm(found[:3, 3] - X[:3, 3]) < 5e-4  # and it did move: the offset is recovered


def test_the_compiled_noise_fits_are_the_least_squares_fits():
    rng = np.random.default_rng(6)
    q = rng.normal(scale=0.01, size=(300, 32, 3)) + [0.0, 0.0, 1.0]
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    r = 0.5 + q[..., 0] * 0.3 + rng.normal(scale=1e-3, size=(300, 32))
    expected = np.empty(len(q))
    for i in range(len(q)):  # the plane along the rays: r = a + b x + c y, x, y across the mean direction
        c = q[i].mean(axis=0)
        c /= np.linalg.norm(c)
        e_1 = np.cross([0.0, 0.0, 1.0], c) if abs(c[2]) < 0.9 else np.cross([1.0, 0.0, 0.0], c)
        e_1 /= np.linalg.norm(e_1)
        A = np.stack([np.ones(32), (q[i] - c) @ e_1, (q[i] - c) @ np.cross(c, e_1)], axis=1)
        residual = r[i] - A @ np.linalg.lstsq(A, r[i], rcond=None)[0]
        expected[i] = np.sqrt(residual @ residual / 29)
    assert np.allclose(_ray_fit_rms(q, r), expected, rtol=1e-6)
    assert 0.8e-3 < np.median(expected) < 1.2e-3
