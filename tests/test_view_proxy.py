"""The seen-fraction forecast: ray casting against the cell, facing, field of view, range."""

import numpy as np
import trimesh

from bestview_drake.sensing.view_proxy import seen_fraction


def _sphere_samples(n=2000, radius=0.05, seed=0):
    rng = np.random.default_rng(seed)
    n_WM = rng.normal(size=(n, 3))
    n_WM /= np.linalg.norm(n_WM, axis=1, keepdims=True)
    return radius * n_WM, n_WM


def test_a_far_camera_sees_the_cap_within_the_incidence_limit():
    p_WM, n_WM = _sphere_samples()
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.0499)  # the part hides its own back
    cameras = np.array([[0.0, 0.0, 5.0], [5.0, 0.0, 0.0]])
    fraction = seen_fraction(p_WM, n_WM, cameras, np.zeros(3), [(ball.vertices, ball.faces)],
                             np.radians(30), (0.1, 10.0), max_incidence_deg=75.0)
    # A distant camera sees the cap within 75 deg of its direction: (1 - cos 75) / 2 of a sphere.
    np.testing.assert_allclose(fraction, (1 - np.cos(np.radians(75))) / 2, atol=0.03)


def test_a_plate_between_camera_and_part_hides_it_and_range_and_fov_count():
    p_WM, n_WM = _sphere_samples()
    plate = trimesh.creation.box(extents=(0.5, 0.5, 0.01))
    plate.apply_translation((0.0, 0.0, 0.3))  # above the part
    cameras = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    fraction = seen_fraction(p_WM, n_WM, cameras, np.zeros(3), [(plate.vertices, plate.faces)],
                             np.radians(30), (0.1, 10.0))
    assert fraction[0] == 0.0  # from above: behind the plate
    assert fraction[1] > 0.3 and fraction[2] > 0.3  # from the side and from below: seen
    # Out of the depth range, or looking elsewhere: nothing.
    assert seen_fraction(p_WM, n_WM, cameras[1:2], np.zeros(3), [], np.radians(30), (2.0, 10.0))[0] == 0.0
    assert seen_fraction(p_WM, n_WM, cameras[1:2], np.array([1.0, 5.0, 0.0]), [], np.radians(30), (0.1, 10.0))[0] == 0.0


def test_the_demo_forecast_peaks_where_the_grid_finds_the_best_views(demo_yaml):
    from bestview_drake.perception.model import part_model
    from bestview_drake.offline.proxy import candidate_forecast
    from bestview_drake.scenario import load_scenario
    from bestview_drake.views import view_sphere

    scenario = load_scenario(demo_yaml)
    sphere = view_sphere(scenario)
    views = {"open side (the grid's best, 23 / -118)": (23, -118), "behind the back wall": (60, 90),
             "from the top (roof)": (5, 0)}
    p_WC = np.array([sphere.sensor_pose(np.radians(a), np.radians(b)).translation() for a, b in views.values()])
    fraction = candidate_forecast(scenario, part_model(scenario), p_WC, sphere.p_WC)
    assert fraction[0] > 0.2
    assert fraction[1] < 0.05 and fraction[2] < 0.1


def test_the_telling_samples_of_a_keyed_cylinder_are_its_keyway_and_the_forecast_looks_for_them():
    from bestview_drake.perception.symmetry import near_symmetries, telling_samples
    from bestview_drake.suite.parts import keyed_cylinder

    mesh = keyed_cylinder()
    p_PM, face = trimesh.sample.sample_surface_even(mesh, 6000, seed=0)
    n_PM = mesh.face_normals[face]
    symmetries = near_symmetries(p_PM, n_PM, 0.002, most=15)
    # Among them the half turn about the axis (trace -1; the axis found from the samples, to 0.01).
    (S,) = [S for S in symmetries if np.trace(S[:3, :3]) < -0.9 and S[2, 2] > 0.99]
    telling = telling_samples(p_PM, n_PM, S, 0.002)
    assert 0.003 < telling.mean() < 0.1  # a small feature
    # The keyway (+x side, 3 mm deep) and where the turn puts it (-x side), nothing at +-y.
    assert (np.abs(p_PM[telling, 1]) < 0.012).mean() > 0.8  # (a few stray samples at edges)
    assert (p_PM[telling, 0] > 0.015).sum() > 0.3 * telling.sum()
    assert (p_PM[telling, 0] < -0.015).sum() > 0.2 * telling.sum()
    # Seen from +x the keyway is in sight, from +y it is not: the plain seen fractions are alike,
    # the telling ones are not.
    cameras = np.array([[0.5, 0.0, 0.1], [0.0, 0.5, 0.1]])
    triangles = [(mesh.vertices, mesh.faces)]
    plain = seen_fraction(p_PM, n_PM, cameras, np.zeros(3), triangles, np.radians(30), (0.1, 2.0))
    told = seen_fraction(p_PM[telling], n_PM[telling], cameras, np.zeros(3), triangles, np.radians(30), (0.1, 2.0))
    assert abs(plain[0] - plain[1]) < 0.05
    assert told[0] > 0.2 and told[0] > 4 * told[1]
