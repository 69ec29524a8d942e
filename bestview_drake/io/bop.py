"""BOP datasets in and out: frames with their ground truth, object models, BOP19 results.

The BOP layout (Hodaň et al., "BOP: Benchmark for 6D object pose estimation", ECCV 2018; the
format of `bop_toolkit_lib/inout.py`):

    DATASET/camera.json                  fx, fy, cx, cy, width, height, depth_scale
    DATASET/models/models_info.json      per object id: diameter (mm), bounding box,
                                         symmetries_discrete / symmetries_continuous
    DATASET/models/obj_000001.ply        the object's mesh, millimetres
    DATASET/SPLIT/000002/scene_camera.json   per image id: cam_K (9, row-major), depth_scale
    DATASET/SPLIT/000002/scene_gt.json       per image id: [{obj_id, cam_R_m2c (9), cam_t_m2c (mm)}]
    DATASET/SPLIT/000002/scene_gt_info.json  per image id: [{visib_fract, px_count_*, bbox_*}]
    DATASET/SPLIT/000002/depth/000003.png    16-bit; value x depth_scale = millimetres
    DATASET/SPLIT/000002/mask_visib/000003_000000.png   the visible mask of ground-truth entry 0

Everything read here is converted to metres: K (3, 3), depth (H, W) in metres (0 = no data), the
poses X_CP (4, 4) of the object's mesh frame P in the camera frame C, the meshes and their
symmetries (4, 4). Each file format has a `load_*` / `save_*` pair. The BOP19 results CSV
(`scene_id,im_id,obj_id,score,R,t,time`, R row-major, t in mm, time in s) is `save_results_csv`.

Bad input raises `BopError` with one line that names the file and the field: a missing file, an
image or object id that is not there, a depth scale that is not > 0, a model whose units disagree
with its models_info diameter.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.errors import BestviewError

#: The step of a continuous symmetry's discretization, as bop_toolkit's `max_sym_disc_step`:
#: the largest arc a surface point moves between two transforms, x the diameter.
MAX_SYMMETRY_STEP_REL = 0.01

_MM = 0.001


class BopError(BestviewError):
    """A BOP folder or file is missing, malformed, or lacks the requested image or object."""


@dataclass(frozen=True)
class BopObject:
    """One ground-truth instance in a frame (an entry of scene_gt.json and scene_gt_info.json).

    Fields:
        obj_id: the object id (models/obj_{obj_id:06d}.ply).
        gt_index: the entry's index in the image's list (names its mask_visib file).
        X_CP: (4, 4) pose of the object's mesh frame P in the camera frame C, metres.
        visib_fract: the visible fraction of its silhouette (NaN when not given).
    """

    obj_id: int
    gt_index: int
    X_CP: np.ndarray
    visib_fract: float


@dataclass(frozen=True)
class BopFrame:
    """One image of a BOP scene, in metres.

    Fields:
        scene_id, im_id: the scene folder and the image id.
        K: (3, 3) intrinsics (pixel centres at integer coordinates, as BOP's renderer).
        depth_m: (H, W) depth along the optical axis, metres; 0 where the sensor gave none.
        objects: the ground-truth instances, in scene_gt.json's order.
        scene_dir: the scene's folder (for its rgb/ and mask_visib/ files).
    """

    scene_id: int
    im_id: int
    K: np.ndarray
    depth_m: np.ndarray
    objects: tuple[BopObject, ...]
    scene_dir: Path = field(compare=False)

    def instances(self, obj_id: int) -> list[BopObject]:
        """The instances of one object id (BOP allows several); raises BopError when there is none."""
        found = [o for o in self.objects if o.obj_id == obj_id]
        if not found:
            have = ", ".join(str(i) for i in sorted({o.obj_id for o in self.objects}))
            raise BopError(f"{self.scene_dir / 'scene_gt.json'}: image {self.im_id} has no object {obj_id} "
                           f"(it holds {have or 'none'})")
        return found


@dataclass(frozen=True)
class BopModel:
    """An object model, in metres.

    Fields:
        obj_id: the object id.
        mesh: the mesh in metres, in the object's frame P.
        diameter_m: models_info's diameter (the largest distance between two vertices), metres.
        symmetries: (4, 4) transforms S in P that map the object onto itself (translation in
            metres), identity first; the continuous ones discretized (`MAX_SYMMETRY_STEP_REL`).
    """

    obj_id: int
    mesh: trimesh.Trimesh
    diameter_m: float
    symmetries: tuple[np.ndarray, ...]

    @property
    def symmetric(self) -> bool:
        """Whether models_info declares a symmetry (BOP then scores the object with ADI)."""
        return len(self.symmetries) > 1


@dataclass(frozen=True)
class BopResult:
    """One row of a BOP19 results CSV, in metres and seconds (time -1 when not measured)."""

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    X_CP: np.ndarray
    time_s: float = -1.0


# --- JSON helpers ------------------------------------------------------------------------------


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise BopError(f"{path}: missing; a BOP folder has this file (layout: bestview_drake/io/bop.py)")
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise BopError(f"{path}: cannot be read as JSON: {e}") from None
    if not isinstance(data, dict):
        raise BopError(f"{path}: expected a JSON object keyed by id, got {type(data).__name__}")
    return data


def _numbers(path: Path, where: str, value, count: int) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        array = np.zeros(0)
    if array.size != count or not np.all(np.isfinite(array)):
        raise BopError(f"{path}: {where}: expected {count} finite numbers, got {value!r}")
    return array


def _entry(path: Path, data: dict, key: int, what: str) -> object:
    if str(key) not in data:
        have = ", ".join(sorted(data, key=lambda k: (len(k), k))[:20])
        raise BopError(f"{path}: has no {what} {key} (it holds {have or 'none'})")
    return data[str(key)]


def _positive(path: Path, where: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not (math.isfinite(number) and number > 0):
        raise BopError(f"{path}: {where}: expected a number > 0, got {value!r}")
    return number


def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1) + "\n")


def _pose(R, t_mm) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = np.asarray(R, dtype=float).reshape(3, 3)
    X[:3, 3] = np.asarray(t_mm, dtype=float).reshape(3) * _MM
    return X


# --- camera.json -------------------------------------------------------------------------------


@dataclass(frozen=True)
class BopCamera:
    """camera.json: K (3, 3), the image size and the default depth scale (mm per depth unit)."""

    K: np.ndarray
    width: int
    height: int
    depth_scale: float


def load_camera(dataset: Path) -> BopCamera:
    """DATASET/camera.json. Raises BopError naming the file and the field."""
    path = Path(dataset) / "camera.json"
    data = _read_json(path)
    values = {}
    for name in ("fx", "fy", "cx", "cy", "width", "height"):
        if name not in data:
            raise BopError(f"{path}: {name}: missing; expected fx, fy, cx, cy, width, height")
        values[name] = data[name]
    for name in ("fx", "fy", "width", "height"):
        _positive(path, name, values[name])
    K = np.array([[values["fx"], 0.0, values["cx"]], [0.0, values["fy"], values["cy"]], [0.0, 0.0, 1.0]], dtype=float)
    depth_scale = _positive(path, "depth_scale", data.get("depth_scale", 1.0))
    return BopCamera(K, int(values["width"]), int(values["height"]), depth_scale)


def save_camera(dataset: Path, camera: BopCamera) -> None:
    """Writes DATASET/camera.json."""
    K = camera.K
    _write_json(Path(dataset) / "camera.json",
                {"cx": float(K[0, 2]), "cy": float(K[1, 2]), "depth_scale": float(camera.depth_scale),
                 "fx": float(K[0, 0]), "fy": float(K[1, 1]), "height": int(camera.height), "width": int(camera.width)})


# --- frames ------------------------------------------------------------------------------------


def scene_dir(dataset: Path, scene_id: int, split: str = "test") -> Path:
    """DATASET/SPLIT/{scene_id:06d}; raises BopError when it is not there."""
    folder = Path(dataset) / split
    if not folder.is_dir():
        raise BopError(f"{folder}: missing; expected the split folder of a BOP dataset (e.g. test/)")
    path = folder / f"{scene_id:06d}"
    if not path.is_dir():
        have = ", ".join(sorted(p.name for p in folder.iterdir() if p.is_dir()))
        raise BopError(f"{path}: scene {scene_id} is not there (the split holds {have or 'none'})")
    return path


def list_frames(dataset: Path, split: str = "test") -> list[tuple[int, int]]:
    """The (scene_id, im_id) of every image with ground truth in DATASET/SPLIT, sorted."""
    folder = Path(dataset) / split
    if not folder.is_dir():
        raise BopError(f"{folder}: missing; expected the split folder of a BOP dataset (e.g. test/)")
    frames = []
    for scene in sorted(p for p in folder.iterdir() if p.is_dir() and p.name.isdigit()):
        gt = _read_json(scene / "scene_gt.json")
        frames += [(int(scene.name), int(im)) for im in gt]
    return sorted(frames)


def load_depth(path: Path, depth_scale_mm: float) -> np.ndarray:
    """A 16-bit BOP depth PNG as metres (H, W): value x depth_scale_mm / 1000; 0 = no data."""
    import cv2

    if not Path(path).is_file():
        raise BopError(f"{path}: missing; expected the frame's 16-bit depth PNG")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2:
        raise BopError(f"{path}: expected a single-channel 16-bit depth PNG")
    return image.astype(float) * (depth_scale_mm * _MM)


def save_depth(path: Path, depth_m: np.ndarray, depth_scale_mm: float) -> None:
    """Writes depth (H, W) metres as a 16-bit PNG of units of depth_scale_mm; NaN and <= 0 become 0."""
    import cv2

    depth = np.nan_to_num(np.asarray(depth_m, dtype=float), nan=0.0)
    units = np.clip(np.round(depth / (depth_scale_mm * _MM)), 0, 65535).astype(np.uint16)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), units):
        raise BopError(f"{path}: cannot write the depth PNG")


def load_frame(dataset: Path, scene_id: int, im_id: int, split: str = "test") -> BopFrame:
    """One image of DATASET/SPLIT/SCENE: intrinsics, depth in metres, ground truth in metres.

    The image's depth_scale comes from scene_camera.json, else camera.json.

    Raises:
        BopError: a missing file, scene, image or field; a depth scale that is not > 0.
    """
    folder = scene_dir(dataset, scene_id, split)
    camera_path, gt_path, info_path = (
        folder / name for name in ("scene_camera.json", "scene_gt.json", "scene_gt_info.json"))
    gts, cameras, infos = _read_json(gt_path), _read_json(camera_path), _read_json(info_path)
    entries = _entry(gt_path, gts, im_id, "image")
    camera, info = _entry(camera_path, cameras, im_id, "image"), _entry(info_path, infos, im_id, "image")
    if not isinstance(camera, dict) or "cam_K" not in camera:
        raise BopError(f"{camera_path}: \"{im_id}\".cam_K: missing; expected 9 numbers, row-major")
    K = _numbers(camera_path, f'"{im_id}".cam_K', camera["cam_K"], 9).reshape(3, 3)
    if "depth_scale" in camera:
        depth_scale = _positive(camera_path, f'"{im_id}".depth_scale', camera["depth_scale"])
    else:
        depth_scale = load_camera(dataset).depth_scale
    if not isinstance(entries, list) or not isinstance(info, list) or len(info) != len(entries):
        raise BopError(f"{info_path}: \"{im_id}\": expected one entry per entry of scene_gt.json ({len(entries)})")
    objects = []
    for i, (entry, extra) in enumerate(zip(entries, info)):
        where = f'"{im_id}"[{i}]'
        try:
            obj_id = int(entry["obj_id"])
            R, t = entry["cam_R_m2c"], entry["cam_t_m2c"]
        except (KeyError, TypeError, ValueError):
            raise BopError(f"{gt_path}: {where}: expected obj_id, cam_R_m2c (9) and cam_t_m2c (3, mm)") from None
        X_CP = _pose(_numbers(gt_path, f"{where}.cam_R_m2c", R, 9), _numbers(gt_path, f"{where}.cam_t_m2c", t, 3))
        objects.append(BopObject(obj_id, i, X_CP, float(extra.get("visib_fract", float("nan")))))
    depth = load_depth(folder / "depth" / f"{im_id:06d}.png", depth_scale)
    return BopFrame(scene_id, im_id, K, depth, tuple(objects), folder)


def save_frame(dataset: Path, frame: BopFrame, split: str = "test", depth_scale_mm: float = 1.0) -> None:
    """Writes (or adds to) SPLIT/SCENE's scene_camera/scene_gt/scene_gt_info.json and the depth PNG."""
    folder = Path(dataset) / split / f"{frame.scene_id:06d}"
    folder.mkdir(parents=True, exist_ok=True)

    def update(name: str, value) -> None:
        path = folder / name
        data = _read_json(path) if path.is_file() else {}
        data[str(frame.im_id)] = value
        _write_json(path, dict(sorted(data.items(), key=lambda kv: int(kv[0]))))

    update("scene_camera.json", {"cam_K": frame.K.reshape(-1).tolist(), "depth_scale": depth_scale_mm})
    update("scene_gt.json", [{"cam_R_m2c": o.X_CP[:3, :3].reshape(-1).tolist(),
                              "cam_t_m2c": (o.X_CP[:3, 3] / _MM).tolist(), "obj_id": o.obj_id} for o in frame.objects])
    update("scene_gt_info.json", [{"visib_fract": o.visib_fract} for o in frame.objects])
    save_depth(folder / "depth" / f"{frame.im_id:06d}.png", frame.depth_m, depth_scale_mm)


def load_mask_visib(frame: BopFrame, gt_index: int) -> np.ndarray | None:
    """The (H, W) bool visible mask of a ground-truth entry (mask_visib/), or None when absent."""
    import cv2

    path = frame.scene_dir / "mask_visib" / f"{frame.im_id:06d}_{gt_index:06d}.png"
    if not path.is_file():
        return None
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.shape[:2] != frame.depth_m.shape:
        raise BopError(f"{path}: expected a {frame.depth_m.shape[1]} x {frame.depth_m.shape[0]} mask PNG")
    return (image if image.ndim == 2 else image[..., 0]) > 0


# --- models ------------------------------------------------------------------------------------


def load_models_info(dataset: Path) -> dict[int, dict]:
    """DATASET/models/models_info.json, keyed by object id (values as in the file, mm)."""
    path = Path(dataset) / "models" / "models_info.json"
    data = _read_json(path)
    try:
        return {int(k): v for k, v in data.items()}
    except ValueError:
        raise BopError(f"{path}: expected object ids as keys, got {sorted(data)[:5]}") from None


def save_models_info(dataset: Path, info: dict[int, dict]) -> None:
    """Writes DATASET/models/models_info.json."""
    _write_json(Path(dataset) / "models" / "models_info.json", {str(k): info[k] for k in sorted(info)})


def symmetry_transforms(info: dict, where: str = "models_info",
                        step_rel: float = MAX_SYMMETRY_STEP_REL) -> list[np.ndarray]:
    """The (4, 4) symmetry transforms of one models_info entry, metres, identity first.

    As bop_toolkit's `misc.get_symmetry_transformations`: every discrete symmetry (16 numbers,
    row-major, translation in mm), every step of each continuous one ({axis, offset (mm)}: the
    rotation about the axis through offset, in steps that move no surface point more than
    step_rel x d), and their combinations.

    Raises:
        BopError: a malformed entry (`where` names it in the message).
    """
    discrete = [np.eye(4)]
    for i, values in enumerate(info.get("symmetries_discrete", [])):
        S = _numbers(Path(where), f"symmetries_discrete[{i}]", values, 16).reshape(4, 4).copy()
        S[:3, 3] *= _MM
        discrete.append(S)
    continuous = [np.eye(4)]
    for i, sym in enumerate(info.get("symmetries_continuous", [])):
        if not isinstance(sym, dict):
            raise BopError(f"{where}: symmetries_continuous[{i}]: expected {{axis, offset}}, got {sym!r}")
        axis = _numbers(Path(where), f"symmetries_continuous[{i}].axis", sym.get("axis"), 3)
        offset = _numbers(Path(where), f"symmetries_continuous[{i}].offset", sym.get("offset", [0, 0, 0]), 3) * _MM
        if not np.linalg.norm(axis) > 0:
            raise BopError(f"{where}: symmetries_continuous[{i}].axis: expected a non-zero axis")
        axis = axis / np.linalg.norm(axis)
        steps = int(math.ceil(math.pi / step_rel))
        for k in range(1, steps):
            angle = 2.0 * math.pi * k / steps
            R = trimesh.transformations.rotation_matrix(angle, axis)[:3, :3]
            S = np.eye(4)
            S[:3, :3] = R
            S[:3, 3] = offset - R @ offset
            continuous.append(S)
    return [D @ C for D in discrete for C in continuous]


def load_model(dataset: Path, obj_id: int, units: str = "mm") -> BopModel:
    """models/obj_{obj_id:06d}.ply in metres, its models_info diameter and symmetries.

    Args:
        dataset: the BOP folder.
        obj_id: the object id.
        units: the units of the PLY ("mm", BOP's; or "m").

    Raises:
        BopError: the object is not in models_info.json, its PLY is missing or unreadable, its
            diameter is not > 0, or the mesh's size in `units` disagrees with the diameter (a model
            in millimetres declared in metres).
    """
    from bestview_drake.errors import MeshError
    from bestview_drake.io.meshes import UNIT_SCALES, read_mesh

    info_path = Path(dataset) / "models" / "models_info.json"
    info = _entry(info_path, {str(k): v for k, v in load_models_info(dataset).items()}, obj_id, "object")
    if not isinstance(info, dict):
        raise BopError(f"{info_path}: \"{obj_id}\": expected an object with diameter and symmetries")
    diameter_m = _positive(info_path, f'"{obj_id}".diameter', info.get("diameter")) * _MM
    if units not in UNIT_SCALES:
        raise BopError(f"units: expected one of {', '.join(UNIT_SCALES)} for object {obj_id}, got {units!r}")
    path = Path(dataset) / "models" / f"obj_{obj_id:06d}.ply"
    if not path.is_file():
        raise BopError(f"{path}: missing; models_info.json lists object {obj_id}")
    try:
        mesh = read_mesh(path, field=f"object {obj_id}")
    except MeshError as e:
        raise BopError(str(e)) from None
    mesh.apply_scale(UNIT_SCALES[units])
    extent_m = float(np.linalg.norm(mesh.extents))
    # The bounding-box diagonal lies between the diameter and sqrt(3) x it (a cube's).
    if not 0.5 * diameter_m <= extent_m <= 2.5 * diameter_m:
        raw = extent_m / UNIT_SCALES[units]
        fits = [u for u, s in UNIT_SCALES.items() if 0.5 * diameter_m <= raw * s <= 2.5 * diameter_m]
        hint = f"; the file looks like {fits[0]}: load it with units={fits[0]!r}" if fits else ""
        raise BopError(f"{path}: units: read as {units!r} the mesh is {extent_m:.4g} m across, but "
                       f"{info_path.name} \"{obj_id}\".diameter says {diameter_m:.4g} m (BOP models are in mm){hint}")
    symmetries = symmetry_transforms(info, f"{info_path}: \"{obj_id}\"")
    return BopModel(obj_id, mesh, diameter_m, tuple(symmetries))


# --- BOP19 results -----------------------------------------------------------------------------

_RESULTS_HEADER = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]


def save_results_csv(path: Path, results: list[BopResult]) -> None:
    """Writes the BOP19 results CSV: R row-major (9, space-separated), t in mm, time in s."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(_RESULTS_HEADER)
        for r in results:
            R = " ".join(repr(float(v)) for v in r.X_CP[:3, :3].reshape(-1))
            t = " ".join(repr(float(v)) for v in r.X_CP[:3, 3] / _MM)
            writer.writerow([r.scene_id, r.im_id, r.obj_id, repr(float(r.score)), R, t, repr(float(r.time_s))])


def load_results_csv(path: Path) -> list[BopResult]:
    """Reads a BOP19 results CSV (metres). Raises BopError naming the file, the line and the field."""
    path = Path(path)
    if not path.is_file():
        raise BopError(f"{path}: missing; expected a BOP19 results CSV")
    results = []
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != _RESULTS_HEADER:
            raise BopError(f"{path}: line 1: expected the header {','.join(_RESULTS_HEADER)}, got {header}")
        for line, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(_RESULTS_HEADER):
                raise BopError(f"{path}: line {line}: expected {len(_RESULTS_HEADER)} fields, got {len(row)}")
            try:
                ids = [int(v) for v in row[:3]]
                score, time_s = float(row[3]), float(row[6])
            except ValueError:
                raise BopError(f"{path}: line {line}: scene_id, im_id, obj_id, score, time: expected numbers") from None
            R = _numbers(path, f"line {line}: R", row[4].split(), 9)
            t = _numbers(path, f"line {line}: t", row[5].split(), 3)
            results.append(BopResult(*ids, score, _pose(R, t), time_s))
    return results
