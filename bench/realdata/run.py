"""The surface matchers on real depth frames in BOP format: recall by the BOP rules, scores, times.

    .venv/bin/python bench/realdata/run.py ../shared/realdata/lmo --out bench/realdata/results.md

Every backend ("ppf" ours, "opencv" OpenCV's PPF, "fpfh" Open3D's FPFH + RANSAC) matches every
ground-truth object of every frame of the BOP folder's split (`--split`, default test), with the
default MatcherConfig (only the backend changes), in two modes:

- prior: the inspection case, the nominal pose known: the ground truth moved by
  `--nominal-offset-mm` (default 5) along a random direction and turned by `--nominal-offset-deg`
  (default 5) about a random axis, seeded per object (`--seed`), never the exact truth. Ours
  searches near it (`matcher.match_near`: the crop of `nominal.near_roi`, votes restricted to
  near-nominal poses, the nominal refined as one more hypothesis, "not found" beyond the limits
  `nominal_distance_m`, `nominal_angle_deg`); the peers get the same crop and their own search
  (`match_surface` with that region: they have no nominal search of their own);
- whole: the whole image. OpenCV's PPF takes minutes per object on a whole image, so it is left
  out of this mode unless `--opencv-whole` is given.

A pose is correct by the BOP rule (Hinterstoisser et al. 2012): ADD, or ADI for the objects with
symmetries in models_info.json, < 0.1 d over the mesh vertices (d: models_info's diameter).
"Accepted" is score >= `--min-score` (default 0.2, the online inspection's `min_score`).

Negative trials, with the prior (the nominal search of each backend, as above):

- removed: the object's own pixels removed from the depth image (BOP's mask_visib masks, or, when
  absent, the mask rendered from the ground truth: the frame's objects ray-cast at their true poses,
  the object's pixels where no other object is in front and the measured depth is not more than
  `MASK_TOLERANCE_M` in front of it), dilated by `--mask-dilate` pixels, then searched for near its
  nominal pose;
- other: object A's nominal region searched with the next object B's model (the frame's objects in
  order, cyclic; B's nominal: A's nominal rotation, B's centre at A's nominal centre), B's own
  pixels removed from the frame first, so that the region does not hold B.

- wrong: the found decision (`perception.found`) at wrong poses of the object itself: its true
  pose moved by 0.2-0.35 d, or turned by 20-60 deg or 90-180 deg about a random axis through its
  centre (three per object, seeded), each refined as the matcher refines a hypothesis (coarse and
  fine ICP) in the nominal search's crop; a refined pose within 0.1 d of the truth (ADD/ADI) is
  left out (it is the right pose), the rest are the negatives (ours only).

A negative trial counts as a false accept when its score is >= min_score, and as a wrong pose
found when the matcher says `found` (the calibrated decision of `perception.found`).

The depth image back-projects with K (0 or NaN = no data) to a camera-frame cloud, viewpoint at the
origin. Writes the Markdown table to --out and the BOP19 results CSVs (one per backend and mode) to
`--csv-dir` (default: beside --out, `bop19/`). The load average is sampled before the run, after
every object and at the end.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
import os
import platform
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from bestview_drake.geometry.pinhole import backproject
from bestview_drake.io import bop
from bestview_drake.perception import metrics
from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.matcher import match_near, match_surface, nominal_roi
from bestview_drake.perception.model import load_model
from bestview_drake.perception.nominal import near_roi, nominal_of
from bestview_drake.perception.scene import prepare_scene
from bestview_drake.perception.score import score_pose
from bestview_drake.scenario.matching import BACKENDS, MatcherConfig

_log = logging.getLogger("bench.realdata")

#: A pixel shows the object when the measured depth is not more than this in front of the
#: rendered one (BOP's visibility test uses 15 mm as well).
MASK_TOLERANCE_M = 0.015


@dataclasses.dataclass
class Trial:
    """One match: which object, backend, mode (prior, whole, removed, other) and what came back."""

    scene_id: int
    im_id: int
    obj_id: int
    visib_fract: float
    backend: str
    mode: str
    model_id: int  # the model asked for (the object itself, or B in the "other" trials)
    found: bool  # the matcher returned a pose
    correct: bool  # ADD/ADI < 0.1 d (only for prior and whole)
    error_mm: float
    score: float
    score_visible: float
    time_s: float
    X_CP: np.ndarray


def render_labels(models: dict[int, bop.BopModel], frame: bop.BopFrame) -> tuple[np.ndarray, np.ndarray]:
    """Ray-casts the frame's objects at their true poses: (H, W) gt index (-1 = none), depth (m)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    ids = {}
    for obj in frame.objects:
        mesh = models[obj.obj_id].mesh.copy().apply_transform(obj.X_CP)
        geometry = scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                                       o3d.core.Tensor(mesh.faces.astype(np.uint32)))
        ids[geometry] = obj.gt_index
    H, W = frame.depth_m.shape
    v, u = np.mgrid[0:H, 0:W]
    K = frame.K
    directions = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], axis=-1)
    rays = np.concatenate([np.zeros_like(directions), directions], axis=-1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy()
    geometry = hit["geometry_ids"].numpy()
    labels = np.full((H, W), -1, dtype=int)
    for g, index in ids.items():
        labels[(geometry == g) & np.isfinite(t)] = index
    return labels, np.where(np.isfinite(t), t, 0.0)  # directions have z = 1: t is the depth


def object_mask(models, frame: bop.BopFrame, obj: bop.BopObject, rendered, dilate: int) -> tuple[np.ndarray, str]:
    """The object's visible pixels, dilated: BOP's mask_visib, else rendered. Returns (mask, source)."""
    import cv2

    mask = bop.load_mask_visib(frame, obj.gt_index)
    source = "mask_visib"
    if mask is None:
        labels, depth_r = rendered
        measured = np.nan_to_num(frame.depth_m)
        mask = (labels == obj.gt_index) & ((measured <= 0) | (measured > depth_r - MASK_TOLERANCE_M))
        source = "rendered"
    if dilate > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate + 1, 2 * dilate + 1))
        mask = cv2.dilate(mask.astype(np.uint8), kernel) > 0
    return mask, source


def without(depth_m: np.ndarray, mask: np.ndarray) -> np.ndarray:
    depth = depth_m.copy()
    depth[mask] = 0.0
    return depth


def perturbed(X_CP: np.ndarray, offset_m: float, angle_deg: float, seed: int) -> np.ndarray:
    """X_CP (4, 4) moved by offset_m along a random direction and turned by angle_deg about a random
    axis (seeded): the nominal pose of a trial, near the truth but not it."""
    rng = np.random.default_rng(seed)
    axis, direction = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    X = X_CP.copy()
    X[:3, :3] = Rotation.from_rotvec(math.radians(angle_deg) * axis).as_matrix() @ X_CP[:3, :3]
    X[:3, 3] += offset_m * direction
    return X


def matched(model, p_CQ: np.ndarray, X_nominal: np.ndarray | None, config: MatcherConfig, backend):
    """Ours: `match_near` with a nominal, else the whole image. The peers: the crop of the nominal
    search (`nominal.near_roi`) given to the peer's own search, else the whole image."""
    if X_nominal is None:
        return match_surface(model, p_CQ, None, None, config, None, backend)
    if config.backend == "ppf":
        return match_near(model, p_CQ, X_nominal, config=config, backend=backend)
    roi = near_roi(model, nominal_of(model, X_nominal, config))
    return match_surface(model, p_CQ, None, None, config, roi, backend)


def wrong_trials(model, truth, obj, p_CQ, nominal, config, scene_id, im_id, seed) -> list[Trial]:
    """The "wrong" trials of one object (module docstring): the found decision at refined wrong poses."""
    from bestview_drake.perception.found import decide, found_evidence
    from bestview_drake.perception.refine import icp_target, refine_pose

    rng = np.random.default_rng([seed, 23, scene_id, im_id, obj.gt_index])
    scene = prepare_scene(p_CQ, None, np.zeros(3), model.diameter_m, config, near_roi(model, nominal_of(model, nominal, config)))
    target = icp_target(model)
    trials = []
    for k in range(3):
        start = time.perf_counter()
        X = obj.X_CP.copy()
        direction, axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        if k == 0:
            X[:3, 3] += rng.uniform(0.2, 0.35) * model.diameter_m * direction
        else:
            angle = rng.uniform(20, 60) if k == 1 else rng.uniform(90, 180)
            c = obj.X_CP[:3, :3] @ model.p_PO + obj.X_CP[:3, 3]
            X[:3, :3] = Rotation.from_rotvec(math.radians(angle) * axis).as_matrix() @ obj.X_CP[:3, :3]
            X[:3, 3] = c - X[:3, :3] @ model.p_PO
        X = refine_pose(refine_pose(X, model, scene, config, target, fine=False), model, scene, config, target, fine=True)
        error = metrics.add_or_adi(X, obj.X_CP, truth.mesh.vertices, truth.symmetric)
        if error < 0.1 * truth.diameter_m:
            continue
        s = score_pose(X, model, scene, config)
        evidence = found_evidence(X, model, scene, config, s.score)
        trials.append(Trial(scene_id, im_id, obj.obj_id, obj.visib_fract, "ppf", "wrong", obj.obj_id,
                            decide(evidence, config), False, 1000 * error, s.score, s.score_visible,
                            time.perf_counter() - start, X))
    return trials


def run(args: argparse.Namespace) -> tuple[list[Trial], dict]:
    frames = bop.list_frames(args.bop_dir, args.split)[: args.max_frames or None]
    loads = [os.getloadavg()[0]]
    trials: list[Trial] = []
    info: dict = {"frames": frames, "mask_source": set(), "mask_px": {}, "truth_score": {}}
    bop_models: dict[int, bop.BopModel] = {}
    for scene_id, im_id in frames:
        frame = bop.load_frame(args.bop_dir, scene_id, im_id, args.split)
        for obj in frame.objects:
            if obj.obj_id not in bop_models:
                bop_models[obj.obj_id] = bop.load_model(args.bop_dir, obj.obj_id)
        rendered = render_labels(bop_models, frame)
        masks = {}
        for obj in frame.objects:
            masks[obj.gt_index], source = object_mask(bop_models, frame, obj, rendered, args.mask_dilate)
            info["mask_source"].add(source)
            info["mask_px"][(scene_id, im_id, obj.gt_index)] = int(masks[obj.gt_index].sum())
        p_CQ = backproject(frame.depth_m, frame.K)
        objects = [o for o in frame.objects if not args.objects or o.obj_id in args.objects]
        for backend_name in args.backends:
            config = dataclasses.replace(MatcherConfig(), backend=backend_name)
            models, backends = {}, {}

            def prepared(obj_id):
                if obj_id not in models:
                    models[obj_id] = load_model(bop_models[obj_id].mesh, config)
                    backends[obj_id] = make_backend(models[obj_id], config)
                return models[obj_id], backends[obj_id]

            for obj in objects:
                model, backend = prepared(obj.obj_id)
                truth = bop_models[obj.obj_id]
                nominal = perturbed(obj.X_CP, args.nominal_offset_mm / 1000, args.nominal_offset_deg,
                                    args.seed + 1000 * scene_id + 100 * im_id + obj.gt_index)
                if (scene_id, im_id, obj.obj_id) not in info["truth_score"]:  # the score of the true pose
                    true = score_pose(obj.X_CP, model, prepare_scene(p_CQ, None, np.zeros(3), model.diameter_m, config,
                                                                     nominal_roi(model, obj.X_CP, config)), config)
                    info["truth_score"][(scene_id, im_id, obj.obj_id)] = (true.score, true.score_visible)
                modes = [("prior", p_CQ, nominal, obj.obj_id)]
                if backend_name != "opencv" or args.opencv_whole:
                    modes.append(("whole", p_CQ, None, obj.obj_id))
                modes.append(("removed", backproject(without(frame.depth_m, masks[obj.gt_index]), frame.K),
                              nominal, obj.obj_id))
                n = len(frame.objects)
                others = [frame.objects[(obj.gt_index + k) % n] for k in range(1, n)]
                others = [o for o in others if o.obj_id != obj.obj_id]
                if others:
                    other = others[0]  # the next object in the frame's order, cyclic
                    # B's nominal: A's nominal rotation, B's centre where A's nominal centre is.
                    m_other, _ = prepared(other.obj_id)
                    X_other = nominal.copy()
                    X_other[:3, 3] += nominal[:3, :3] @ (model.p_PO - m_other.p_PO)
                    modes.append(("other", backproject(without(frame.depth_m, masks[other.gt_index]), frame.K),
                                  X_other, other.obj_id))
                if backend_name == "ppf":
                    trials += wrong_trials(model, truth, obj, p_CQ, nominal, config, scene_id, im_id, args.seed)
                for mode, cloud, X_nominal, model_id in modes:
                    m, b = prepared(model_id)
                    match = matched(m, cloud, X_nominal, config, b)
                    error = metrics.add_or_adi(match.X_CP, obj.X_CP, truth.mesh.vertices, truth.symmetric)
                    correct = mode in ("prior", "whole") and match.found and error < 0.1 * truth.diameter_m
                    trials.append(Trial(scene_id, im_id, obj.obj_id, obj.visib_fract, backend_name, mode, model_id,
                                        match.found, bool(correct), 1000 * error, match.score, match.score_visible,
                                        match.time_s, match.X_CP))
                    _log.info("%s %s obj %d (model %d): found %s, correct %s, error %.1f mm, score %.3f, %.1f s",
                              backend_name, mode, obj.obj_id, model_id, match.found, correct, 1000 * error,
                              match.score, match.time_s)
                loads.append(os.getloadavg()[0])
    loads.append(os.getloadavg()[0])
    info.update(loads=loads, models=bop_models)
    return trials, info


def write_csvs(trials: list[Trial], folder: Path, dataset: str, split: str) -> list[Path]:
    """One BOP19 CSV per backend and positive mode (prior, whole)."""
    paths = []
    for backend in sorted({t.backend for t in trials}):
        for mode in ("prior", "whole"):
            rows = [t for t in trials if t.backend == backend and t.mode == mode and t.found]
            if not any(t.backend == backend and t.mode == mode for t in trials):
                continue
            path = folder / f"{backend}-{mode}_{dataset}-{split}.csv"
            bop.save_results_csv(path, [bop.BopResult(t.scene_id, t.im_id, t.obj_id, t.score, t.X_CP, t.time_s)
                                        for t in rows])
            paths.append(path)
    return paths


def report(trials: list[Trial], info: dict, args: argparse.Namespace, command: str, csvs: list[Path]) -> str:
    loads = info["loads"]
    min_score = args.min_score
    lines = [
        "# Surface matching on real depth frames (BOP)",
        "",
        f"Command: `{command}`",
        "",
        f"Code: commit {_commit()}. "
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}. The machine is "
        f"shared with other jobs (another session's work ran beside this one): load average (1 min) "
        f"{min(loads):.2f}-{max(loads):.2f}, median {statistics.median(loads):.2f}, sampled before, after every "
        "object and at the end; the times are inflated accordingly.",
        "",
        f"Data: `{args.bop_dir}` split `{args.split}`, frames (scene/image) "
        + ", ".join(f"{s}/{i}" for s, i in info["frames"])
        + ". Default MatcherConfig, only the backend changes. Correct: ADD (ADI for the objects with symmetries in "
        "models_info.json, marked *) < 0.1 d over the mesh vertices. Accepted: score >= "
        f"{min_score} (the online inspection's `min_score`). prior: the nominal search from the truth moved by "
        f"{args.nominal_offset_mm:g} mm and turned by {args.nominal_offset_deg:g} deg (seeded, seed {args.seed}): ours "
        "`match_near`, the peers their own search in the same crop; whole: the whole image"
        + ("" if args.opencv_whole else " (OpenCV's PPF left out of whole: minutes per object; `--opencv-whole` adds it)")
        + ". Negative trials (the prior's search): removed = the object's pixels removed "
        f"(masks: {', '.join(sorted(info['mask_source']))}, dilated {args.mask_dilate} px); other = object A's "
        "nominal region searched with the next object B's model, B's pixels removed. Time: the match's wall time (scene "
        "preparation included, model training not).",
        "",
    ]
    backends = [b for b in BACKENDS if any(t.backend == b for t in trials)]
    models = info["models"]

    def name(obj_id):
        return f"{obj_id}*" if models[obj_id].symmetric else str(obj_id)

    lines += ["## Totals", "", "Correct: found (the calibrated decision) and within 0.1 d. Wrong but found: a pose found "
              "that is not within 0.1 d.", "",
              "| backend | mode | objects | correct (recall) | correct and accepted | wrong but found | wrong but accepted "
              "| median score of the correct | median time s | max time s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for b in backends:
        for mode in ("prior", "whole"):
            rows = [t for t in trials if t.backend == b and t.mode == mode]
            if not rows:
                lines.append(f"| {b} | {mode} | skipped | | | | | | | |")
                continue
            good = [t for t in rows if t.correct]
            lines.append(
                f"| {b} | {mode} | {len(rows)} | {len(good)} ({100 * len(good) / len(rows):.0f} %) "
                f"| {sum(t.score >= min_score for t in good)} | {sum(t.found for t in rows if not t.correct)} "
                f"| {sum(t.score >= min_score for t in rows if not t.correct)} "
                f"| {statistics.median([t.score for t in good]) if good else float('nan'):.3f} "
                f"| {statistics.median([t.time_s for t in rows]):.2f} | {max(t.time_s for t in rows):.2f} |")
    lines += ["", "## Negative trials", "", "| backend | trial | trials | found (the calibrated decision) | accepted (score >= "
              f"{min_score}) | max score | median time s |", "|---|---|---|---|---|---|---|"]
    for b in backends:
        for mode in ("removed", "other", "wrong"):
            rows = [t for t in trials if t.backend == b and t.mode == mode]
            if rows:
                accepted = sum(t.score >= min_score for t in rows)
                found = sum(t.found for t in rows)
                lines.append(f"| {b} | {mode} | {len(rows)} | {found} ({100 * found / len(rows):.0f} %) "
                             f"| {accepted} ({100 * accepted / len(rows):.0f} %) "
                             f"| {max(t.score for t in rows):.3f} | {statistics.median([t.time_s for t in rows]):.2f} |")
    lines += ["", "## Per object", "",
              "Error: ADD or ADI (*) of the returned pose, mm; correct below 0.1 d. Score: the matcher's score "
              "(its visible-fraction variant `score_visible` in brackets). True pose: the score of the ground-truth "
              "pose itself in the scan cropped to 0.75 d around it (same settings; a correct match, fitted to the data by "
              "ICP, may score "
              "higher). Scores of the "
              "negative trials in the last columns (other: the model asked for in brackets).", "",
              "| frame | object | visible | 0.1 d mm | true pose: score (visible) | backend | prior: correct, error mm, score "
              "(visible), s | whole: correct, error mm, score (visible), s | removed: score | other: score (model) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    keys = sorted({(t.scene_id, t.im_id, t.obj_id) for t in trials})
    for scene_id, im_id, obj_id in keys:
        for b in backends:
            by_mode = {t.mode: t for t in trials if (t.scene_id, t.im_id, t.obj_id, t.backend) == (scene_id, im_id, obj_id, b)}
            if not by_mode:
                continue
            any_t = next(iter(by_mode.values()))

            def cell(mode):
                t = by_mode.get(mode)
                if t is None:
                    return "skipped"
                mark = "yes" if t.correct else ("no" if t.found else "none")
                return f"{mark}, {t.error_mm:.1f}, {t.score:.3f} ({t.score_visible:.3f}), {t.time_s:.2f}"

            removed = by_mode.get("removed")
            other = by_mode.get("other")
            true, true_visible = info["truth_score"][(scene_id, im_id, obj_id)]
            lines.append(
                f"| {scene_id}/{im_id} | {name(obj_id)} | {any_t.visib_fract:.2f} | {100 * models[obj_id].diameter_m:.1f} "
                f"| {true:.3f} ({true_visible:.3f}) | {b} | {cell('prior')} | {cell('whole')} "
                f"| {removed.score:.3f} | " + (f"{other.score:.3f} ({other.model_id}) |" if other else "|"))
    lines += ["", "BOP19 results (the poses of the positive trials, one file per backend and mode): "
              + ", ".join(f"`{p}`" for p in csvs), ""]
    return "\n".join(lines)


def _commit() -> str:
    try:
        root = Path(__file__).resolve().parents[2]  # the repository: paths below are relative to it
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=root).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "bestview_drake"], capture_output=True,
                               text=True, cwd=root).stdout.strip()
        return head + (" (with uncommitted changes in bestview_drake/)" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("bop_dir", type=Path, help="a BOP dataset folder (camera.json, models/, SPLIT/)")
    parser.add_argument("--out", type=Path, required=True, help="the Markdown table to write")
    parser.add_argument("--split", default="test", help="the split folder (default test)")
    parser.add_argument("--backends", nargs="+", choices=BACKENDS, default=list(BACKENDS))
    parser.add_argument("--opencv-whole", action="store_true",
                        help="also match the whole image with OpenCV's PPF (minutes per object)")
    parser.add_argument("--objects", type=int, nargs="*", default=[], help="only these object ids")
    parser.add_argument("--max-frames", type=int, default=0, help="only the first N frames (0 = all)")
    parser.add_argument("--min-score", type=float, default=0.2, help="acceptance threshold (online min_score)")
    parser.add_argument("--mask-dilate", type=int, default=3, help="pixels the removed masks are dilated by")
    parser.add_argument("--csv-dir", type=Path, default=None, help="BOP19 CSVs (default: OUT's folder/bop19)")
    parser.add_argument("--nominal-offset-mm", type=float, default=5.0,
                        help="the nominal pose: the truth moved this far in a random direction (default 5)")
    parser.add_argument("--nominal-offset-deg", type=float, default=5.0,
                        help="... and turned this far about a random axis (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the nominal poses' offsets")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    command = ".venv/bin/python " + " ".join(shlex.quote(a) for a in [os.path.relpath(__file__)] + (argv or sys.argv[1:]))
    start = time.perf_counter()
    trials, info = run(args)
    csv_dir = args.csv_dir or args.out.parent / "bop19"
    csvs = write_csvs(trials, csv_dir, args.bop_dir.resolve().name, args.split)
    text = report(trials, info, args, command, csvs)
    text += f"\nRun time: {(time.perf_counter() - start) / 60:.1f} min.\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
