"""The evidence of the "found" decision on simulated and real positives and negatives (issue 23).

    .venv/bin/python bench/found/calibrate.py --bop ../shared/realdata/lmo --seeds 2 --workers 2 \
        --out bench/found/results.md
    .venv/bin/python bench/found/calibrate.py --from-csv bench/found/evidence.csv --out bench/found/results.md

For every pose below, `perception.found.found_evidence` (support of what the view can see, free
space, silhouette on depth edges, the score) and `found.decide` with the thresholds of the
default `MatcherConfig`; one CSV row each (`--out`'s folder, evidence.csv), and the table of the
rates per source and kind.

Simulated (the twin of each scene of bench/inspection's SCENES, error levels none and realistic,
seeds 1..--seeds, the scene's first two reachable views, measured as the inspection does:
`perception.measure.Measurer`, fixture-referenced):
- present: the nominal search's match with the part at its nominal pose (a positive when its
  ADD is under 0.1 d, else a wrong pose the matcher returned: a negative);
- absent: the nominal search's and the free search's best pose with the part not in the cell;
- wrong: the true pose moved by 0.2-0.35 d along a random direction, or turned by 20-60 deg about
  a random axis through the centre, or by 90-180 deg (seeded), then refined as the matcher
  refines a hypothesis (the coarse and fine ICP stages) in the same crop: what a local minimum
  gives. A refined pose within 0.1 d of the truth is a positive ("converged"); within 0.1 d of a
  twin of the part (X_WP S, S a near-symmetry) it is a "twin" (the margin's job, not found's).
Real (the BOP frames of --bop, every annotated object, seeds 0..--seeds-1 of the nominal's
offset, 5 mm / 5 deg as bench/realdata/run.py):
- present: the nominal search from the perturbed truth;
- removed: the object's pixels removed, the same search;
- other: the next object's model searched at the object's nominal (its pixels removed);
- wrong: as simulated, in the nominal search's crop.
"""

from __future__ import annotations

import argparse
import functools
import csv
import dataclasses
import logging
import math
import os
import shlex
import statistics
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench" / "inspection"))
sys.path.insert(0, str(ROOT / "bench" / "realdata"))

_log = logging.getLogger("bench.found")

LEVELS = ("none", "realistic")
#: The evidence's counts, stored so that a decision can be evaluated again from the CSV.
COUNTS = ("visible", "supported", "through", "silhouette_supported", "silhouette_contradicted", "score", "unhidden")
FIELDS = ("source", "scene", "level", "seed", "view", "kind", "positive", "error_rel") + COUNTS


def wrong_poses(X_true: np.ndarray, model, rng: np.random.Generator, count: int = 3) -> list[np.ndarray]:
    """count wrong starts (4, 4) from X_true: a shift of 0.2-0.35 d, a turn of 20-60 deg, a turn of
    90-180 deg (about random axes through the part's centre), in turn."""
    p_PO = model.p_PO
    out = []
    for k in range(count):
        X = X_true.copy()
        direction, axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        if k % 3 == 0:
            X[:3, 3] += rng.uniform(0.2, 0.35) * model.diameter_m * direction
        else:
            angle = rng.uniform(20, 60) if k % 3 == 1 else rng.uniform(90, 180)
            R = Rotation.from_rotvec(math.radians(angle) * axis).as_matrix()
            c = X_true[:3, :3] @ p_PO + X_true[:3, 3]
            X[:3, :3] = R @ X_true[:3, :3]
            X[:3, 3] = c - X[:3, :3] @ p_PO
        out.append(X)
    return out


def refined(X: np.ndarray, model, scene, config) -> np.ndarray:
    """X refined as the matcher refines a hypothesis (coarse, then fine ICP)."""
    from bestview_drake.perception.refine import icp_target, refine_pose

    target = icp_target(model)
    X = refine_pose(X, model, scene, config, target, fine=False)
    return refine_pose(X, model, scene, config, target, fine=True)


def evidence_row(X, model, cloud, config, **fields) -> dict:
    from bestview_drake.perception.found import found_evidence
    from bestview_drake.perception.score import score_pose

    score = score_pose(X, model, cloud, config, visibility=False).score
    return dict(fields, **dataclasses.asdict(found_evidence(X, model, cloud, config, score)))


def match_row(match, config, **fields) -> dict | None:
    """The row of a match's chosen pose (None when it had no hypothesis)."""
    if match.evidence is None:
        return None
    return dict(fields, **dataclasses.asdict(match.evidence))


def label(X, X_true, model, symmetric: bool = False) -> tuple[str, float]:
    """"converged" within 0.1 d of the truth, "twin" within it of a near-symmetry's pose, else "wrong"."""
    from bestview_drake.perception import metrics

    error = metrics.add_or_adi(X, X_true, model.p_PM, symmetric) / model.diameter_m
    if error < 0.1:
        return "converged", error
    if any(metrics.add(X, X_true @ np.asarray(S), model.p_PM) / model.diameter_m < 0.1 for S in model.symmetries):
        return "twin", error
    return "wrong", error


def sim_task(task: tuple[str, str, int], kinds: tuple[str, ...] = ("present", "absent")) -> list[dict]:
    """One scene, level and seed: the part present (two views), then absent; with "mounted", the
    part mounted 2-5 mm / 1-3 deg off its nominal pose (bench/inspection's wrong mountings: the
    nominal search's match of such a part is a positive the inspection must find, to measure it)."""
    import bench_inspection as B
    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform

    from bestview_drake.perception.measure import Measurer
    from bestview_drake.perception import metrics
    from bestview_drake.perception.nominal import near_roi, nominal_of
    from bestview_drake.perception.scene import prepare_scene
    from bestview_drake.scenario import pose
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell
    from bestview_drake.twin.truth import ErrorsConfig, TruthConfig

    name, level, seed = task
    logging.getLogger("bestview_drake").setLevel(logging.ERROR)
    scene = B._Scene(name)
    scenario, model, config = scene.scenario, scene.model, scene.scenario.matching
    measurer = Measurer(scenario, model, scene.config.fixture, scene.config.use_roi)
    X_WPn = pose(scenario.part.X_WP).GetAsMatrix4()
    views = [v for v in scene.views if scene.checker.check(v.X_WS).reachable][:2]
    rows = []
    rng = np.random.default_rng([seed, 23, B.LEVELS.index(level), list(B.SCENES).index(name)])
    for present in [k for k in (True, False, "mounted") if {True: "present", False: "absent"}.get(k, k) in kinds]:
        X_WPt = X_WPn @ B.wrong_offset(rng).GetAsMatrix4() if present == "mounted" else X_WPn
        truth = TruthConfig(errors=ErrorsConfig(level=level), seed=seed, part_present=bool(present),
                            part_X_WP=Transform(RigidTransform(X_WPt)))
        cell = SimCell(real_cell(scenario, truth), scene.config.motion.resolution_rad, scene.config.motion.speed_rad_s)
        for k, view in enumerate(views):
            cell.place(scene.checker.check(view.X_WS).q)
            capture = cell.camera.capture()
            m = measurer.measure(capture.p_WQ, capture.X_WS.GetAsMatrix4())
            common = dict(source="sim", scene=name, level=level, seed=seed, view=k)
            if not present:
                for kind, match in (("absent", m.match), ("absent-free", m.free_match)):
                    row = match_row(match, config, kind=kind, positive=False, error_rel=math.nan, **common)
                    if row:
                        rows.append(row)
                continue
            X_true = X_WPt  # where the part is in the assembly (the corrected cloud's frame)
            kind, error = label(m.match.X_CP, X_true, model)
            if present == "mounted":
                row = match_row(m.match, config, kind="mounted", positive=kind == "converged", error_rel=error, **common)
                if row:
                    rows.append(row)
                continue
            row = match_row(m.match, config, kind="present" if kind != "twin" else "present-twin",
                            positive=kind == "converged", error_rel=error, **common)
            if row:
                rows.append(row)
            crop = prepare_scene(m.p_WQ, None, m.p_WV, model.diameter_m, config,
                                 near_roi(model, nominal_of(model, X_WPn, config)))
            for X0 in wrong_poses(X_true, model, rng):
                X = refined(X0, model, crop, config)
                kind, err = label(X, X_true, model)
                rows.append(evidence_row(X, model, crop, config, kind=kind, positive=kind == "converged",
                                         error_rel=err, **common))
    return rows


def real_rows(bop_dir: Path, seeds: int) -> list[dict]:
    import run as R

    from bestview_drake.geometry.pinhole import backproject as depth_to_points
    from bestview_drake.io import bop
    from bestview_drake.perception import metrics
    from bestview_drake.perception.backends import make_backend
    from bestview_drake.perception.matcher import match_near
    from bestview_drake.perception.model import load_model
    from bestview_drake.perception.nominal import near_roi, nominal_of
    from bestview_drake.perception.scene import prepare_scene
    from bestview_drake.scenario.matching import MatcherConfig

    config = MatcherConfig()
    rows = []
    for scene_id, im_id in bop.list_frames(bop_dir, "test"):
        frame = bop.load_frame(bop_dir, scene_id, im_id, "test")
        truths = {o.obj_id: bop.load_model(bop_dir, o.obj_id) for o in frame.objects}
        rendered = R.render_labels(truths, frame)
        masks = {o.gt_index: R.object_mask(truths, frame, o, rendered, 3)[0] for o in frame.objects}
        p_CQ = depth_to_points(frame.depth_m, frame.K)
        models = {i: load_model(truths[i].mesh, config) for i in truths}
        backends = {i: make_backend(models[i], config) for i in truths}
        n = len(frame.objects)
        for o in frame.objects:
            model, truth = models[o.obj_id], truths[o.obj_id]
            other = [frame.objects[(o.gt_index + k) % n] for k in range(1, n)]
            other = next(x for x in other if x.obj_id != o.obj_id)
            for seed in range(seeds):
                rng = np.random.default_rng([seed, 23, scene_id, im_id, o.gt_index])
                nominal = R.perturbed(o.X_CP, 0.005, 5.0, seed + 1000 * scene_id + 100 * im_id + o.gt_index)
                X_other = nominal.copy()
                X_other[:3, 3] += nominal[:3, :3] @ (model.p_PO - models[other.obj_id].p_PO)
                common = dict(source="real", scene=f"{scene_id}/{im_id}/{o.obj_id}", level="kinect", seed=seed, view=0)
                trials = [("present", p_CQ, nominal, o.obj_id),
                          ("removed", depth_to_points(R.without(frame.depth_m, masks[o.gt_index]), frame.K), nominal,
                           o.obj_id),
                          ("other", depth_to_points(R.without(frame.depth_m, masks[other.gt_index]), frame.K), X_other,
                           other.obj_id)]
                for kind, cloud, X_nominal, model_id in trials:
                    match = match_near(models[model_id], cloud, X_nominal, config=config, backend=backends[model_id])
                    error = metrics.add_or_adi(match.X_CP, o.X_CP, truth.mesh.vertices, truth.symmetric) / truth.diameter_m
                    positive = kind == "present" and bool(error < 0.1)
                    row = match_row(match, config, kind=kind, positive=positive, error_rel=error, **common)
                    if row:
                        rows.append(row)
                crop = prepare_scene(p_CQ, None, np.zeros(3), model.diameter_m, config,
                                     near_roi(model, nominal_of(model, nominal, config)))
                for X0 in wrong_poses(o.X_CP, model, rng):
                    X = refined(X0, model, crop, config)
                    kind, err = label(X, o.X_CP, model, truth.symmetric)
                    rows.append(evidence_row(X, model, crop, config, kind=kind, positive=kind == "converged",
                                             error_rel=err, **common))
                _log.info("real %s seed %d done", common["scene"], seed)
    return rows


def evidence_of(row: dict):
    from bestview_drake.perception.found import FoundEvidence

    return FoundEvidence(**{k: (float(row[k]) if k == "score" else int(float(row[k]))) for k in COUNTS})


def negatives(rows: list[dict]) -> list[dict]:
    """The negatives: not positive, and not a twin (the margin's job, not found's)."""
    return [r for r in rows if not r["positive"] and "twin" not in r["kind"]]


def rates(rows: list[dict], config) -> str:
    from bestview_drake.perception.found import decide

    lines = ["| source | kind | poses | positives | positives found | negatives | negatives found | "
             "support: positives' min / negatives' max | seen through: positives' max | silhouette: positives' min |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    groups = defaultdict(list)
    for r in rows:
        groups[(r["source"], r["kind"])].append(r)
    for (source, kind), group in sorted(groups.items()):
        pos = [r for r in group if r["positive"]]
        neg = negatives(group)

        def extreme(f, rs, what):
            return f"{f(getattr(evidence_of(r), what) for r in rs):.2f}" if rs else "-"

        found = lambda rs: sum(decide(evidence_of(r), config) for r in rs)  # noqa: E731
        lines.append(f"| {source} | {kind} | {len(group)} | {len(pos)} | {found(pos)} | {len(neg)} | {found(neg)} "
                     f"| {extreme(min, pos, 'support')} / {extreme(max, neg, 'support')} "
                     f"| {extreme(max, pos, 'free_space')} | {extreme(min, pos, 'silhouette')} |")
    return "\n".join(lines)


#: The thresholds' grid (`choose`).
GRID = dict(found_min_unoccluded=np.arange(0.0, 0.51, 0.05), found_min_support=np.arange(0.3, 0.91, 0.05),
            found_max_through=np.arange(0.04, 0.41, 0.02), found_min_silhouette=np.arange(0.0, 0.51, 0.05))


def choose(rows: list[dict], base) -> tuple[dict, int, int]:
    """The thresholds of GRID that find no negative and miss the fewest positives of `rows`, the
    middle of that set on each axis (the median of the tied grid points, a margin on both sides);
    returns (thresholds, positives missed, negatives found)."""
    import itertools

    pos = np.array([[getattr(evidence_of(r), k) for k in ("unoccluded", "support", "free_space", "silhouette")]
                    for r in rows if r["positive"]])
    neg_rows = negatives(rows)
    neg = np.array([[getattr(evidence_of(r), k) for k in ("unoccluded", "support", "free_space", "silhouette")]
                    for r in neg_rows])
    # The minimum of evidence (score, samples) is fixed: only the four shares are chosen.
    from bestview_drake.perception.found import decide

    loose = dataclasses.replace(base, found_min_unoccluded=0.0, found_min_support=0.0, found_max_through=1.0,
                                found_min_silhouette=0.0)
    base_pos = np.array([decide(evidence_of(r), loose) for r in rows if r["positive"]], dtype=bool)
    base_neg = np.array([decide(evidence_of(r), loose) for r in neg_rows], dtype=bool)
    best, points = None, []
    for u, sup, fs, sil in itertools.product(*GRID.values()):
        def ok(x):
            return (x[:, 0] >= u) & (x[:, 1] >= sup) & (x[:, 2] <= fs) & (x[:, 3] >= sil)

        missed = int((base_pos & ~ok(pos)).sum()) + int((~base_pos).sum())
        false = int((base_neg & ok(neg)).sum()) if len(neg) else 0
        key = (false, missed)
        if best is None or key < best:
            best, points = key, []
        if key == best:
            points.append((u, sup, fs, sil))
    middle = np.median(np.array(points), axis=0)
    snapped = [float(v[np.argmin(np.abs(v - m))]) for v, m in zip(GRID.values(), middle)]
    return dict(zip(GRID, snapped)), best[1], best[0]


def report(rows: list[dict], command: str, minutes: float) -> str:
    from bestview_drake.scenario.matching import MatcherConfig

    c = MatcherConfig()
    lines = ["# The found decision on simulated and real positives and negatives", "",
             f"Command: `{command}`", "", __doc__.split("\n\n", 2)[2].strip(), "",
             f"Thresholds (the MatcherConfig defaults): score >= {c.min_found_score}, supported samples >= "
             f"{c.found_min_samples}, unoccluded >= {c.found_min_unoccluded:g}, support >= {c.found_min_support:g}, "
             f"seen through <= {c.found_max_through:g}, silhouette >= {c.found_min_silhouette:g} (an edge: a depth step "
             f"of {c.found_edge_rel:g} d, at least the inlier tolerance; within the tolerance: a continuous surface). Negatives exclude the twins (a refined "
             "pose within 0.1 d of a near-symmetry's: the margin's job).", "", rates(rows, c), "",
             "## How the thresholds were chosen", "",
             "`choose`: over a grid of the four shares (unoccluded, support, seen through, silhouette), the thresholds "
             "that find no negative and miss the fewest positives, and of those the middle (the median of the tied grid "
             "points on each axis). Chosen on each source alone and checked on the other, then on both (the defaults "
             "above are the pooled choice):", "",
             "| chosen on | unoccluded | support | seen through | silhouette | missed / found there | "
             "checked on | positives found | negatives found |", "|---|---|---|---|---|---|---|---|---|"]
    from bestview_drake.perception.found import decide

    for fit_on, check_on in (("sim", "real"), ("real", "sim"), ("both", "both")):
        fit = [r for r in rows if fit_on == "both" or r["source"] == fit_on]
        check = [r for r in rows if check_on == "both" or r["source"] == check_on]
        chosen, missed, false = choose(fit, c)
        cc = dataclasses.replace(c, **chosen)
        pos = [r for r in check if r["positive"]]
        neg = negatives(check)
        lines.append(f"| {fit_on} | {chosen['found_min_unoccluded']:.2f} | {chosen['found_min_support']:.2f} | "
                     f"{chosen['found_max_through']:.2f} | {chosen['found_min_silhouette']:.2f} | {missed} / {false} | "
                     f"{check_on} | {sum(decide(evidence_of(r), cc) for r in pos)}/{len(pos)} | "
                     f"{sum(decide(evidence_of(r), cc) for r in neg)}/{len(neg)} |")
    lines += ["", f"Run time: {minutes:.1f} min.", ""]
    return "\n".join(lines)


def read_csv(path: Path) -> list[dict]:
    rows = []
    with open(path) as f:
        for r in csv.DictReader(f):
            r["positive"] = r["positive"] == "True"
            rows.append(r)
    return rows


def main(argv: list[str] | None = None) -> int:
    import bench_inspection as B

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bop", type=Path, default=None, help="a BOP folder (real positives and negatives)")
    parser.add_argument("--scenes", nargs="*", default=list(B.SCENES))
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--from-csv", type=Path, default=None, help="report an earlier run's evidence.csv again")
    parser.add_argument("--kinds", nargs="*", default=["present", "absent", "mounted"],
                        help="the simulated trials (present: with the wrong-pose refinements; absent; mounted)")
    parser.add_argument("--append", action="store_true", help="add the rows to --out's evidence.csv (no real frames)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("bestview_drake").setLevel(logging.WARNING)
    command = ".venv/bin/python " + " ".join(shlex.quote(a) for a in [os.path.relpath(__file__)] + (argv or sys.argv[1:]))
    start = time.perf_counter()
    if args.from_csv:
        rows = read_csv(args.from_csv)
    else:
        tasks = [(s, level, seed) for s in args.scenes for level in LEVELS for seed in range(1, args.seeds + 1)]
        rows = []
        with ProcessPoolExecutor(args.workers) as pool:
            future = pool.submit(real_rows, args.bop, args.seeds) if args.bop else None
            for task, result in zip(tasks, pool.map(functools.partial(sim_task, kinds=tuple(args.kinds)), tasks)):
                _log.info("sim %s done", task)
                rows += result
            if future is not None:
                rows += future.result()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        if args.append:
            rows = read_csv(args.out.parent / "evidence.csv") + rows
        with open(args.out.parent / "evidence.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, FIELDS)
            writer.writeheader()
            for r in rows:
                writer.writerow({k: (f"{v:.5f}" if isinstance(v, float) else v) for k, v in r.items() if k in FIELDS})
        rows = read_csv(args.out.parent / "evidence.csv")
    text = report(rows, command, (time.perf_counter() - start) / 60)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
