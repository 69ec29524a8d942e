"""The planner on the scene suite (issues 11 and 26): BO against the 20 x 20 grid on every scene.

    .venv/bin/python bench/suite/run.py --out bench/suite/results.md --seeds 10 [--four-d]

For every scene of scenes/suite/ (`--only NAME...` for some): the 20 x 20 grid once and BO with
`--seeds` seeds (default settings: 10 initial views + 40 iterations, the seen-fraction forecast,
the margin objective), all through `plan_batch` (one process per plan, `--workers` at a time,
each plan on one worker, so the wall-time ratio compares equal worker counts). With `--four-d`
also BO in the 4-D view space (roll in [-90, 90] deg, radius in [0.35, 0.65] m, 20 + 80 views)
and a random 4-D reference of `--reference` views. The plans go to --runs (reused when already
there: an interrupted benchmark resumes). Each scene's "best" is its best objective (a correct
match's score, scaled down where it cannot tell the part from its twin).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.io.views_csv import expected_objective, load_views_csv
from bestview_drake.offline.batch import PlanJob, plan_batch
from bestview_drake.offline.compare import best_correct, evaluations_to_reach

_log = logging.getLogger("bench.suite")
ROOT = Path(__file__).resolve().parents[2]
SUITE = ROOT / "scenes" / "suite"

FOUR_D = """
# bench/suite/run.py --four-d: the 4-D view space
view_sphere:
  roll_range_deg: [-90.0, 90.0]
  radius_range: [0.35, 0.65]
"""


FOUR_D_BO = """
planner:
  bo: {initial_views: 20, iterations: 80}
"""


def _variant(scene: Path, kind: str, text: str) -> Path:
    """A scenario file beside the scene's (its relative mesh paths hold) with `text` merged in."""
    path = scene.parent / f".bench_{scene.stem}_{kind}.yaml"
    path.write_text(_merge(scene.read_text(), text))
    return path


def _merge(source: str, extra: str) -> str:
    """The scenario text with extra top-level sections merged in (view_sphere, planner)."""
    import yaml

    from bestview_drake.io.typed_yaml import DrakeTagLoader

    base = yaml.load(source, Loader=DrakeTagLoader)
    more = yaml.safe_load(extra)
    lines = source.rstrip("\n").split("\n")
    for section, values in more.items():
        if section in base:  # append the keys under the existing section (indented two spaces)
            at = next(i for i, line in enumerate(lines) if line.startswith(f"{section}:"))
            if lines[at].rstrip().endswith("}") or ":" in lines[at][len(section) + 1:].strip():
                raise SystemExit(f"bench: {section} in flow style is not supported")
            for key, value in reversed(list(values.items())):
                lines.insert(at + 1, f"  {key}: {json.dumps(value)}")
        else:
            lines.append(f"{section}:")
            lines += [f"  {key}: {json.dumps(value)}" for key, value in values.items()]
    return "\n".join(lines) + "\n"


def run_missing(jobs: list[PlanJob], variants: list[Path], runs: Path, workers: int) -> int:
    """Runs the jobs whose folder holds no summary.json yet (a resumed benchmark reuses the rest),
    `workers` plans at a time, then removes the variant scenario files. Returns how many ran."""
    todo = [job for job in jobs if not (job.out_dir / "summary.json").is_file()]
    _log.info("%d plans, %d to run", len(jobs), len(todo))
    try:
        if todo:
            plan_batch(todo, runs / "_batch", workers=workers)
    finally:
        for path in variants:
            path.unlink(missing_ok=True)
    return len(todo)


def _row(folder: Path) -> dict:
    records = load_views_csv(folder / "views.csv")
    summary = json.loads((folder / "summary.json").read_text())
    best = best_correct(records)
    stages = summary.get("stage_time_s", {})
    rendered = sum(stages.get(k, 0.0) for k in ("render", "effects", "cloud", "match"))
    return {"records": records, "best": expected_objective(best) if best else 0.0, "wall": summary["wall_time_s"],
            "best_sd": best.objective_sd if best and best.objective_draws > 1 else float("nan"),
            "evaluations": summary["evaluations"], "thesis": summary.get("thesis_mode", False),
            "per_view": rendered / summary["evaluations"] if summary["evaluations"] else float("nan")}


def _figure(path: Path, rows: list[tuple]) -> None:
    """Per scene: the grid's best (bar), BO's median (dot) and range (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r[0] for r in rows]
    y = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(7, 0.35 * len(rows) + 1.2))
    ax.barh(y, [r[1] for r in rows], color="0.8", edgecolor="black", label="grid 20 x 20, best")
    ax.hlines(y, [r[3] for r in rows], [r[4] for r in rows], color="tab:blue", lw=2, label="BO, range over seeds")
    ax.plot([r[2] for r in rows], y, "o", color="tab:blue", label="BO, median")
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("best correct objective")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="the Markdown table")
    parser.add_argument("--runs", type=Path, default=ROOT / "out" / "bench_suite", help="plans (reused)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--seeds-2d", type=int, default=None,
                        help="seeds of the 2-D BO (default --seeds; 0 with --four-d: the 4-D runs and the grid only)")
    parser.add_argument("--workers", type=int, default=2, help="plans at a time")
    parser.add_argument("--only", nargs="*", default=None, help="scene names")
    parser.add_argument("--four-d", action="store_true", help="also BO in the 4-D view space")
    parser.add_argument("--reference", type=int, default=500, help="views of the random 4-D reference")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    scenes = sorted(p for p in SUITE.glob("*.yaml") if not p.stem.endswith("_truth") and p.stem != "suite")
    if args.only:
        scenes = [p for p in scenes if p.stem in args.only]
    variants = []
    jobs = []
    seeds_2d = args.seeds if args.seeds_2d is None else args.seeds_2d
    for scene in scenes:
        folder = args.runs / scene.stem
        jobs.append(PlanJob(scene, folder / "grid", "grid"))
        jobs += [PlanJob(scene, folder / f"bo_{seed}", "bo", seed) for seed in range(seeds_2d)]
        if args.four_d:
            bo4 = _variant(scene, "4d_bo", FOUR_D + FOUR_D_BO)
            ref = _variant(scene, "4d_ref", FOUR_D + f"planner:\n  random_views: {args.reference}\n")
            variants += [bo4, ref]
            jobs += [PlanJob(bo4, folder / f"bo4d_{seed}", "bo", seed) for seed in range(args.seeds)]
            jobs.append(PlanJob(ref, folder / "random4d", "random", 0))
    start = time.perf_counter()
    ran = run_missing(jobs, variants, args.runs, args.workers)
    wall = time.perf_counter() - start
    plans_s = sum(json.loads((job.out_dir / "summary.json").read_text())["wall_time_s"] for job in jobs)
    timing = (f"{wall / 60:.0f} min for the {ran} plans not reused" if ran else "every plan reused from --runs")

    lines = ["# The planner on the scene suite (issues 11 and 26)", "",
             f"Command: `.venv/bin/python {' '.join(['bench/suite/run.py', *sys.argv[1:]])}` "
             f"({timing}; the {len(jobs)} plans' wall times sum to {plans_s / 60:.0f} min; {platform.machine()}, {os.cpu_count()} cores, "
             f"load average at the end {os.getloadavg()[0]:.1f}).", ""]
    if seeds_2d:
        lines += [
            "Every plan's best is its expected best: its top 3 correct views re-scored with 4 fresh depth-noise draws "
            "each (offline/rescore.py), the best mean of 5 draws; 'noise sd' is the grid's best view's standard "
            "deviation over its 5 draws. "
            "BO: 10 initial views + 40 iterations at most (the early stop may end it sooner: 'BO views' is the median "
            "of the views it evaluated), median over the seeds; % of the grid's expected best; "
            "evaluations until 95 % / 99 % of the grid's best (median over the seeds that got there); "
            "wall time as % of the grid's (one worker each), and both in seconds (BO: median over the seeds); "
            "a rendered view's render + effects + cloud + match, the mean over the grid's rendered views. The plans run "
            f"{args.workers} at a time, so the seconds include that sharing of the cores (and the load of other "
            "work on the machine when they ran).", "",
            "| scene | grid best | noise sd | BO median | BO worst - best | median % | worst % | evals to 95 % | "
            "evals to 99 % | BO views | wall % | grid wall s | BO wall s (min - max) | s per view |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

        medians, worsts, walls, per_views = [], [], [], []
        figure_rows = []
        for scene in scenes:
            folder = args.runs / scene.stem
            grid = _row(folder / "grid")
            runs = [_row(folder / f"bo_{seed}") for seed in range(seeds_2d)]
            scores = np.array([r["best"] for r in runs])
            g = grid["best"]
            pct = 100 * scores / g if g > 0 else np.full(len(scores), np.nan)
            reach = []
            for fraction in (0.95, 0.99):
                needed = [evaluations_to_reach(r["records"], fraction * g, False) for r in runs] if g > 0 else []
                got = [n for n in needed if n is not None]
                reach.append(f"{np.median(got):.0f} ({len(got)}/{len(runs)})" if got else f"- (0/{len(runs)})")
            bo_walls = np.array([r["wall"] for r in runs])
            wall_pct = 100 * np.median(bo_walls) / grid["wall"]
            per_views.append(grid["per_view"])
            medians.append(np.median(pct))
            worsts.append(np.min(pct))
            figure_rows.append((scene.stem, g, np.median(scores), scores.min(), scores.max()))
            walls.append(wall_pct)
            views = np.median([r["evaluations"] for r in runs])
            lines.append(f"| {scene.stem} | {g:.3f} | {grid['best_sd']:.4f} | {np.median(scores):.3f} | "
                         f"{scores.min():.3f} - {scores.max():.3f} | "
                         f"{np.median(pct):.1f} | {np.min(pct):.1f} | {reach[0]} | {reach[1]} | {views:.0f} | {wall_pct:.0f} | "
                         f"{grid['wall']:.1f} | {np.median(bo_walls):.1f} ({bo_walls.min():.1f} - {bo_walls.max():.1f}) | "
                         f"{grid['per_view']:.3f} |")
        lines += ["", f"Over the {len(scenes)} scenes: median of the per-scene medians {np.nanmedian(medians):.1f} %, "
                  f"scenes with median >= 99 %: {sum(m >= 99 for m in medians)}/{len(scenes)}, "
                  f"with worst seed >= 90 %: {sum(w >= 90 for w in worsts)}/{len(scenes)}, "
                  f"wall <= 25 % of the grid's: {sum(w <= 25 for w in walls)}/{len(scenes)}; "
                  f"seconds per rendered view over the scenes: median {np.median(per_views):.3f}, "
                  f"range {np.min(per_views):.3f} - {np.max(per_views):.3f}."]
        figure = args.out.with_name(args.out.stem + "_scenes.png")
        _figure(figure, figure_rows)
        lines += ["", f"![grid best and BO per scene]({figure.name})", "",
                  f"*Figure: per scene, the 20 x 20 grid's best correct objective (black bar) and BO's median "
                  f"(blue dot) with its range over {seeds_2d} seeds (blue line).*"]
    if args.four_d:
        lines += ["", "## 4-D (roll in [-90, 90] deg, radius in [0.35, 0.65] m)", "",
                  f"BO 20 + 80 views in 4-D, median over the seeds; the random 4-D reference: {args.reference} views"
                  + (" (issue 26 asks for 2,000; fewer here for time)." if args.reference < 2000 else ".")
                  + " Every best is an expected objective: the mean of its 5 noise draws (the re-scoring).", "",
                  "| scene | 2-D grid best | 4-D BO median | 4-D BO worst - best | median >= 2-D grid | "
                  "4-D random best | BO median % of random | worst % of random | BO wall s (median) | random wall s |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        beats, of_random, worst_of_random, blind = 0, [], [], []
        for scene in scenes:
            folder = args.runs / scene.stem
            g = _row(folder / "grid")["best"]
            rows = [_row(folder / f"bo4d_{seed}") for seed in range(args.seeds)]
            runs = np.array([r["best"] for r in rows])
            ref = _row(folder / "random4d")
            if g <= 0 and ref["best"] <= 0 and runs.max() <= 0:  # no method found a correct view
                blind.append(scene.stem)
            beats += g > 0 and np.median(runs) >= g
            of_random.append(100 * np.median(runs) / ref["best"] if ref["best"] > 0 else np.nan)
            worst_of_random.append(100 * runs.min() / ref["best"] if ref["best"] > 0 else np.nan)
            lines.append(f"| {scene.stem} | {g:.3f} | {np.median(runs):.3f} | {runs.min():.3f} - {runs.max():.3f} | "
                         f"{('yes' if np.median(runs) >= g else 'no') if g > 0 else '-'} | {ref['best']:.3f} | {of_random[-1]:.1f} | "
                         f"{worst_of_random[-1]:.1f} | {np.median([r['wall'] for r in rows]):.1f} | {ref['wall']:.1f} |")
        told = len(scenes) - len(blind)
        lines += ["", f"4-D BO (median over {args.seeds} seeds) reaches the 2-D grid's best on {beats}/{told} "
                  f"scenes; >= 98 % of the random reference on {sum(p >= 98 for p in of_random)}/{told} "
                  f"(the worst seed: on {sum(p >= 98 for p in worst_of_random)}/{told})"
                  + (f"; no method finds a correct view of {', '.join(blind)} (left out of the counts)." if blind else ".")]
    args.out.write_text("\n".join(lines) + "\n")
    _log.info("wrote %s", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
