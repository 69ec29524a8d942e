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


def _stereo_cell():
    """A camera 1 m above a floor (normals +z), looking down, its right imager B = 55 mm along +x_S
    (= +x_W), and a bar 0.5 m above the floor over x in [0, 0.02] m: it hides x in [0, 0.04] from
    the left imager and x in [-0.055, -0.015] from the right one alone (similar triangles)."""
    B = 0.055
    x = np.linspace(-0.2, 0.2, 401)
    p_WM = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    n_WM = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    R_WS = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # x_S = +x, z_S = down
    p_WC = np.array([[0.0, 0.0, 1.0]])
    bar = trimesh.creation.box(extents=(0.08, 1.0, 0.01))
    bar.apply_translation((0.04, 0.0, 0.5))
    floor = trimesh.creation.box(extents=(2.0, 2.0, 0.01))
    floor.apply_translation((0.0, 0.0, -0.0051))
    return B, p_WM, n_WM, R_WS, p_WC, [(bar.vertices, bar.faces), (floor.vertices, floor.faces)]


def test_a_point_only_the_right_imager_cannot_see_is_forecast_unseen():
    from bestview_drake.sensing.view_proxy import seen_mask

    B, p_WM, n_WM, R_WS, p_WC, triangles = _stereo_cell()
    x = p_WM[:, 0]
    p_WI = p_WC + B * R_WS[:, 0]  # the right imager: B along x_S
    left = seen_mask(p_WM, n_WM, p_WC, np.zeros(3), triangles, np.radians(30), (0.1, 10.0))[0]
    both = seen_mask(p_WM, n_WM, p_WC, np.zeros(3), triangles, np.radians(30), (0.1, 10.0), p_WI=p_WI)[0]
    right_shadow = (x > -0.055 + 2e-3) & (x < -2e-3)
    left_hidden = (x > 2e-3) & (x < 0.16 - 2e-3)
    assert right_shadow.sum() > 30
    assert left[right_shadow].all() and not both[right_shadow].any()  # the shadow: left sees, right not
    assert not left[left_hidden].any() and not both[left_hidden].any()
    clear = (x < -0.06) | (x > 0.17)
    assert left[clear].all() and both[clear].all()


def test_the_forecast_shadow_is_where_the_d400_effects_put_it():
    """The ideal depth of the same cell, ray cast pixel by pixel, through `occlusion_shadow` with the
    D400's own second imager (`second_imager_p_SR`): the samples it blanks are those the stereo
    forecast calls unseen and the left imager alone sees."""
    import open3d as o3d

    from bestview_drake.sensing.d400 import D400Effects, occlusion_shadow, second_imager_p_SR
    from bestview_drake.sensing.view_proxy import seen_mask

    B, p_WM, n_WM, R_WS, p_WC, triangles = _stereo_cell()
    W, H, f = 400, 5, 800.0
    effects = D400Effects(fx_px=f, baseline_m=B, depth_min_m=0.1, depth_max_m=10.0)
    p_WI = p_WC + R_WS @ second_imager_p_SR(effects)
    scene = o3d.t.geometry.RaycastingScene()
    for vertices, faces in triangles:
        scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    r_S = np.stack([(u - W / 2) / f, (v - H // 2) / f, np.ones_like(u, dtype=float)], axis=-1).reshape(-1, 3)
    d_W = (R_WS @ (r_S / np.linalg.norm(r_S, axis=1, keepdims=True)).T).T
    rays = np.concatenate([np.broadcast_to(p_WC, d_W.shape), d_W], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    depth = (t / np.linalg.norm(r_S, axis=1)).reshape(H, W)
    shadow = occlusion_shadow(depth, f, B)[H // 2]
    left = seen_mask(p_WM, n_WM, p_WC, np.zeros(3), triangles, np.radians(30), (0.1, 10.0))[0]
    both = seen_mask(p_WM, n_WM, p_WC, np.zeros(3), triangles, np.radians(30), (0.1, 10.0), p_WI=p_WI)[0]
    p_SM = (R_WS.T @ (p_WM - p_WC[0]).T).T
    column = np.round(f * p_SM[:, 0] / p_SM[:, 2] + W / 2).astype(int)
    inside = (column >= 0) & (column < W) & left
    forecast_shadow = left & ~both
    assert shadow[column[inside]].sum() > 30 and forecast_shadow.sum() > 30
    agree = shadow[column[inside]] == forecast_shadow[inside]
    assert agree.mean() > 0.97  # the two differ at most at the shadow's two edges (a pixel each)


def test_the_look_at_rotations_are_the_view_spheres(demo_yaml):
    from bestview_drake.offline.proxy import look_at_rotations
    from bestview_drake.geometry.viewpoints import sensor_pose

    p_WT = np.array([0.4, -0.1, 0.2])
    views = [(0.3, -2.0), (1.2, 0.5), (1.5, 3.0)]
    X = [sensor_pose(a, b, p_WT, 0.5, 0.7) for a, b in views]
    R = look_at_rotations(np.array([x.translation() for x in X]), p_WT, 0.7)
    np.testing.assert_allclose(R, np.array([x.rotation().matrix() for x in X]), atol=1e-9)
