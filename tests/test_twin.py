"""The twin of a real cell (bestview_drake/twin): the truth's errors, drawn, checked and applied.

The scans are of a small box cell without D400 noise: a 0.4 x 0.4 x 0.1 m block whose top is the
plane z = 0.1 m, seen from 0.4 m above. Every point of it that the twin renders lies on that
plane when it is put into the world with the camera's true pose (which the tests predict by
forward kinematics); put there with the pose the robot reports, it moves, as in a real cell.
"""

import dataclasses
import math
import textwrap

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.calibration.io import CalibrationFile, pose_record, save_calibration
from bestview_drake.cli import main
from bestview_drake.io.meshes import load_mesh
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.reconstruction.merging import SensorScan
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario.calibration import CalibrationConfig
from bestview_drake.twin.cell import WORST_NOISE, real_cell
from bestview_drake.twin.error_model import LEVELS, NUM_JOINTS, draw_level, measured_depth, pose_offset_size
from bestview_drake.twin.kinematics import ArmModel, perturbed_arm_urdf
from bestview_drake.twin.sim import SimCell
from bestview_drake.twin.truth import (
    DepthErrorsConfig,
    ErrorsConfig,
    JointErrorsConfig,
    KinematicErrorsConfig,
    MountingErrorsConfig,
    PartErrorsConfig,
    TruthConfig,
    TruthError,
    load_truth,
    magnitudes_of,
)
from tests.conftest import write_box

TOP_Z_M = 0.1  # the block's top face
#: The sensor 0.4 m above the block's top, looking straight down, beside the part.
X_WS_DOWN = RigidTransform(RollPitchYaw(np.pi, 0.0, np.pi / 2), [0.55, 0.1, 0.5])


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """The box cell (noise off), the joints of the downward view, and the robot's model."""
    folder = tmp_path_factory.mktemp("box")
    write_box(folder / "block.stl", (0.4, 0.4, 0.1), center=(0.0, 0.0, 0.05))
    write_box(folder / "part.obj", (0.06, 0.06, 0.06), center=(0.0, 0.0, 0.03))
    (folder / "box.yaml").write_text(textwrap.dedent("""\
        scene: {file: block.stl, X_WA: {translation: [0.6, 0.0, 0.0]}}
        part: {file: part.obj, X_WP: {translation: [0.6, 0.0, 0.1]}}
        sensor: {noise: {enabled: false}}
        """))
    scenario = load_scenario(folder / "box.yaml")
    reach = reachability_checker(scenario).check(X_WS_DOWN)
    assert reach.reachable
    return dict(scenario=scenario, q=reach.q, arm=ArmModel(pose(scenario.robot.X_WB)), folder=folder)


def _errors(**sections) -> TruthConfig:
    return TruthConfig(errors=ErrorsConfig(**sections), seed=5)


def _scan(box, truth):
    """(the cell, the scan: sensor-frame cloud and reported X_BE) at the downward view's joints,
    taken through the twin's Robot and Camera."""
    cell = real_cell(box["scenario"], truth)
    sim = SimCell(cell, 0.05, 2.0)
    execution = sim.robot.move_to(box["q"])
    assert execution.completed
    np.testing.assert_array_equal(execution.q, box["q"])  # no execution error: the robot reports the command
    return cell, SensorScan("down.ply", sim.camera.capture().p_SQ, sim.robot.X_BE())


def _in_world(p_SQ, X_WS: RigidTransform) -> np.ndarray:
    X = X_WS.GetAsMatrix4()
    return p_SQ @ X[:3, :3].T + X[:3, 3]


def _top(p_WQ) -> np.ndarray:
    """The heights above the block's top of the points near it (the part's top is 60 mm higher)."""
    dz = p_WQ[:, 2] - TOP_Z_M
    return dz[np.abs(dz) < 0.01]


# The error model's core.

def test_level_draws_are_deterministic_and_have_their_magnitudes():
    for level in ("realistic", "severe"):
        m = LEVELS[level]
        a, b, other = draw_level(level, 3), draw_level(level, 3), draw_level(level, 4)
        assert pose_offset_size(a.X_SSt) == pytest.approx((m.mounting_translation_m, math.radians(m.mounting_rotation_deg)))
        np.testing.assert_allclose(np.abs(a.joint_offsets_rad), m.joint_offset_rad)
        for X in a.X_JJt:
            assert pose_offset_size(X) == pytest.approx((m.kinematic_translation_m, m.kinematic_rotation_rad))
        assert abs(a.depth_scale) == pytest.approx(m.depth_scale) and a.d400_worst == m.d400_worst
        assert a.X_SSt.IsExactlyEqualTo(b.X_SSt) and np.array_equal(a.joint_offsets_rad, b.joint_offsets_rad)
        assert a.depth_scale == b.depth_scale and all(x.IsExactlyEqualTo(y) for x, y in zip(a.X_JJt, b.X_JJt))
        assert not a.X_SSt.IsNearlyEqualTo(other.X_SSt, 1e-9)  # another seed, another cell
    assert LEVELS["realistic"].mounting_translation_m == 0.001 and LEVELS["severe"].depth_scale == 0.01
    assert draw_level("none", 3).exact() and not draw_level("realistic", 3).exact()
    with pytest.raises(ValueError, match="realistic"):
        draw_level("typical", 0)


def test_a_depth_scale_of_1_percent_moves_a_point_at_half_a_metre_by_5_mm_along_its_ray():
    p_SQ = np.array([[0.0, 0.0, 0.5], [0.1, -0.05, 0.5], [0.0, 0.0, 0.0]])
    measured = measured_depth(p_SQ, 0.01, 0.0)
    np.testing.assert_allclose(measured[0], [0.0, 0.0, 0.505])
    np.testing.assert_allclose(np.cross(measured[1], p_SQ[1]), 0.0, atol=1e-15)  # along the ray
    assert measured[1, 2] == pytest.approx(0.505)
    np.testing.assert_array_equal(measured[2], 0.0)
    np.testing.assert_allclose(measured_depth(p_SQ[:1], 0.0, -0.002), [[0.0, 0.0, 0.498]])


def test_a_level_with_magnitudes_given_in_the_truth():
    errors = ErrorsConfig(level="realistic", mounting=MountingErrorsConfig(translation_m=0.002), d400="worst")
    m = magnitudes_of(errors)
    assert m.mounting_translation_m == 0.002 and m.mounting_rotation_deg == 0.2 and m.depth_scale == 0.003
    assert m.d400_worst and magnitudes_of(ErrorsConfig()) == LEVELS["none"]
    truth = TruthConfig(errors=errors, seed=2)
    again = yaml_load_typed(schema=TruthConfig, data=yaml_dump_typed(truth))
    assert again.errors == errors and again.seed == 2


def test_the_arm_urdf_with_kinematic_errors(box):
    q = box["q"]
    exact = ArmModel(RigidTransform(), urdf=perturbed_arm_urdf([RigidTransform()] * NUM_JOINTS))
    assert exact.X_BE(q).IsNearlyEqualTo(box["arm"].X_BE(q), 1e-12)  # the URDF round trip is exact
    # Joint 1's origin (in panda_link0, no rotation) moved by t moves the whole arm by t.
    t = np.array([0.0003, -0.0002, 0.0001])
    shifted = ArmModel(RigidTransform(), urdf=perturbed_arm_urdf([RigidTransform(t)] + [RigidTransform()] * 6))
    assert shifted.X_BE(q).IsNearlyEqualTo(RigidTransform(t) @ box["arm"].X_BE(q), 1e-12)


# Bad input: one line naming the truth file and the field.

@pytest.mark.parametrize("text, field, words", [
    ("errors: {mounting: {translation_m: -0.001}}\n", "errors.mounting.translation_m", ">= 0"),
    ("errors: {depth: {scale: .nan}}\n", "errors.depth.scale", "nan"),
    ("errors: {kinematics: {rotation_rad: -1.0e-4}}\n", "errors.kinematics.rotation_rad", ">= 0"),
    ("errors: {part: {tolerance_m: 0.5}}\n", "errors.part.tolerance_m", "<= 0.01"),
    ("errors: {joints: {offsets_rad: [0.001, 0.0, 0.0]}}\n", "errors.joints.offsets_rad", "expected 7"),
    ("errors: {joints: {offsets_rad: [.nan, 0, 0, 0, 0, 0, 0]}}\n", "errors.joints.offsets_rad", "finite"),
    ("errors: {level: typical}\n", "errors.level", "realistic"),
    ("errors: {d400: awful}\n", "errors.d400", "worst"),
    ("errors: {mounting: {calibration_file: calib.yaml}}\n", "errors.mounting.calibration_file", "not found"),
    ("errors: {mounting: {calibration_file: broken.yaml}}\n", "errors.mounting.calibration_file", "not valid YAML"),
    ("errors: {mounting: {calibration_file: other.yaml}}\n", "errors.mounting.calibration_file", "unknown key"),
    ("errors: {depth: {gain: 0.01}}\n", "errors.depth.gain", "unknown key"),
])
def test_bad_errors_name_the_truth_file_and_the_field(tmp_path, text, field, words):
    (tmp_path / "broken.yaml").write_text("X_ES: {translation: [0, 0\n")
    (tmp_path / "other.yaml").write_text("part_present: true\n")
    path = tmp_path / "truth.yaml"
    path.write_text(text)
    with pytest.raises(TruthError) as error:
        load_truth(path)
    message = str(error.value)
    assert message.startswith(f"{path}: ") and field in message and words in message and "\n" not in message


def test_a_truth_built_in_code_is_checked_too(box):
    with pytest.raises(TruthError, match="errors.level: expected one of none, realistic, severe"):
        real_cell(box["scenario"], TruthConfig(errors=ErrorsConfig(level="typical")))
    with pytest.raises(TruthError, match="errors.joints.offset_rad: expected a magnitude >= 0"):
        real_cell(box["scenario"], _errors(joints=JointErrorsConfig(offset_rad=-0.001)))


def test_cli_inspect_with_a_bad_truth_exits_2_with_one_line(box, tmp_path, capsys):
    truth = tmp_path / "truth.yaml"
    truth.write_text("errors: {joints: {offsets_rad: [0.001, 0.001]}}\n")
    status = main(["inspect", str(box["folder"] / "box.yaml"), "--plan", str(tmp_path), "--truth", str(truth),
                   "--no-meshcat"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert str(truth) in err[0] and "errors.joints.offsets_rad" in err[0]


# The twin applies them.

def test_the_exact_twin_sees_the_plane_where_the_robot_says(box):
    _, scan = _scan(box, TruthConfig())
    assert scan.X_BE.IsNearlyEqualTo(box["arm"].X_BE(box["q"]), 1e-12)
    dz = _top(_in_world(scan.p_SQ, pose(box["scenario"].robot.X_WB) @ scan.X_BE @ pose(box["scenario"].sensor.X_ES)))
    assert len(dz) > 100_000 and np.percentile(np.abs(dz), 99) < 2e-5


@pytest.mark.parametrize("errors, moved_mm", [
    (dict(joints=JointErrorsConfig(offsets_rad=[0.002, -0.001, 0.0015, 0.001, -0.002, 0.002, 0.001])), 0.3),
    (dict(mounting=MountingErrorsConfig(translation_m=0.003, rotation_deg=0.5)), 0.3),
    (dict(kinematics=KinematicErrorsConfig(translation_m=0.0005, rotation_rad=0.001)), 0.1),
])
def test_an_error_moves_the_scan_by_what_forward_kinematics_predicts(box, errors, moved_mm):
    scenario, q, arm = box["scenario"], box["q"], box["arm"]
    cell, scan = _scan(box, _errors(**errors))
    # The robot reports the exact model's pose at the joints it was commanded.
    assert scan.X_BE.IsNearlyEqualTo(arm.X_BE(q), 1e-12)
    X_WB, X_ES = pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES)
    # Predicted by forward kinematics: the links at q + offsets of the true arm, the true mounting.
    offsets = np.array(errors["joints"].offsets_rad) if "joints" in errors else np.zeros(7)
    true_arm = ArmModel(X_WB, urdf=cell.robot_urdf) if "kinematics" in errors else arm
    X_ES_true = cell.X_ES_true
    if "mounting" in errors:
        assert pose_offset_size(X_ES.inverse() @ X_ES_true) == pytest.approx((0.003, math.radians(0.5)))
    else:
        assert X_ES_true.IsExactlyEqualTo(X_ES)
    X_WS_true = true_arm.X_WE(q + offsets) @ X_ES_true
    assert not X_WS_true.IsNearlyEqualTo(X_WB @ scan.X_BE @ X_ES, 1e-5)
    on_plane = _top(_in_world(scan.p_SQ, X_WS_true))
    assert len(on_plane) > 100_000 and np.percentile(np.abs(on_plane), 99) < 2e-5
    # With the reported pose, as a real back end computes it, the plane is off.
    reported = _top(_in_world(scan.p_SQ, X_WB @ scan.X_BE @ X_ES))
    assert np.mean(np.abs(reported)) > moved_mm / 1000


def test_the_depth_scale_and_bias_act_along_the_rays(box):
    _, exact = _scan(box, TruthConfig())
    cell, scan = _scan(box, _errors(depth=DepthErrorsConfig(scale=0.01, bias_m=0.001)))
    scale, bias = cell.errors.depth_scale, cell.errors.depth_bias_m
    assert abs(scale) == 0.01 and abs(bias) == 0.001
    # The same pixels (the pose is exact), each point along its ray to (1 + scale) z + bias.
    assert scan.p_SQ.shape == exact.p_SQ.shape
    z = exact.p_SQ[:, 2]
    # (the depth image is float32, as a sensor's: 0.4 m is resolved to 3e-8 m)
    np.testing.assert_allclose(scan.p_SQ[:, 2], (1 + scale) * z + bias, atol=1e-7)
    np.testing.assert_allclose(np.cross(scan.p_SQ, exact.p_SQ), 0.0, atol=1e-9)
    # The block's top, about 0.4 m away, is measured about 5 mm off.
    top = np.abs(z - 0.4) < 0.01
    assert top.mean() > 0.8
    assert np.median(np.abs(scan.p_SQ[top, 2] - z[top])) == pytest.approx(0.4 * 0.01 + 0.001 * np.sign(scale * bias), abs=2e-4)


def test_the_inspection_twin_reports_the_plan_and_renders_from_the_true_pose(box):
    scenario, q = box["scenario"], box["q"]
    offsets = [0.002, -0.001, 0.0015, 0.001, -0.002, 0.002, 0.001]
    captures = []
    for truth in (TruthConfig(), _errors(joints=JointErrorsConfig(offsets_rad=offsets))):
        sim = SimCell(real_cell(scenario, truth), 0.05, 2.0)
        execution = sim.robot.execute(np.array([scenario.robot.q_home, q]))
        assert execution.completed
        np.testing.assert_allclose(sim.robot.joints(), q, atol=1e-12)  # the robot reports the plan's joints
        captures.append((sim.camera.capture(), sim.cell))
    (exact, _), (off, cell) = captures
    assert off.X_WS.IsNearlyEqualTo(exact.X_WS, 1e-12)  # the pose the robot reports
    assert np.percentile(np.abs(_top(exact.p_WQ)), 99) < 2e-5
    assert np.mean(np.abs(_top(off.p_WQ))) > 0.0003  # the plane moved in the world
    X_WS_true = box["arm"].X_WE(q + np.array(offsets)) @ pose(scenario.sensor.X_ES)
    back = _in_world(_in_world(off.p_WQ, off.X_WS.inverse()), X_WS_true)
    assert np.percentile(np.abs(_top(back)), 99) < 2e-5
    assert np.array_equal(cell.errors.joint_offsets_rad, offsets)


def test_the_true_mounting_from_a_calibration_file(box, tmp_path):
    X_ES_file = RigidTransform(RollPitchYaw(np.radians([0.4, -0.3, 0.2])), [-0.021, 0.001, 0.051])
    save_calibration(tmp_path / "calibration.yaml", CalibrationFile(X_ES=pose_record(X_ES_file)))
    (tmp_path / "truth.yaml").write_text("errors: {mounting: {calibration_file: calibration.yaml}}\n")
    cell = real_cell(box["scenario"], load_truth(tmp_path / "truth.yaml"))
    assert cell.X_ES_true.IsNearlyEqualTo(X_ES_file, 1e-12)
    assert pose(cell.scenario.sensor.X_ES).IsNearlyEqualTo(X_ES_file, 1e-12)
    assert pose(cell.nominal.sensor.X_ES).IsExactlyEqualTo(pose(box["scenario"].sensor.X_ES))


def test_the_worst_d400_and_a_part_within_its_tolerance(box):
    scenario = box["scenario"]
    cell = real_cell(scenario, _errors(d400="worst", part=PartErrorsConfig(tolerance_m=0.0005)))
    assert cell.scenario.sensor.noise == WORST_NOISE and not scenario.sensor.noise.enabled
    cad = load_mesh(scenario.part.file, units=scenario.part.units, field="part.file", source=None)
    real = load_mesh(cell.scenario.part.file, units=cell.scenario.part.units, field="part.file", source=None)
    # Scaled about its centre: the bounding box's corners moved by the tolerance, nothing more.
    np.testing.assert_allclose(real.bounds.mean(axis=0), cad.bounds.mean(axis=0), atol=1e-8)
    assert np.linalg.norm((real.extents - cad.extents) / 2) == pytest.approx(0.0005, abs=1e-8)  # OBJ digits
    assert len(real.vertices) == len(cad.vertices) and cell.scenario.part.file != scenario.part.file
    absent = real_cell(scenario, dataclasses.replace(_errors(part=PartErrorsConfig(tolerance_m=0.0005)),
                                                      part_present=False))
    assert absent.scenario.part.file == scenario.part.file


def test_the_calibration_twin_is_a_real_cell(box):
    from bestview_drake.calibration.simulation import twin_cell

    config = CalibrationConfig()
    cell = twin_cell(box["scenario"], config)
    assert cell.X_ES_true.IsNearlyEqualTo(pose(config.X_ES_true), 1e-12) and cell.errors.exact()
    shifted = twin_cell(box["scenario"], config, truth=_errors(mounting=MountingErrorsConfig(translation_m=0.002)))
    assert pose_offset_size(pose(config.X_ES_true).inverse() @ shifted.X_ES_true)[0] == pytest.approx(0.002)
