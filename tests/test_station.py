"""The station diagram's outputs: depth, world-frame cloud, D400 noise, IK reachability."""

import numpy as np
import open3d as o3d
import pytest
import trimesh
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.planning.reachability import COLLISION, OUT_OF_WORKSPACE, ReachabilityChecker
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.sensing.d400 import apply_d400_effects, depth_sigma_m, rng_for_image
from bestview_drake.sensing.scan import take_scan
from bestview_drake.station.builder import camera_model, d400_effects, make_station
from bestview_drake.views import view_sphere
from tests.conftest import write_box


def _reach_and_scan(scenario, phi_deg, theta_deg):
    diagram = make_station(scenario)
    checker = ReachabilityChecker(diagram, scenario.reachability, scenario.robot.q_home, scenario.seed)
    X_WS = view_sphere(scenario).sensor_pose(np.deg2rad(phi_deg), np.deg2rad(theta_deg))
    reach = checker.check(X_WS)
    assert reach.reachable, reach
    context = diagram.CreateDefaultContext()
    return diagram, context, take_scan(diagram, context, reach.q), X_WS


def test_ports_are_named_instance_dot_signal(box_scenario):
    diagram = make_station(load_scenario(box_scenario()))
    names = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert {"camera.depth_image", "camera.depth_image_ideal", "camera.color_image", "camera.point_cloud",
            "camera.body_pose_in_world", "panda.state", "scene_graph.query"} <= names


def test_depth_of_a_known_box_from_a_known_pose(box_scenario):
    # Camera at phi = 0, 0.5 m above the part's centre (z = 0.13): the 60 mm cube's top face
    # (z = 0.16) is 0.47 m away, the block's top (z = 0.10) 0.53 m.
    scenario = load_scenario(box_scenario())
    diagram, context, scan, X_WS = _reach_and_scan(scenario, 0.0, 0.0)
    np.testing.assert_allclose(scan.X_WS.translation(), [0.6, 0.0, 0.63], atol=1e-3)
    depth = diagram.GetOutputPort("camera.depth_image_ideal").Eval(context).data[:, :, 0]
    K = camera_model(scenario).K
    u0, v0 = int(round(K[0, 2])), int(round(K[1, 2]))
    # Correct for the sub-millimetre IK tolerance along the optical axis.
    dz = scan.X_WS.translation()[2] - 0.63
    assert np.median(depth[v0 - 5:v0 + 5, u0 - 5:u0 + 5]) == pytest.approx(0.47 + dz, abs=1e-3)
    assert np.median(depth[v0 - 5:v0 + 5, u0 + 150:u0 + 160]) == pytest.approx(0.53 + dz, abs=1e-3)
    # The cloud of the cube's top face is centred on it: no half-pixel shift between the
    # renderer's and the back-projection's pixel conventions (it would be 0.25 mm here).
    top = scan.p_WQ[np.abs(scan.p_WQ[:, 2] - 0.16) < 1e-3]
    assert len(top) > 5000
    np.testing.assert_allclose(top[:, :2].mean(axis=0), [0.6, 0.0], atol=5e-5)
    # Noise off: the D400 output equals the rendered depth inside the range.
    np.testing.assert_array_equal(scan.depth[v0 - 5:v0 + 5, u0 - 5:u0 + 5], depth[v0 - 5:v0 + 5, u0 - 5:u0 + 5])


def test_world_cloud_lies_on_the_part_surface(demo_yaml):
    scenario = load_scenario(demo_yaml)
    scenario = _without_noise(scenario)
    _, _, scan, _ = _reach_and_scan(scenario, 55.0, -116.0)
    part = trimesh.load(scenario.part.file, force="mesh").apply_transform(pose(scenario.part.X_WP).GetAsMatrix4())
    scene = trimesh.load(scenario.scene.file, force="mesh").apply_transform(pose(scenario.scene.X_WA).GetAsMatrix4())
    d_part = _distance(part, scan.p_WQ)
    d_scene = _distance(scene, scan.p_WQ)
    on_part = d_part < np.minimum(d_scene, 0.005)
    assert on_part.sum() > 2000  # the part is seen from this view
    assert np.max(d_part[on_part]) < 1e-3
    assert np.quantile(np.minimum(d_part, d_scene), 0.999) < 1e-3


def test_depth_noise_grows_with_z_squared(box_scenario, tmp_path):
    # A wide plane seen straight down from 0.5 m and from 1.0 m: sigma_z = z^2 sigma_d / (f B).
    stds = {}
    for distance in (0.5, 1.0):
        top = 0.65 - distance
        write_box(tmp_path / "plane.stl", (1.4, 1.6, 0.1), center=(0.0, 0.0, top - 0.05))
        path = box_scenario(
            base=f"""\
scene: {{file: plane.stl, X_WA: {{translation: [0.9, 0.0, 0.0]}}}}
part: {{file: part.obj, X_WP: {{translation: [0.9, 0.7, {top}]}}}}
view_sphere: {{center: [0.45, 0.0, {top}], radius: {distance}}}
sensor: {{noise: {{enabled: true}}}}
seed: 3
""",
            name=f"plane_{distance}.yaml",
        )
        scenario = load_scenario(path)
        diagram, context, scan, _ = _reach_and_scan(scenario, 0.0, 0.0)
        ideal = diagram.GetOutputPort("camera.depth_image_ideal").Eval(context).data[:, :, 0]
        patch = (slice(260, 460), slice(500, 800))
        error = (scan.depth - ideal)[patch][scan.depth[patch] > 0]
        assert error.size > 50_000
        stds[distance] = error.std()
        K = camera_model(scenario).K
        expected = depth_sigma_m(distance, K[0, 0], 0.055, scenario.sensor.noise.sigma_disparity_px)
        assert stds[distance] == pytest.approx(expected, rel=0.1)
    assert stds[1.0] / stds[0.5] == pytest.approx(4.0, rel=0.1)


def test_d400_port_equals_the_pure_function(demo_yaml):
    scenario = load_scenario(demo_yaml)
    diagram, context, scan, _ = _reach_and_scan(scenario, 55.0, -116.0)
    ideal = diagram.GetOutputPort("camera.depth_image_ideal").Eval(context).data[:, :, 0]
    K = camera_model(scenario).K
    expected = apply_d400_effects(ideal, K, d400_effects(scenario), rng_for_image(scenario.seed, ideal))
    np.testing.assert_array_equal(scan.depth, expected)
    # The left band of the stereo non-overlap is blank.
    assert np.all(scan.depth[:, :40] == 0)


@pytest.mark.parametrize("phi_deg, theta_deg", [(5.0, 0.0), (55.0, -116.0), (40.0, 120.0), (70.0, -150.0)])
def test_ik_solution_reproduces_the_sensor_pose(demo_yaml, phi_deg, theta_deg):
    scenario = load_scenario(demo_yaml)
    diagram = make_station(scenario)
    checker = ReachabilityChecker(diagram, scenario.reachability, scenario.robot.q_home, scenario.seed)
    X_WS = view_sphere(scenario).sensor_pose(np.deg2rad(phi_deg), np.deg2rad(theta_deg))
    reach = checker.check(X_WS)
    assert reach.reachable
    # Forward kinematics through the diagram's camera port, not through the checker.
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), plant.GetModelInstanceByName("panda"), reach.q)
    X_WS_fk = diagram.GetOutputPort("camera.body_pose_in_world").Eval(context)
    assert np.linalg.norm(X_WS_fk.translation() - X_WS.translation()) <= 1e-3
    angle = (X_WS_fk.rotation().inverse() @ X_WS.rotation()).ToAngleAxis().angle()
    assert np.degrees(angle) <= 0.5
    assert reach.min_distance_m >= scenario.reachability.min_distance_m * 0.99


def test_pose_two_metres_away_is_out_of_workspace(demo_yaml):
    scenario = load_scenario(demo_yaml)
    checker = ReachabilityChecker(make_station(scenario, render=False), scenario.reachability, scenario.robot.q_home)
    reach = checker.check(RigidTransform(RotationMatrix.MakeXRotation(np.pi), [2.0, 0.0, 0.4]))
    assert not reach.reachable and reach.reason == OUT_OF_WORKSPACE and reach.q is None


def test_pose_inside_the_scene_is_in_collision(box_scenario):
    # The sensor 5 cm inside the 0.4 x 0.4 x 0.1 m block, looking down: the arm could put it
    # there, but only through the block.
    scenario = load_scenario(box_scenario())
    checker = ReachabilityChecker(make_station(scenario, render=False), scenario.reachability, scenario.robot.q_home)
    reach = checker.check(RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.55, 0.1, 0.05]))
    assert not reach.reachable and reach.reason == COLLISION


def test_reachability_is_deterministic(demo_yaml):
    scenario = load_scenario(demo_yaml)
    X_WS = view_sphere(scenario).sensor_pose(np.deg2rad(61.7), np.deg2rad(150.0))
    answers = []
    for _ in range(2):
        checker = ReachabilityChecker(make_station(scenario, render=False), scenario.reachability, scenario.robot.q_home)
        answers.append(checker.check(X_WS))
    assert answers[0].reason == answers[1].reason
    if answers[0].reachable:
        np.testing.assert_array_equal(answers[0].q, answers[1].q)


def _without_noise(scenario):
    import dataclasses

    noise = dataclasses.replace(scenario.sensor.noise, enabled=False)
    return dataclasses.replace(scenario, sensor=dataclasses.replace(scenario.sensor, noise=noise))


def _distance(mesh: trimesh.Trimesh, p: np.ndarray) -> np.ndarray:
    raycasting = o3d.t.geometry.RaycastingScene()
    raycasting.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32))
    )
    return raycasting.compute_distance(o3d.core.Tensor(p.astype(np.float32))).numpy()


def test_extra_models_are_welded_and_collide(box_scenario, tmp_path):
    # An obstacle box added as an extra model blocks a pose that is reachable without it.
    write_box(tmp_path / "obstacle.obj", (0.1, 0.1, 0.1))
    X = RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0.0, 0.5])
    plain = load_scenario(box_scenario())
    checker = ReachabilityChecker(make_station(plain, render=False), plain.reachability, plain.robot.q_home)
    assert checker.check(X).reachable
    extra = "extra_models:\n  - {name: obstacle, file: obstacle.obj, X_WM: {translation: [0.45, 0.0, 0.5]}}\n"
    blocked = load_scenario(box_scenario(extra, name="blocked.yaml"))
    diagram = make_station(blocked, render=False)
    assert diagram.GetSubsystemByName("plant").HasModelInstanceNamed("obstacle")
    checker = ReachabilityChecker(diagram, blocked.reachability, blocked.robot.q_home)
    assert checker.check(X).reason == COLLISION


def test_srdf_pairs_are_filtered_and_others_are_not(box_scenario):
    from bestview_drake.station.panda import srdf_disabled_pairs

    diagram = make_station(load_scenario(box_scenario()), render=False)
    plant = diagram.GetSubsystemByName("plant")
    context = diagram.CreateDefaultContext()
    inspector = plant.get_geometry_query_input_port().Eval(plant.GetMyContextFromRoot(context)).inspector()

    def filtered(link_a, link_b):
        (a,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(link_a))
        (b,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(link_b))
        return inspector.CollisionFiltered(a, b)

    pairs = srdf_disabled_pairs()
    assert ("panda_link0", "panda_link4") in pairs and len(pairs) >= 15
    assert all(filtered(a, b) for a, b in pairs)
    assert not filtered("panda_link1", "panda_link7")  # not in the SRDF: it must be checked
    # The camera housing collides with the scene and with the arm's forearm.
    housing = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("camera_body"))
    (link4,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("panda_link4"))
    assert housing and not inspector.CollisionFiltered(housing[0], link4)


def test_position_input_station_renders_what_the_plant_context_does(box_scenario):
    scenario = load_scenario(box_scenario())
    plain = make_station(scenario)
    driven = make_station(scenario, position_input=True)
    checker = ReachabilityChecker(plain, scenario.reachability, scenario.robot.q_home)
    reach = checker.check(view_sphere(scenario).sensor_pose(0.3, -2.0))
    assert reach.reachable
    context = plain.CreateDefaultContext()
    expected = take_scan(plain, context, reach.q)
    driven_context = driven.CreateDefaultContext()
    driven.GetInputPort("panda.position").FixValue(driven_context, reach.q)
    depth = driven.GetOutputPort("camera.depth_image").Eval(driven_context).data[:, :, 0]
    np.testing.assert_array_equal(depth, expected.depth)
    X = driven.GetOutputPort("camera.body_pose_in_world").Eval(driven_context)
    np.testing.assert_allclose(X.GetAsMatrix4(), expected.X_WS.GetAsMatrix4(), atol=1e-12)
    with pytest.raises(ValueError):
        ReachabilityChecker(driven, scenario.reachability, scenario.robot.q_home)
