"""A quick check of the fixture referencing: correct, 3 mm wrong and absent parts at an error level.

    .venv/bin/python bench/inspection/fixture_check.py --trials 10 --out bench/inspection/fixture_check.md

For each scene (the demo, and a suite scene with its _truth.yaml's obstacles) and trial t, the twin
of the real cell is built with the error level's errors drawn from seed t + 1 (`errors: {level}`),
and the part either correctly mounted, 3 mm off its nominal pose (a seeded random direction), or
absent. The inspection runs without the mapping (no OctoMap: the motion is planned on the CAD; the
scenes' unknown boxes are left out, they are the mapping's test, not this one) on a hand-made plan
of the scene's best views (the demo's: tests/test_online_inspection.py's; the suite scene's: the
best of `bestview plan SCENE --method bo`). Each verdict gives both deviations; the base-frame
verdict is the same judgement (`verdict.judge`, same uncertainty rule: the base frame carries the
reported sensor pose's sigma, `inspection.fixture.sensor_pose_sigma_mm` / `_deg`) of the base-frame
deviation, i.e. what the inspection would say without the fixture referencing; "value alone" judges
the base-frame value without an interval (what the inspection said before issue 13). Reports per scene and case the
verdicts of both, the deviations (median, range), the error of the fixture-referenced distance
against the truth, its reported sigma (the fit's and the systematic term), the fixture-referenced
angle (the true one is 0), the fixture's correction at the part, and the wall time per trial.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import platform
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.online.manual_plan import write_manual_plan
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import load_plan
from bestview_drake.online.sequence import inspect, part_model
from bestview_drake.online.verdict import judge
from bestview_drake.online.verdict_file import MISSING
from bestview_drake.paths import SCENES_DIR
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.twin.cell import real_cell
from bestview_drake.twin.sim import SimCell
from bestview_drake.twin.truth import ErrorsConfig, TruthConfig

_log = logging.getLogger("bench.fixture_check")

#: (scenario, views (phi, theta, score) best first).
SCENES = {
    "demo": (SCENES_DIR / "demo.yaml", [(55, -116, 0.30), (55, -96, 0.29), (45, -116, 0.28)]),
    # The best three of `bestview plan scenes/suite/bracket_plate_left.yaml --method bo --workers 1`.
    "bracket_plate_left": (SCENES_DIR / "suite" / "bracket_plate_left.yaml",
                           [(49.5, -144.4, 0.452), (74.9, -141.0, 0.449), (71.3, -144.6, 0.443)]),
}
CASES = ("correct", "3 mm", "absent")


def truth_of(scenario, case: str, level: str, seed: int) -> tuple[TruthConfig, float]:
    """The truth of a trial and the true deviation's distance, mm (NaN when absent)."""
    truth = TruthConfig(errors=ErrorsConfig(level=level), seed=seed)
    if case == "absent":
        return dataclasses.replace(truth, part_present=False), float("nan")
    if case == "correct":
        return truth, 0.0
    direction = np.random.default_rng([seed, 13]).normal(size=3)
    offset = 0.003 * direction / np.linalg.norm(direction)
    X_WP = pose(scenario.part.X_WP) @ RigidTransform(offset)
    return dataclasses.replace(truth, part_X_WP=Transform(X_WP)), 3.0


def run_scene(name: str, trials: int, level: str) -> list[dict]:
    path, plan_views = SCENES[name]
    scenario = load_scenario(path)
    config = dataclasses.replace(scenario.inspection, scan=dataclasses.replace(scenario.inspection.scan, waypoints=[]))
    scenario = dataclasses.replace(scenario, inspection=config)
    checker = reachability_checker(scenario)
    with tempfile.TemporaryDirectory(prefix="fixture_check_") as plan_dir:
        write_manual_plan(scenario, plan_views, plan_dir, checker)
        views = load_plan(plan_dir)
    scene = PlanningScene(scenario, config.motion.margin_m)
    model = part_model(scenario)
    tol = config.tolerance
    rows = []
    for trial in range(trials):
        for case in CASES:
            truth, true_mm = truth_of(scenario, case, level, trial + 1)
            start = time.perf_counter()
            cell = SimCell(real_cell(scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
            verdict = inspect(scenario, views, cell.robot, cell.camera, config=config, scene=scene,
                              reach_check=checker.check, model=model).verdict
            base, fixture = verdict.deviation_base, verdict.deviation_fixture
            base_status = (MISSING if verdict.status == MISSING else verdict.status if base is None
                           else judge(base, tol.translation_mm, tol.rotation_deg, config.uncertainty_sigmas)[0])
            value_status = (MISSING if verdict.status == MISSING else verdict.status if base is None
                            else judge(base, tol.translation_mm, tol.rotation_deg, 0.0)[0])
            row = dict(scene=name, case=case, trial=trial, status=verdict.status, reference=verdict.reference or "-",
                       base_status=base_status, value_status=value_status, true_mm=true_mm,
                       fixture_mm=np.nan if fixture is None else fixture.distance_mm,
                       fixture_deg=np.nan if fixture is None else fixture.angle_deg,
                       sigma_mm=np.nan if verdict.deviation is None else verdict.deviation.distance_sigma_mm,
                       base_mm=np.nan if base is None else base.distance_mm,
                       base_sigma_mm=np.nan if base is None else base.distance_sigma_mm,
                       correction_mm=np.nan if verdict.fixture is None else verdict.fixture.correction_mm,
                       seconds=time.perf_counter() - start)
            rows.append(row)
            _log.info("%s %s #%d: %s (%s; base frame %s), fixture %.2f mm (sigma %.3f), base %.2f mm, %.1f s",
                      name, case, trial, row["status"], row["reference"], base_status, row["fixture_mm"],
                      row["sigma_mm"], row["base_mm"], row["seconds"])
    return rows


def _range(values) -> str:
    values = np.asarray([v for v in values if np.isfinite(v)])
    if not len(values):
        return "-"
    return f"{np.median(values):.2f} ({values.min():.2f} - {values.max():.2f})"


def table(rows: list[dict]) -> str:
    lines = ["| scene | case | n | verdicts, fixture-referenced | verdicts, base frame | base frame, value alone | "
             "fixture deviation mm | its error mm | sigma mm | fixture angle deg | base deviation mm | base sigma mm | "
             "correction mm | s/trial |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for scene in dict.fromkeys(r["scene"] for r in rows):
        for case in CASES:
            group = [r for r in rows if r["scene"] == scene and r["case"] == case]
            if not group:
                continue
            count = lambda key: ", ".join(f"{k} {v}" for k, v in sorted(Counter(r[key] for r in group).items()))  # noqa: E731
            errors = [abs(r["fixture_mm"] - r["true_mm"]) for r in group]
            lines.append(
                f"| {scene} | {case} | {len(group)} | {count('status')} | {count('base_status')} | "
                f"{count('value_status')} | "
                f"{_range(r['fixture_mm'] for r in group)} | {_range(errors)} | {_range(r['sigma_mm'] for r in group)} | "
                f"{_range(r['fixture_deg'] for r in group)} | "
                f"{_range(r['base_mm'] for r in group)} | {_range(r['base_sigma_mm'] for r in group)} | "
                f"{_range(r['correction_mm'] for r in group)} | "
                f"{np.mean([r['seconds'] for r in group]):.1f} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--level", default="realistic", choices=("none", "realistic", "severe"))
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    for name in ("bestview_drake",):
        logging.getLogger(name).setLevel(logging.ERROR)
    start = time.perf_counter()
    rows = [row for name in args.scenes for row in run_scene(name, args.trials, args.level)]
    text = table(rows)
    print(text)
    if args.out is not None:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        header = (f"# Fixture referencing, {args.level} level\n\n`{' '.join(['.venv/bin/python', *sys.argv])}` "
                  f"(commit {commit}, {platform.machine()}, {time.perf_counter() - start:.0f} s)\n\n")
        write_text_atomic(args.out, header + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
