"""The online inspection on the demo cell against its digital twin (acceptance tests of issue 5).

A hand-made plan of five views around phi 55, theta -116 deg (the best view of the demo) stands in
for `bestview plan`. The mapping runs the default scan trajectory at 1 cloud per second (9 clouds)
to keep the tests fast; the tests that need no map skip it.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.cli import main
from bestview_drake.geometry.poses import pose_matrix
from bestview_drake.online.manual_plan import write_manual_plan
from bestview_drake.online.motion import interpolate_path, segment_valid
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import load_plan
from bestview_drake.online.sequence import inspect, part_model
from bestview_drake.online.verdict_file import (
    ABSENT,
    BLOCKED,
    FAIL,
    MATCHED,
    MISSING,
    PASS,
    load_verdict_json,
)
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.metrics import rotation_error_deg
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import dump_scenario, load_scenario, pose
from bestview_drake.twin.cell import real_cell, twin_scenario
from bestview_drake.twin.sim import SimCell
from bestview_drake.twin.truth import ObstacleConfig, TruthConfig, load_truth

PLAN_VIEWS = [(55, -116, 0.30), (55, -96, 0.29), (45, -116, 0.28), (45, -96, 0.27), (65, -116, 0.26)]
BOX_ACROSS_THE_PATH = ([0.10, 0.10, 0.10], [0.38, -0.20, 0.47])  # as in scenes/demo_truth.yaml


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo scenario (mapping at 1 Hz), its plan, planning scene, IK checker and part model."""
    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    inspection = scenario.inspection
    inspection = dataclasses.replace(
        inspection, octomap=dataclasses.replace(inspection.octomap, update_rate_hz=1.0),
        motion=dataclasses.replace(inspection.motion, time_limit_s=3.0))
    scenario = dataclasses.replace(scenario, inspection=inspection)
    checker = reachability_checker(scenario)
    plan_dir = tmp_path_factory.mktemp("plan")
    write_manual_plan(scenario, PLAN_VIEWS, plan_dir, checker)
    return dict(scenario=scenario, checker=checker, plan_dir=plan_dir, views=load_plan(plan_dir),
                scene=PlanningScene(scenario, inspection.motion.margin_m), model=part_model(scenario))


def _inspect(demo, truth: TruthConfig, mapping: bool = True):
    scenario = demo["scenario"]
    config = scenario.inspection
    if not mapping:
        config = dataclasses.replace(config, scan=dataclasses.replace(config.scan, waypoints=[]))
    cell = SimCell(real_cell(scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
    inspection = inspect(scenario, demo["views"], cell.robot, cell.camera, config=config, scene=demo["scene"],
                         reach_check=demo["checker"].check, model=demo["model"])
    return inspection, cell


def _box(name, size, centre) -> ObstacleConfig:
    return ObstacleConfig(name=name, box=list(size), X_WO=Transform(RigidTransform(centre)))


def test_the_twin_stops_the_robot_at_the_first_contact(demo):
    scenario = demo["scenario"]
    cell = SimCell(real_cell(scenario, TruthConfig(obstacles=[_box("tray", *BOX_ACROSS_THE_PATH)])), 0.02, 0.5)
    q_goal = demo["checker"].check(demo["views"][0].X_WS).q
    execution = cell.robot.execute(np.array([cell.robot.joints(), q_goal]))
    assert not execution.completed and execution.contacts == 1 and execution.min_distance_m <= 0
    assert "tray" in execution.reason
    assert 0 < execution.configurations < len(interpolate_path(np.array([scenario.robot.q_home, q_goal]), 0.02))
    np.testing.assert_array_equal(cell.robot.joints(), execution.q)  # it stays where it stopped


def test_box_across_the_straight_path_is_mapped_avoided_and_never_touched(demo):
    scenario, scene = demo["scenario"], demo["scene"]
    size, centre = BOX_ACROSS_THE_PATH
    truth = TruthConfig(obstacles=[_box("tray", size, centre)])
    # Without the map the straight joint path from home to the best view runs through the box.
    q_home = np.asarray(scenario.robot.q_home)
    q_goal = demo["checker"].check(demo["views"][0].X_WS).q
    truth_scene = PlanningScene(twin_scenario(scenario, truth), 0.0)
    straight = interpolate_path(np.array([q_home, q_goal]), 0.02)
    assert min(truth_scene.clearance(q, 0.05) for q in straight) < 0
    assert segment_valid(PlanningScene(scenario, 0.01).is_valid, q_home, q_goal, 0.02)  # the CAD does not know it

    inspection, cell = _inspect(demo, truth)
    obstacle_map = inspection.obstacle_map
    # The OctoMap sees the box: its unexpected voxels lie on the box (within a voxel).
    seen = obstacle_map.summary.unexpected_voxels
    assert seen > 100
    lo, hi = np.subtract(centre, np.divide(size, 2)), np.add(centre, np.divide(size, 2))
    centres = obstacle_map.occupancy.voxel_centres(obstacle_map.obstacle_voxels)
    on_box = np.all((centres > lo - 0.011) & (centres < hi + 0.011), axis=1)
    assert on_box.sum() >= seen  # every seen voxel (its shadow may reach beyond the box)
    assert not segment_valid(scene.is_valid, q_home, q_goal, 0.02)  # the planner now knows
    # The motion goes around it: no executed configuration touches the box (or anything else).
    verdict = inspection.verdict
    assert verdict.attempts[0].outcome == MATCHED and verdict.status == PASS
    assert verdict.attempts[0].path_length_rad > np.linalg.norm(q_goal - q_home)
    log = cell.monitor_log()
    assert verdict.contacts == 0 and log.contacts == 0 and log.min_distance_m > 0
    assert log.checked == verdict.executed_configurations > 100


def test_the_best_view_blocked_by_a_box_makes_the_tool_take_the_next_view(demo):
    X_WS = demo["views"][0].X_WS
    truth = TruthConfig(obstacles=[_box("lamp", [0.08, 0.08, 0.08], X_WS.translation())])
    inspection, cell = _inspect(demo, truth)
    verdict = inspection.verdict
    assert verdict.attempts[0].outcome == BLOCKED and "OctoMap" in verdict.attempts[0].detail
    assert verdict.view_rank == 2 and verdict.status == PASS
    assert verdict.contacts == 0 and cell.monitor_log().contacts == 0


def test_a_part_mis_mounted_by_5_mm_and_3_deg_fails_with_its_deviation(demo):
    scenario = demo["scenario"]
    axis = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    X_PnPt = RigidTransform(RotationMatrix(AngleAxis(np.radians(3.0), axis)), [0.003, -0.004, 0.0])
    X_WPt = pose(scenario.part.X_WP) @ X_PnPt
    inspection, _ = _inspect(demo, TruthConfig(part_X_WP=Transform(X_WPt)), mapping=False)
    verdict = inspection.verdict
    assert verdict.status == FAIL
    dev = verdict.deviation
    assert np.linalg.norm(np.subtract(dev.translation_mm, 1000 * X_PnPt.translation())) <= 1.0
    X_WPe = pose_matrix(verdict.X_WP_estimated)
    assert rotation_error_deg(X_WPe[:3, :3], X_WPt.rotation().matrix()) <= 0.5
    assert abs(dev.distance_mm - 5.0) <= 1.0 and abs(dev.angle_deg - 3.0) <= 0.5


def test_a_part_turned_a_quarter_about_its_axis_fails_with_that_turn(demo):
    """The near-nominal search's mis-fit of a turned part may score above min_score; the free
    search, run on every scan, fits it better and its pose is the one judged (issue 13)."""
    X_PnPt = RigidTransform(RotationMatrix(AngleAxis(np.pi / 2, [0.0, 0.0, 1.0])), [0.0, 0.0, 0.0])
    X_WPt = pose(demo["scenario"].part.X_WP) @ X_PnPt
    inspection, _ = _inspect(demo, TruthConfig(part_X_WP=Transform(X_WPt)), mapping=False)
    verdict = inspection.verdict
    assert verdict.status == FAIL and abs(verdict.deviation.angle_deg - 90.0) < 1.0
    assert verdict.deviation.distance_mm < 1.0
    assert rotation_error_deg(pose_matrix(verdict.X_WP_estimated)[:3, :3], X_WPt.rotation().matrix()) < 1.0


def test_a_correctly_mounted_part_passes(demo):
    inspection, _ = _inspect(demo, TruthConfig(), mapping=False)
    verdict = inspection.verdict
    assert verdict.status == PASS and verdict.view_rank == 1
    assert verdict.deviation.distance_mm < 1.0 and verdict.deviation.angle_deg < 0.5
    assert verdict.score >= demo["scenario"].inspection.min_score


def test_a_missing_part_is_missing_never_a_deviation(demo):
    inspection, _ = _inspect(demo, TruthConfig(part_present=False), mapping=False)
    verdict = inspection.verdict
    assert verdict.status == MISSING
    assert verdict.deviation is None and verdict.deviation_base is None and verdict.X_WP_estimated == []
    assert [a.outcome for a in verdict.attempts] == [ABSENT, ABSENT]  # inspection.absent_views (2)


def test_cli_inspect_writes_the_verdict(demo, tmp_path, capsys):
    scenario_file = tmp_path / "cell.yaml"
    scenario_file.write_text(dump_scenario(demo["scenario"]))  # absolute mesh paths, mapping at 1 Hz
    out = tmp_path / "inspect"
    status = main(["inspect", str(scenario_file), "--plan", str(demo["plan_dir"]),
                   "--truth", str(SCENES_DIR / "demo_truth.yaml"), "--out", str(out), "--no-meshcat"])
    printed = capsys.readouterr().out
    assert status == 1 and "FAIL" in printed  # demo_truth.yaml: mis-mounted by 5 mm and 3 deg
    verdict = load_verdict_json(out / "verdict.json")
    truth = load_truth(SCENES_DIR / "demo_truth.yaml")
    assert verdict.status == FAIL and verdict.contacts == 0
    assert abs(verdict.deviation.distance_mm - 5.0) < 1.0 and abs(verdict.deviation.angle_deg - 3.0) < 0.5
    assert (out / "scan.ply").is_file() and (out / "octomap.bt").is_file() and not list(out.glob(".*"))
    assert truth.obstacles[0].name == "cable_tray"
    assert main(["inspect", str(scenario_file), "--plan", str(tmp_path / "none"), "--no-meshcat"]) == 2
