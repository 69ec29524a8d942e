"""Hand-eye calibration on the digital twin: rendered AprilTag images, true vs analytic mounting."""

import logging

import numpy as np
import pytest
import yaml
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.calibration.detection import detect_corners, project
from bestview_drake.calibration.io import load_recorded, save_recorded
from bestview_drake.calibration.simulation import observe, twin
from bestview_drake.calibration.solve import METHODS, REFINED, rotation_diversity_deg
from bestview_drake.calibration.tag_views import PlannedPose
from bestview_drake.calibration.target import tag_corners
from bestview_drake.calibration.workflow import calibrate_observations, simulate_observations
from bestview_drake.cli import main
from bestview_drake.errors import CalibrationError
from bestview_drake.geometry.poses import pose_error
from bestview_drake.geometry.transforms import schema_transform
from bestview_drake.io.calibration_file import load_calibrated_X_ES
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario import overlay_of
from bestview_drake.scenario.calibration import X_ES_ANALYTIC, CalibrationConfig, calibration_settings

CONFIG = CalibrationConfig()  # 15 poses, 0.3 px corner noise, the D415's 1280 x 720


@pytest.fixture(scope="module")
def scenario(demo_yaml):
    return load_scenario(demo_yaml)


@pytest.fixture(scope="module")
def simulated(scenario):
    return simulate_observations(scenario, CONFIG)


@pytest.fixture(scope="module")
def result(simulated):
    return calibrate_observations(simulated.observations, simulated.intrinsics, CONFIG, pose(CONFIG.X_SC))


def test_recovers_the_true_mounting_within_1_mm_and_0_1_deg(simulated, result):
    assert len(simulated.observations) == 15 and len(result.used) == 15 and not result.skipped
    dp, dr = pose_error(result.X_ES, simulated.X_ES_true)
    logging.getLogger(__name__).info("15 poses, 0.3 px: error %.3f mm, %.4f deg", 1000 * dp, dr)
    assert dp < 1e-3 and dr < 0.1, (dp, dr)
    # The analytic mounting the poses were planned with is measurably wrong; the result is not it.
    analytic_dp, analytic_dr = pose_error(X_ES_ANALYTIC, simulated.X_ES_true)
    assert analytic_dp > 3 * dp and analytic_dr > 3 * dr
    # Every method is reported, with its residuals; the refinement explains the corners best.
    assert set(result.estimates) == {*METHODS, REFINED}
    assert result.refined.rms_reprojection_px == min(e.rms_reprojection_px for e in result.estimates.values())
    assert result.refined.rms_reprojection_px == pytest.approx(CONFIG.detection.pixel_noise_px * np.sqrt(2), rel=0.3)


def test_factory_transform_of_equation_5_3_is_applied(scenario):
    # A colour camera 15 mm beside the depth origin (as a D415's RGB module): the twin renders from
    # X_ES_true X_SC; the solve finds that colour mounting, and equation 5.3 gives back X_ES_true.
    X_SC = RigidTransform(RollPitchYaw(np.radians([0.3, -0.2, 0.1])), [0.015, 0.0, 0.0])
    config = calibration_settings([overlay_of(
        {"X_SC": schema_transform(X_SC), "render_width": 640, "render_height": 360, "poses.num_poses": 10})])
    simulated = simulate_observations(scenario, config)
    result = calibrate_observations(simulated.observations, simulated.intrinsics, config, X_SC)
    dp, dr = pose_error(result.X_ES, simulated.X_ES_true)
    assert dp < 1e-3 and dr < 0.15, (dp, dr)
    assert pose_error(result.refined.X_EC, simulated.X_ES_true @ X_SC)[0] < 1e-3
    assert pose_error(result.refined.X_EC, simulated.X_ES_true)[0] > 0.01


def test_rendered_tag_corners_are_where_the_true_camera_sees_them(scenario, simulated):
    # The board's texture and the intrinsics' pixel convention: the detector finds the corners of
    # the rendered tag within a tenth of a pixel of their projection from the twin's true camera.
    X_WT, X_WB = pose(CONFIG.target.X_WT), pose(scenario.robot.X_WB)
    p_TQ = np.c_[tag_corners(CONFIG.target.size_m), np.ones(4)].T
    for observation in simulated.observations[:5]:
        X_WC = X_WB @ observation.X_BE @ simulated.X_ES_true @ pose(CONFIG.X_SC)
        p_CQ = ((X_WC.inverse() @ X_WT).GetAsMatrix4() @ p_TQ)[:3].T
        corners = detect_corners(observation.image, CONFIG.target.tag_id)
        assert np.max(np.abs(corners - project(p_CQ, simulated.intrinsics))) < 0.1


def test_poses_are_spread_in_rotation(simulated):
    first, second = rotation_diversity_deg([o.X_BE for o in simulated.observations])
    assert second > 10.0
    assert [p.name for p in simulated.planned] == [o.name for o in simulated.observations]


def test_image_without_the_tag_is_skipped_with_a_warning(scenario, simulated, result, caplog):
    cell = twin(scenario, CONFIG)
    (away,), _ = observe(cell.robot, cell.camera, [PlannedPose("home", None, np.array(scenario.robot.q_home))])
    observations = [*simulated.observations[:7], away, *simulated.observations[7:]]
    with caplog.at_level(logging.WARNING):
        with_away = calibrate_observations(observations, simulated.intrinsics, CONFIG, pose(CONFIG.X_SC))
    assert "tag 0 not visible in image home: skipped" in caplog.text
    assert with_away.skipped == ("home",) and len(with_away.used) == 15
    np.testing.assert_allclose(with_away.X_ES.GetAsMatrix4(), result.X_ES.GetAsMatrix4(), atol=1e-12)
    # With only two usable images left, the error says what to change.
    with pytest.raises(CalibrationError, match=r"only 2 usable poses .* at least 3: add poses"):
        calibrate_observations([*simulated.observations[:2], away], simulated.intrinsics, CONFIG, pose(CONFIG.X_SC))


def test_recorded_files_give_the_same_result(simulated, result, tmp_path):
    folder = save_recorded(tmp_path / "recorded", simulated.observations, simulated.intrinsics, pose(CONFIG.X_SC))
    observations, intrinsics, X_SC = load_recorded(
        folder / "images", folder / "robot_poses.csv", folder / "intrinsics.yaml")
    again = calibrate_observations(observations, intrinsics, CONFIG, X_SC)
    assert again.used == result.used
    dp, dr = pose_error(again.X_ES, result.X_ES)
    assert dp < 1e-9 and dr < 1e-7


def test_cli_simulate_then_the_recorded_files(demo_yaml, tmp_path, capsys):
    # The two commands of the issue; the second runs on what the first wrote.
    sim = tmp_path / "sim"
    assert main(["calibrate", str(demo_yaml), "--simulate", "--poses", "15", "--out", str(sim)]) == 0
    out = capsys.readouterr().out
    assert "15 of 15 images used" in out and "refined" in out and "bestview calibrate --images" in out
    record = yaml.safe_load((sim / "calibration.yaml").read_text().replace("!Rpy", ""))
    assert record["residuals"]["error_translation_m"] < 1e-3 and record["residuals"]["error_rotation_deg"] < 0.1
    assert set(record["methods"]) == {*METHODS, REFINED}
    rec = sim / "recorded"
    assert main([
        "calibrate", "--images", str(rec / "images"), "--robot-poses", str(rec / "robot_poses.csv"),
        "--intrinsics", str(rec / "intrinsics.yaml"), "--tag-size", "0.08", "--pixel-noise", "0.3",
        "--seed", "0", "--out", str(tmp_path / "files"),
    ]) == 0
    dp, dr = pose_error(load_calibrated_X_ES(tmp_path / "files" / "calibration.yaml"), load_calibrated_X_ES(sim / "calibration.yaml"))
    assert dp < 1e-9 and dr < 1e-7
    assert not list(sim.glob(".*")) and not list((rec / "images").glob(".*"))


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    assert main(["calibrate", "--images", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "also give --robot-poses and --intrinsics" in capsys.readouterr().err
    (tmp_path / "poses.csv").write_text("image,x,y,z,qx,qy,qz,qw\n")
    (tmp_path / "cam.yaml").write_text("width: 64\nheight: 48\nfx: 50\nfy: 50\ncx: 32\ncy: 24\n")
    args = ["calibrate", "--images", str(tmp_path), "--robot-poses", str(tmp_path / "poses.csv"),
            "--intrinsics", str(tmp_path / "cam.yaml"), "--out", str(tmp_path / "out")]
    assert main(args) == 2
    assert "give --tag-size" in capsys.readouterr().err
    assert main([*args, "--tag-size", "0.06"]) == 2
    assert "poses.csv: no poses listed" in capsys.readouterr().err
