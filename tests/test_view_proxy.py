"""The seen-fraction forecast: ray casting against the cell, facing, field of view, range."""

import numpy as np
import pytest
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
    from bestview_drake.config import load_scenario
    from bestview_drake.offline.evaluator import part_model
    from bestview_drake.offline.proxy import candidate_forecast
    from bestview_drake.views import view_sphere

    scenario = load_scenario(demo_yaml)
    sphere = view_sphere(scenario)
    views = {"open side (the grid's best, 23 / -118)": (23, -118), "behind the back wall": (60, 90),
             "from the top (roof)": (5, 0)}
    p_WC = np.array([sphere.sensor_pose(np.radians(a), np.radians(b)).translation() for a, b in views.values()])
    fraction = candidate_forecast(scenario, part_model(scenario), p_WC, sphere.p_WC)
    assert fraction[0] > 0.2
    assert fraction[1] < 0.05 and fraction[2] < 0.1
