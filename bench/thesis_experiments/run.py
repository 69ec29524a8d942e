"""The thesis's experiments of chapter 6 on our demo cell, BO against the sphere grid.

    .venv/bin/python bench/thesis_experiments/run.py --out bench/thesis_experiments/results.md

- table 6.3: BO (10 seeds) vs the 20 x 20 grid on scenes/demo.yaml;
- table 6.5: the same on scenes/demo_occluded.yaml;
- 6.5.1: UCB alpha 1e3 / 1e4 / 1e5 (kappa = alpha / std(costs), see optimization/bo.py);
- 6.5.2: J1 vs J2;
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
import logging
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.config import load_scenario
from bestview_drake.offline.compare import best_correct, evaluations_to_reach
from bestview_drake.offline.run import plan
from bestview_drake.paths import SCENES_DIR

_log = logging.getLogger("bench.thesis")


def _variant(scenario, seed=None, **changes):
    planner = scenario.planner
    bo = dataclasses.replace(planner.bo, **{k: v for k, v in changes.items() if k in ("alpha", "thesis_mode")})
    cost = dataclasses.replace(planner.cost, **({"function": changes["cost"]} if "cost" in changes else {}))
    planner = dataclasses.replace(planner, bo=bo, cost=cost)
    return dataclasses.replace(scenario, planner=planner, seed=scenario.seed if seed is None else seed)


def _run(scenario, method, folder: Path):
    result = plan(scenario, method, folder, progress=False)
    best = best_correct(result.records)
    return {
        "records": result.records,
        "score": best.score if best else 0.0,
        "phi": best.phi_deg if best else float("nan"),
        "theta": best.theta_deg if best else float("nan"),
        "evaluations": result.summary["evaluations"],
        "wall": result.summary["wall_time_s"],
        "thesis": scenario.planner.bo.thesis_mode,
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
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    sensitivity = args.sensitivity_seeds or args.seeds
    start = time.perf_counter()
    sections = []
    for name in ("demo", "demo_occluded"):
        scenario = load_scenario(SCENES_DIR / f"{name}.yaml")
        _log.info("%s: grid", name)
        grid = _run(scenario, "grid", args.runs / name / "grid")
        rows = [_grid_row(grid)]
        groups = [("BO, J2, alpha 1e4 (ours: known constraint)", {}, args.seeds)]
        if name == "demo":
            groups += [
                ("BO, J2, alpha 1e4, thesis penalty mode", {"thesis_mode": True}, sensitivity),
                ("BO, J2, alpha 1e3", {"alpha": 1e3}, sensitivity),
                ("BO, J2, alpha 1e5", {"alpha": 1e5}, sensitivity),
                ("BO, J1, alpha 1e4", {"cost": "J1"}, sensitivity),
            ]
        for label, changes, seeds in groups:
            runs = []
            for seed in range(seeds):
                _log.info("%s: %s, seed %d", name, label, seed)
                tag = "_".join(f"{k}{v}" for k, v in changes.items()) or "default"
                runs.append(_run(_variant(scenario, seed, **changes), "bo", args.runs / name / f"bo_{tag}_{seed}"))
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
