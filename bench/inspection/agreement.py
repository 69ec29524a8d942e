"""Offline and online agree (issue 23, item 3): the online deviation of a correctly mounted part at
error level none against the plan's pose error at the same view, on every suite scene.

    .venv/bin/python bench/inspection/agreement.py --workers 2 --out bench/inspection/agreement.md

Per scene (scenes/demo.yaml and every scenes/suite/*.yaml but suite.yaml): the view is the
reachable one of bench/suite/checks.csv with the most part pixels (a rule, no choice by hand;
the next one where the plan's checker does not reach it).
Offline: the plan's evaluation of that view (`offline.view_pipeline.ViewWorker`: render, D400
effects, the world cloud, the matcher), its pose error against the nominal pose (views.csv's
translation_error_mm, rotation_error_deg). Online: the inspection of the twin at error level none
(`twin.cell.real_cell`, the part at its nominal pose, the scenario's seed: the same cell and noise)
from a one-view plan of that view (`online.sequence.inspect`, no mapping), its deviation (the
verdict's, or, where the verdict has none, a twin the view cannot tell apart, the deviation of
the pose the attempt matched). Target: within 0.1 mm and 0.05 deg.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import logging
import os
import shlex
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
_log = logging.getLogger("bench.agreement")

#: The targets.
MAX_MM, MAX_DEG = 0.1, 0.05


def scene_paths() -> list[Path]:
    suite = sorted(p for p in (ROOT / "scenes" / "suite").glob("*.yaml")
                   if not p.stem.endswith("_truth") and p.stem != "suite")
    return [ROOT / "scenes" / "demo.yaml"] + suite


def best_views(name: str) -> list[tuple[float, float]]:
    """The reachable views of bench/suite/checks.csv, the most part pixels first (empty: not listed)."""
    views = []
    with open(ROOT / "bench" / "suite" / "checks.csv") as f:
        for row in csv.DictReader(f):
            if row["scene"] == name and row["reachable"] == "1":
                views.append((-int(row["part_pixels"]), float(row["phi_deg"]), float(row["theta_deg"])))
    return [v[1:] for v in sorted(views)]


def agreement(path: Path, phi_deg: float, theta_deg: float, alternatives=()) -> dict:
    """The plan's pose error and the online deviation at one view (module docstring); the first of
    `alternatives` (phi, theta) that the checker reaches when that view is not (checks.csv's answer
    was another station's)."""
    from bestview_drake.geometry.poses import pose_error
    from bestview_drake.offline.view_pipeline import ViewTask, ViewWorker
    from bestview_drake.online.manual_plan import write_manual_plan
    from bestview_drake.online.planning_scene import PlanningScene
    from bestview_drake.online.reader import load_plan
    from bestview_drake.online.sequence import inspect
    from bestview_drake.perception.model import part_model
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.scenario import load_scenario, pose
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell
    from bestview_drake.twin.truth import ErrorsConfig, TruthConfig
    from bestview_drake.views import view_sphere

    scenario = load_scenario(path)
    sphere = view_sphere(scenario)
    config = dataclasses.replace(scenario.inspection, scan=dataclasses.replace(scenario.inspection.scan, waypoints=[]))
    scenario = dataclasses.replace(scenario, inspection=config)
    checker = reachability_checker(scenario)
    view = next((v for v in [(phi_deg, theta_deg), *alternatives] if checker.check(sphere.sensor_pose(
        np.radians(v[0]), np.radians(v[1]))).reachable), None)
    if view is None:
        return dict(scene=path.stem, phi_deg=phi_deg, theta_deg=theta_deg, status="no view reachable now")
    phi_deg, theta_deg = view
    with tempfile.TemporaryDirectory(prefix="agreement_") as plan_dir:
        write_manual_plan(scenario, [(phi_deg, theta_deg, 1.0)], plan_dir, checker)
        views = load_plan(plan_dir)
    X_WPn = pose(scenario.part.X_WP).GetAsMatrix4()
    offline = ViewWorker(scenario).run(ViewTask(0, views[0].X_WS.GetAsMatrix4()))
    row = dict(scene=path.stem, phi_deg=phi_deg, theta_deg=theta_deg)
    if offline.match is None:
        return dict(row, status="unreachable offline")
    plan_m, plan_deg = pose_error(offline.match.X_CP, X_WPn)
    row.update(plan_mm=1000 * plan_m, plan_deg=plan_deg, plan_found=offline.match.found)
    truth = TruthConfig(errors=ErrorsConfig(level="none"))
    cell = SimCell(real_cell(scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
    verdict = inspect(scenario, views, cell.robot, cell.camera, config=config,
                      scene=PlanningScene(scenario, config.motion.margin_m), reach_check=checker.check,
                      model=part_model(scenario)).verdict
    row.update(status=verdict.status, outcome=verdict.attempts[-1].outcome if verdict.attempts else "")
    if verdict.deviation is not None:
        online_mm, online_deg = verdict.deviation.distance_mm, verdict.deviation.angle_deg
        row["from"] = "verdict"
    elif verdict.attempts and verdict.attempts[-1].X_WP_estimated:
        from scipy.spatial.transform import Rotation

        x = np.asarray(verdict.attempts[-1].X_WP_estimated, dtype=float)  # [x, y, z, qx, qy, qz, qw]
        X_WPe = np.eye(4)
        X_WPe[:3, :3], X_WPe[:3, 3] = Rotation.from_quat(x[3:]).as_matrix(), x[:3]
        online_m, online_deg = pose_error(X_WPe, X_WPn)
        online_mm = 1000 * online_m
        row["from"] = "attempt"
    else:
        return dict(row, online_mm=np.nan, online_deg=np.nan, d_mm=np.nan, d_deg=np.nan)
    return dict(row, online_mm=online_mm, online_deg=online_deg, d_mm=abs(online_mm - row["plan_mm"]),
                d_deg=abs(online_deg - plan_deg))


def _task(path: Path) -> dict:
    logging.getLogger("bestview_drake").setLevel(logging.ERROR)
    views = best_views(path.stem) or [(55.0, -116.0)]  # the demo's view (tests/test_online_inspection.py)
    start = time.perf_counter()
    try:
        row = agreement(path, *views[0], alternatives=views[1:20])
    except Exception as error:  # noqa: BLE001 (one scene's failure is a row of the table)
        row = dict(scene=path.stem, phi_deg=views[0][0], theta_deg=views[0][1], status=f"error: {error}")
    row["seconds"] = time.perf_counter() - start
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", nargs="*", default=None, help="scene names (default: all)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    command = ".venv/bin/python " + " ".join(shlex.quote(a) for a in [os.path.relpath(__file__)] + (argv or sys.argv[1:]))
    paths = [p for p in scene_paths() if not args.scenes or p.stem in args.scenes]
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(_task, paths))
    lines = ["# Offline and online agree: the plan's pose error and the online deviation at error level none", "",
             f"Command: `{command}`", "", __doc__.split("\n\n", 2)[2].strip(), "",
             "| scene | view (phi, theta) | plan: mm, deg (found) | online: mm, deg (from) | verdict | difference mm, deg "
             "| within 0.1 mm / 0.05 deg |", "|---|---|---|---|---|---|---|"]
    within = 0
    compared = 0
    for r in rows:
        if "plan_mm" not in r or not np.isfinite(r.get("d_mm", np.nan)):
            lines.append(f"| {r['scene']} | {r['phi_deg']:g}, {r['theta_deg']:g} | {r.get('plan_mm', np.nan):.3f}, "
                         f"{r.get('plan_deg', np.nan):.3f} | - | {r.get('status', '')} | - | - |")
            continue
        ok = r["d_mm"] <= MAX_MM and r["d_deg"] <= MAX_DEG
        compared += 1
        within += ok
        lines.append(f"| {r['scene']} | {r['phi_deg']:g}, {r['theta_deg']:g} | {r['plan_mm']:.3f}, {r['plan_deg']:.3f} "
                     f"({'yes' if r['plan_found'] else 'no'}) | {r['online_mm']:.3f}, {r['online_deg']:.3f} ({r['from']}) "
                     f"| {r['status']} | {r['d_mm']:.3f}, {r['d_deg']:.3f} | {'yes' if ok else 'NO'} |")
    lines += ["", f"Within the target: {within} of {compared} scenes compared ({len(rows)} scenes). "
              f"Run time: {(time.perf_counter() - start) / 60:.1f} min.", ""]
    text = "\n".join(lines)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
