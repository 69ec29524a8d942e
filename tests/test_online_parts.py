"""The parts of the online inspection, one at a time: config, truth, reader, OctoMap, OMPL, verdict, systems."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.errors import BestviewError, InspectionConfigError, ScenarioError
from bestview_drake.geometry.poses import pose_list, pose_matrix
from bestview_drake.geometry.voxels import merge_voxels
from bestview_drake.io.views_csv import ViewRecord, save_views_csv
from bestview_drake.online.mapping import scan_pieces
from bestview_drake.online.motion import (
    FOUND,
    GOAL_BLOCKED,
    START_INVALID,
    interpolate_path,
    plan_motion,
    segment_valid,
)
from bestview_drake.online.occupancy import OccupancyMap, cut_cloud, fill_shadows
from bestview_drake.online.reader import load_plan
from bestview_drake.online.verdict import deviation, within_tolerance
from bestview_drake.online.verdict_file import (
    Attempt,
    MapSummary,
    Verdict,
    load_verdict_json,
    save_verdict_json,
)
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario
from bestview_drake.scenario.inspection import RegistrationSettings
from bestview_drake.scenario.inspection import (
    FixtureConfig,
    InspectionConfig,
    MotionConfig,
    OctomapConfig,
    check_inspection_config,
)
from bestview_drake.systems.joint_path_player import JointPathPlayer
from bestview_drake.twin.cell import twin_scenario
from bestview_drake.twin.truth import ABSENT_PART_DEPTH_M, TruthError, load_truth

# Config.

def test_inspection_config_round_trips_and_lives_in_the_scenario(box_scenario):
    config = InspectionConfig(min_score=0.3, motion=MotionConfig(time_limit_s=1.5))
    again = yaml_load_typed(schema=InspectionConfig, data=yaml_dump_typed(config))
    assert again == config
    scenario = load_scenario(box_scenario("inspection: {tolerance: {translation_mm: 1.5}, octomap: {subsample: 3}, "
                                          "fixture: {margin_m: 0.015, registration: {depth_scale: false}}}\n"))
    assert scenario.inspection.fixture.margin_m == 0.015 and not scenario.inspection.fixture.registration.depth_scale
    assert scenario.inspection.tolerance.translation_mm == 1.5 and scenario.inspection.tolerance.rotation_deg == 1.0
    assert scenario.inspection.octomap.subsample == 3 and len(scenario.inspection.scan.waypoints[0]) == 7
    with pytest.raises(ScenarioError, match="unknown key 'inspection.octomap.sampling'"):
        load_scenario(box_scenario("inspection: {octomap: {sampling: 3}}\n", name="bad.yaml"))


@pytest.mark.parametrize("change, field", [
    ({"min_score": 1.5}, "inspection.min_score"),
    ({"octomap": OctomapConfig(resolution_m=0.0)}, "inspection.octomap.resolution_m"),
    ({"motion": MotionConfig(planner="PRM")}, "inspection.motion.planner"),
    ({"scan": dataclasses.replace(InspectionConfig().scan, waypoints=[[0.0, 1.0]])}, "inspection.scan.waypoints[0]"),
    ({"fixture": FixtureConfig(margin_m=-0.01)}, "inspection.fixture.margin_m"),
    ({"fixture": FixtureConfig(radius_m=math.nan)}, "inspection.fixture.radius_m"),
    ({"fixture": FixtureConfig(registration=RegistrationSettings(inlier_m=0.05))},
     "inspection.fixture.registration.inlier_m"),
    ({"fixture": FixtureConfig(registration=RegistrationSettings(min_constraint=1.5))},
     "inspection.fixture.registration.min_constraint"),
    ({"fixture": FixtureConfig(registration=RegistrationSettings(min_inliers=3))},
     "inspection.fixture.registration.min_inliers"),
    ({"uncertainty_sigmas": -1.0}, "inspection.uncertainty_sigmas"),
    ({"absent_views": 0}, "inspection.absent_views"),
])
def test_bad_inspection_values_name_the_field(change, field):
    with pytest.raises(InspectionConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        check_inspection_config(dataclasses.replace(InspectionConfig(), **change), "cell.yaml")


# Truth.

def test_demo_truth_and_its_twin(demo_yaml):
    scenario = load_scenario(demo_yaml)
    truth = load_truth(SCENES_DIR / "demo_truth.yaml")
    assert truth.part_present and truth.obstacles[0].box == [0.1, 0.1, 0.1]
    twin = twin_scenario(scenario, truth)
    assert [m.name for m in twin.extra_models] == ["cable_tray"] and twin.extra_models[0].file.endswith(".sdf")
    assert twin.seed == truth.seed and scenario.extra_models == []  # the scenario is left alone
    np.testing.assert_allclose(twin.part.X_WP.GetDeterministicValue().translation(), [0.503, 0.016, 0.0205])
    absent = twin_scenario(scenario, dataclasses.replace(truth, part_present=False, obstacles=[]))
    assert absent.part.X_WP.GetDeterministicValue().translation()[2] == -ABSENT_PART_DEPTH_M


@pytest.mark.parametrize("text, words", [
    ("obstacles: [{name: a, box: [0.1, 0.1, 0.1], file: x.obj}]\n", ["obstacles[0]", "exactly one"]),
    ("obstacles: [{name: a, box: [0.1, -0.1, 0.1]}]\n", ["obstacles[0].box", "> 0"]),
    ("obstacles: [{name: a, box: [0.1, 0.1, 0.1]}, {name: a, box: [0.1, 0.1, 0.1]}]\n", ["obstacles[1].name", "unique"]),
    ("part_pose: {}\n", ["unknown key 'part_pose'"]),
    ("obstacles: [{name: a, file: missing.obj}]\n", ["obstacles[0].file", "not found"]),
])
def test_bad_truth_files_name_the_field(tmp_path, text, words):
    path = tmp_path / "truth.yaml"
    path.write_text(text)
    with pytest.raises(TruthError) as error:
        load_truth(path)
    assert all(w in str(error.value) for w in words) and str(path) in str(error.value)


# Reader.

def _record(iteration, score, reach=1, correct=1):
    return ViewRecord(0.3, -0.35, 0.33, 0.0, 0.0, 0.0, 1.0, reach, score, 55.0, -116.0 + iteration, -score,
                      iteration, "manual", "reachable", correct=correct)


def test_reader_sorts_by_score_and_skips_unreachable_views(tmp_path):
    save_views_csv(tmp_path / "views.csv", [_record(0, 0.4), _record(1, 0.9, reach=-1), _record(2, 0.7), _record(3, 0.8, correct=0)])
    views = load_plan(tmp_path)
    assert [v.record.iteration for v in views] == [2, 0, 3]  # correct by score, then the wrong match
    assert [v.rank for v in views] == [1, 2, 3]
    np.testing.assert_allclose(views[0].X_WS.translation(), [0.3, -0.35, 0.33])
    with pytest.raises(BestviewError, match="no views.csv"):
        load_plan(tmp_path / "..")
    save_views_csv(tmp_path / "views.csv", [_record(0, 0.4, reach=-1)])
    with pytest.raises(BestviewError, match="none of its 1 views is reachable"):
        load_plan(tmp_path)


# OctoMap.

def _wall_cloud(x=1.0, half=0.2, spacing=0.005):
    g = np.arange(-half, half + 1e-9, spacing)
    y, z = np.meshgrid(g, g)
    return np.column_stack([np.full(y.size, x), y.ravel(), z.ravel()])


def _looking_along_x(p=(0.0, 0.0, 0.0)) -> RigidTransform:
    # Camera z along world x (optical axis), x along -y, y along -z.
    return RigidTransform(RollPitchYaw(-np.pi / 2, 0.0, -np.pi / 2), p)


def test_cut_cloud_subsamples_and_drops_far_points():
    X_WS = _looking_along_x()
    cloud = np.vstack([_wall_cloud(1.0), _wall_cloud(2.0), [[np.nan, 0, 0]]])
    near = cut_cloud(cloud, X_WS, subsample=1, max_depth_m=1.5)
    assert len(near) == len(_wall_cloud()) and np.all(near[:, 0] == 1.0)
    assert len(cut_cloud(cloud, X_WS, subsample=5, max_depth_m=3.0)) == math.ceil((len(cloud) - 1) / 5)


def test_octomap_marks_the_wall_and_clears_the_rays():
    occupancy = OccupancyMap(OctomapConfig(subsample=1, resolution_m=0.02, max_depth_m=3.0))
    occupancy.insert(_wall_cloud(1.0), _looking_along_x())
    centres = occupancy.voxel_centres(occupancy.occupied_voxels())
    assert len(centres) > 300 and np.all(np.abs(centres[:, 0] - 1.0) < 0.02)
    block = occupancy.observed(np.array([10, -2, -2]), (50, 4, 4))  # x from 0.2 to 1.2 m, around the axis
    assert block[:38].all()  # the rays cleared the space in front of the wall
    assert not block[-5:].any()  # behind it: unknown
    # The shadow: behind each wall voxel, along its ray, through unknown space only.
    wall = occupancy.occupied_voxels()
    filled = fill_shadows(occupancy, wall, depth_m=0.1)
    behind = occupancy.voxel_centres(filled)
    assert len(filled) > 4 * len(wall) and behind[:, 0].max() == pytest.approx(1.11, abs=0.011)
    assert behind[:, 0].min() >= 0.99  # never into the cleared space in front


def test_merge_voxels_covers_exactly():
    rng = np.random.default_rng(3)
    voxels = np.unique(rng.integers(0, 6, size=(120, 3)), axis=0)
    voxels = np.vstack([voxels, np.argwhere(np.ones((4, 3, 2), dtype=bool)) + 20])  # a solid block
    lower, upper = merge_voxels(voxels)
    covered = [tuple(v) for lo, hi in zip(lower, upper) for v in np.argwhere(np.ones(hi - lo, dtype=bool)) + lo]
    assert sorted(covered) == sorted(map(tuple, voxels))  # every voxel once, nothing else
    assert len(lower) < len(voxels)


# Motion planning (a 2-D toy: a wall with a gap).

def _wall_valid(q):
    q = np.asarray(q)
    return not (abs(q[0]) < 0.1 and q[1] < 0.6)


def test_ompl_goes_around_a_wall_deterministically():
    lower, upper = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    config = MotionConfig(time_limit_s=2.0, resolution_rad=0.01, range_rad=0.3)
    start, goal = np.array([-0.5, 0.0]), np.array([0.5, 0.0])
    assert not segment_valid(_wall_valid, start, goal, 0.01)
    plans = [plan_motion(_wall_valid, lower, upper, start, goal, config, seed=7) for _ in range(2)]
    assert plans[0].found and plans[0].reason == FOUND
    np.testing.assert_array_equal(plans[0].path, plans[1].path)  # deterministic for a seed
    dense = interpolate_path(plans[0].path, 0.01)
    assert all(_wall_valid(q) for q in dense) and np.max(np.linalg.norm(np.diff(dense, axis=0), axis=1)) <= 0.01 + 1e-12
    np.testing.assert_allclose(plans[0].path[[0, -1]], [start, goal])
    assert plan_motion(_wall_valid, lower, upper, np.array([0.0, 0.0]), goal, config, 0).reason == START_INVALID
    assert plan_motion(_wall_valid, lower, upper, start, np.array([0.05, 0.0]), config, 0).reason == GOAL_BLOCKED
    straight = plan_motion(_wall_valid, lower, upper, start, np.array([-0.5, 0.8]), config, 0)
    assert straight.found and len(straight.path) == 2


def test_scan_pieces_follow_the_path():
    path = np.array([[0.0] * 7, [1.0] + [0.0] * 6, [1.0, 1.0] + [0.0] * 5])
    pieces = scan_pieces(path, 0.02, 0.25)
    assert len(pieces) == 8
    for a, b in zip(pieces[:-1], pieces[1:]):
        np.testing.assert_array_equal(a[-1], b[0])
    np.testing.assert_allclose(np.vstack([p[1:] for p in pieces])[-1], path[-1])


# Verdict.

def test_deviation_and_tolerances():
    X_WPn = RigidTransform(RollPitchYaw(0, 0, np.radians(30)), [0.5, 0.02, 0.02]).GetAsMatrix4()
    X_PnPe = RigidTransform(RollPitchYaw(0, 0, np.radians(3)), [0.003, -0.004, 0.0]).GetAsMatrix4()
    dev = deviation(X_WPn, X_WPn @ X_PnPe)
    assert dev.distance_mm == pytest.approx(5.0) and dev.angle_deg == pytest.approx(3.0)
    np.testing.assert_allclose(dev.translation_mm, [3.0, -4.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(dev.axis, [0, 0, 1], atol=1e-9)
    assert not within_tolerance(dev, 2.0, 1.0) and within_tolerance(dev, 5.1, 3.1)
    np.testing.assert_allclose(pose_matrix(pose_list(X_WPn)), X_WPn, atol=1e-12)


def test_verdict_json_round_trips(tmp_path):
    dev = deviation(np.eye(4), np.eye(4))
    verdict = Verdict("pass", "fine", dev, 2.0, 1.0, 0.3, 1, pose_list(np.eye(4)), pose_list(np.eye(4)),
                      [Attempt(1, 55.0, -116.0, "matched", min_clearance_m=math.inf), Attempt(2, 45.0, -96.0, "blocked")],
                      MapSummary(clouds=3), 0, 120, 4.2)
    path = save_verdict_json(tmp_path / "verdict.json", verdict)
    again = load_verdict_json(path)
    assert again.status == "pass" and again.deviation == dev and again.octomap.clouds == 3
    assert again.attempts[1].outcome == "blocked" and math.isnan(again.attempts[1].score)
    assert not list(tmp_path.glob(".*"))
    (tmp_path / "bad.json").write_text('{"status": "maybe"}')
    with pytest.raises(BestviewError, match="bad.json"):
        load_verdict_json(tmp_path / "bad.json")


# Systems.

def test_joint_path_player_steps_through_the_path():
    player = JointPathPlayer(np.zeros(7), step_s=0.1)
    context = player.CreateDefaultContext()
    np.testing.assert_array_equal(player.GetOutputPort("q").Eval(context), np.zeros(7))
    path = np.outer(np.arange(4), np.ones(7))
    player.load(context, path, t0_s=1.0)
    for t, k in ((0.5, 0), (1.0, 0), (1.15, 1), (1.3, 3), (9.0, 3)):
        context.SetTime(t)
        np.testing.assert_array_equal(player.GetOutputPort("q").Eval(context), path[k])
