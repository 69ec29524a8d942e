"""The hardware seam (bestview_drake/hardware): a recording of a cell, replayed through the same workflow.

First the format on a small cell written in numpy (a robot whose flange follows its first joint,
a camera that sees a plane with a hole): what is recorded comes back, and a workflow that asks
for something else than the recording holds gets an error naming the manifest and the step.
Then the twin: an inspection, a calibration and a reconstruction recorded on it and replayed
give the same verdict, the same mounting, the same cloud.
"""

import dataclasses
import json
import math

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.cli import main
from bestview_drake.hardware.interfaces import CameraIntrinsics, Capture, Execution, depth_points
from bestview_drake.hardware.record import MANIFEST, Recording
from bestview_drake.hardware.replay import ReplayCell, ReplayError
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario

INTRINSICS = CameraIntrinsics.pinhole(6, 4, np.array([[5.0, 0, 2.5], [0, 5.0, 1.5], [0, 0, 1]]))


class PlaneCell:
    """A cell in numpy: the flange at x = q[0] (metres) above the base; the camera sees a plane
    0.5 m away with one pixel without a return, and a colour image of the joint's value."""

    def __init__(self):
        self.q = np.zeros(7)
        self.robot, self.camera = self, self

    def joints(self):
        return self.q.copy()

    def X_BE(self):
        return RigidTransform([self.q[0], 0.0, 0.0])

    def move_to(self, q):
        self.q = np.asarray(q, dtype=float).copy()
        return Execution(True, 1, 0, math.inf, self.q.copy())

    def execute(self, path):
        self.q = np.asarray(path, dtype=float)[-1].copy()
        stopped = self.q[1] > 1.0  # beyond 1 rad on joint 2, a protective stop
        return Execution(not stopped, len(path), int(stopped), 0.01, self.q.copy(), "protective stop" if stopped else "")

    def capture(self):
        depth = np.full((4, 6), 0.5 + self.q[0], dtype=np.float32)
        depth[0, 0] = 0.0
        color = np.full((4, 6, 3), int(100 * self.q[0]) % 256, dtype=np.uint8)
        return Capture(depth, INTRINSICS, RigidTransform(RollPitchYaw(0.1, 0, 0), [self.q[0], 0, 1]), color, INTRINSICS)


def _workflow(robot, camera):
    """A small workflow: two moves and a path, three captures."""
    out = []
    for q0 in (0.1, 0.2):
        execution = robot.move_to(np.r_[q0, np.zeros(6)])
        out.append((execution, robot.X_BE(), camera.capture()))
    execution = robot.execute(np.array([robot.joints(), np.r_[0.3, 1.5, np.zeros(5)]]))
    out.append((execution, robot.X_BE(), camera.capture()))
    return out


@pytest.fixture()
def recorded(tmp_path):
    cell = PlaneCell()
    with Recording(tmp_path / "rec", cell.robot, cell.camera) as recording:
        taken = _workflow(recording.robot, recording.camera)
    return tmp_path / "rec", taken


def test_depth_points_back_project_row_by_row():
    depth = np.zeros((4, 6), dtype=np.float32)
    depth[1, 4], depth[3, 0], depth[2, 2] = 0.5, 2.0, np.inf
    p = depth_points(depth, INTRINSICS)
    np.testing.assert_allclose(p, [[(4 - 2.5) * 0.5 / 5, (1 - 1.5) * 0.5 / 5, 0.5], [(0 - 2.5) * 2 / 5, (3 - 1.5) * 2 / 5, 2.0]])
    with pytest.raises(ValueError, match="does not match"):
        depth_points(depth.T, INTRINSICS)


def test_a_replay_serves_what_was_recorded(recorded):
    folder, taken = recorded
    replay = ReplayCell(folder)
    np.testing.assert_array_equal(replay.robot.joints(), np.zeros(7))
    again = _workflow(replay.robot, replay.camera)
    assert replay.remaining == 0
    for (execution, X_BE, capture), (execution_r, X_BE_r, capture_r) in zip(taken, again):
        assert execution_r.completed == execution.completed and execution_r.reason == execution.reason
        assert (execution_r.configurations, execution_r.contacts) == (execution.configurations, execution.contacts)
        assert execution_r.min_distance_m == execution.min_distance_m  # inf and 0.01 written exactly
        np.testing.assert_array_equal(execution_r.q, execution.q)
        assert X_BE_r.IsExactlyEqualTo(X_BE) and capture_r.X_WS.IsExactlyEqualTo(capture.X_WS)
        np.testing.assert_array_equal(capture_r.depth, capture.depth)
        np.testing.assert_array_equal(capture_r.color, capture.color)
        np.testing.assert_array_equal(capture_r.intrinsics.K, INTRINSICS.K)
        np.testing.assert_array_equal(capture_r.p_WQ, capture.p_WQ)
        assert len(capture_r.p_WQ) == 23  # the pixel without a return left out
    assert not again[-1][0].completed  # the recorded protective stop stops the replay too
    np.testing.assert_array_equal(replay.robot.joints(), taken[-1][0].q)


def test_a_replay_refuses_another_workflow(recorded):
    folder, _ = recorded
    manifest = str(folder / MANIFEST)
    replay = ReplayCell(folder)
    with pytest.raises(ReplayError, match=r"recording.json: steps\[0\].goal: the workflow commanded .*\(0.05 rad apart"):
        replay.robot.move_to(np.r_[0.15, np.zeros(6)])
    replay = ReplayCell(folder)
    with pytest.raises(ReplayError) as error:
        replay.camera.capture()
    assert str(error.value).startswith(f"{manifest}: steps[0].step: the recording holds a move")
    replay = ReplayCell(folder)
    _workflow(replay.robot, replay.camera)
    with pytest.raises(ReplayError, match="the recording ends after 6 steps"):
        replay.camera.capture()


def test_a_depth_png_in_millimetres_and_bad_fields(recorded):
    folder, taken = recorded
    manifest = json.loads((folder / MANIFEST).read_text())
    step = manifest["steps"][1]
    depth_mm = np.round(np.load(folder / step["depth"]) * 1000).astype(np.uint16)
    cv2.imwrite(str(folder / "frames" / "000_depth.png"), depth_mm)
    step.update(depth="frames/000_depth.png", depth_scale_m=0.001)
    (folder / MANIFEST).write_text(json.dumps(manifest))
    replay = ReplayCell(folder)
    replay.robot.move_to(np.r_[0.1, np.zeros(6)])
    capture = replay.camera.capture()
    assert np.max(np.abs(capture.p_WQ - taken[0][2].p_WQ)) < 0.0005
    # A missing image, a pose that is not one: each named by file and field.
    step["color"] = "frames/nowhere.png"
    manifest["steps"][0]["X_BE"] = [1, 2, 3]
    (folder / MANIFEST).write_text(json.dumps(manifest))
    replay = ReplayCell(folder)
    with pytest.raises(ReplayError, match=r"recording.json: steps\[0\].X_BE: expected a 4x4 rigid transform"):
        replay.robot.move_to(np.r_[0.1, np.zeros(6)])
    manifest["steps"][0]["X_BE"] = [0.1, 0, 0, 0, 0, 0, 1]  # x y z qx qy qz qw
    (folder / MANIFEST).write_text(json.dumps(manifest))
    replay = ReplayCell(folder)
    replay.robot.move_to(np.r_[0.1, np.zeros(6)])
    assert replay.robot.X_BE().IsNearlyEqualTo(taken[0][1], 1e-15)
    with pytest.raises(ReplayError, match=r"steps\[1\].color: .*nowhere.png: no such file"):
        replay.camera.capture()
    (folder / MANIFEST).write_text('{"format": "bestview_drake recording", "steps": []}')
    with pytest.raises(ReplayError, match="recording.json: initial: missing"):
        ReplayCell(folder)
    with pytest.raises(ReplayError, match="no such file"):
        ReplayCell(folder / "elsewhere")


# The twin, recorded and replayed through the same workflows.

@pytest.fixture(scope="module")
def demo():
    return load_scenario(SCENES_DIR / "demo.yaml")


def test_an_inspection_replayed_gives_the_same_verdict(demo, tmp_path):
    from pydrake.common.schema import Transform

    from bestview_drake.online.manual_plan import write_manual_plan
    from bestview_drake.online.run import replay_inspection, run_inspection
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.scenario import pose
    from bestview_drake.twin.truth import TruthConfig

    inspection = demo.inspection
    inspection = dataclasses.replace(
        inspection, octomap=dataclasses.replace(inspection.octomap, update_rate_hz=1.0),
        motion=dataclasses.replace(inspection.motion, time_limit_s=3.0))
    scenario = dataclasses.replace(demo, inspection=inspection)
    write_manual_plan(scenario, [(55, -116, 0.30), (55, -96, 0.29)], tmp_path / "plan", reachability_checker(scenario))
    # The part 3 mm off: a fail with a deviation.
    X_WP = pose(scenario.part.X_WP)
    truth = TruthConfig(part_X_WP=Transform(RigidTransform(X_WP.rotation(), X_WP.translation() + [0.003, 0, 0])))
    twin = run_inspection(scenario, tmp_path / "plan", truth, tmp_path / "twin", record=tmp_path / "rec", bag=True)
    # The session's ROS 2 bag (tests/test_rosbag.py: its topics) here, the recorded folder by the command below.
    replay = replay_inspection(scenario, tmp_path / "plan", tmp_path / "rec" / "bag", tmp_path / "replay")
    a, b = twin.inspection.verdict, replay.inspection.verdict
    assert a.status == "fail" and b.status == a.status and b.reason == a.reason
    assert b.deviation.distance_mm == pytest.approx(a.deviation.distance_mm, abs=1e-9)
    assert b.deviation.angle_deg == pytest.approx(a.deviation.angle_deg, abs=1e-9)
    assert (b.executed_configurations, b.contacts) == (a.executed_configurations, a.contacts)
    assert dataclasses.replace(b.octomap, time_s=0.0) == dataclasses.replace(a.octomap, time_s=0.0)
    steps = json.loads((tmp_path / "rec" / MANIFEST).read_text())["steps"]
    assert sum(s["step"] == "capture" for s in steps) >= 2 and all(s["command"] == "execute" for s in steps if s["step"] == "move")
    # The command replays it too (exit status 1: fail); --truth is the twin's, not a recording's.
    from bestview_drake.online.verdict_file import load_verdict_json
    from bestview_drake.scenario import dump_scenario

    (tmp_path / "cell.yaml").write_text(dump_scenario(scenario))
    command = ["inspect", str(tmp_path / "cell.yaml"), "--plan", str(tmp_path / "plan"), "--replay", str(tmp_path / "rec"),
               "--no-meshcat"]
    assert main([*command, "--out", str(tmp_path / "cli")]) == 1
    assert load_verdict_json(tmp_path / "cli" / "verdict.json").deviation.distance_mm == pytest.approx(
        a.deviation.distance_mm, abs=1e-9)
    assert main([*command, "--truth", str(SCENES_DIR / "demo_truth.yaml"), "--out", str(tmp_path / "cli2")]) == 2
    # Another plan asks for another motion than the recording holds.
    write_manual_plan(scenario, [(45, -116, 0.30)], tmp_path / "other", reachability_checker(scenario))
    with pytest.raises(ReplayError, match="goal: the workflow commanded"):
        replay_inspection(scenario, tmp_path / "other", tmp_path / "rec")


def test_a_calibration_replayed_gives_the_same_mounting(demo_yaml, tmp_path, capsys):
    from bestview_drake.io.calibration_file import load_calibrated_X_ES

    small = ["--poses", "6", "--render-size", "640", "360"]
    assert main(["calibrate", str(demo_yaml), "--simulate", *small, "--record", str(tmp_path / "rec"),
                 "--out", str(tmp_path / "twin")]) == 0
    assert main(["calibrate", str(demo_yaml), "--replay", str(tmp_path / "rec"), *small, "--pixel-noise", "0.3",
                 "--out", str(tmp_path / "replay")]) == 0
    X_twin = load_calibrated_X_ES(tmp_path / "twin" / "calibration.yaml")
    X_replay = load_calibrated_X_ES(tmp_path / "replay" / "calibration.yaml")
    np.testing.assert_allclose(X_replay.GetAsMatrix4(), X_twin.GetAsMatrix4(), atol=1e-12)
    steps = json.loads((tmp_path / "rec" / MANIFEST).read_text())["steps"]
    assert [s["step"] for s in steps] == ["move", "capture"] * 6 and all(s["color"] for s in steps[1::2])
    # A seventh pose planned (the first six are the same): the recording has no seventh.
    capsys.readouterr()
    assert main(["calibrate", str(demo_yaml), "--replay", str(tmp_path / "rec"), "--poses", "7",
                 "--render-size", "640", "360", "--out", str(tmp_path / "more")]) == 2
    assert "recording.json: steps: the recording ends after 12 steps" in capsys.readouterr().err
    # --record records the twin, not a replay.
    assert main(["calibrate", str(demo_yaml), "--replay", str(tmp_path / "rec"), "--record", str(tmp_path / "again"),
                 "--out", str(tmp_path / "again_out")]) == 2
    assert "--record: records the twin; give --simulate too" in capsys.readouterr().err


def test_a_reconstruction_replayed_gives_the_same_cloud(demo_yaml, tmp_path):
    from bestview_drake.io.pointclouds import load_ply

    truth = str(SCENES_DIR / "demo_truth.yaml")
    common = ["--auto", "--scans", "3", "--no-mesh", "--truth", truth]
    assert main(["reconstruct", str(demo_yaml), *common, "--record", str(tmp_path / "rec"), "--out", str(tmp_path / "twin")]) == 0
    assert main(["reconstruct", str(demo_yaml), *common, "--replay", str(tmp_path / "rec"), "--out", str(tmp_path / "replay")]) == 0
    (a, _), (b, _) = load_ply(tmp_path / "twin" / "scene.ply"), load_ply(tmp_path / "replay" / "scene.ply")
    assert len(a) > 10_000
    np.testing.assert_array_equal(b, a)
    summaries = [json.loads((tmp_path / d / "summary.json").read_text()) for d in ("twin", "replay")]
    assert summaries[1]["error_vs_true_surface"] == summaries[0]["error_vs_true_surface"]
    assert summaries[1]["mode"].startswith("replay of ") and summaries[0]["mode"] == "twin, automatic path"
    assert main(["reconstruct", str(demo_yaml), *common, "--replay", str(tmp_path / "rec"), "--record",
                 str(tmp_path / "again"), "--out", str(tmp_path / "again_out")]) == 2
