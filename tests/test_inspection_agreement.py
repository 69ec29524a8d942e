"""Offline and online agree (issue 23): one reachability answer per view.

The plan checks each view with `planning.reachability` on a render-free station, seeded by the
plan's seed and the view's pose; the inspection (`online.run.inspect_cell`) checks the same pose,
read back from views.csv, on the planning scene's station, seeded by the plan's seed (its
summary.json), whatever seed the inspection itself runs with.
"""

import dataclasses
import json

import numpy as np

from bestview_drake.io.views_csv import ViewRecord, load_views_csv, save_views_csv
from bestview_drake.online.manual_plan import write_manual_plan
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import load_plan, plan_seed
from bestview_drake.paths import SCENES_DIR
from bestview_drake.planning.reachability import ReachabilityChecker, reachability_checker
from bestview_drake.scenario import load_scenario

#: Views of the demo: three reachable, one not (behind the robot's reach).
VIEWS = [(55, -116, 0.30), (45, -96, 0.27), (80, 140, 0.1), (20, 0, 0.1)]


def test_views_csv_keeps_the_sensor_pose_exactly(tmp_path):
    """A pose written with 6 digits moves the sensor by up to 5e-7 m and the IK restarts with it."""
    values = dict(x=0.123456789012345, y=-0.98765432109876, z=0.5000000001, qx=0.1234567891, qy=0.2, qz=0.3,
                  qw=0.9141122956512345)
    record = ViewRecord(**values, reach=1, score=0.3, phi_deg=55.0, theta_deg=-116.0, cost=-0.3, iteration=0,
                        method="manual", reason="reachable", correct=1)
    (read,) = load_views_csv(save_views_csv(tmp_path / "views.csv", [record]))
    assert all(getattr(read, k) == v for k, v in values.items())
    assert read.score == 0.3 and read.phi_deg == 55.0


def test_the_inspection_checks_each_view_as_the_plan_did(tmp_path):
    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    planned = dataclasses.replace(scenario, seed=3)
    plan_dir = tmp_path / "plan"
    write_manual_plan(planned, VIEWS, plan_dir, reachability_checker(planned))
    (plan_dir / "summary.json").write_text(json.dumps({"seed": 3}))
    records = load_views_csv(plan_dir / "views.csv")
    offline = {(r.phi_deg, r.theta_deg): r.reach for r in records}
    assert sorted(offline.values()) == [-1, 1, 1, 1]  # the test needs both answers
    # The inspection runs with another seed (`inspect --seed 7`): its checker takes the plan's.
    inspecting = dataclasses.replace(scenario, seed=7)
    scene = PlanningScene(inspecting, inspecting.inspection.motion.margin_m)
    assert plan_seed(plan_dir) == 3
    online = ReachabilityChecker(scene.station, inspecting.reachability, inspecting.robot.q_home, plan_seed(plan_dir))
    offline_checker = reachability_checker(planned)
    for view in load_plan(plan_dir):
        a, b = offline_checker.check(view.X_WS), online.check(view.X_WS)
        assert a.reachable and b.reachable and a.reason == b.reason
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)
    assert plan_seed(tmp_path) is None  # a folder without summary.json: the inspection's own seed


def test_the_online_deviation_of_a_correct_part_is_the_plans_pose_error_at_that_view():
    """At error level none the twin is the plan's cell (same meshes, same noise seed): the online
    deviation of a correctly mounted part equals the plan's pose error at the view within 0.1 mm
    and 0.05 deg. Here the demo; every suite scene: bench/inspection/agreement.md."""
    from bestview_drake.geometry.poses import pose_error
    from bestview_drake.offline.view_pipeline import ViewTask, ViewWorker
    from bestview_drake.online.sequence import inspect
    from bestview_drake.perception.model import part_model
    from bestview_drake.scenario import pose
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell
    from bestview_drake.twin.truth import ErrorsConfig, TruthConfig

    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    config = dataclasses.replace(scenario.inspection, scan=dataclasses.replace(scenario.inspection.scan, waypoints=[]))
    scenario = dataclasses.replace(scenario, inspection=config)
    checker = reachability_checker(scenario)
    import tempfile

    with tempfile.TemporaryDirectory() as plan_dir:
        write_manual_plan(scenario, [VIEWS[0]], plan_dir, checker)
        views = load_plan(plan_dir)
    X_WPn = pose(scenario.part.X_WP).GetAsMatrix4()
    offline = ViewWorker(scenario).run(ViewTask(0, views[0].X_WS.GetAsMatrix4())).match
    plan_m, plan_deg = pose_error(offline.X_CP, X_WPn)
    cell = SimCell(real_cell(scenario, TruthConfig(errors=ErrorsConfig(level="none"))), config.motion.resolution_rad,
                   config.motion.speed_rad_s)
    verdict = inspect(scenario, views, cell.robot, cell.camera, config=config,
                      scene=PlanningScene(scenario, config.motion.margin_m), reach_check=checker.check,
                      model=part_model(scenario)).verdict
    assert offline.found and verdict.status == "pass"
    assert abs(verdict.deviation.distance_mm - 1000 * plan_m) <= 0.1
    assert abs(verdict.deviation.angle_deg - plan_deg) <= 0.05
