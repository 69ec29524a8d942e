"""The thesis's experiments of chapter 6 on our demo cell, BO against the sphere grid.

    .venv/bin/python bench/thesis_experiments/run.py --out bench/thesis_experiments/results.md

- table 6.3: BO (10 seeds) vs the 20 x 20 grid on scenes/demo.yaml;
- table 6.5: the same on scenes/demo_occluded.yaml;
- 6.5.1: UCB alpha 1e3 / 1e4 / 1e5 (kappa = alpha / std(costs), see optimization/bo.py);
- 6.5.2: J1 vs J2;
(`--reuse` reads the runs already in --runs, so an interrupted benchmark resumes.)
- and the thesis's penalty mode (unreachable views fed to the GP) beside our known constraint.

Each BO figure is the median over the seeds. "score" is the best correct score (a match whose
ADD is under 0.1 x the part's diameter); "% of grid" compares it with the grid's best correct
score; "evals to 95% / 99%" counts the evaluations until a correct score >= that fraction of the
grid's best (median over the seeds that got there, and how many did). The runs' folders go to
--runs (not committed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.io.views_csv import load_views_csv
from bestview_drake.offline.compare import best_correct, evaluations_to_reach
from bestview_drake.offline.run import plan
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario
from bestview_drake.scenario.planner import BoConfig

_log = logging.getLogger("bench.thesis")


def _variant(scenario, seed: int, alpha: float, cost: str, thesis: bool):
    planner = scenario.planner
    bo = dataclasses.replace(planner.bo, alpha=alpha, thesis_mode=thesis)
    planner = dataclasses.replace(planner, bo=bo, cost=dataclasses.replace(planner.cost, function=cost))
    return dataclasses.replace(scenario, planner=planner, seed=seed)


def _run(scenario, method, folder: Path, reuse: bool):
    """Runs the planner into `folder`, or reads the run already there when `reuse` is set."""
    if reuse and (folder / "summary.json").is_file():
        records = load_views_csv(folder / "views.csv")
        summary = json.loads((folder / "summary.json").read_text())
    else:
        result = plan(scenario, method, folder, progress=False)
        records, summary = result.records, result.summary
    best = best_correct(records)
    return {
        "records": records,
        "score": best.score if best else 0.0,
        "phi": best.phi_deg if best else float("nan"),
        "theta": best.theta_deg if best else float("nan"),
        "evaluations": summary["evaluations"],
        "wall": summary["wall_time_s"],
        "thesis": summary.get("thesis_mode", False),
    }


def _bo_row(label, runs, grid):
    scores = np.array([r["score"] for r in runs])
    walls = np.array([r["wall"] for r in runs])
    cells = [label, f"{len(runs)}", f"{np.median(scores):.3f}", f"{scores.min():.3f} - {scores.max():.3f}",
             f"{100 * np.median(scores) / grid['score']:.1f}%" if grid["score"] else "-",
             f"{np.median([r['evaluations'] for r in runs]):.0f}", f"{np.median(walls):.1f}",
             f"{100 * np.median(walls) / grid['wall']:.1f}%"]
    for fraction in (0.95, 0.99):
        needed = [evaluations_to_reach(r["records"], fraction * grid["score"], r["thesis"]) for r in runs]
        reached = [n for n in needed if n is not None]
        cells.append(f"{np.median(reached):.0f} ({len(reached)}/{len(runs)})" if reached else f"- (0/{len(runs)})")
    best = max(runs, key=lambda r: r["score"])
    cells.append(f"{best['phi']:.0f}, {best['theta']:.0f}")
    return "| " + " | ".join(cells) + " |"


HEADER = [
    "| run | seeds | best correct score (median) | range | % of grid | evaluations | wall s (median) | % of grid time | evals to 95% | evals to 99% | best phi, theta (deg) |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
]


def _grid_row(grid):
    return (f"| grid 20 x 20 | - | {grid['score']:.3f} | - | 100% | {grid['evaluations']} | {grid['wall']:.1f} | 100% | - | - | "
            f"{grid['phi']:.0f}, {grid['theta']:.0f} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--sensitivity-seeds", type=int, default=None, help="seeds of the alpha and J1 runs (default --seeds)")
    parser.add_argument("--runs", type=Path, default=Path("out/thesis_experiments"))
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--scenes", nargs="+", default=["demo", "demo_occluded"], help="scenario names in scenes/")
    parser.add_argument("--reuse", action="store_true", help="read runs already in --runs instead of running them again")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    sensitivity = args.sensitivity_seeds or args.seeds
    start = time.perf_counter()
    sections = []
    default_alpha = BoConfig().alpha
    for name in args.scenes:
        scenario = load_scenario(SCENES_DIR / f"{name}.yaml")
        _log.info("%s: grid", name)
        grid = _run(scenario, "grid", args.runs / name / "grid", args.reuse)
        rows = [_grid_row(grid)]
        # (label, alpha, cost function, thesis penalty mode, seeds)
        groups = [
            (f"BO, J2, alpha {default_alpha:.0e} (default; ours: known constraint)", default_alpha, "J2", False, args.seeds),
            ("BO, J2, alpha 1e4 (the thesis's value)", 1e4, "J2", False, args.seeds),
        ]
        if name == "demo":
            groups += [
                ("BO, J2, alpha 1e4, thesis penalty mode", 1e4, "J2", True, sensitivity),
                ("BO, J2, alpha 1e3", 1e3, "J2", False, sensitivity),
                ("BO, J1, alpha 1e4", 1e4, "J1", False, sensitivity),
                ("BO, J1, alpha 1e5", 1e5, "J1", False, sensitivity),
            ]
        for label, alpha, cost, thesis, seeds in groups:
            runs = []
            for seed in range(seeds):
                _log.info("%s: %s, seed %d", name, label, seed)
                folder = args.runs / name / f"bo_alpha{alpha:g}_{cost}{'_thesis' if thesis else ''}_{seed}"
                runs.append(_run(_variant(scenario, seed, alpha, cost, thesis), "bo", folder, args.reuse))
            rows.append(_bo_row(label, runs, grid))
        sections.append((name, rows))
    lines = [
        "# The thesis's experiments (chapter 6) on the demo cell",
        "",
        "Command: `.venv/bin/python bench/thesis_experiments/run.py --out bench/thesis_experiments/results.md"
        f" --seeds {args.seeds} --sensitivity-seeds {sensitivity}`",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}; total {time.perf_counter() - start:.0f} s.",
        "",
        "Budget: 10 initial views + 40 iterations (table 6.2); J2 with table 6.4's multipliers; UCB with",
        "kappa = alpha / std(observed costs). Scores count only correct matches (ADD < 0.1 d).",
        f"Wall times: the machine may be shared with other jobs (load average at the end {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores), so compare ratios.",
        "The thesis (HALCON, its own cell): BO 0.552 at (55, 244) vs grid 0.541 at (72, 262), 50 vs 400 evaluations.",
        "",
    ]
    for name, rows in sections:
        lines += [f"## scenes/{name}.yaml", "", *HEADER, *rows, ""]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
