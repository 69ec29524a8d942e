"""Hand-eye calibration, pure parts: the tag target, detection, AX = XB, files, settings."""

import dataclasses
import logging

import cv2
import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from bestview_drake.calibration.detection import CameraIntrinsics, detect_tag, estimate_tag_pose, project
from bestview_drake.calibration.io import (
    calibration_file,
    load_intrinsics,
    load_recorded,
    save_calibration,
    save_intrinsics,
    save_recorded,
    save_robot_poses,
)
from bestview_drake.calibration.observation import Observation
from bestview_drake.calibration.tag_views import candidate_views, tag_visible
from bestview_drake.calibration.solve import (
    METHODS,
    REFINED,
    HandEyeSample,
    calibrate,
    check_samples,
)
from bestview_drake.calibration.target import TagSpec, tag_corners, tag_image, write_board_model
from bestview_drake.errors import CalibrationError, ScenarioError
from bestview_drake.geometry.poses import pose_error
from bestview_drake.io.calibration_file import load_calibrated_X_ES, load_calibration
from bestview_drake.io.robot_poses_csv import load_robot_poses
from bestview_drake.io.typed_yaml import read_yaml_file
from bestview_drake.paths import MODELS_DIR, SCENES_DIR
from bestview_drake.scenario import dump_scenario, load_scenario, pose, scenario_from_text
from bestview_drake.scenario.calibration import (
    X_ES_ANALYTIC,
    X_ES_TRUE,
    CalibrationConfig,
    PosesConfig,
    calibration_settings,
)
from bestview_drake.sensing.realsense import intrinsics

CAMERA = CameraIntrinsics.pinhole(1280, 720, intrinsics(1280, 720, 69.4, 42.5))
X_SC_D415 = RigidTransform(RollPitchYaw(np.radians([0.3, -0.2, 0.1])), [0.015, 0.0, 0.0])  # an RGB module's offset


def _render_tag(X_CT: RigidTransform, spec: TagSpec = TagSpec(), camera: CameraIntrinsics = CAMERA) -> np.ndarray:
    """A (H, W) grey image of the board seen from the camera: the tag plane's homography."""
    board = tag_image(spec)
    n, side = board.shape[0], spec.board_side_m
    A = np.array([[side / n, 0, side / (2 * n) - side / 2], [0, -side / n, side / 2 - side / (2 * n)], [0, 0, 1]])
    M = X_CT.GetAsMatrix4()
    H = camera.K @ np.column_stack([M[:3, 0], M[:3, 1], M[:3, 3]]) @ A
    return cv2.warpPerspective(board, H, (camera.width, camera.height), flags=cv2.INTER_LINEAR, borderValue=150)


def _synthetic_samples(n: int, X_EC: RigidTransform, rng, noise_px: float = 0.0, rotate: bool = True):
    """Samples of a tag at X_BT seen from n end-effector poses: X_CT and the corners exact (plus noise)."""
    X_BT = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.4, 0.3, 0.0])
    samples = []
    for i in range(n):
        rpy = rng.uniform(-0.4, 0.4, 3) if rotate else np.zeros(3)
        X_TC = RigidTransform(RollPitchYaw(np.pi + rpy[0], rpy[1], rpy[2]), [*rng.uniform(-0.05, 0.05, 2), 0.35])
        if not rotate:
            X_TC = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [*rng.uniform(-0.05, 0.05, 2), 0.35])
        X_BE = X_BT @ X_TC @ X_EC.inverse()
        X_CT = X_TC.inverse()
        corners = project((X_CT.GetAsMatrix4() @ np.c_[tag_corners(0.08), np.ones(4)].T)[:3].T, CAMERA)
        corners = corners + rng.normal(0.0, noise_px, corners.shape) if noise_px else corners
        if noise_px:
            X_CT, _ = estimate_tag_pose(corners, CAMERA, 0.08)
        samples.append(HandEyeSample(f"pose_{i:03d}", X_BE, X_CT, corners))
    return samples


# --- target ---------------------------------------------------------------------------------------

def test_committed_board_model_is_the_generators(tmp_path):
    write_board_model(TagSpec(), tmp_path)
    for suffix in (".sdf", ".obj", ".mtl"):
        assert (tmp_path / f"apriltag_board{suffix}").read_text() == (MODELS_DIR / f"apriltag_board{suffix}").read_text()
    committed = cv2.imread(str(MODELS_DIR / "apriltag_board.png"), cv2.IMREAD_GRAYSCALE)
    np.testing.assert_array_equal(committed, tag_image(TagSpec()))


def test_tag_image_has_a_white_margin_and_a_black_border():
    spec = TagSpec()
    image = tag_image(spec)
    margin = spec.margin_cells * spec.cell_px
    assert image.shape == ((8 + 2 * spec.margin_cells) * spec.cell_px,) * 2
    assert np.all(image[:margin] == 255) and np.all(image[:, -margin:] == 255)
    assert np.all(image[margin:margin + spec.cell_px, margin:-margin] == 0)  # the black border cells
    assert spec.board_side_m == pytest.approx(0.12)


# --- detection ------------------------------------------------------------------------------------

@pytest.mark.parametrize("rpy_deg", [(180, 0, 0), (160, 20, 35), (200, -25, -120)])
def test_detected_pose_of_a_synthetic_view(rpy_deg):
    X_CT = RigidTransform(RollPitchYaw(np.radians(rpy_deg)), [0.03, -0.02, 0.4])  # 0.4 m ahead, facing the camera
    assert X_CT.rotation().col(2)[2] < 0
    detection = detect_tag(_render_tag(X_CT), CAMERA, 0, 0.08)
    assert detection is not None
    truth = project((X_CT.GetAsMatrix4() @ np.c_[tag_corners(0.08), np.ones(4)].T)[:3].T, CAMERA)
    assert np.max(np.abs(detection.corners_px - truth)) < 0.1  # edge refinement: subpixel
    dp, dr = pose_error(detection.X_CT, X_CT)
    assert dp < 0.001 and dr < 0.5
    assert detection.reprojection_rms_px < 0.1


def test_no_tag_and_other_tags_give_no_detection():
    X_CT = RigidTransform(RollPitchYaw(np.pi, 0.0, 0.0), [0.0, 0.0, 0.4])
    assert detect_tag(np.full((720, 1280), 200, np.uint8), CAMERA, 0, 0.08) is None
    assert detect_tag(_render_tag(X_CT, TagSpec(tag_id=5)), CAMERA, 0, 0.08) is None
    assert detect_tag(_render_tag(X_CT, TagSpec(tag_id=5)), CAMERA, 5, 0.08) is not None


def test_pixel_noise_is_seeded_by_the_image():
    from bestview_drake.seeds import rng_for_image

    image = _render_tag(RigidTransform(RollPitchYaw(np.pi, 0.2, 0.0), [0.0, 0.0, 0.4]))
    a = detect_tag(image, CAMERA, 0, 0.08, 0.3, rng_for_image(0, image))
    b = detect_tag(image.copy(), CAMERA, 0, 0.08, 0.3, rng_for_image(0, image.copy()))
    c = detect_tag(image, CAMERA, 0, 0.08, 0.3, rng_for_image(1, image))
    np.testing.assert_array_equal(a.corners_px, b.corners_px)
    assert not np.allclose(a.corners_px, c.corners_px)


# --- solve ----------------------------------------------------------------------------------------

def test_exact_data_gives_the_mounting_by_every_method_and_applies_eq_5_3():
    X_EC = X_ES_TRUE @ X_SC_D415
    samples = _synthetic_samples(8, X_EC, np.random.default_rng(0))
    result = calibrate(samples, CAMERA, 0.08, X_SC_D415)
    assert set(result.estimates) == {*METHODS, REFINED}
    for name in ("tsai", "park", "horaud", "daniilidis", REFINED):
        dp, dr = pose_error(result.estimates[name].X_ES, X_ES_TRUE)
        assert dp < 1e-6 and dr < 1e-5, name
    # Equation 5.3: the solved colour mounting is X_ES X_SC.
    dp, dr = pose_error(result.refined.X_EC, X_EC)
    assert dp < 1e-6 and dr < 1e-5
    assert result.refined.rms_reprojection_px < 1e-4
    np.testing.assert_allclose(result.X_ES.GetAsMatrix4(), result.refined.X_ES.GetAsMatrix4())


def test_refinement_beats_the_closed_forms_under_noise():
    samples = _synthetic_samples(15, X_ES_TRUE, np.random.default_rng(1), noise_px=0.3)
    result = calibrate(samples, CAMERA, 0.08)
    dp, dr = pose_error(result.X_ES, X_ES_TRUE)
    assert dp < 1e-3 and dr < 0.1
    best_closed = min(result.estimates[m].rms_reprojection_px for m in METHODS)
    assert result.refined.rms_reprojection_px <= best_closed
    assert result.refined.rms_reprojection_px == pytest.approx(0.3 * np.sqrt(2), rel=0.3)


def test_fewer_than_three_poses_is_a_clear_error():
    samples = _synthetic_samples(2, X_ES_TRUE, np.random.default_rng(2))
    with pytest.raises(CalibrationError, match=r"only 2 usable poses .* at least 3: add poses \(--poses\)"):
        calibrate(samples, CAMERA, 0.08)


def test_poses_without_rotation_are_a_clear_error():
    samples = _synthetic_samples(6, X_ES_TRUE, np.random.default_rng(3), rotate=False)
    with pytest.raises(CalibrationError, match=r"rotate the end effector too little.*Tilt the camera about two different axes"):
        check_samples(samples)
    # Rotation about one axis only is not enough either.
    about_z = [dataclasses.replace(s, X_BE=RigidTransform(RotationMatrix.MakeZRotation(0.3 * i), s.X_BE.translation()))
               for i, s in enumerate(samples)]
    with pytest.raises(CalibrationError, match=r"about a second"):
        check_samples(about_z)


# --- files ----------------------------------------------------------------------------------------

def test_calibration_file_round_trip_and_scenario_points_to_it(tmp_path, box_scenario):
    samples = _synthetic_samples(6, X_ES_TRUE, np.random.default_rng(4))
    result = calibrate(samples, CAMERA, 0.08)
    record = calibration_file(result, tag_id=0, tag_size_m=0.08, pixel_noise_px=0.0, seed=0, X_ES_true=X_ES_TRUE)
    path = save_calibration(tmp_path / "calib" / "calibration.yaml", record)
    again = load_calibration(path, CalibrationError)
    assert again.methods.keys() == record.methods.keys() and again.used == record.used
    assert again.residuals.error_translation_m < 1e-6
    np.testing.assert_allclose(load_calibrated_X_ES(path, CalibrationError).GetAsMatrix4(), result.X_ES.GetAsMatrix4(), atol=1e-12)
    # A scenario with sensor.calibration_file takes X_ES from it (relative to the YAML file).
    scenario_path = box_scenario(name="calibrated.yaml")
    scenario_path.write_text(scenario_path.read_text().replace("sensor:\n", "sensor:\n  calibration_file: calib/calibration.yaml\n"))
    scenario = load_scenario(scenario_path)
    assert scenario.sensor.calibration_file == str(path.resolve())
    np.testing.assert_allclose(pose(scenario.sensor.X_ES).GetAsMatrix4(), result.X_ES.GetAsMatrix4(), atol=1e-9)
    assert not np.allclose(pose(scenario.sensor.X_ES).translation(), X_ES_ANALYTIC.translation(), atol=1e-3)


def test_scenario_with_a_missing_or_bad_calibration_file_names_the_field(tmp_path, box_scenario):
    path = box_scenario(name="missing.yaml")
    path.write_text(path.read_text().replace("sensor:\n", "sensor:\n  calibration_file: nowhere.yaml\n"))
    with pytest.raises(ScenarioError, match=r"sensor\.calibration_file: file 'nowhere.yaml' not found"):
        load_scenario(path)
    (tmp_path / "bad.yaml").write_text("X_ES: {translation: [0, 0], quaternion_xyzw: [0, 0, 0, 1]}\n")
    path.write_text(path.read_text().replace("nowhere.yaml", "bad.yaml"))
    with pytest.raises(ScenarioError, match=r"sensor\.calibration_file: .*bad.yaml: X_ES: expected a translation"):
        load_scenario(path)


def test_robot_poses_csv_round_trip_and_errors(tmp_path):
    X = [RigidTransform(RollPitchYaw(0.1 * i, -0.2, 0.3), [0.1 * i, 0.2, 0.3]) for i in range(3)]
    path = save_robot_poses(tmp_path / "poses.csv", ["a.png", "b.png", "c.png"], X)
    loaded = load_robot_poses(path, CalibrationError)
    assert [name for name, _ in loaded] == ["a.png", "b.png", "c.png"]
    for (_, X_loaded), X_saved in zip(loaded, X):
        np.testing.assert_allclose(X_loaded.GetAsMatrix4(), X_saved.GetAsMatrix4(), atol=1e-15)
    bad = tmp_path / "bad.csv"
    bad.write_text("image,x,y,z,qx,qy,qz\na.png,0,0,0,0,0,0\n")
    with pytest.raises(CalibrationError, match=r"bad.csv: line 1: missing column\(s\) qw"):
        load_robot_poses(bad, CalibrationError)
    bad.write_text("image,x,y,z,qx,qy,qz,qw\na.png,0,0,0,0,0,0,1\nb.png,0,0,0,0,0,0,2\n")
    with pytest.raises(CalibrationError, match=r"bad.csv: line 3: the quaternion .* norm 2.0"):
        load_robot_poses(bad, CalibrationError)
    bad.write_text("image,x,y,z,qx,qy,qz,qw\na.png,0,zero,0,0,0,0,1\n")
    with pytest.raises(CalibrationError, match=r"line 2: expected numbers"):
        load_robot_poses(bad, CalibrationError)


def test_recorded_folder_round_trip_and_errors(tmp_path):
    image = np.zeros((720, 1280, 3), np.uint8)
    image[100:200, 300:400] = (10, 200, 30)
    observations = [Observation("pose_000", image, RigidTransform([0.1, 0.2, 0.3]))]
    folder = save_recorded(tmp_path / "rec", observations, CAMERA, X_SC_D415)
    loaded, camera, X_SC = load_recorded(folder / "images", folder / "robot_poses.csv", folder / "intrinsics.yaml")
    np.testing.assert_array_equal(loaded[0].image, image)
    assert loaded[0].name == "pose_000"
    np.testing.assert_allclose(camera.K, CAMERA.K)
    np.testing.assert_allclose(X_SC.GetAsMatrix4(), X_SC_D415.GetAsMatrix4(), atol=1e-12)
    (folder / "images" / "pose_000.png").unlink()
    with pytest.raises(CalibrationError, match=r"robot_poses.csv: line 2: image 'pose_000.png' not found"):
        load_recorded(folder / "images", folder / "robot_poses.csv", folder / "intrinsics.yaml")
    small = CameraIntrinsics.pinhole(640, 360, CAMERA.K / 2)
    save_intrinsics(folder / "small.yaml", small, RigidTransform())
    save_recorded(tmp_path / "rec", observations, CAMERA, X_SC_D415)
    with pytest.raises(CalibrationError, match=r"image is 1280x720 but .*small.yaml says 640x360"):
        load_recorded(folder / "images", folder / "robot_poses.csv", folder / "small.yaml")
    (folder / "bad.yaml").write_text("width: 1280\nheight: 720\nfx: 0\nfy: 900\ncx: 640\ncy: 360\n")
    with pytest.raises(CalibrationError, match=r"bad.yaml: fx: expected a value > 0"):
        load_intrinsics(folder / "bad.yaml")
    assert not list(folder.glob(".*")) and not list((folder / "images").glob(".*"))


def test_calibration_settings_reject_unknown_keys(tmp_path):
    path = tmp_path / "settings.yaml"
    path.write_text("poses: {num_poses: 10, distance_m: [0.3, 0.4]}\ndetection: {pixel_noise_px: 0.1}\n")
    config = calibration_settings([read_yaml_file(path)], str(path))
    assert config.poses.num_poses == 10 and config.detection.pixel_noise_px == 0.1
    assert config.target.size_m == CalibrationConfig().target.size_m
    with pytest.raises(ScenarioError, match=r"settings.yaml: .*num_posess"):
        calibration_settings([{"poses": {"num_posess": 10}}], str(path))
    with pytest.raises(ScenarioError, match=r"settings.yaml: solve.min_poses: expected >= 3"):
        calibration_settings([{"solve": {"min_poses": 2}}], str(path))


def test_calibration_is_a_scenario_section_with_its_check(tmp_path):
    # The section loads from a scenario, round-trips, and its check names the dotted field.
    scenario = load_scenario(SCENES_DIR / "demo.yaml", [{"calibration": {"poses": {"num_poses": 7}}}], "a test")
    assert scenario.calibration.poses.num_poses == 7
    assert scenario_from_text(dump_scenario(scenario), "x").calibration.poses.num_poses == 7
    with pytest.raises(ScenarioError, match=r"demo.yaml with a test: calibration.target.size_m: expected a tag size > 0 m"):
        load_scenario(SCENES_DIR / "demo.yaml", [{"calibration": {"target": {"size_m": 0.0}}}], "a test")


# --- poses ----------------------------------------------------------------------------------------

def test_candidate_views_are_seeded_and_see_the_tag():
    X_WT = RigidTransform([0.3, 0.4, 0.0])
    config = PosesConfig(max_candidates=30)
    a, b = candidate_views(X_WT, config, CAMERA, 0), candidate_views(X_WT, config, CAMERA, 0)
    assert all(np.array_equal(x.GetAsMatrix4(), y.GetAsMatrix4()) for x, y in zip(a, b))
    c = candidate_views(X_WT, config, CAMERA, 1)
    assert not np.allclose(a[0].GetAsMatrix4(), c[0].GetAsMatrix4())
    for X_WC in a:
        p_CT = (X_WC.inverse() @ X_WT).translation()
        assert config.distance_m[0] - 1e-9 <= np.linalg.norm(p_CT) <= config.distance_m[1] + 1e-9
        tilt = np.degrees(np.arccos((X_WC.translation() - X_WT.translation())[2] / np.linalg.norm(p_CT)))
        assert config.tilt_deg[0] - 1e-6 <= tilt <= config.tilt_deg[1] + 1e-6
    assert sum(tag_visible(X_WC, X_WT, 0.08, CAMERA, 20.0) for X_WC in a) >= 25
    # Looking away from the tag, it is not visible.
    assert not tag_visible(RigidTransform([0.3, 0.4, 0.4]), X_WT, 0.08, CAMERA, 20.0)


def test_analytic_and_true_mountings_are_equations_4_5_and_5_4():
    np.testing.assert_allclose(X_ES_ANALYTIC.translation(), [-0.02, 0.0, 0.05285])
    q = X_ES_TRUE.rotation().ToQuaternion()
    np.testing.assert_allclose([q.x(), q.y(), q.z(), q.w()], [0.0066612, -0.0114342, 0.0115436, 0.999845], atol=1e-5)
    dp, dr = pose_error(X_ES_ANALYTIC, X_ES_TRUE)
    assert 0.002 < dp < 0.005 and 1.0 < dr < 3.0  # the 3D-printed flange's error


def test_library_logs_instead_of_printing(caplog, capsys):
    samples = _synthetic_samples(5, X_ES_TRUE, np.random.default_rng(5))
    with caplog.at_level(logging.INFO, logger="bestview_drake.calibration"):
        calibrate(samples, CAMERA, 0.08)
    assert "hand-eye calibration from 5 poses" in caplog.text
    assert capsys.readouterr().out == ""


def test_other_tags_are_generated_into_the_cache(tmp_path):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from bestview_drake.calibration.target import board_sdf

    assert board_sdf(TagSpec(), tmp_path) == MODELS_DIR / "apriltag_board.sdf"
    spec = TagSpec(tag_id=7, size_m=0.06)
    sdf = board_sdf(spec, tmp_path)
    assert sdf.parent.parent == tmp_path / "apriltag" and board_sdf(spec, tmp_path) == sdf
    assert "v 0.045 0.045 0" in sdf.with_suffix(".obj").read_text()  # board side 0.09 m
    plant = MultibodyPlant(0.0)
    (instance,) = Parser(plant).AddModels(str(sdf))
    assert plant.HasBodyNamed("apriltag_board", instance)
    image = cv2.imread(str(sdf.with_suffix(".png")), cv2.IMREAD_GRAYSCALE)
    assert detect_tag(np.pad(image, 40, constant_values=255), CameraIntrinsics.pinhole(
        image.shape[1] + 80, image.shape[0] + 80, np.diag([500.0, 500.0, 1.0])), 7, 0.06) is not None


def test_calibrate_config_is_an_overlay_on_the_scenarios_section(tmp_path, capsys):
    # --config FILE is merged onto the scenario's `calibration` section, then the options are: a
    # mistake in FILE names the scenario and FILE, one of an option names the command line.
    from bestview_drake.cli import main

    config = tmp_path / "cal.yaml"
    config.write_text("poses: {num_posess: 3}\n")
    demo = str(SCENES_DIR / "demo.yaml")
    assert main(["calibrate", demo, "--simulate", "--config", str(config), "--out", str(tmp_path / "a")]) == 2
    assert f"demo.yaml with {config}: unknown key 'calibration.poses.num_posess'" in capsys.readouterr().err
    config.write_text("solve: {min_poses: 4}\nposes: {num_poses: 3}\n")
    assert main(["calibrate", demo, "--simulate", "--config", str(config), "--out", str(tmp_path / "b")]) == 2
    assert "calibration.poses.num_poses: the solve needs at least 4 poses" in capsys.readouterr().err
    assert main(["calibrate", demo, "--simulate", "--config", str(config), "--tilt-deg", "10", "90",
                 "--out", str(tmp_path / "c")]) == 2
    assert "demo.yaml with the command line: calibration.poses.tilt_deg: expected [min, max]" in capsys.readouterr().err
    assert not any(tmp_path.glob("[abc]"))
