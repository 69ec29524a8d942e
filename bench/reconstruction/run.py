"""Scene reconstruction benchmark (thesis sections 5.3 and 6.7) on the demo cell's twin.

    .venv/bin/python bench/reconstruction/run.py --out bench/reconstruction/results.md

1. Reconstruction error against the true surface vs the voxel size and the number of scans of
   the spherical path (phi 45 deg, radius 0.45 m around the part), with the D415's noise and the
   twin's joint execution error; then, at 5 scans and 2 mm, the poses the robot commanded instead
   of those it reports, and a mounting X_ES 1, 2 and 5 mm off, with and without ICP.
2. Table 6.6: BO (--seeds seeds) and the 20 x 20 grid on the reconstructed scene
   (scenes/demo_reconstructed.yaml) beside the CAD scene (scenes/demo.yaml), every best view
   then scanned on the true scene (the twin of scenes/demo_truth.yaml: part mis-mounted by 5 mm,
   a cable tray the CAD does not know) and judged against the part's actual pose.

--skip-planning does part 1 only. The planner runs go to --runs (not committed); an existing
run folder (summary.json) is reused, so an interrupted benchmark resumes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.io.views_csv import load_views_csv
from bestview_drake.offline.compare import best_correct
from bestview_drake.paths import SCENES_DIR
from bestview_drake.reconstruction.acquisition import commanded_X_BE
from bestview_drake.reconstruction.evaluation import scene_mesh_in_world, surface_error, true_scene_mesh
from bestview_drake.reconstruction.merging import SensorScan, merge_scans
from bestview_drake.reconstruction.workflow import part_samples_in_base, scan_cell, twin
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario.reconstruction import IcpConfig
from bestview_drake.sensing.hpr import sample_surface_uniform
from bestview_drake.twin.cell import twin_scenario
from bestview_drake.twin.truth import load_truth

_log = logging.getLogger("bench.reconstruction")

ERROR_HEADER = [
    "| scans | voxel (mm) | X_ES, poses | ICP | points | median (mm) | 90% (mm) | mean (mm) | coverage | merge s |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def _error_row(n, voxel, label, icp, cloud, error, seconds) -> str:
    return (f"| {n} | {1000 * voxel:g} | {label} | {'yes' if icp else 'no'} | {len(cloud.p_BQ)} | {error.median_mm:.3f} | "
            f"{error.p90_mm:.3f} | {error.mean_mm:.3f} | {100 * error.coverage:.1f}% | {seconds:.1f} |")


def error_tables(scenario, truth, scan_counts, voxels) -> tuple[list[str], list[str], list[str]]:
    """Part 1: (the voxel x scans table, the paths' views, the poses/calibration/ICP table)."""
    true_surface = true_scene_mesh(scenario, truth)
    reference, _ = sample_surface_uniform(scene_mesh_in_world(scenario), 0.002, scenario.seed)
    part = part_samples_in_base(scenario)
    X_ES = pose(scenario.sensor.X_ES)
    base = scenario.reconstruction

    def run(scans, X, config, label, n):
        start = time.perf_counter()
        cloud = merge_scans(scans, X, config, part)
        seconds = time.perf_counter() - start
        error = surface_error(cloud.p_BQ, true_surface, reference)
        _log.info("%d scans, %s, voxel %.1f mm, ICP %s: median %.3f mm", n, label, 1000 * config.voxel_size_m,
                  config.icp.enabled, error.median_mm)
        return _error_row(n, config.voxel_size_m, label, config.icp.enabled, cloud, error, seconds)

    grid_rows, variant_rows, paths = [], [], []
    for n in scan_counts:
        config = dataclasses.replace(base, path=dataclasses.replace(base.path, scans=n))
        cell = twin(scenario, truth, config)
        poses, scans, _ = scan_cell(scenario, config, cell.robot, cell.camera, auto=True)
        views = ", ".join(f"({p.phi_deg:.0f}, {p.theta_deg:.0f})" for p in poses)
        _log.info("%d scans taken: %s", len(scans), views)
        paths.append(f"- {n} scans: {views}")
        for voxel in voxels:
            grid_rows.append(run(scans, X_ES, dataclasses.replace(config, voxel_size_m=voxel), "true, reported", len(scans)))
        if n != 5:
            continue
        config = dataclasses.replace(config, voxel_size_m=0.002)
        icp = dataclasses.replace(config, icp=IcpConfig(enabled=True))
        commanded = [SensorScan(s.name, s.p_SQ, commanded_X_BE(p, pose(scenario.robot.X_WB), X_ES)) for s, p in zip(scans, poses)]
        variant_rows.append(run(scans, X_ES, config, "true, reported", len(scans)))
        variant_rows.append(run(scans, X_ES, icp, "true, reported", len(scans)))
        variant_rows.append(run(commanded, X_ES, config, "true, **commanded**", len(scans)))
        variant_rows.append(run(commanded, X_ES, icp, "true, **commanded**", len(scans)))
        for offset_mm in (1.0, 2.0, 5.0):
            # A translation error of X_ES along a fixed direction of E (3-4-0 mm for 5 mm).
            X_wrong = RigidTransform(np.array([0.6, 0.8, 0.0]) * offset_mm / 1000) @ X_ES
            label = f"**{offset_mm:g} mm off**, reported"
            variant_rows.append(run(scans, X_wrong, config, label, len(scans)))
            variant_rows.append(run(scans, X_wrong, icp, label, len(scans)))
    return grid_rows, paths, variant_rows


def _plan(scenario, method, seed, folder: Path):
    from bestview_drake.offline.run import plan

    if (folder / "summary.json").is_file() and (folder / "views.csv").is_file():
        _log.info("reusing %s", folder)
        summary = json.loads((folder / "summary.json").read_text())
        records = load_views_csv(folder / "views.csv")
    else:
        scenario = dataclasses.replace(scenario, seed=seed)
        result = plan(scenario, method, folder, progress=False)
        summary, records = result.summary, result.records
    best = best_correct(records)
    return {"method": method, "seed": seed, "best": best, "evaluations": summary["evaluations"],
            "wall": summary["wall_time_s"]}


class TrueScene:
    """Scans a view on the twin of the real cell and judges the match against the part's actual pose."""

    def __init__(self, scenario, truth):
        from bestview_drake.io.meshes import load_mesh
        from bestview_drake.perception.matcher import nominal_roi
        from bestview_drake.perception.model import load_model
        from bestview_drake.planning.reachability import reachability_checker
        from bestview_drake.station.builder import make_station
        from bestview_drake.twin.truth import actual_part_pose
        from bestview_drake.views import view_sphere

        twin = twin_scenario(scenario, truth)
        self._scenario = scenario
        self._checker = reachability_checker(twin)
        self._station = make_station(twin)
        self._context = self._station.CreateDefaultContext()
        self._sphere = view_sphere(scenario)
        mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=None)
        self._model = load_model(mesh, scenario.matching)
        X_WP_nominal = pose(scenario.part.X_WP).GetAsMatrix4()
        self._roi = nominal_roi(self._model, X_WP_nominal, scenario.matching) if scenario.planner.use_roi else None
        self._X_WP_true = actual_part_pose(scenario, truth).GetAsMatrix4()

    def evaluate(self, phi_deg: float, theta_deg: float) -> dict:
        from bestview_drake.offline.evaluation import judge
        from bestview_drake.perception.matcher import match_surface
        from bestview_drake.sensing.scan import take_scan

        X_WS = self._sphere.sensor_pose(math.radians(phi_deg), math.radians(theta_deg))
        reach = self._checker.check(X_WS)
        if not reach.reachable:
            return {"reachable": False, "reason": reach.reason, "score": 0.0, "correct": False}
        scan = take_scan(self._station, self._context, reach.q)
        match = match_surface(self._model, scan.p_WQ, None, scan.X_WS.translation(), self._scenario.matching, self._roi)
        outcome = judge(match.X_CP, match.score, match.time_s, self._X_WP_true, self._model.p_PD,
                        self._model.diameter_m, self._scenario.planner.correct_add_rel)
        return {"reachable": True, "score": outcome.objective_score, "raw_score": outcome.score,
                "correct": outcome.correct, "add_mm": outcome.add_mm}


PLAN_HEADER = [
    "| scene model | method | seed | best phi, theta (deg) | score on the model | evaluations | wall s | score on the true scene | ADD (mm) | score, part's actual pose, no tray | ADD (mm) |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
]


def _cell(result: dict) -> list[str]:
    if not result["reachable"]:
        return [f"unreachable ({result['reason']})", "-"]
    return [f"{result['score']:.3f}" + ("" if result["correct"] else " (wrong match)"), f"{result['add_mm']:.2f}"]


def planning_rows(cad, reconstructed, truth, seeds: int, runs: Path) -> list[str]:
    """Part 2: table 6.6 with the true-scene scores."""
    true_scene = TrueScene(cad, truth)
    without_obstacles = TrueScene(cad, dataclasses.replace(truth, obstacles=[]))
    rows = []
    for label, scenario, name in (("CAD (demo.yaml)", cad, "cad"), ("reconstructed (demo_reconstructed.yaml)", reconstructed, "recon")):
        plans = [_plan(scenario, "grid", scenario.seed, runs / name / "grid")]
        plans += [_plan(scenario, "bo", seed, runs / name / f"bo_{seed}") for seed in range(seeds)]
        for p in plans:
            best = p["best"]
            if best is None:
                rows.append(f"| {label} | {p['method']} | {p['seed']} | - | no correct match | {p['evaluations']} | {p['wall']:.0f} | - | - | - | - |")
                continue
            cells = _cell(true_scene.evaluate(best.phi_deg, best.theta_deg))
            cells += _cell(without_obstacles.evaluate(best.phi_deg, best.theta_deg))
            rows.append(f"| {label} | {p['method']} | {p['seed'] if p['method'] == 'bo' else '-'} | "
                        f"{best.phi_deg:.0f}, {best.theta_deg:.0f} | {best.score:.3f} | {p['evaluations']} | {p['wall']:.0f} | "
                        + " | ".join(cells) + " |")
            _log.info("%s", rows[-1])
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", type=int, nargs="+", default=[1, 3, 5, 7], help="numbers of scans")
    parser.add_argument("--voxels-mm", type=float, nargs="+", default=[1.0, 2.0, 3.0], help="voxel sizes, mm")
    parser.add_argument("--seeds", type=int, default=3, help="BO seeds")
    parser.add_argument("--skip-planning", action="store_true", help="only the reconstruction error tables")
    parser.add_argument("--runs", type=Path, default=Path("out/bench_reconstruction"))
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    start = time.perf_counter()
    cad = load_scenario(SCENES_DIR / "demo.yaml")
    truth = load_truth(SCENES_DIR / "demo_truth.yaml")
    grid_rows, paths, variant_rows = error_tables(cad, truth, args.scans, [v / 1000 for v in args.voxels_mm])
    part1_s = time.perf_counter() - start
    plan_rows = []
    if not args.skip_planning:
        reconstructed = load_scenario(SCENES_DIR / "demo_reconstructed.yaml")
        plan_rows = planning_rows(cad, reconstructed, truth, args.seeds, args.runs)
    command = shlex.join([".venv/bin/python", "bench/reconstruction/run.py", *sys.argv[1:]])  # as it was run
    lines = [
        "# Scene reconstruction benchmark (thesis sections 5.3 and 6.7)",
        "",
        f"Command: `{command}`",
        f"Machine: {platform.node()} ({platform.machine()}, {os.cpu_count()} cores, shared), Python {sys.version.split()[0]}; "
        f"part 1 {part1_s:.0f} s, total {time.perf_counter() - start:.0f} s.",
        "",
        "The twin of `scenes/demo.yaml` with `scenes/demo_truth.yaml` (part 5 mm and 3 deg off its nominal pose, a",
        "cable tray): D415 at 1280 x 720 with its noise (disparity sigma 0.08 px, stereo band, grazing dropout), joints",
        "landing N(0, 1e-4 rad) off their commands, the robot reporting the executed joints. Scans on the spherical path",
        "(phi 45 deg, radius 0.45 m around the part's centre, azimuths evenly from -150 to 150 deg; a view out of",
        "reach, or where the arm would touch the cable tray, moves to the nearest good one of its slot, higher up).",
        "The part's nominal region (8 mm around its surface) is cut out. The views (phi, theta) of each path are",
        "listed under the first table.",
        "",
        "Accuracy: distance of each reconstructed point to the real cell's surface without the part (median, 90th",
        "percentile, mean). Coverage: the fraction of 2 mm samples of the designed scene (all of it, the unseeable",
        "underside included) with a reconstructed point within 3 mm.",
        "",
        "## Error vs voxel size and number of scans (true X_ES, reported poses)",
        "",
        *ERROR_HEADER, *grid_rows,
        "",
        "Views (phi, theta) in degrees:",
        "",
        *paths,
        "",
        "## Poses, calibration and ICP (5 scans, voxel 2 mm)",
        "",
        "Commanded: X_BE = X_WB^-1 X_WS X_ES^-1 of the pose the robot was sent to (IK meets it within 1 mm and",
        "0.5 deg, then the joints land off), instead of forward kinematics of the executed joints. N mm off: the",
        "merge uses X_ES translated by N mm along (0.6, 0.8, 0) of E.",
        "",
        *ERROR_HEADER, *variant_rows,
        "",
    ]
    if plan_rows:
        lines += [
            "## Table 6.6: BO and grid on the reconstructed scene beside the CAD scene",
            "",
            "BO: 10 initial views + 40 iterations (table 6.2), J2; grid 20 x 20. \"Score on the model\": the best",
            "correct score the planner found on its scene model. \"Score on the true scene\": that view scanned on the",
            "twin of the real cell (reachability there too: the cable tray) and matched; the score counts only when",
            "the match is correct against the part's actual pose (ADD < 0.1 d). The last two columns: the same on",
            "the twin without the cable tray (the part still at its actual pose), which neither model contains: the",
            "automatic path looks at the part from 0.45 m and never sees the tray (0.42 to 0.52 m above the table).",
            "",
            *PLAN_HEADER, *plan_rows,
            "",
            "The thesis (HALCON, its cell): BO 0.552 at (55, 244) and grid 0.541 at (72, 262) on the CAD scene;",
            "0.419 at (89, 234) and 0.421 at (84, 234) on the reconstructed one.",
            "",
        ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        from bestview_drake.io.atomic import write_text_atomic

        write_text_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
