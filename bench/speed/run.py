"""Speed benchmark (issue 10): a view at the cost of its parts, plans on every core, plan-batch.

    .venv/bin/python bench/speed/run.py --out bench/speed/results.md [--before-tree DIR]

Rows (all on scenes/demo.yaml unless said otherwise):
1. per reachable view, one core: render + D400 effects + world cloud + match + score, timed
   stage by stage by a ViewWorker (offline/view_pipeline.py) on the reachable views of a 10 x 10
   grid; median, p10, p90;
2. `bestview plan scenes/demo.yaml --method bo` as a user runs it (a fresh process, report and
   scene.html included, default workers = cores), for `--seeds` seeds: cold (reachability not
   cached: `--no-reach-cache`) and warm (its answers cached by an earlier run), and with
   `--workers 1`; the stage times from summary.json; BO's best score against the grid's;
3. the 20 x 20 grid with `--workers 2` and `--workers 1`;
4. `bestview plan-batch` of 8 demo-sized scenarios (scenes/demo.yaml and
   scenes/demo_occluded.yaml with 4 seeds each, BO) on 1 and on 2 workers: the speed-up.
With `--before-tree DIR` (a checkout of the code before issue 10, e.g. `git worktree add DIR
4d96837`), rows 2 and 3 are also run on that code, in the same way, for the before column.

Memory: each worker's peak resident set (getrusage) from summary.json. The machine's load
average is written with the table: on a shared machine wall times are noisy.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

_log = logging.getLogger("bench.speed")
ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "scenes" / "demo.yaml"
OCCLUDED = ROOT / "scenes" / "demo_occluded.yaml"


def _bestview(args: list[str], tree: Path | None = None, env: dict | None = None) -> float:
    """Runs the CLI in a fresh process (from `tree`'s code if given); returns the wall time."""
    environment = dict(os.environ, **(env or {}))
    if tree is not None:
        environment["PYTHONPATH"] = str(tree)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "bestview_drake.cli", *args], env=environment,
                          capture_output=True, text=True, cwd=tree or ROOT)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"bestview {' '.join(args)} failed:\n{done.stderr[-2000:]}")
    return wall


def per_view(views: int) -> dict:
    """Stage times of single views on one core (this process limited to one thread)."""
    from bestview_drake.geometry.viewpoints import sphere_grid
    from bestview_drake.offline.view_pipeline import ViewTask, ViewWorker
    from bestview_drake.offline.workers import limit_threads
    from bestview_drake.scenario import load_scenario
    from bestview_drake.views import view_sphere

    limit_threads()
    scenario = load_scenario(DEMO)
    worker = ViewWorker(scenario)
    sphere = view_sphere(scenario)
    grid = sphere_grid(sphere.limits, 10, 10)
    stages: dict[str, list[float]] = {}
    done = 0
    for index, (phi, theta) in enumerate(grid):
        result = worker.run(ViewTask(index, sphere.sensor_pose(phi, theta).GetAsMatrix4()))
        if not result.reach.reachable:
            continue
        if done > 0:  # the first view pays for first-call compilation and allocations
            for name in ("render", "effects", "cloud", "match"):
                stages.setdefault(name, []).append(result.stages[name])
            stages.setdefault("total", []).append(sum(result.stages[n] for n in ("render", "effects", "cloud", "match")))
        done += 1
        if done > views:
            break
    return {name: np.array(v) for name, v in stages.items()}


def plan_runs(out: Path, seeds: list[int], tree: Path | None, cache: Path) -> dict:
    """Wall times and summaries of `bestview plan` (BO, the grid) in fresh processes."""
    env = {"BESTVIEW_CACHE": str(cache)}
    rows: dict[str, list] = {}
    new = tree is None
    for seed in seeds:
        for label, extra in (("bo, cold", ["--no-reach-cache"] if new else []),
                             ("bo, warm", []),
                             ("bo, 1 worker, warm", ["--workers", "1"])):
            if not new and label != "bo, cold":
                continue  # the old code has no cache and one worker only
            folder = out / f"{label.replace(', ', '_').replace(' ', '_')}_{seed}"
            wall = _bestview(["plan", str(DEMO), "--method", "bo", "--seed", str(seed), "--out", str(folder), *extra],
                             tree, env)
            if label == "bo, cold" and new:
                # Fill the cache for the warm runs of this seed.
                _bestview(["plan", str(DEMO), "--method", "bo", "--seed", str(seed), "--out", str(folder) + "_fill"],
                          tree, env)
            rows.setdefault(label, []).append((wall, json.loads((folder / "summary.json").read_text())))
    for label, extra in (("grid, 2 workers", ["--workers", "2"]), ("grid, 1 worker", ["--workers", "1"])):
        if not new and label != "grid, 1 worker":
            continue
        folder = out / label.replace(", ", "_").replace(" ", "_")
        wall = _bestview(["plan", str(DEMO), "--method", "grid", "--out", str(folder), *(extra if new else [])], tree, env)
        rows.setdefault(label, []).append((wall, json.loads((folder / "summary.json").read_text())))
    return rows


def batch_runs(out: Path, cache: Path, repeats: int) -> dict:
    """plan-batch of 8 scenarios on 1 and 2 workers (warm caches: the second run of each)."""
    scenarios = []
    folder = out / "batch_scenarios"
    folder.mkdir(parents=True, exist_ok=True)
    for source in (DEMO, OCCLUDED):
        for seed in range(4):
            text = source.read_text()
            path = source.parent / f".bench_{source.stem}_seed{seed}.yaml"
            path.write_text(text + f"\nseed: {seed}\n" if "\nseed:" not in text else text.replace("\nseed: 0", f"\nseed: {seed}"))
            scenarios.append(path)
    env = {"BESTVIEW_CACHE": str(cache)}
    try:
        walls = {}
        for workers in (1, 2) * repeats:  # alternate, so that a change of load hits both
            wall = _bestview(["plan-batch", *map(str, scenarios), "--method", "bo", "--workers", str(workers),
                              "--out", str(out / f"batch_{workers}")], None, env)
            walls.setdefault(workers, []).append(wall)
    finally:
        for path in scenarios:
            path.unlink(missing_ok=True)
    return walls


def _stats(values) -> str:
    values = np.asarray(values, dtype=float)
    return f"{np.median(values):.3f} ({np.percentile(values, 10):.3f} - {np.percentile(values, 90):.3f})"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="the Markdown table")
    parser.add_argument("--runs", type=Path, default=None, help="folder for the plans (default: a temporary one)")
    parser.add_argument("--seeds", type=int, default=3, help="BO seeds (default 3)")
    parser.add_argument("--views", type=int, default=30, help="views of the per-view row (default 30)")
    parser.add_argument("--before-tree", type=Path, default=None, help="a checkout of the code before issue 10")
    parser.add_argument("--skip-batch", action="store_true", help="leave out the plan-batch rows")
    parser.add_argument("--batch-repeats", type=int, default=2, help="plan-batch runs per worker count (default 2)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    runs = args.runs or Path(tempfile.mkdtemp(prefix="bench_speed_"))
    cache = runs / "cache"
    seeds = list(range(args.seeds))
    loads = []

    _log.info("per view, one core")
    stages = per_view(args.views)
    loads.append(os.getloadavg()[0])
    _log.info("plans, this code")
    after = plan_runs(runs / "after", seeds, None, cache)
    loads.append(os.getloadavg()[0])
    before = {}
    if args.before_tree:
        _log.info("plans, the code before")
        before = plan_runs(runs / "before", seeds, args.before_tree.resolve(), runs / "cache_before")
        loads.append(os.getloadavg()[0])
    batch = {} if args.skip_batch else batch_runs(runs, cache, args.batch_repeats)
    loads.append(os.getloadavg()[0])

    command = "`.venv/bin/python " + " ".join(["bench/speed/run.py", *sys.argv[1:]]) + "`"
    lines = [
        "# Speed benchmark (issue 10)", "",
        f"Command: {command}.",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average (1 min) during the run: {', '.join(f'{x:.1f}' for x in loads)}.", "",
        "## One reachable view on one core (demo, 10 x 10 grid's reachable views)", "",
        "| stage | median s (p10 - p90) | target |", "|---|---|---|",
    ]
    for name, target in (("render", ""), ("effects", ""), ("cloud", ""), ("match", ""), ("total", "<= 0.10")):
        lines.append(f"| {name} | {_stats(stages[name])} | {target} |")
    lines += ["", f"{len(stages['total'])} views (the first one, which pays for first calls, left out).", "",
              "## `bestview plan` on the demo, a fresh process each (report and scene.html included)", "",
              "| run | code | wall s, median (min - max) | seeds | views/s | reachability checks computed | "
              "best score | worker peak MB | target |", "|---|---|---|---|---|---|---|---|---|"]
    targets = {"bo, cold": "<= 10", "bo, warm": "<= 10", "grid, 2 workers": "<= 30"}
    for code, rows in (("before", before), ("after", after)):
        for label, entries in rows.items():
            walls = np.array([w for w, _ in entries])
            summaries = [s for _, s in entries]
            best = [s["best_view"]["score"] if s.get("best_view") else 0.0 for s in summaries]
            rate = [s.get("views_per_s") for s in summaries if s.get("views_per_s")]
            computed = [s.get("reachability_computed", s.get("reachability_checks")) for s in summaries]
            rss = [s.get("worker_peak_rss_mb") for s in summaries if s.get("worker_peak_rss_mb")]
            label_before = "bo" if (code == "before" and label.startswith("bo")) else label
            # Rate and worker memory exist only for runs with worker processes.
            rate_cell, rss_cell = (f"{np.median(rate):.2f}", f"{max(rss):.0f}") if rate and rss else ("-", "-")
            lines.append(
                f"| {label_before} | {code} | {np.median(walls):.1f} ({walls.min():.1f} - {walls.max():.1f}) | {len(entries)} | "
                f"{rate_cell} | {np.median(computed):.0f} | {np.median(best):.3f} ({min(best):.3f} - {max(best):.3f}) | "
                f"{rss_cell} | {targets.get(label, '') if code == 'after' else ''} |")
    lines += ["", "Where the time of the BO runs goes (after; seconds, summed over the workers; median over the runs):", "",
              "| run | " + " | ".join(("reachability", "render", "effects", "cloud", "match", "gp", "report")) + " | loop | setup |",
              "|---" * 10 + "|"]
    for label, entries in after.items():
        summaries = [s for _, s in entries]
        cells = [f"{np.median([s['stage_time_s'].get(k, 0.0) for s in summaries]):.2f}"
                 for k in ("reachability", "render", "effects", "cloud", "match", "gp", "report")]
        cells += [f"{np.median([s['loop_time_s'] for s in summaries]):.2f}", f"{np.median([s['setup_time_s'] for s in summaries]):.2f}"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    if batch:
        one, two = np.median(batch[1]), np.median(batch[2])
        lines += ["", "## `bestview plan-batch`: 8 demo-sized BO plans (demo and demo_occluded, seeds 0-3)", "",
                  "| workers | wall s (runs) | speed-up | target |", "|---|---|---|---|",
                  f"| 1 | {one:.1f} ({', '.join(f'{w:.1f}' for w in batch[1])}) | 1.00 | |",
                  f"| 2 | {two:.1f} ({', '.join(f'{w:.1f}' for w in batch[2])}) | {one / two:.2f} | >= 1.8 |"]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    _log.info("wrote %s", args.out)
    if args.runs is None:
        shutil.rmtree(runs, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
