"""BOP datasets in and out (io/bop.py) and the ADD/ADI rule, on a tiny synthetic BOP folder."""

import json
import math

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from bestview_drake.errors import BestviewError
from bestview_drake.io import bop
from bestview_drake.perception import metrics

FX, FY, CX, CY = 600.0, 600.0, 320.0, 240.0
WIDTH, HEIGHT = 640, 480
K = np.array([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]])
EXTENTS_MM = (80.0, 40.0, 20.0)
DEPTH_SCALE = 0.1  # mm per PNG unit
SCENE, IMAGE, OBJ = 1, 7, 1

# The box's z axis along the camera's, 400 mm away: the ray through (CX, CY) meets its top face at 390 mm.
X_CP = np.eye(4)
X_CP[:3, :3] = Rotation.from_euler("xyz", [180.0, 0.0, 30.0], degrees=True).as_matrix()
X_CP[:3, 3] = [0.0, 0.0, 0.4]
# Half a turn about the box's z axis maps it onto itself.
S_Z = np.diag([-1.0, -1.0, 1.0, 1.0])


def raycast_depth(mesh: trimesh.Trimesh) -> np.ndarray:
    """The (H, W) depth (m, 0 = no hit) of a mesh given in the camera frame (as tests/test_matching.py)."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)), o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    directions = np.stack([(u - CX) / FX, (v - CY) / FY, np.ones((HEIGHT, WIDTH))], axis=-1)
    rays = np.concatenate([np.zeros_like(directions), directions], axis=-1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    return np.where(np.isfinite(t), t, 0.0)


def _write(path, data):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))


@pytest.fixture()
def dataset(tmp_path):
    """A BOP folder: a box model in mm with a half-turn symmetry, one frame of it, depth by ray casting."""
    box_mm = trimesh.creation.box(extents=EXTENTS_MM)
    (tmp_path / "models").mkdir()
    box_mm.export(tmp_path / "models" / f"obj_{OBJ:06d}.ply")
    symmetry_mm = S_Z.reshape(-1).tolist()
    bop.save_models_info(tmp_path, {OBJ: {"diameter": float(np.linalg.norm(EXTENTS_MM)), "symmetries_discrete": [symmetry_mm]}})
    _write(tmp_path / "camera.json", {"fx": FX, "fy": FY, "cx": CX, "cy": CY, "width": WIDTH, "height": HEIGHT,
                                      "depth_scale": 1.0})
    scene = tmp_path / "test" / f"{SCENE:06d}"
    _write(scene / "scene_camera.json", {str(IMAGE): {"cam_K": K.reshape(-1).tolist(), "depth_scale": DEPTH_SCALE}})
    _write(scene / "scene_gt.json", {str(IMAGE): [{"obj_id": OBJ, "cam_R_m2c": X_CP[:3, :3].reshape(-1).tolist(),
                                                   "cam_t_m2c": (1000 * X_CP[:3, 3]).tolist()}]})
    _write(scene / "scene_gt_info.json", {str(IMAGE): [{"visib_fract": 0.9, "px_count_visib": 1000}]})
    box_m = trimesh.creation.box(extents=np.array(EXTENTS_MM) / 1000).apply_transform(X_CP)
    depth_units = np.round(raycast_depth(box_m) * 1000 / DEPTH_SCALE).astype(np.uint16)
    (scene / "depth").mkdir()
    cv2.imwrite(str(scene / "depth" / f"{IMAGE:06d}.png"), depth_units)
    return tmp_path


def test_frame_in_metres(dataset):
    assert bop.list_frames(dataset) == [(SCENE, IMAGE)]
    frame = bop.load_frame(dataset, SCENE, IMAGE)
    assert np.allclose(frame.K, K)
    assert frame.depth_m.shape == (HEIGHT, WIDTH)
    assert frame.depth_m[int(CY), int(CX)] == pytest.approx(0.390, abs=1e-4)  # the top face
    assert frame.depth_m[0, 0] == 0.0  # no data
    (obj,) = frame.instances(OBJ)
    assert obj.gt_index == 0 and obj.visib_fract == pytest.approx(0.9)
    assert np.allclose(obj.X_CP, X_CP, atol=1e-9)
    assert bop.load_mask_visib(frame, 0) is None  # the folder has no mask_visib/


def test_model_in_metres_with_its_symmetry(dataset):
    model = bop.load_model(dataset, OBJ)
    assert np.allclose(model.mesh.extents, np.array(EXTENTS_MM) / 1000)
    assert model.diameter_m == pytest.approx(np.linalg.norm(EXTENTS_MM) / 1000)
    assert model.symmetric and len(model.symmetries) == 2
    assert np.allclose(model.symmetries[0], np.eye(4)) and np.allclose(model.symmetries[1], S_Z)


def test_continuous_symmetry_is_discretized_and_translation_converted():
    info = {"diameter": 100.0, "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [10.0, 0, 0]}],
            "symmetries_discrete": [[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 5.0, 0, 0, 0, 1]]}
    transforms = bop.symmetry_transforms(info)
    steps = math.ceil(math.pi / bop.MAX_SYMMETRY_STEP_REL)
    assert len(transforms) == 2 * steps
    for S in transforms:  # each turns about the axis through (0.01, 0, 0) m, or also shifts z by 5 mm
        assert np.allclose(S[:3, :3] @ [0.01, 0, 0] + S[:3, 3] - [0.01, 0, 0], [0, 0, 0]) or \
            np.allclose(S[:3, :3] @ [0.01, 0, 0] + S[:3, 3] - [0.01, 0, 0.005], [0, 0, 0])


def test_adi_is_zero_for_a_pose_differing_by_the_symmetry(dataset):
    model = bop.load_model(dataset, OBJ)
    vertices = np.asarray(model.mesh.vertices)
    X_twin = X_CP @ model.symmetries[1]
    assert metrics.add(X_twin, X_CP, vertices) > 0.02
    assert metrics.adi(X_twin, X_CP, vertices) == pytest.approx(0.0, abs=1e-9)
    assert metrics.add_adi_correct(X_twin, X_CP, vertices, model.diameter_m, symmetric=True)
    assert not metrics.add_adi_correct(X_twin, X_CP, vertices, model.diameter_m, symmetric=False)
    assert metrics.add_or_adi(X_twin, X_CP, vertices, False) == metrics.add(X_twin, X_CP, vertices)


def test_bop19_csv_round_trip(tmp_path):
    X = X_CP.copy()
    X[:3, 3] = [0.0123, -0.045, 0.9876]
    results = [bop.BopResult(2, 3, 1, 0.25, X, 1.5), bop.BopResult(2, 3, 10, 0.0, np.eye(4))]
    path = tmp_path / "ours_lmo-test.csv"
    bop.save_results_csv(path, results)
    lines = path.read_text().splitlines()
    assert lines[0] == "scene_id,im_id,obj_id,score,R,t,time"
    assert lines[1].split(",")[5].split() == ["12.3", "-45.0", "987.6"]  # t in mm
    loaded = bop.load_results_csv(path)
    assert [(r.scene_id, r.im_id, r.obj_id, r.score, r.time_s) for r in loaded] == [(2, 3, 1, 0.25, 1.5), (2, 3, 10, 0.0, -1.0)]
    assert np.allclose(loaded[0].X_CP, X, atol=1e-12) and np.allclose(loaded[1].X_CP, np.eye(4))


def test_frame_and_camera_round_trip(dataset, tmp_path):
    frame = bop.load_frame(dataset, SCENE, IMAGE)
    out = tmp_path / "copy"
    bop.save_camera(out, bop.load_camera(dataset))
    bop.save_frame(out, frame, depth_scale_mm=DEPTH_SCALE)
    again = bop.load_frame(out, SCENE, IMAGE)
    assert np.allclose(again.K, frame.K) and np.allclose(again.depth_m, frame.depth_m, atol=1e-7)
    assert np.allclose(again.objects[0].X_CP, frame.objects[0].X_CP)
    assert bop.load_camera(out).width == WIDTH


def _remove(path):
    path.unlink()


def _set(path, key, field, value):
    data = json.loads(path.read_text())
    data[key][field] = value
    path.write_text(json.dumps(data))


SCENE_DIR = f"test/{SCENE:06d}"


@pytest.mark.parametrize("spoil, call, names", [
    (lambda d: _remove(d / SCENE_DIR / "scene_gt.json"), "frame", ["scene_gt.json", "missing"]),
    (lambda d: _remove(d / SCENE_DIR / "scene_camera.json"), "frame", ["scene_camera.json", "missing"]),
    (lambda d: _remove(d / SCENE_DIR / "scene_gt_info.json"), "frame", ["scene_gt_info.json", "missing"]),
    (lambda d: _remove(d / SCENE_DIR / "depth" / f"{IMAGE:06d}.png"), "frame", [f"{IMAGE:06d}.png", "missing"]),
    (lambda d: _remove(d / "models" / "models_info.json"), "model", ["models_info.json", "missing"]),
    (lambda d: _remove(d / "models" / f"obj_{OBJ:06d}.ply"), "model", [f"obj_{OBJ:06d}.ply", "missing"]),
    (lambda d: None, "other image", ["scene_gt.json", "image 8"]),
    (lambda d: None, "other scene", [f"{SCENE + 1:06d}", "scene 2"]),
    (lambda d: None, "other object", ["models_info.json", "object 2"]),
    (lambda d: None, "object not in frame", ["scene_gt.json", "object 2"]),
    (lambda d: _set(d / SCENE_DIR / "scene_camera.json", str(IMAGE), "depth_scale", 0),
     "frame", ["scene_camera.json", f'"{IMAGE}".depth_scale']),
    (lambda d: _set(d / "models" / "models_info.json", str(OBJ), "diameter", 0), "model",
     ["models_info.json", f'"{OBJ}".diameter']),
    (lambda d: None, "model in metres", [f"obj_{OBJ:06d}.ply", "units", "mm"]),
])
def test_bad_input_gives_one_line_naming_the_file(dataset, spoil, call, names):
    spoil(dataset)
    calls = {
        "frame": lambda: bop.load_frame(dataset, SCENE, IMAGE),
        "model": lambda: bop.load_model(dataset, OBJ),
        "other image": lambda: bop.load_frame(dataset, SCENE, IMAGE + 1),
        "other scene": lambda: bop.load_frame(dataset, SCENE + 1, IMAGE),
        "other object": lambda: bop.load_model(dataset, OBJ + 1),
        "object not in frame": lambda: bop.load_frame(dataset, SCENE, IMAGE).instances(OBJ + 1),
        "model in metres": lambda: bop.load_model(dataset, OBJ, units="m"),
    }
    with pytest.raises(BestviewError) as error:
        calls[call]()
    message = str(error.value)
    assert "\n" not in message
    for name in names:
        assert name in message, message


def test_depth_scale_zero_in_camera_json(dataset):
    path = dataset / SCENE_DIR / "scene_camera.json"
    data = json.loads(path.read_text())
    del data[str(IMAGE)]["depth_scale"]
    path.write_text(json.dumps(data))
    # camera.json's depth_scale (1 mm per unit) applies: the 0.1 mm units read 10 x too far.
    assert bop.load_frame(dataset, SCENE, IMAGE).depth_m[int(CY), int(CX)] == pytest.approx(3.90, abs=1e-3)
    camera = json.loads((dataset / "camera.json").read_text())
    camera["depth_scale"] = 0
    (dataset / "camera.json").write_text(json.dumps(camera))
    with pytest.raises(BestviewError, match="camera.json: depth_scale"):
        bop.load_frame(dataset, SCENE, IMAGE)


def test_match_command_reads_a_bop_frame(dataset, tmp_path, capsys, monkeypatch):
    from bestview_drake.cli import main

    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    code = main(["match", "--bop", str(dataset), "--obj", str(OBJ), "--json"])
    record = json.loads(capsys.readouterr().out)
    assert code == (0 if record["found"] else 1)
    # A pose found is X_CP; one not found is no X_CP (issue 23), the pose rejected X_CP_rejected.
    pose = record["X_CP"] if record["found"] else record["X_CP_rejected"]
    assert (record["X_CP"] is None) == (not record["found"])
    assert record["frame"] == [SCENE, IMAGE] and record["metric"] == "ADI" and np.array(pose).shape == (4, 4)
    assert record["error_mm"] >= 0 and isinstance(record["correct"], bool)
    assert main(["match", "--bop", str(dataset)]) == 2
    assert "--obj" in capsys.readouterr().err
    assert main(["match", "--bop", str(dataset), "--frame", f"{SCENE}/{IMAGE}", "--obj", "2"]) == 2
    assert "scene_gt.json: image 7 has no object 2" in capsys.readouterr().err
    assert main(["match", "--scene", str(tmp_path / "x.ply")]) == 2
    assert "--model" in capsys.readouterr().err
