"""Models as point clouds (perception/cloud_model.py) and the scan's viewpoint beside its PLY."""

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from bestview_drake.cli import main
from bestview_drake.errors import BestviewError, PointCloudError
from bestview_drake.io.pointclouds import load_scan_pose, save_ply, save_scan_pose
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception import metrics
from bestview_drake.perception.cloud_model import cloud_normals, load_cloud_model, orient_outward
from bestview_drake.perception.matcher import match_surface
from bestview_drake.perception.model import load_model
from bestview_drake.scenario import load_scenario
from bestview_drake.scenario.matching import MatcherConfig
from bestview_drake.sensing.hpr import sample_surface_uniform
from tests.test_matching import _posed, _table, raycast_depth, scan_points


def _pose(rpy_deg, xyz) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
    X[:3, 3] = xyz
    return X


# Four poses of the demo part on a table seen by the camera at the origin (as tests/test_matching.py).
POSES = [_pose([215.0, 0.0, 20.0], [0.01, -0.015, 0.45]), _pose([200.0, 15.0, 110.0], [-0.02, 0.01, 0.42]),
         _pose([230.0, -10.0, 250.0], [0.0, 0.02, 0.5]), _pose([190.0, 5.0, -60.0], [0.015, 0.0, 0.4])]


@pytest.fixture(scope="module")
def part() -> trimesh.Trimesh:
    return trimesh.load(SCENES_DIR / "meshes" / "demo_part.obj", force="mesh")


def _outward_fraction(p, n, mesh_p, mesh_n) -> float:
    _, i = cKDTree(mesh_p).query(p)
    return float(np.mean(np.einsum("ij,ij->i", n, mesh_n[i]) > 0))


def test_estimated_normals_face_out_of_a_concave_part():
    # A tube: "away from the centroid" is wrong on its whole inner wall; the propagation is not.
    tube = trimesh.creation.annulus(0.015, 0.03, 0.04)
    p, n = sample_surface_uniform(tube, 0.002, 0)
    q, m = cloud_normals(p, MatcherConfig())
    assert len(q) > 0.98 * len(p)
    assert _outward_fraction(q, m, p, n) > 0.99
    inner = np.linalg.norm(q[:, :2], axis=1) < 0.02
    assert inner.sum() > 500 and _outward_fraction(q[inner], m[inner], p, n) > 0.99
    # Flipping every input normal gives the same result: the seeds fix the sign.
    assert np.allclose(orient_outward(p, -n), orient_outward(p, n))


def _errors_and_recall(model, part, config):
    errors = []
    for X_CP in POSES:
        scan = scan_points(raycast_depth([_posed(part, X_CP), _posed(_table(), X_CP)]))
        match = match_surface(model, scan, config=config)
        errors.append((1000 * metrics.translation_error(match.X_CP[:3, 3], X_CP[:3, 3]),
                       metrics.rotation_error_deg(match.X_CP[:3, :3], X_CP[:3, :3]), match.score))
    errors = np.array(errors)
    return errors, int(np.sum((errors[:, 0] < 2.0) & (errors[:, 1] < 1.0)))


@pytest.mark.parametrize("with_normals", [False, True])
def test_a_cloud_model_matches_as_well_as_the_mesh(part, tmp_path, with_normals):
    config = MatcherConfig()
    p, n = sample_surface_uniform(part, 0.001, 7)  # a scanned part: 1 mm point spacing, no faces
    cloud = load_cloud_model(p, n if with_normals else None, config, tmp_path)
    mesh_errors, mesh_recall = _errors_and_recall(load_model(part, config, tmp_path), part, config)
    cloud_errors, cloud_recall = _errors_and_recall(cloud, part, config)
    assert mesh_recall == len(POSES) and cloud_recall == len(POSES), (mesh_errors, cloud_errors)
    assert np.max(cloud_errors[:, 0]) < 1.0 and np.max(cloud_errors[:, 1]) < 0.5, cloud_errors
    # The score means the same: the cloud's dense samples stand where the mesh's do.
    assert np.allclose(cloud_errors[:, 2], mesh_errors[:, 2], atol=0.05), (mesh_errors[:, 2], cloud_errors[:, 2])
    assert cloud.diameter_m == pytest.approx(load_model(part, config, tmp_path).diameter_m, rel=0.02)
    # Cached by content: the second load reads the file.
    assert load_cloud_model(p, n if with_normals else None, config, tmp_path).key == cloud.key


def test_match_command_takes_a_cloud_model(part, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    p, _ = sample_surface_uniform(part, 0.001, 7)
    save_ply(tmp_path / "part_mm.ply", 1000 * p)
    scan = save_ply(tmp_path / "scan.ply", scan_points(raycast_depth([_posed(part, POSES[0]), _posed(_table(), POSES[0])])))
    assert main(["match", "--model", str(tmp_path / "part_mm.ply"), "--model-units", "mm", "--scene", str(scan),
                 "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    X_CP = np.array(record["X_CP"])
    assert metrics.translation_error(X_CP[:3, 3], POSES[0][:3, 3]) < 0.001
    assert metrics.rotation_error_deg(X_CP[:3, :3], POSES[0][:3, :3]) < 0.5
    # The same cloud declared in metres: 80 m across, one line naming the flag, exit 2.
    assert main(["match", "--model", str(tmp_path / "part_mm.ply"), "--scene", str(scan)]) == 2
    err = capsys.readouterr().err
    assert "--model 'part_mm.ply'" in err.replace(str(tmp_path) + "/", "") and "--model-units: mm" in err
    assert err.count("\n") == 1


def test_too_few_points_is_a_clear_error():
    with pytest.raises(PointCloudError, match="points with a normal"):
        load_cloud_model(np.zeros((5, 3)), None, MatcherConfig())


def test_scan_pose_round_trip_and_bad_pose(tmp_path):
    X = _pose([10.0, 20.0, 30.0], [0.1, 0.2, 0.3])
    ply = tmp_path / "scan.ply"
    save_scan_pose(ply, X, {"points": 3})
    assert np.allclose(load_scan_pose(ply), X)
    assert json.loads((tmp_path / "scan.json").read_text())["points"] == 3
    assert load_scan_pose(tmp_path / "other.ply") is None
    (tmp_path / "b.json").write_text(json.dumps({"X_WS": [[1, 0, 0], [0, 1, 0]]}))
    with pytest.raises(BestviewError, match="b.json: X_WS"):
        load_scan_pose(tmp_path / "b.ply")
    (tmp_path / "c.json").write_text(json.dumps({"something": "else"}))
    assert load_scan_pose(tmp_path / "c.ply") is None


def test_sense_then_match_without_viewpoint_gives_the_true_pose(demo_yaml, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    assert main(["sense", str(demo_yaml), "--phi", "55", "--theta", "244", "--out", str(tmp_path)]) == 0
    ply = tmp_path / "scan_phi55_theta-116.ply"
    X_WS = load_scan_pose(ply)
    assert X_WS is not None and 0.3 < X_WS[2, 3] < 0.4
    scenario = load_scenario(demo_yaml)
    capsys.readouterr()
    assert main(["match", "--model", scenario.part.file, "--model-units", scenario.part.units, "--scene", str(ply),
                 "--json"]) == 0
    X_WP = np.array(json.loads(capsys.readouterr().out)["X_CP"])
    from bestview_drake.scenario import pose

    X_WP_true = pose(scenario.part.X_WP).GetAsMatrix4()
    assert metrics.rotation_error_deg(X_WP[:3, :3], X_WP_true[:3, :3]) < 2.0
    assert metrics.translation_error(X_WP[:3, 3], X_WP_true[:3, 3]) < 0.003
