"""The `bestview match` subcommand: the pose of a part in a scan, for users who need only the matcher.

    bestview match --model PART_MESH --scene SCAN.ply [--model-units mm] [--scene-units m] [--json]
    bestview match --model PART_MESH --depth depth.png --intrinsics K.json [--depth-scale 0.001]
    bestview match --bop BOP_DIR --frame SCENE/IM --obj ID          (a BOP dataset's frame and model)
    bestview match ... --nominal POSE                               (the inspection: near a nominal pose)

Prints the pose X_CP of the part frame P (the mesh's frame) in the scan's frame C as a 4 x 4
matrix (translation in the scene's units; metres for a depth image), the score in [0, 1], the
visible-fraction score, the raw votes and the time. The whole scan is matched (no region of
interest). The scan's normals are used when the PLY has them; else they are estimated and turned
towards --viewpoint (default: the sensor pose X_WS in the JSON beside the PLY, SCAN.json, as
`bestview sense` writes it; else the origin, the camera of a camera-frame scan). The model is a
mesh or a PLY point cloud (a scanned part; normals estimated and oriented outward when it has none,
`perception/cloud_model.py`). A depth image is read
with its intrinsics in the BOP layout: a 16-bit PNG whose values times --depth-scale are metres
along the optical axis, and a JSON with fx, fy, cx, cy (BOP's camera.json), cam_K (a row of
scene_camera.json: a list of 9) or K (3 x 3). Exit status: 0 when a pose was found, 1 when not,
2 for an input error. With --bop the frame's depth image, its K and the object's model (mm) come from
the BOP folder (`io/bop.py`), and the pose is also compared with the ground truth (ADD, or ADI for a
symmetric object, against 0.1 d).

--nominal POSE searches near a known nominal pose of the part instead of the whole scan (the
inspection case, `perception.matcher.match_near`): the part is "found" only with its centre within
--nominal-distance-mm (default 30) and its rotation within --nominal-angle-deg (default 30) of the
nominal, else `found: false`, `X_CP: null` (the best pose rejected is `X_CP_rejected`) and exit 1.
POSE is X_CP, the part in the scan frame (the camera frame for --depth and --bop), translation in the
scene's units (metres for --depth and --bop), as either
six numbers `X Y Z ROLL PITCH YAW` (angles in degrees; R = Rz(yaw) Ry(pitch) Rx(roll), Drake's
RollPitchYaw), or one JSON or YAML file holding a 4 x 4 matrix (a list of 4 rows), or a mapping with
the key X_CP (what `bestview match --json` prints: one match's pose is the next one's nominal).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from bestview_drake.cli.args import finite_float, nonnegative_int, positive_float
from bestview_drake.errors import MatchingError, PointCloudError
from bestview_drake.geometry.pinhole import backproject
from bestview_drake.scenario.matching import BACKENDS, MatcherConfig, check_matcher_config

_log = logging.getLogger(__name__)
_UNITS = {"m": 1.0, "mm": 0.001}
#: The plausible size of a scan, metres: the diagonal of the box holding 98 % of its points (1st to
#: 99th percentile per axis, so that a few stray points do not count). A depth camera sees a few
#: millimetres to about 10 m; a scan in millimetres read as metres is a thousand times too big.
PLAUSIBLE_SCAN_M = (0.005, 20.0)


def _largest_image() -> tuple[int, int]:
    from bestview_drake.scenario.sensor import PRESETS

    return max(((p.width, p.height) for p in PRESETS.values()), key=lambda size: size[0] * size[1])


#: The most points a scan may hold: one per pixel of the largest depth image of the sensor presets
#: (1280 x 720 = 921,600). More is not one camera's scan (merge and voxelize clouds first).
LARGEST_IMAGE = _largest_image()
MAX_SCAN_POINTS = LARGEST_IMAGE[0] * LARGEST_IMAGE[1]


def add_match_parser(subparsers) -> argparse.ArgumentParser:
    """Adds `match` to the CLI's subparsers; returns its parser."""
    parser = subparsers.add_parser("match", help="find a part in a scan: its pose, score and the time",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path,
                        help="the part's mesh (OBJ, STL, PLY, glTF) or PLY point cloud; with --bop: the BOP model")
    parser.add_argument("--model-units", choices=tuple(_UNITS), default="m", help="units of the mesh (default m)")
    scan = parser.add_mutually_exclusive_group(required=True)
    scan.add_argument("--scene", type=Path, help="the scan as a PLY point cloud")
    scan.add_argument("--depth", type=Path, help="the scan as a depth image (16-bit PNG, BOP layout)")
    scan.add_argument("--bop", type=Path, help="a BOP dataset folder: the scan is --frame's depth, the model --obj's")
    parser.add_argument("--frame", type=_frame_id, default=None, metavar="SCENE/IM",
                        help="with --bop: the scene and image ids (default: the folder's only frame)")
    parser.add_argument("--obj", type=nonnegative_int, default=None, help="with --bop: the object id")
    parser.add_argument("--split", default="test", help="with --bop: the split folder (default test)")
    parser.add_argument("--scene-units", choices=tuple(_UNITS), default="m", help="units of the PLY (default m)")
    parser.add_argument("--intrinsics", type=Path, help="JSON intrinsics of --depth: fx fy cx cy, cam_K or K")
    parser.add_argument("--depth-scale", type=positive_float, default=0.001,
                        help="metres per unit of --depth (default 0.001: the PNG holds millimetres)")
    parser.add_argument("--viewpoint", type=finite_float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                        help="the sensor's position in the scan frame, scene units (default: X_WS of SCAN.json "
                        "beside the PLY, as bestview sense writes it; else the origin)")
    parser.add_argument("--backend", choices=BACKENDS, default="ppf",
                        help="ppf (ours), opencv (cv2.ppf_match_3d) or fpfh (Open3D, no PPF patents)")
    parser.add_argument("--nominal", nargs="+", metavar="POSE", default=None,
                        help="search near this nominal pose X_CP of the part (the inspection case): "
                        "X Y Z ROLL PITCH YAW (scene units, degrees) or a JSON/YAML file with a 4 x 4 matrix "
                        "or X_CP; not found (exit 1) when the part is not near it")
    parser.add_argument("--nominal-distance-mm", type=finite_float, default=MatcherConfig.nominal_distance_m * 1000,
                        help="with --nominal: the largest offset of the part's centre, mm (default 30)")
    parser.add_argument("--nominal-angle-deg", type=finite_float, default=MatcherConfig.nominal_angle_deg,
                        help="with --nominal: the largest rotation from the nominal, degrees (default 30)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    parser.set_defaults(run=run_match)
    return parser


def run_match(args: argparse.Namespace) -> int:
    """Runs `bestview match`; returns the exit status."""
    from bestview_drake.io.pointclouds import load_scan_pose
    from bestview_drake.perception.backends import make_backend
    from bestview_drake.perception.cloud_model import load_part_model

    config = dataclasses.replace(MatcherConfig(), backend=args.backend,
                                 nominal_distance_m=args.nominal_distance_mm / 1000,
                                 nominal_angle_deg=args.nominal_angle_deg)
    check_matcher_config(config)
    if args.bop is not None:
        return _run_bop_match(args, config)
    if args.model is None:
        raise MatchingError("--model: required (the part's mesh), unless --bop gives the model")
    if args.scene is not None:
        check_scan_count(ply_vertex_count(args.scene), args.scene)
        p_CQ, n_CQ = _read_ply(args.scene)
        check_scan_count(len(p_CQ), args.scene)
        scale = _UNITS[args.scene_units]
        units = args.scene_units
        check_scan_units(p_CQ, scale, f"--scene {args.scene}", "--scene-units", units)
    else:
        p_CQ, n_CQ = backproject(_read_depth(args.depth, args.depth_scale), load_intrinsics(args.intrinsics)), None
        scale, units = 1.0, "m"
        if len(p_CQ):
            _check_depth_scale(p_CQ, args.depth, args.depth_scale)
    if args.viewpoint is not None:
        p_CV = np.asarray(args.viewpoint, dtype=float)
    else:  # the sensor of `bestview sense` (metres), else the origin
        X_CS = load_scan_pose(args.scene) if args.scene is not None else None
        p_CV = np.zeros(3) if X_CS is None else X_CS[:3, 3] / scale
    start = time.perf_counter()
    model = load_part_model(args.model, units=args.model_units, field="--model", source=None, config=config)
    backend = make_backend(model, config)
    setup_s = time.perf_counter() - start
    X_nominal = None if args.nominal is None else scaled(load_nominal(args.nominal), scale)
    _log.info("matching %d scan points (voxels, normals, voting, refinement)", len(p_CQ))
    match = find(model, p_CQ * scale, n_CQ, p_CV * scale, X_nominal, config, backend)
    X_CP = match.X_CP.copy()
    X_CP[:3, 3] /= scale
    record = {**_poses(match, X_CP), "units": units, "found": match.found, "score": match.score,
              "score_visible": match.score_visible, "votes": match.votes, "hypotheses": match.hypotheses,
              "time_s": match.time_s, "setup_time_s": setup_s, "backend": match.backend,
              "evidence": None if match.evidence is None else match.evidence.words()}
    if X_nominal is not None:
        record["nominal"] = scaled(X_nominal, 1 / scale).tolist()
    if args.json:
        print(json.dumps(record))
    else:
        print(f"pose of the part in the scan frame (X_CP, translation in {units}):" if match.found else
              f"the best pose rejected (not found; translation in {units}):")
        print(np.array2string(X_CP, precision=6, suppress_small=True))
        print(f"score {match.score:.3f} (visible fraction {match.score_visible:.3f}), votes {match.votes:g}, "
              f"{match.hypotheses} hypotheses, match {match.time_s:.2f} s "
              f"(backend {match.backend}; model loaded or trained in {setup_s:.2f} s)")
        if match.evidence is not None:
            print(f"evidence: {match.evidence.words()}")
        if not match.found:
            print(_not_found(config, X_nominal is not None))
    return 0 if match.found else 1


def find(model, p_CQ: np.ndarray, n_CQ: np.ndarray | None, p_CV: np.ndarray | None, X_nominal: np.ndarray | None,
         config: MatcherConfig, backend):
    """The match: near X_nominal (4, 4), metres, when given (`match_near`), else in the whole scan."""
    from bestview_drake.perception.matcher import match_near, match_surface

    if X_nominal is None:
        return match_surface(model, p_CQ, n_CQ, p_CV, config, None, backend)
    return match_near(model, p_CQ, X_nominal, n_CQ, p_CV, config, backend)


def _not_found(config: MatcherConfig, nominal: bool) -> str:
    if nominal:
        return (f"not found: no pose within {1000 * config.nominal_distance_m:g} mm and "
                f"{config.nominal_angle_deg:g} deg of the nominal fits the scan")
    return "no pose found: the scan is empty or holds nothing like the part"


def _poses(match, X_CP: np.ndarray) -> dict:
    """The record's poses: X_CP the pose found, null when none is (never the nominal echoed back
    or a rejected pose passed off as one); X_CP_rejected the best pose the decision rejected (null
    when found, or when there was none)."""
    if match.found:
        return {"X_CP": X_CP.tolist(), "X_CP_rejected": None}
    return {"X_CP": None, "X_CP_rejected": X_CP.tolist() if match.hypotheses else None}


def load_nominal(values: list[str]) -> np.ndarray:
    """--nominal's X_CP (4, 4): six numbers X Y Z ROLL PITCH YAW (degrees), or a JSON/YAML file with a
    4 x 4 matrix or a mapping with X_CP. Raises MatchingError naming the value or the file."""
    from scipy.spatial.transform import Rotation

    if len(values) == 6:
        try:
            numbers = [float(v) for v in values]
        except ValueError:
            raise MatchingError(f"--nominal: expected six numbers X Y Z ROLL PITCH YAW, "
                                f"got {' '.join(values)}") from None
        X = np.eye(4)
        X[:3, :3] = Rotation.from_euler("xyz", numbers[3:], degrees=True).as_matrix()
        X[:3, 3] = numbers[:3]
        return _checked_pose(X, "--nominal")
    if len(values) != 1:
        raise MatchingError(f"--nominal: expected a pose file or six numbers X Y Z ROLL PITCH YAW, "
                            f"got {len(values)} values")
    import yaml

    path = Path(values[0])
    try:
        data = yaml.safe_load(path.read_text())  # JSON is YAML
    except (OSError, yaml.YAMLError) as e:
        raise MatchingError(f"--nominal: cannot read {path} as JSON or YAML: {e}") from None
    if isinstance(data, dict) and "X_CP" in data:
        if data["X_CP"] is None:
            raise MatchingError(f"--nominal: {path}: X_CP is null (the match it records found no pose): "
                                "expected a pose")
        data = data["X_CP"]
    try:
        X = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        X = np.zeros(0)
    if X.shape != (4, 4):
        raise MatchingError(f"--nominal: {path}: expected a 4 x 4 matrix (a list of 4 rows) or a mapping with X_CP")
    return _checked_pose(X, f"--nominal: {path}")


def _checked_pose(X: np.ndarray, where: str) -> np.ndarray:
    """X, its rotation made exactly orthonormal (files round rotations: BOP's to 1e-3); raises
    MatchingError when it is not a rigid transform to 1e-2."""
    R = X[:3, :3]
    if not (np.all(np.isfinite(X)) and np.allclose(X[3], [0, 0, 0, 1]) and np.allclose(R.T @ R, np.eye(3), atol=1e-2)
            and np.linalg.det(R) > 0):
        raise MatchingError(f"{where}: expected a rigid transform (a rotation, a translation, last row 0 0 0 1)")
    U, _, Vt = np.linalg.svd(R)
    X = X.copy()
    X[:3, :3] = U @ Vt
    return X


def scaled(X: np.ndarray, scale: float) -> np.ndarray:
    """X (4, 4) with its translation times scale."""
    X = X.copy()
    X[:3, 3] *= scale
    return X


def check_scan_units(p_CQ: np.ndarray, scale: float, what: str, units_flag: str, units: str) -> None:
    """Raises PointCloudError when the scan p_CQ (N, 3), times `scale` (metres per unit), is not
    `PLAUSIBLE_SCAN_M` across, naming the units that would fit (millimetres read as metres)."""
    low, high = PLAUSIBLE_SCAN_M
    size = _scan_size_m(p_CQ, scale, what)
    if low <= size <= high or size == 0.0:
        return
    stem = f"{what} is {size:.4g} m across with {units_flag} {units}"
    fits = [u for u, s in _UNITS.items() if u != units and low <= size / scale * s <= high]
    if fits:
        name = {"m": "metres", "mm": "millimetres"}[fits[0]]
        raise PointCloudError(f"{stem}: it looks like {name}; pass {units_flag} {fits[0]}")
    raise PointCloudError(f"{stem}: expected a scan {low} m to {high:g} m across; check the file and {units_flag}")


def check_scan_count(count: int | None, path: Path) -> None:
    """Raises PointCloudError when a scan holds more than MAX_SCAN_POINTS points (None: unknown)."""
    if count is not None and count > MAX_SCAN_POINTS:
        raise PointCloudError(f"--scene {path} holds {count:,} points: more than the {MAX_SCAN_POINTS:,} pixels of a "
                              f"depth image ({LARGEST_IMAGE[0]} x {LARGEST_IMAGE[1]}, the largest preset's), so "
                              "not one camera's scan; voxelize or crop it first")


def ply_vertex_count(path: Path) -> int | None:
    """The vertex count a PLY's header declares (read before the points), or None (not a PLY)."""
    try:
        with open(path, "rb") as f:
            header = f.read(4096)
    except OSError:
        return None
    if not header.startswith(b"ply"):
        return None
    for line in header.split(b"end_header")[0].decode("ascii", errors="replace").splitlines():
        words = line.split()
        if len(words) == 3 and words[:2] == ["element", "vertex"] and words[2].isdigit():
            return int(words[2])
    return None


def _check_depth_scale(p_CQ: np.ndarray, path: Path, depth_scale: float) -> None:
    """Raises PointCloudError when the depth image's points (N, 3), metres, are not
    `PLAUSIBLE_SCAN_M` across: --depth-scale does not fit the PNG."""
    low, high = PLAUSIBLE_SCAN_M
    size = _scan_size_m(p_CQ, 1.0, f"--depth {path}")
    if not (low <= size <= high or size == 0.0):
        raise PointCloudError(f"--depth {path} is {size:.4g} m across with --depth-scale {depth_scale:g}: expected "
                              f"a scan {low} m to {high:g} m across; a PNG holding millimetres needs "
                              "--depth-scale 0.001")


def _scan_size_m(p_CQ: np.ndarray, scale: float, what: str) -> float:
    """The diagonal of the box holding the 1st to 99th percentile of the points per axis, times scale."""
    finite = p_CQ[np.all(np.isfinite(p_CQ), axis=1)]
    if len(finite) == 0:
        raise PointCloudError(f"{what}: no finite point; expected a scan")
    return float(np.linalg.norm(np.percentile(finite, 99, axis=0) - np.percentile(finite, 1, axis=0))) * scale


def _frame_id(text: str) -> tuple[int, int]:
    try:
        scene, image = text.split("/")
        return int(scene), int(image)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected SCENE/IM (two integers, e.g. 2/3), got {text!r}") from None


def _run_bop_match(args: argparse.Namespace, config: MatcherConfig) -> int:
    """`bestview match --bop`: one object in one BOP frame, the pose compared with the ground truth."""
    from bestview_drake.io import bop
    from bestview_drake.io.meshes import load_mesh
    from bestview_drake.perception import metrics
    from bestview_drake.perception.backends import make_backend
    from bestview_drake.perception.model import load_model

    if args.obj is None:
        raise MatchingError("--obj: required with --bop (the object id, as in models/models_info.json)")
    frame_id = args.frame
    if frame_id is None:
        frames = bop.list_frames(args.bop, args.split)
        if len(frames) != 1:
            raise MatchingError(f"--frame: required, {args.bop / args.split} holds {len(frames)} frames")
        frame_id = frames[0]
    frame = bop.load_frame(args.bop, *frame_id, args.split)
    truth = frame.instances(args.obj)[0]
    model_bop = bop.load_model(args.bop, args.obj)
    mesh = model_bop.mesh if args.model is None else load_mesh(args.model, units=args.model_units, field="--model",
                                                                source=None)
    start = time.perf_counter()
    model = load_model(mesh, config)
    backend = make_backend(model, config)
    setup_s = time.perf_counter() - start
    X_nominal = None if args.nominal is None else load_nominal(args.nominal)
    match = find(model, backproject(frame.depth_m, frame.K), None, None, X_nominal, config, backend)
    error = metrics.add_or_adi(match.X_CP, truth.X_CP, np.asarray(model_bop.mesh.vertices), model_bop.symmetric)
    correct = match.found and error < 0.1 * model_bop.diameter_m
    record = {**_poses(match, match.X_CP), "units": "m", "found": match.found, "score": match.score,
              "score_visible": match.score_visible, "votes": match.votes, "hypotheses": match.hypotheses,
              "time_s": match.time_s, "setup_time_s": setup_s, "backend": match.backend,
              "frame": list(frame_id), "obj_id": args.obj, "error_mm": 1000 * error,
              "metric": "ADI" if model_bop.symmetric else "ADD", "correct": bool(correct)}
    if X_nominal is not None:
        record["nominal"] = X_nominal.tolist()
    if args.json:
        print(json.dumps(record))
    else:
        print(f"pose of object {args.obj} in the camera frame of {frame_id[0]}/{frame_id[1]} (X_CP, metres):"
              if match.found else f"the best pose of object {args.obj} rejected (not found; metres):")
        print(np.array2string(match.X_CP, precision=6, suppress_small=True))
        print(f"score {match.score:.3f} (visible fraction {match.score_visible:.3f}), {match.hypotheses} hypotheses, "
              f"match {match.time_s:.2f} s (backend {match.backend}); against the ground truth: "
              f"{record['metric']} {1000 * error:.1f} mm, {'correct' if correct else 'wrong'} "
              f"(< 0.1 d = {100 * model_bop.diameter_m:.1f} mm)")
        if match.evidence is not None:
            print(f"evidence: {match.evidence.words()}")
        if not match.found:
            print(_not_found(config, X_nominal is not None))
    return 0 if match.found else 1


def load_intrinsics(path: Path | None) -> np.ndarray:
    """The 3 x 3 K of a JSON file: fx, fy, cx, cy; cam_K (9 numbers, row-major); or K (3 x 3).

    A BOP scene_camera.json (image ids mapping to entries) is accepted when it holds one image.
    Raises MatchingError naming the file and what was expected.
    """
    if path is None:
        raise MatchingError("--depth needs --intrinsics K.json (fx, fy, cx, cy or cam_K)")
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise MatchingError(f"{path}: cannot read the intrinsics as JSON: {e}") from None
    if isinstance(data, dict) and data and all(str(k).isdigit() for k in data):
        if len(data) != 1:
            raise MatchingError(f"{path}: holds the cameras of {len(data)} images; expected one")
        data = next(iter(data.values()))
    try:
        if "cam_K" in data or "K" in data:
            K = np.asarray(data.get("cam_K", data.get("K")), dtype=float).reshape(3, 3)
        else:
            K = np.array([[data["fx"], 0.0, data["cx"]], [0.0, data["fy"], data["cy"]], [0.0, 0.0, 1.0]], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise MatchingError(f"{path}: expected fx, fy, cx, cy, or cam_K (9 numbers), or K (3 x 3)") from None
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
        raise MatchingError(f"{path}: expected positive focal lengths, got K = {K.tolist()}")
    return K


def _read_depth(path: Path, scale: float) -> np.ndarray:
    import cv2

    if not (math.isfinite(scale) and scale > 0):
        raise MatchingError(f"--depth-scale: expected metres per unit > 0, got {scale}")
    if not Path(path).is_file():
        raise PointCloudError(f"{path}: depth image not found")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2:
        raise PointCloudError(f"{path}: expected a single-channel depth image (16-bit PNG)")
    return image.astype(float) * scale


def _read_ply(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    from bestview_drake.io.pointclouds import load_ply

    return load_ply(path)
