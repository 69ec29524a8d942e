"""Surface matching: the part at a known pose in synthetic scans, bad input, the cache, the CLI."""

import dataclasses
import json

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from bestview_drake.cli import main
from bestview_drake.errors import BestviewError, MatchingError, MeshError, PointCloudError, ScenarioError
from bestview_drake.io.pointclouds import save_ply
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception import metrics
from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.matcher import match_surface, nominal_roi
from bestview_drake.perception.model import build_model, load_model
from bestview_drake.perception.ppf import local_frames, pair_features
from bestview_drake.perception.sampling import thin_by_normals
from bestview_drake.scenario import load_scenario
from bestview_drake.scenario.matching import MatcherConfig, check_matcher_config

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 640, 480


def _pose(rpy_deg, xyz) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("xyz", rpy_deg, degrees=True).as_matrix()
    X[:3, 3] = xyz
    return X


# The camera C at the origin looks down z at the part lying on a table, tilted 35 degrees.
X_CP = _pose([215.0, 0.0, 20.0], [0.01, -0.015, 0.45])


def _table() -> trimesh.Trimesh:
    """A 0.2 x 0.2 m table whose top is the part frame's z = 0 plane."""
    return trimesh.creation.box(extents=(0.2, 0.2, 0.02), transform=trimesh.transformations.translation_matrix((0, 0, -0.0105)))


def raycast_depth(meshes: list[trimesh.Trimesh]) -> np.ndarray:
    """The (H, W) depth image (m, 0 = no hit) of meshes given in the camera frame, pinhole K."""
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    directions = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, dtype=float)], axis=-1)
    rays = np.concatenate([np.zeros_like(directions), directions], axis=-1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    return np.where(np.isfinite(t), t, 0.0)  # the directions have z = 1: t is the depth


def scan_points(depth: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(depth > 0)
    z = depth[v, u]
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)


def _posed(mesh: trimesh.Trimesh, X: np.ndarray) -> trimesh.Trimesh:
    return mesh.copy().apply_transform(X)


@pytest.fixture(scope="module")
def part() -> trimesh.Trimesh:
    return trimesh.load(SCENES_DIR / "meshes" / "demo_part.obj", force="mesh")


@pytest.fixture(scope="module")
def model(part, tmp_path_factory):
    return load_model(part, MatcherConfig(), tmp_path_factory.mktemp("models"))


@pytest.fixture(scope="module")
def scan(part) -> np.ndarray:
    return scan_points(raycast_depth([_posed(part, X_CP), _posed(_table(), X_CP)]))


def _errors(X_est: np.ndarray, X_gt: np.ndarray) -> tuple[float, float]:
    return (1000 * metrics.translation_error(X_est[:3, 3], X_gt[:3, 3]),
            metrics.rotation_error_deg(X_est[:3, :3], X_gt[:3, :3]))


def test_part_at_known_pose_is_found_within_1_mm_and_half_a_degree(model, scan):
    match = match_surface(model, scan)
    te_mm, re_deg = _errors(match.X_CP, X_CP)
    assert te_mm < 1.0 and re_deg < 0.5, (te_mm, re_deg)
    assert match.found and 0.2 < match.score <= 1.0 and match.score_visible > 0.8
    assert match.votes > 0 and match.time_s > 0 and match.backend == "ppf"


def test_region_of_interest_gives_the_same_pose(model, scan):
    config = MatcherConfig()
    nominal = X_CP @ _pose([2.0, -1.0, 3.0], [0.004, 0.0, -0.003])  # a mounting error
    match = match_surface(model, scan, config=config, roi=nominal_roi(model, nominal, config))
    assert max(np.array(_errors(match.X_CP, X_CP)) / [1.0, 0.5]) < 1.0


def test_scan_without_the_part_scores_below_0_1(model, part):
    clutter = trimesh.creation.cylinder(radius=0.02, height=0.04, transform=trimesh.transformations.translation_matrix((0.03, 0.0, 0.02)))
    scan = scan_points(raycast_depth([_posed(_table(), X_CP), _posed(clutter, X_CP)]))
    assert match_surface(model, scan).score < 0.1


def test_given_normals_and_nans_are_handled(model, scan):
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scan))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(0.003, 30))
    cloud.orient_normals_towards_camera_location(np.zeros(3))
    p, n = scan.copy(), np.asarray(cloud.normals).copy()
    p[::7] = np.nan
    n[1::11] = np.nan
    match = match_surface(model, p, n)
    te_mm, re_deg = _errors(match.X_CP, X_CP)
    assert te_mm < 1.0 and re_deg < 0.5


@pytest.mark.parametrize("points", [np.zeros((0, 3)), np.full((50, 3), np.nan), np.zeros((5, 3))])
def test_empty_or_degenerate_clouds_score_zero(model, points):
    match = match_surface(model, points)
    assert match.score == 0.0 and not match.found and np.array_equal(match.X_CP, np.eye(4))


def test_bad_shapes_are_clear_errors(model, scan):
    with pytest.raises(PointCloudError, match="shape"):
        match_surface(model, scan[:, :2])
    with pytest.raises(PointCloudError, match="normals of shape"):
        match_surface(model, scan, scan[:10])


def test_mesh_without_faces_is_a_mesh_error(tmp_path):
    empty = trimesh.Trimesh(vertices=np.random.default_rng(0).random((10, 3)), faces=np.zeros((0, 3), dtype=int))
    with pytest.raises(MeshError, match="faces"):
        build_model(empty, MatcherConfig())
    with pytest.raises(MeshError, match="faces"):
        load_model(empty, MatcherConfig(), tmp_path)


def test_model_cache_is_keyed_by_mesh_and_settings(part, tmp_path):
    config = MatcherConfig(sampling_rel=0.08)
    first = load_model(part, config, tmp_path)
    files = list(tmp_path.glob("model_*.npz"))
    assert len(files) == 1
    again = load_model(part, config, tmp_path)
    assert again.key == first.key and np.array_equal(again.p_PM, first.p_PM)
    np.testing.assert_array_equal(again.table.offsets, first.table.offsets)
    load_model(part.copy().apply_scale(1.1), config, tmp_path)
    load_model(part, dataclasses.replace(config, angle_step_deg=15.0), tmp_path)
    assert len(list(tmp_path.glob("model_*.npz"))) == 3
    files[0].write_bytes(b"not a zip")
    assert load_model(part, config, tmp_path).key == first.key  # rebuilt


def test_model_is_deterministic(part):
    a, b = build_model(part, MatcherConfig(sampling_rel=0.08)), build_model(part, MatcherConfig(sampling_rel=0.08))
    np.testing.assert_array_equal(a.p_PM, b.p_PM)
    np.testing.assert_array_equal(a.table.model_cell, b.table.model_cell)
    assert a.diameter_m == pytest.approx(np.linalg.norm([0.08, 0.06, 0.05]), rel=0.15)


def test_pair_features_are_invariant_to_rigid_motion():
    rng = np.random.default_rng(1)
    p1, p2 = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    n1, n2 = (x / np.linalg.norm(x, axis=1, keepdims=True) for x in rng.normal(size=(2, 20, 3)))
    R = Rotation.from_euler("xyz", [10, 70, -40], degrees=True).as_matrix()
    moved = pair_features((p2 - p1) @ R.T, n1 @ R.T, n2 @ R.T)
    np.testing.assert_allclose(moved, pair_features(p2 - p1, n1, n2), atol=1e-9)
    frames = local_frames(n1)
    np.testing.assert_allclose(frames @ np.swapaxes(frames, 1, 2), np.tile(np.eye(3), (20, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", frames, n1), np.tile([1.0, 0, 0], (20, 1)), atol=1e-12)


def test_thinning_keeps_both_sides_of_an_edge():
    # Two faces of a box edge inside one voxel: a plain voxel grid would merge them.
    p = np.array([[0.001, 0.002, 0.0], [0.002, 0.001, 0.0], [0.0, 0.001, 0.002], [0.0, 0.002, 0.001]])
    n = np.array([[0, 0, -1.0], [0, 0, -1.0], [-1.0, 0, 0], [-1.0, 0, 0]])
    q, m = thin_by_normals(p, n, 0.01)
    assert len(q) == 2 and {tuple(x) for x in np.rint(m).astype(int)} == {(0, 0, -1), (-1, 0, 0)}


@pytest.mark.parametrize("backend", ["fpfh", "opencv"])
def test_peer_backends_behind_the_same_interface(part, scan, backend):
    # A coarse sampling keeps OpenCV's training short (it grows fast with the model's size).
    config = MatcherConfig(backend=backend, sampling_rel=0.1)
    coarse = build_model(part, config)
    match = match_surface(coarse, scan, config=config, backend=make_backend(coarse, config))
    # OpenCV's pose at this coarse sampling misses the part (score 0): then it is not found.
    assert match.backend == backend and 0.0 <= match.score <= 1.0 and match.hypotheses > 0
    assert match.found == (match.score > 0)


def test_bad_settings_are_clear_errors(box_scenario):
    with pytest.raises(MatchingError, match="backend"):
        check_matcher_config(MatcherConfig(backend="halcon"))
    with pytest.raises(MatchingError, match="sampling_rel"):
        check_matcher_config(MatcherConfig(sampling_rel=0.0))
    with pytest.raises(ScenarioError, match="matching.*spread_margin"):
        load_scenario(box_scenario("matching: {spread_margin: 0.7}\n", name="bad.yaml"))
    with pytest.raises(ScenarioError, match="unknown key 'matching.sampling'"):
        load_scenario(box_scenario("matching: {sampling: 0.05}\n", name="bad2.yaml"))
    assert load_scenario(box_scenario("matching: {backend: fpfh}\n", name="ok.yaml")).matching.backend == "fpfh"


def test_match_command_on_a_ply_in_millimetres(scan, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    ply = save_ply(tmp_path / "scan.ply", scan * 1000.0)
    code = main(["match", "--model", str(SCENES_DIR / "meshes" / "demo_part.obj"), "--scene", str(ply),
                 "--scene-units", "mm", "--json"])
    record = json.loads(capsys.readouterr().out)
    assert code == 0 and record["units"] == "mm" and record["found"]
    X = np.array(record["X_CP"])
    X[:3, 3] /= 1000.0
    te_mm, re_deg = _errors(X, X_CP)
    assert te_mm < 1.0 and re_deg < 0.5


def test_match_command_on_a_bop_depth_image(part, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    depth = raycast_depth([_posed(part, X_CP), _posed(_table(), X_CP)])
    cv2.imwrite(str(tmp_path / "depth.png"), np.rint(depth * 10000).astype(np.uint16))  # 0.1 mm units
    (tmp_path / "scene_camera.json").write_text(json.dumps({"0": {"cam_K": K.ravel().tolist(), "depth_scale": 0.1}}))
    code = main(["match", "--model", str(SCENES_DIR / "meshes" / "demo_part.obj"), "--depth", str(tmp_path / "depth.png"),
                 "--intrinsics", str(tmp_path / "scene_camera.json"), "--depth-scale", "0.0001"])
    out = capsys.readouterr().out
    assert code == 0 and "score" in out
    rows = [line.strip(" []") for line in out.splitlines()[1:5]]
    X = np.array([[float(v) for v in row.split()] for row in rows])
    te_mm, re_deg = _errors(X, X_CP)
    assert te_mm < 1.0 and re_deg < 0.5


def test_match_command_input_errors(tmp_path, capsys):
    model = str(SCENES_DIR / "meshes" / "demo_part.obj")
    (tmp_path / "K.json").write_text(json.dumps({"fx": 600.0}))
    cv2.imwrite(str(tmp_path / "d.png"), np.zeros((4, 4), np.uint16))
    for argv, words in [
        (["--scene", str(tmp_path / "missing.ply")], "not found"),
        (["--depth", str(tmp_path / "d.png")], "--intrinsics"),
        (["--depth", str(tmp_path / "d.png"), "--intrinsics", str(tmp_path / "K.json")], "fx, fy, cx, cy"),
    ]:
        assert main(["match", "--model", model, *argv]) == 2
        assert words in capsys.readouterr().err
    assert issubclass(MatchingError, BestviewError)


def test_scene_normals_agree_with_open3d_and_face_the_viewpoint():
    from bestview_drake.perception.scene import estimate_normals, voxel_down

    rng = np.random.default_rng(2)
    direction = rng.normal(size=(4000, 3))
    direction[:, 2] = -np.abs(direction[:, 2])  # the half of a 50 mm sphere that faces the origin
    p = 0.025 * direction / np.linalg.norm(direction, axis=1, keepdims=True) + [0.0, 0.0, 0.4]
    p += rng.normal(0, 0.0002, p.shape)
    q, _ = voxel_down(p, None, 0.002)
    assert len(q) < len(p) and np.all(np.abs(np.linalg.norm(q - [0.0, 0.0, 0.4], axis=1) - 0.025) < 0.001)
    n = estimate_normals(q, 0.006, np.zeros(3))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(q))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(0.006, 30))
    cloud.orient_normals_towards_camera_location(np.zeros(3))
    cosine = np.einsum("ij,ij->i", n, np.asarray(cloud.normals))
    assert np.all(np.einsum("ij,ij->i", n, -q) > 0) and np.percentile(cosine, 1) > 1 - 1e-9
