"""Benchmark of the online inspection: random mountings of the demo part, judged against the truth.

    /tmp/venv/bin/python bench/inspection/bench_inspection.py --trials 50 --out bench/inspection/results.md

Each trial builds the digital twin of the demo cell with the unknown box of scenes/demo_truth.yaml
(across the straight path from home to the best view) and the part either correctly mounted (even
trials) or off its nominal pose by a translation of 2 to 10 mm in a random direction and a rotation
of 1 to 5 deg about a random axis (odd trials; uniform magnitudes, seeded per trial), with its own
sensor-noise seed. It then runs the whole inspection with the scenario's default settings: the
OctoMap along the default scan trajectory, OMPL RRT-Connect to the views of a hand-made plan (the
five views around phi 55, theta -116 deg of tests/test_online_inspection.py), the scan, the match
and the verdict. Reports the detection rate of the wrong mountings (verdict "fail"), the
false-alarm rate (a correct mounting failed), the undetermined verdicts, the planning time of every
planning query (median, worst), the executed configurations in collision with the true cell, and
the error of the estimated deviation against the true one. Writes a Markdown table with the command
that made it and one row per trial.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.config import load_scenario, pose
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.online.manual_plan import write_manual_plan
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import load_plan
from bestview_drake.online.sequence import inspect, part_model
from bestview_drake.online.truth import load_truth, twin_scenario
from bestview_drake.online.twin import SimCell
from bestview_drake.online.verdict import FAIL, PASS, UNDETERMINED, pose_matrix
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.metrics import rotation_error_deg
from bestview_drake.planning.reachability import reachability_checker

_log = logging.getLogger("bench.inspection")

PLAN_VIEWS = [(55, -116, 0.30), (55, -96, 0.29), (45, -116, 0.28), (45, -96, 0.27), (65, -116, 0.26)]


def random_offset(rng: np.random.Generator) -> RigidTransform:
    """X_PnPt: 2-10 mm along a random direction, 1-5 deg about a random axis (uniform magnitudes)."""
    direction, axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    distance, angle = rng.uniform(0.002, 0.010), np.radians(rng.uniform(1.0, 5.0))
    return RigidTransform(RotationMatrix(AngleAxis(angle, axis)), distance * direction)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=SCENES_DIR / "demo.yaml")
    parser.add_argument("--truth", type=Path, default=SCENES_DIR / "demo_truth.yaml", help="its obstacles are used")
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    for name in ("bestview_drake.online.mapping", "bestview_drake.online.sequence"):
        logging.getLogger(name).setLevel(logging.WARNING)

    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    obstacles = load_truth(args.truth).obstacles
    config = scenario.inspection
    checker = reachability_checker(scenario)
    with tempfile.TemporaryDirectory(prefix="bench_inspection_plan_") as plan_dir:
        write_manual_plan(scenario, PLAN_VIEWS, plan_dir, checker)
        views = load_plan(plan_dir)
    scene = PlanningScene(scenario, config.motion.margin_m)
    model = part_model(scenario)
    X_WPn = pose(scenario.part.X_WP)
    rows = []
    for trial in range(args.trials):
        rng = np.random.default_rng([args.seed, trial])
        correct = trial % 2 == 0
        X_PnPt = RigidTransform() if correct else random_offset(rng)
        X_WPt = X_WPn @ X_PnPt
        truth = dataclasses.replace(load_truth(args.truth), part_X_WP=Transform(X_WPt), obstacles=obstacles,
                                    seed=args.seed * 1000 + trial)
        cell = SimCell(twin_scenario(scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
        t0 = time.perf_counter()
        verdict = inspect(scenario, views, cell.robot, cell.camera, config=config, scene=scene,
                          reach_check=checker.check, model=model).verdict
        wall = time.perf_counter() - t0
        row = dict(trial=trial, correct=correct, true_mm=1000 * np.linalg.norm(X_PnPt.translation()),
                   true_deg=np.degrees(X_PnPt.rotation().ToAngleAxis().angle()), status=verdict.status,
                   view=verdict.view_rank, score=verdict.score,
                   planning=[a.planning_time_s for a in verdict.attempts if np.isfinite(a.planning_time_s)],
                   contacts=cell.monitor_log().contacts, configurations=cell.monitor_log().checked,
                   min_clearance_mm=1000 * cell.monitor_log().min_distance_m, wall_s=wall,
                   est_mm=np.nan, est_deg=np.nan, err_mm=np.nan, err_deg=np.nan)
        if verdict.deviation is not None:
            X_WPe = pose_matrix(verdict.X_WP_estimated)
            row.update(est_mm=verdict.deviation.distance_mm, est_deg=verdict.deviation.angle_deg,
                       err_mm=1000 * np.linalg.norm(X_WPe[:3, 3] - X_WPt.translation()),
                       err_deg=rotation_error_deg(X_WPe[:3, :3], X_WPt.rotation().matrix()))
        rows.append(row)
        _log.info("trial %d/%d: %s, true %.2f mm %.2f deg -> %s (est %.2f mm %.2f deg), planning %s s, "
                  "%d contacts, %.1f s", trial + 1, args.trials, "correct" if correct else "wrong", row["true_mm"],
                  row["true_deg"], verdict.status, row["est_mm"], row["est_deg"],
                  ", ".join(f"{t:.2f}" for t in row["planning"]), row["contacts"], wall)
    text = report(rows, args, time.perf_counter() - start)
    print(text)
    if args.out is not None:
        write_text_atomic(args.out, text)
        _log.info("wrote %s", args.out)
    return 0


def report(rows: list[dict], args, total_s: float) -> str:
    wrong = [r for r in rows if not r["correct"]]
    right = [r for r in rows if r["correct"]]
    planning = np.array([t for r in rows for t in r["planning"]])
    judged = [r for r in rows if np.isfinite(r["err_mm"])]

    def rate(subset, status):
        n = sum(r["status"] == status for r in subset)
        return f"{n}/{len(subset)} = {100 * n / max(len(subset), 1):.0f} %"

    command = "python " + " ".join([sys.argv[0], *sys.argv[1:]])
    lines = [
        "# Online inspection benchmark",
        "",
        f"Made by `{command}`",
        f"on {platform.node() or 'a machine'} ({platform.machine()}, {os.cpu_count()} cores), Python "
        f"{platform.python_version()}; {len(rows)} trials in {total_s:.0f} s (median {np.median([r['wall_s'] for r in rows]):.1f} s "
        "per inspection: mapping, planning, motion, scan, matching).",
        "",
        f"Demo cell (`{args.scenario.name}`) with the unknown box of `{args.truth.name}` across the straight path "
        "from home to the best view. Even trials: the part correctly mounted; odd trials: off its nominal pose by "
        "2 to 10 mm in a random direction and 1 to 5 deg about a random axis. Default inspection settings "
        "(tolerances 2 mm and 1 deg, minimum score 0.2, OctoMap 1 cm voxels along the default scan trajectory at "
        "2 Hz, RRT-Connect with shortcutting, 5 s per query). Seed "
        f"{args.seed}; each trial has its own sensor-noise seed.",
        "",
        "| measure | result | target |",
        "|---|---|---|",
        f"| detection rate of wrong mountings (verdict fail) | {rate(wrong, FAIL)} | >= 95 % |",
        f"| false-alarm rate (correct mounting failed) | {rate(right, FAIL)} | <= 5 % |",
        f"| correct mountings passed | {rate(right, PASS)} | |",
        f"| undetermined verdicts (wrong / correct) | {sum(r['status'] == UNDETERMINED for r in wrong)} / "
        f"{sum(r['status'] == UNDETERMINED for r in right)} | |",
        f"| wrong mountings passed | {rate(wrong, PASS)} | 0 |",
        f"| planning time per query, median (worst), {len(planning)} queries | "
        f"{np.median(planning):.2f} s ({planning.max():.2f} s) | median <= 2 s |",
        f"| executed configurations in collision with the true cell | {sum(r['contacts'] for r in rows)} of "
        f"{sum(r['configurations'] for r in rows)} | 0 |",
        f"| smallest true clearance between the robot and the cell, median over trials (worst) | "
        f"{np.median([r['min_clearance_mm'] for r in rows]):.1f} mm ({min(r['min_clearance_mm'] for r in rows):.1f} mm) | > 0 |",
        f"| error of the estimated part pose, median (worst), translation | "
        f"{np.median([r['err_mm'] for r in judged]):.2f} mm ({max(r['err_mm'] for r in judged):.2f} mm) | |",
        f"| error of the estimated part pose, median (worst), rotation | "
        f"{np.median([r['err_deg'] for r in judged]):.3f} deg ({max(r['err_deg'] for r in judged):.3f} deg) | |",
        "",
        "Detection counts a wrong mounting as found only with the verdict fail; an undetermined verdict is neither "
        "a detection nor a pass. The clearance of a trial is the smallest signed distance between the robot (camera "
        "included) and the true cell (the unknown box included) over every configuration the twin executed, scan "
        "trajectory included, exact Drake query; pairs farther than 10 cm are not computed (inf).",
        "",
        "### Trials",
        "",
        "| trial | mounting | true deviation | verdict | estimated deviation | pose error | view | score | planning (s) | clearance | contacts |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        est = f"{r['est_mm']:.2f} mm, {r['est_deg']:.2f} deg" if np.isfinite(r["est_mm"]) else "-"
        err = f"{r['err_mm']:.2f} mm, {r['err_deg']:.3f} deg" if np.isfinite(r["err_mm"]) else "-"
        lines.append(
            f"| {r['trial']} | {'correct' if r['correct'] else 'wrong'} | {r['true_mm']:.2f} mm, {r['true_deg']:.2f} deg | "
            f"{r['status']} | {est} | {err} | {r['view'] or '-'} | {r['score']:.3f} | "
            f"{', '.join(f'{t:.2f}' for t in r['planning']) or '-'} | {r['min_clearance_mm']:.1f} mm | {r['contacts']} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
