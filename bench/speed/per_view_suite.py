"""A rendered view's cost per stage on every suite scene, one core (issue 26, point 3).

    .venv/bin/python bench/speed/per_view_suite.py --out bench/speed/per_view_suite.md \
        --csv bench/speed/per_view_suite.csv [--before bench/speed/per_view_suite_before.csv]

For each scene of scenes/suite/*.yaml (not the *_truth files) a planner worker (`ViewWorker`,
the offline planner's view pipeline: render, D400 effects, world cloud, match, then the
detectable errors) evaluates the reachable views of the 8 x 8 grid of its view sphere in grid
order until `--views` + 1 are done; the first is left out (numba kernels loaded, caches warm).
The medians of each stage's wall time (s) over those views are written per scene; "view" is
render + effects + cloud + match, the target's figure (<= 0.1 s). One thread
(`workers.limit_threads`), so the figures are one core's. The load average before and after
the run is written with the table: other work on the machine inflates the times.
With --before, the table shows a CSV of an earlier run (the same command on another commit)
next to this one. With --before-tree DIR (a checkout of the commit to compare with) each scene is
timed twice in turn, in a fresh process each: first on DIR's code (PYTHONPATH=DIR), then on this
tree's, so both see the same load.
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.offline.workers import limit_threads

STAGES = ("render", "effects", "cloud", "match", "detectable")
VIEW = ("render", "effects", "cloud", "match")
TARGET_S = 0.1

_log = logging.getLogger("bench.speed.per_view_suite")


def scene_figures(path: Path, views: int) -> dict:
    """The stage medians (s) of one scene's first `views` reachable grid views after the first."""
    from bestview_drake.geometry.viewpoints import sphere_grid
    from bestview_drake.offline.view_pipeline import ViewTask, ViewWorker
    from bestview_drake.scenario import load_scenario
    from bestview_drake.views import view_sphere

    scenario = load_scenario(path)
    worker = ViewWorker(scenario)
    sphere = view_sphere(scenario)
    times = {stage: [] for stage in STAGES}
    found, done = 0, 0
    for index, (phi, theta) in enumerate(sphere_grid(sphere.limits, 8, 8)):
        result = worker.run(ViewTask(index, sphere.sensor_pose(phi, theta).GetAsMatrix4()))
        if not result.reach.reachable:
            continue
        if done > 0:
            for stage in STAGES:
                times[stage].append(result.stages[stage])
            found += bool(result.match.found)
        done += 1
        if done > views:
            break
    view = [sum(times[s][i] for s in VIEW) for i in range(len(times["match"]))]
    row = {"scene": path.stem, "views": len(view), "found": found,
           **{stage: float(np.median(times[stage])) if times[stage] else float("nan") for stage in STAGES},
           "view": float(np.median(view)) if view else float("nan"),
           "view_p90": float(np.percentile(view, 90)) if view else float("nan")}
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="scenes/suite", type=Path, help="folder of the suite scenes")
    parser.add_argument("--views", type=int, default=12, help="views timed per scene (default 12)")
    parser.add_argument("--only", default="", help="comma-separated scene names (default all)")
    parser.add_argument("--csv", type=Path, default=None, help="write the per-scene figures here")
    parser.add_argument("--before", type=Path, default=None, help="a CSV of an earlier run, shown next to this one")
    parser.add_argument("--before-tree", type=Path, default=None,
                        help="a checkout of the commit to compare with: each scene on its code, then on this tree's")
    parser.add_argument("--before-label", default="", help="what the before figures are (a commit), for the report")
    parser.add_argument("--out", type=Path, default=None, help="write the markdown table here")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    limit_threads()
    scenes = sorted(p for p in args.scenes.glob("*.yaml") if not p.stem.endswith("_truth") and p.stem != "suite")
    if args.only:
        scenes = [p for p in scenes if p.stem in args.only.split(",")]
    load_before = os.getloadavg()
    start = time.perf_counter()
    rows, before = [], {}
    for path in scenes:
        if args.before_tree:
            before[path.stem] = _in_process(path, args.views, args.before_tree.resolve())
            row = _in_process(path, args.views, Path(__file__).resolve().parents[2])
        else:
            row = scene_figures(path, args.views)
        rows.append(row)
        _log.info("%s: view %.3f s (match %.3f s), %d views, %d found", row["scene"], row["view"], row["match"],
                  row["views"], row["found"])
    wall_s = time.perf_counter() - start
    load_after = os.getloadavg()
    if args.csv:
        _write(args.csv, rows)
        if before:
            _write(args.csv.with_name(args.csv.stem + "_before.csv"), list(before.values()))
    if args.before:
        with args.before.open() as f:
            before = {r["scene"]: r for r in csv.DictReader(f)}
    text = report(rows, before, args, load_before, load_after, wall_s)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


def _write(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _in_process(path: Path, views: int, tree: Path) -> dict:
    """`scene_figures` of one scene in a fresh process on the code of `tree` (PYTHONPATH)."""
    import json

    code = ("import json, sys; sys.argv = ['x']; from pathlib import Path; "
            f"sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); import per_view_suite as b; "
            "b.limit_threads(); "
            f"print('ROW ' + json.dumps(b.scene_figures(Path({str(path.resolve())!r}), {views})))")
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree, capture_output=True, text=True, check=True)
    line = [x for x in done.stdout.splitlines() if x.startswith("ROW ")][-1]
    row = json.loads(line[4:])
    row["tree"] = str(tree)
    return row


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def report(rows, before, args, load_before, load_after, wall_s) -> str:
    command = ".venv/bin/python bench/speed/per_view_suite.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    lines = ["# A rendered view's cost per stage on the suite scenes (one core)", "",
             f"Command: `{command}` (commit {_commit()}, {wall_s:.0f} s)",
             f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
             f"{sys.version.split()[0]}; one thread; load average (1, 5, 15 min) before "
             f"{', '.join(f'{v:.2f}' for v in load_before)}, after {', '.join(f'{v:.2f}' for v in load_after)} "
             "(other work on the machine inflates the times).", "",
             f"Per scene: the medians (s) over {args.views} reachable views of the 8 x 8 grid (the first reachable "
             "view left out). view = render + effects + cloud + match (the target: <= 0.1 s); detectable is "
             "timed apart. found: views whose match is found."
             + (f" Before: {args.before_label or 'the earlier run'}"
                + (", each scene timed on it just before this tree's run, in fresh processes." if args.before_tree
                   else ".") if before else ""), ""]
    head = "| scene | views | found | render | effects | cloud | match | view | view p90 | detectable |"
    rule = "|---|---|---|---|---|---|---|---|---|---|"
    if before:
        head += " match before | view before | found before |"
        rule += "---|---|---|"
    lines += [head, rule]
    for r in rows:
        line = (f"| {r['scene']} | {r['views']} | {r['found']} | {r['render']:.3f} | {r['effects']:.3f} | "
                f"{r['cloud']:.3f} | {r['match']:.3f} | {r['view']:.3f} | {r['view_p90']:.3f} | "
                f"{r['detectable']:.3f} |")
        if before:
            b = before.get(r["scene"])
            line += (f" {float(b['match']):.3f} | {float(b['view']):.3f} | {b['found']} |" if b else " - | - | - |")
        lines.append(line)
    met = sum(r["view"] <= TARGET_S for r in rows)
    lines += ["", f"Scenes whose median view costs <= {TARGET_S} s: {met} of {len(rows)}; median over the scenes "
              f"{np.median([r['view'] for r in rows]):.3f} s."]
    if before:
        common = [r for r in rows if r["scene"] in before]
        met_b = sum(float(before[r["scene"]]["view"]) <= TARGET_S for r in common)
        lines.append(f"Before: {met_b} of {len(common)}; median over the scenes "
                     f"{np.median([float(before[r['scene']]['view']) for r in common]):.3f} s.")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
