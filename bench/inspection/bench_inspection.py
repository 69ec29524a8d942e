"""Benchmark of the online inspection against the twin of a real cell (issue 13's table).

    .venv/bin/python bench/inspection/bench_inspection.py --trials 9 --workers 2 --out bench/inspection/results.md

For each error level (none, realistic, severe: `twin.error_model`), scene and trial t, the twin of
the real cell is built with the level's errors drawn from the trial's seed (the calibration's
X_ES, the joint offsets and kinematic errors, the depth scale and bias, the D400 effects, the
part's shape error), and the part
- correct: at its nominal pose (the error model alone);
- wrong: off by 2-5 mm along a random direction and 1-3 deg about a random axis through its
  origin (uniform magnitudes, both at once);
- flip: turned 180 deg about its near-symmetry axis through the samples' centroid (the axis of
  the part's first near-symmetry, `perception.symmetry`: the keyed cylinder's axis; a part
  without one: its frame's z, the part mounted backwards on its base), so that much of its
  surface lies where the nominal part's does;
- twin: turned to its twin, exactly (X_WPn S, S the part's near-symmetry that is not exact with
  the fewest telling samples, `perception.twins.part_twins`; a part without a twin: flip);
- absent: not in the cell.
The trials cycle through the cases (correct, wrong, correct, wrong, flip, absent, correct, wrong,
twin, ...; 3 : 3 : 1 : 1 : 1) and every draw is seeded by (level, scene, trial): the run is
deterministic, for any worker count. Coverage: the share of the trials with a deviation whose
3-sigma intervals (the distance's and the angle's) both hold the true deviation; the interval
column gives their median half-widths (3 sigma).

At each level the scenario states its sensor's priors (`STATED`: the defaults at none and
realistic; at severe an uncalibrated cell, 1 % depth scale, 2.5 mm / 0.4 deg sensor pose).
The inspection runs with the scenario's settings but without the mapping (no OctoMap: the motion
is planned on the CAD, RRT-Connect; the truth files' unknown boxes are left out, they are the
mapping's test) on a hand-made plan of each scene's best views (`SCENES`). The twin executes the
planned joint paths with its own kinematic errors and counts every executed configuration in
collision with the true cell (the part where it really is). Each verdict is taken
fixture-referenced (what the inspection says) and, from the same scan and match, in the base
frame (`verdict.judge` of the base-frame deviation with the reported sensor pose's sigma): what the
fixture referencing buys. Drake diagrams do not pickle: each worker process builds its own
scenes' stations, plans and models.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import multiprocessing
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RotationMatrix

_log = logging.getLogger("bench.inspection")

LEVELS = ("none", "realistic", "severe")
CASES = ("correct", "wrong", "flip", "twin", "absent")
#: The case of trial t: correct, wrong, correct, wrong, flip, absent, correct, wrong, twin, then
#: again ("twin" is "flip" for a part without a twin).
CYCLE = ("correct", "wrong", "correct", "wrong", "flip", "absent", "correct", "wrong", "twin")
#: scene: (scenario path under the repository, views (phi, theta, score) best first).
SCENES = {
    # tests/test_online_inspection.py's views.
    "demo": ("scenes/demo.yaml", [(55, -116, 0.30), (55, -96, 0.29), (45, -116, 0.28)]),
    # The best three of `bestview plan scenes/suite/bracket_plate_left.yaml --method bo --workers 1`.
    "bracket_plate_left": ("scenes/suite/bracket_plate_left.yaml",
                           [(49.5, -144.4, 0.452), (74.9, -141.0, 0.449), (71.3, -144.6, 0.443)]),
    # A keyed cylinder (near-symmetric: the half turn about its axis); the best three objectives
    # (score scaled by the margin) of `bestview plan scenes/suite/keyed_cylinder_plate_right.yaml --method grid`.
    "keyed_cylinder_plate_right": ("scenes/suite/keyed_cylinder_plate_right.yaml",
                                   [(36.3158, 86.8421, 0.286), (45.2632, 86.8421, 0.251),
                                    (49.7368, 86.8421, 0.215)]),
    # Issue 23's near-symmetric parts (the difference one small feature): the best three views of
    # `bestview plan scenes/suite/NAME.yaml --method bo --workers 1`.
    "nozzle_bottle_plate_right": ("scenes/suite/nozzle_bottle_plate_right.yaml",
        [(30.8142, 85.4619, 0.000), (87.3921, 86.5176, 0.000), (30.2881, -149.4290, 0.000)]),
    "oval_plate_left": ("scenes/suite/oval_plate_left.yaml",
        [(34.3946, -122.8220, 0.334), (45.7466, -90.7881, 0.312), (43.9042, -100.2600, 0.322)]),
    "flange_plate_center": ("scenes/suite/flange_plate_center.yaml",
        [(48.0743, -88.9791, 0.370), (47.5329, -81.3161, 0.359), (58.5671, -112.3950, 0.363)]),
    "connector_plate_near": ("scenes/suite/connector_plate_near.yaml",
        [(74.9992, -108.5130, 0.449), (75.4140, -116.1760, 0.454), (71.4479, -112.1310, 0.453)]),
    # Issue 23: a scanned mesh of a real object (the LM-O duck, decimated) on a bolted plate.
    "lmo_duck_plate_center": ("scenes/suite/lmo_duck_plate_center.yaml",
        [(46.6463, -86.0521, 0.467), (49.7968, -79.5071, 0.466), (48.9412, -84.2431, 0.462)]),
}
ROOT = Path(__file__).resolve().parents[2]

#: What the cell's scenario states of its sensor at each error level (`inspection.fixture`: the
#: priors the deviation carries where the registration cannot measure the error), as the cell's
#: commissioning would: none and realistic, the defaults (a calibrated D400 and hand-eye
#: calibration: 0.3 %, 1 mm / 0.2 deg per axis); severe, an uncalibrated cell (the depth scale 1 %,
#: within the D400's 2 % at 2 m; the sensor pose 2.5 mm / 0.4 deg per axis: the 3 mm / 0.5 deg
#: mounting and the joints' 1 mrad). The pipeline reads only the scenario, never the twin's level.
STATED = {"none": {}, "realistic": {},
          "severe": dict(depth_scale_sigma=0.01, sensor_pose_sigma_mm=2.5, sensor_pose_sigma_deg=0.4)}


def case_of(trial: int) -> str:
    return CYCLE[trial % len(CYCLE)]


def wrong_offset(rng: np.random.Generator) -> RigidTransform:
    """X_PnPt: 2-5 mm along a random direction and 1-3 deg about a random axis (uniform magnitudes)."""
    direction, axis = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    distance, angle = rng.uniform(0.002, 0.005), np.radians(rng.uniform(1.0, 3.0))
    return RigidTransform(RotationMatrix(AngleAxis(angle, axis)), distance * direction)


def flip_of(model) -> np.ndarray:
    """S (4, 4) in P: the half turn about the axis of the part's first near-symmetry (a keyed
    cylinder's: its axis), else about the part frame's z (the suite's parts stand on their base,
    z up: the part mounted backwards), through the samples' centroid."""
    from scipy.spatial.transform import Rotation

    centre = model.p_PM.mean(axis=0)
    if model.symmetries:
        axis = Rotation.from_matrix(np.asarray(model.symmetries[0])[:3, :3]).as_rotvec()
    else:
        axis = np.array([0.0, 0.0, 1.0])
    R = Rotation.from_rotvec(np.pi * axis / np.linalg.norm(axis)).as_matrix()
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = R, centre - R @ centre
    return S


class _Scene:
    """What a worker holds for one scene: the scenario, its plan, planning scene, checker, model."""

    def __init__(self, name: str):
        from bestview_drake.online.manual_plan import write_manual_plan
        from bestview_drake.online.planning_scene import PlanningScene
        from bestview_drake.online.reader import load_plan
        from bestview_drake.perception.model import part_model
        from bestview_drake.planning.reachability import reachability_checker
        from bestview_drake.scenario import load_scenario

        path, plan_views = SCENES[name]
        scenario = load_scenario(ROOT / path)
        config = dataclasses.replace(scenario.inspection,
                                     scan=dataclasses.replace(scenario.inspection.scan, waypoints=[]))
        self.scenario = dataclasses.replace(scenario, inspection=config)
        self.config = config
        self.checker = reachability_checker(self.scenario)
        with tempfile.TemporaryDirectory(prefix="bench_inspection_") as plan_dir:
            write_manual_plan(self.scenario, plan_views, plan_dir, self.checker)
            self.views = load_plan(plan_dir)
        self.scene = PlanningScene(self.scenario, config.motion.margin_m)
        self.model = part_model(self.scenario)
        self.flip = flip_of(self.model)
        from bestview_drake.perception.twins import part_twins

        twins = [t for t in part_twins(self.scenario, self.model) if not t.exact]
        #: The part's hardest twin (the fewest telling samples): X_WPn S, exactly where it fits.
        self.twin = min(twins, key=lambda t: t.telling).S if twins else None


_scenes: dict[str, _Scene] = {}


def _start_worker() -> None:
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("bestview_drake").setLevel(logging.ERROR)


def truth_of(scene: _Scene, level: str, case: str, seed: int):
    """The trial's truth and its true deviation (distance mm, angle deg; NaN when absent)."""
    from bestview_drake.scenario import pose
    from bestview_drake.twin.truth import ErrorsConfig, TruthConfig

    truth = TruthConfig(errors=ErrorsConfig(level=level), seed=seed)
    X_WPn = pose(scene.scenario.part.X_WP)
    if case == "absent":
        return dataclasses.replace(truth, part_present=False), np.nan, np.nan
    if case == "correct":
        return truth, 0.0, 0.0
    if case == "wrong":
        X_PnPt = wrong_offset(np.random.default_rng([seed, 13]))
    elif case == "twin":
        X_PnPt = RigidTransform(scene.twin)
    else:
        X_PnPt = RigidTransform(scene.flip)
    return (dataclasses.replace(truth, part_X_WP=Transform(X_WPn @ X_PnPt)),
            1000 * float(np.linalg.norm(X_PnPt.translation())), float(np.degrees(X_PnPt.rotation().ToAngleAxis().angle())))


def run_trial(task: tuple[str, str, int]) -> dict:
    """One trial (level, scene, t): the inspection's verdict, both references, the collisions."""
    from bestview_drake.online.sequence import inspect
    from bestview_drake.online.verdict import judge
    from bestview_drake.online.verdict_file import MISSING
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell

    level, name, trial = task
    if name not in _scenes:
        _scenes[name] = _Scene(name)
    scene = _scenes[name]
    case = case_of(trial)
    if case == "twin" and scene.twin is None:
        case = "flip"
    seed = 1 + 1000 * LEVELS.index(level) + 100_000 * list(SCENES).index(name) + trial
    truth, true_mm, true_deg = truth_of(scene, level, case, seed)
    config, tol = scene.config, scene.config.tolerance
    config = dataclasses.replace(config, fixture=dataclasses.replace(config.fixture, **STATED[level]))
    start = time.perf_counter()
    cell = SimCell(real_cell(scene.scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
    verdict = inspect(scene.scenario, scene.views, cell.robot, cell.camera, config=config, scene=scene.scene,
                      reach_check=scene.checker.check, model=scene.model).verdict
    base, fixture = verdict.deviation_base, verdict.deviation_fixture
    base_status = (MISSING if verdict.status == MISSING else verdict.status if base is None
                   else judge(base, tol.translation_mm, tol.rotation_deg, config.uncertainty_sigmas)[0])
    dev = verdict.deviation
    return dict(level=level, scene=name, trial=trial, case=case, seed=seed, true_mm=true_mm, true_deg=true_deg,
                status=verdict.status, reference=verdict.reference or "-", base_status=base_status,
                mm=np.nan if dev is None else dev.distance_mm, deg=np.nan if dev is None else dev.angle_deg,
                sigma_mm=np.nan if dev is None else dev.distance_sigma_mm,
                sigma_deg=np.nan if dev is None else dev.angle_sigma_deg, twin=verdict.twin,
                k=config.uncertainty_sigmas,
                fixture_mm=np.nan if fixture is None else fixture.distance_mm,
                base_mm=np.nan if base is None else base.distance_mm,
                contacts=verdict.contacts, configurations=verdict.executed_configurations,
                planning=[a.planning_time_s for a in verdict.attempts if np.isfinite(a.planning_time_s)],
                reason=verdict.reason, seconds=time.perf_counter() - start)


def _count(group, key) -> str:
    counts = Counter(r[key] for r in group)
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


def _rate(group, key, status) -> str:
    hits = sum(r[key] == status for r in group)
    return f"{hits}/{len(group)} = {100 * hits / len(group):.0f} %" if group else "-"


#: The verdict each case should get.
EXPECTED = {"correct": "pass", "wrong": "fail", "flip": "fail", "twin": "fail", "absent": "missing"}


def covered(r: dict) -> bool | None:
    """Whether the trial's k-sigma intervals (distance and angle) hold its true deviation; None
    without a deviation (or its sigma)."""
    if not (np.isfinite(r["mm"]) and np.isfinite(r["sigma_mm"]) and np.isfinite(r["true_mm"])):
        return None
    k = r["k"]
    return bool(abs(r["mm"] - r["true_mm"]) <= k * r["sigma_mm"] + 1e-9 and
                abs(r["deg"] - r["true_deg"]) <= k * r["sigma_deg"] + 1e-9)


def coverage(group: list[dict]) -> str:
    hits = [c for c in map(covered, group) if c is not None]
    return f"{sum(hits)}/{len(hits)} = {100 * sum(hits) / len(hits):.0f} %" if hits else "-"


def widths(group: list[dict]) -> str:
    """The median half-widths (k sigma) of the distance and the angle intervals."""
    rows = [r for r in group if covered(r) is not None]
    if not rows:
        return "-"
    return (f"{np.median([r['k'] * r['sigma_mm'] for r in rows]):.2f} mm, "
            f"{np.median([r['k'] * r['sigma_deg'] for r in rows]):.2f} deg")


def tables(rows: list[dict]) -> str:
    """The rates per level, scene and case (fixture-referenced and base frame), the collisions,
    the deviation's error, then the per-level totals."""
    lines = ["| level | scene | case | n | expected | fixture-referenced: rate | verdicts | base frame: rate | verdicts | "
             "deviation error mm, median (max) | its sigma mm, median | 3-sigma coverage | interval +-, median | "
             "s/trial |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for level in LEVELS:
        for scene in SCENES:
            for case in CASES:
                group = [r for r in rows if r["level"] == level and r["scene"] == scene and r["case"] == case]
                if not group:
                    continue
                expected = EXPECTED[case]
                errors = [abs(r["mm"] - r["true_mm"]) for r in group if np.isfinite(r["mm"]) and case != "flip"]
                error = f"{np.median(errors):.2f} ({np.max(errors):.2f})" if errors else "-"
                sigmas = [r["sigma_mm"] for r in group if np.isfinite(r["sigma_mm"]) and case != "flip"]
                sigma = f"{np.median(sigmas):.2f}" if sigmas else "-"
                lines.append(f"| {level} | {scene} | {case} | {len(group)} | {expected} | "
                             f"{_rate(group, 'status', expected)} | {_count(group, 'status')} | "
                             f"{_rate(group, 'base_status', expected)} | {_count(group, 'base_status')} | {error} | "
                             f"{sigma} | {coverage(group)} | {widths(group)} | "
                             f"{np.mean([r['seconds'] for r in group]):.1f} |")
    lines += ["", "Per scene and level, every case with a deviation together:", "",
              "| level | scene | trials with a deviation | 3-sigma coverage | interval +-, median |", "|---|---|---|---|---|"]
    for level in LEVELS:
        for scene in SCENES:
            group = [r for r in rows if r["level"] == level and r["scene"] == scene]
            if group:
                lines.append(f"| {level} | {scene} | {sum(covered(r) is not None for r in group)} | {coverage(group)} | "
                             f"{widths(group)} |")
    lines += ["", "All scenes together:", "",
              "| level | case | n | fixture-referenced: rate | base frame: rate | correct failed (fixture / base) | "
              "3-sigma coverage | executed configurations in collision |", "|---|---|---|---|---|---|---|---|"]
    for level in LEVELS:
        for case in CASES:
            group = [r for r in rows if r["level"] == level and r["case"] == case]
            if not group:
                continue
            expected = EXPECTED[case]
            failed = (f"{sum(r['status'] == 'fail' for r in group)} / {sum(r['base_status'] == 'fail' for r in group)}"
                      if case == "correct" else "")
            contacts = sum(r["contacts"] for r in group)
            configurations = sum(r["configurations"] for r in group)
            lines.append(f"| {level} | {case} | {len(group)} | {_rate(group, 'status', expected)} | "
                         f"{_rate(group, 'base_status', expected)} | {failed} | {coverage(group)} | "
                         f"{contacts} of {configurations} |")
    planning = [t for r in rows for t in r["planning"]]
    if planning:
        lines += ["", f"Planning queries: {len(planning)}, median {np.median(planning):.2f} s, worst {np.max(planning):.2f} s."]
    return "\n".join(lines)


def details(rows: list[dict]) -> str:
    """The trials whose fixture-referenced verdict is not the expected one."""
    lines = ["| level | scene | trial | case | true deviation | verdict | deviation | reference | reason |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["status"] != EXPECTED[r["case"]]:
            lines.append(f"| {r['level']} | {r['scene']} | {r['trial']} | {r['case']} | {r['true_mm']:.2f} mm, "
                         f"{r['true_deg']:.2f} deg | {r['status']} | {r['mm']:.2f} mm, {r['deg']:.2f} deg | "
                         f"{r['reference']} | {r['reason']} |")
    return "\n".join(lines) if len(lines) > 2 else "None."


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50, help="trials per level and scene")
    parser.add_argument("--levels", nargs="+", default=list(LEVELS), choices=LEVELS)
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    logging.getLogger("bestview_drake").setLevel(logging.ERROR)
    start = time.perf_counter()
    # Scene-major, so that a worker builds few scenes.
    tasks = [(level, name, t) for name in args.scenes for level in args.levels for t in range(args.trials)]
    rows = []
    env = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")}
    os.environ.update(env)
    with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_start_worker) as pool:
        for row in pool.map(run_trial, tasks, chunksize=1):
            rows.append(row)
            _log.info("%d/%d %s %s #%d %s: %s (%s; base %s) %.2f mm %.2f deg, %.1f s", len(rows), len(tasks),
                      row["level"], row["scene"], row["trial"], row["case"], row["status"], row["reference"],
                      row["base_status"], row["mm"], row["deg"], row["seconds"])
    wall = time.perf_counter() - start
    text = tables(rows) + "\n\n### Trials not given the expected verdict (fixture-referenced)\n\n" + details(rows)
    print(text)
    if args.out is not None:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=ROOT).stdout.strip()
        header = (f"# Online inspection against the twin of a real cell (issue 13)\n\n"
                  f"`{' '.join(['.venv/bin/python', *sys.argv])}` (commit {commit}, {platform.machine()}, "
                  f"{os.cpu_count()} cores, {wall / 60:.1f} min)\n\n" + __doc__.split("\n\n", 2)[2].strip() + "\n\n")
        out = args.out
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
