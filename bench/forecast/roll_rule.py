"""The roll rule (offline/roll_rule.py): its decision on every suite scene, and BO with and without it.

    .venv/bin/python bench/forecast/roll_rule.py --runs out/roll_rule --out bench/forecast/roll_rule.md --seeds 3 \
        [--before-tree DIR]

1. Every scene of scenes/suite/: the rule's sweep (`roll_decision`): the best forecast at the fixed
   roll and over the sweep, the gain, whether roll opens (`planner.auto_roll_gain`).
2. On the scenes where it opens (or `--only NAME...`): BO with the defaults (the rule on) against
   BO with `planner.auto_roll: false` (roll fixed at 0, as before), `--seeds` seeds each, one
   worker per plan, `--workers` plans at a time (the folders in --runs are reused: an
   interrupted run resumes). Per arm: each seed's best correct objective, the median, the roll
   of the best view and the plan's wall time. With `--before-tree DIR` (`git worktree add DIR
   e93db58`: the code before issue 26's shadows, one-imager forecast) also BO of that code, the
   same seeds. The 20 x 20 grid's best (bench/suite/results.md) gives the scale.
"""

from __future__ import annotations

import argparse
import json
import logging
import multiprocessing
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SUITE = ROOT / "scenes" / "suite"
_log = logging.getLogger("bench.forecast.roll_rule")


#: One plan: argv scene, seed, output folder, and "on"/"off" for the rule (none: the code before).
_PLAN = """
import sys
from pathlib import Path
from bestview_drake.offline.run import plan
from bestview_drake.scenario import load_scenario, overlay_of
scene, seed, out = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
values = {"seed": seed}
if len(sys.argv) > 4:
    values["planner.auto_roll"] = sys.argv[4] == "on"
scenario = load_scenario(Path(SUITE) / (scene + ".yaml"), [overlay_of(values)], "bench/forecast/roll_rule.py")
plan(scenario, "bo", out, progress=False, workers=1)
"""


def _plan(scene: str, arm: str, seed: int, out: Path, tree: Path) -> None:
    """One BO plan of a suite scene in its own process, with the code of `tree` (a worker's job)."""
    args = [scene, str(seed), str(out)] + ([] if arm == "before" else [arm])
    code = f"SUITE = {str(SUITE)!r}\n" + _PLAN
    log = out.with_suffix(".log")
    with open(log, "w") as stream:
        subprocess.run([sys.executable, "-c", code, *args], cwd=tree, env={**os.environ, "PYTHONPATH": str(tree)},
                       stdout=stream, stderr=subprocess.STDOUT, check=True)


def decisions() -> list[tuple[str, object]]:
    from bestview_drake.offline.roll_rule import roll_decision
    from bestview_drake.perception.model import part_model
    from bestview_drake.scenario import load_scenario
    from bestview_drake.views import view_sphere

    result = []
    for path in sorted(SUITE.glob("*.yaml")):
        if path.stem.endswith("_truth") or path.stem == "suite" or path.stem.startswith("."):
            continue
        scenario = load_scenario(path)
        result.append((path.stem, roll_decision(scenario, part_model(scenario), view_sphere(scenario))))
    return result


def arm(runs: Path, scene: str, rule: str, seeds: int) -> dict:
    from bestview_drake.io.views_csv import load_views_csv, objective
    from bestview_drake.offline.compare import best_correct

    best, rolls, walls = [], [], []
    for seed in range(seeds):
        folder = runs / f"{scene}_{rule}_s{seed}"
        record = best_correct(load_views_csv(folder / "views.csv"))
        best.append(objective(record) if record else 0.0)
        rolls.append(record.roll_deg if record else float("nan"))
        walls.append(json.loads((folder / "summary.json").read_text())["wall_time_s"])
    return {"best": np.array(best), "roll": np.array(rolls), "wall": np.array(walls)}


def grid_best(scene: str) -> str:
    for line in (ROOT / "bench" / "suite" / "results.md").read_text().splitlines():
        if line.startswith(f"| {scene} |"):
            return line.split("|")[2].strip()
    return "-"


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, required=True, help="plans (reused)")
    parser.add_argument("--out", type=Path, required=True, help="the Markdown table")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", nargs="+", metavar="NAME", help="plan these scenes instead of those the rule opens")
    parser.add_argument("--before-tree", type=Path, default=None,
                        help="a worktree of the code before (e93db58): BO of that code too, the same seeds")
    args = parser.parse_args()
    start = time.perf_counter()
    table = decisions()
    opened = args.only or [name for name, d in table if d.opened]
    arms = ("on", "off") + (("before",) if args.before_tree else ())
    jobs = [(scene, arm, seed, args.runs / f"{scene}_{arm}_s{seed}")
            for scene in opened for seed in range(args.seeds) for arm in arms
            if not (args.runs / f"{scene}_{arm}_s{seed}" / "summary.json").is_file()]
    if jobs:
        args.runs.mkdir(parents=True, exist_ok=True)
        with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_plan, scene, arm, seed, out, args.before_tree if arm == "before" else ROOT)
                       for scene, arm, seed, out in jobs]
            for future in futures:
                future.result()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    lines = [
        "# The roll rule: its decision per suite scene and BO with and without it",
        "",
        f"`.venv/bin/python {' '.join(['bench/forecast/roll_rule.py', *sys.argv[1:]])}` (code {commit}, "
        f"{time.perf_counter() - start:.0f} s this time; plans reused from --runs count only when made). "
        "Method: the script's docstring.",
        "",
        "## The rule's sweep",
        "",
        "`at roll`: the roll of the sweep's best (on ties, the first of -90, -45, 0, 45, 90).",
        "",
        "| scene | best forecast, roll 0 | best over the sweep | at roll (deg) | gain | roll opened |",
        "|---|---|---|---|---|---|",
        *[f"| {name} | {d.best_fixed:.3f} | {d.best_swept:.3f} | {d.best_roll_deg:.0f} | {d.gain:.2f} | "
          f"{'yes' if d.opened else 'no'} |" for name, d in table],
        "",
        f"## BO (50 views) with the rule (roll over +-90 deg) and without (roll 0), {args.seeds} seeds",
        "",
        "Wall times come from a 2-core machine shared with other work (load 7-11): they do not compare. The grid's best is bench/suite/results.md's (code 4dced31, 10 seeds' grid, the one-imager forecast does not enter it).",
        "",
        "| scene | grid's best (results.md) | arm | best objective per seed | median | best view's roll (deg) "
        "| median wall (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    names = {"on": "rule on (default)", "off": "rule off (roll 0)", "before": "code before (e93db58)"}
    for scene in opened:
        for name in arms:
            a = arm(args.runs, scene, name, args.seeds)
            lines.append(
                f"| {scene} | {grid_best(scene)} | {names[name]} | {' '.join(f'{v:.3f}' for v in a['best'])} | "
                f"{np.median(a['best']):.3f} | {' '.join(f'{v:.0f}' for v in a['roll'])} | {np.median(a['wall']):.0f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
