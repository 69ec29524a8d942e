"""Benchmark of the foundation: one reachability check, one render + D400 effects + cloud.

    .venv/bin/python bench/foundation.py --out bench/foundation.md
    .venv/bin/python bench/foundation.py --only render    # the render rows only (prints them)

Checks every view of the 20 x 20 sphere grid of table 6.1 on the demo scene for reachability,
then renders the reachable ones (up to --renders) and times the depth image with the D400
effects and the world-frame point cloud. Writes a Markdown table with the command that made it.
With --only render, grid views are checked only until --renders are reachable, and only the
render rows are timed. Budgets (issue 2): reachability <= 10 ms median, render + cloud <= 80 ms
median at 1280 x 720.
"""

from __future__ import annotations

import argparse
import collections
import logging
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.config import load_scenario
from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.paths import SCENES_DIR
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.station.builder import make_station
from bestview_drake.views import view_sphere

_log = logging.getLogger("bench.foundation")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=SCENES_DIR / "demo.yaml")
    parser.add_argument("--renders", type=int, default=40, help="reachable views to render")
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    parser.add_argument("--only", choices=("all", "render"), default="all",
                        help="render: skip the reachability timings, time the render rows only")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    load_start = os.getloadavg()[0]

    scenario = load_scenario(args.scenario)
    diagram = make_station(scenario)
    sphere = view_sphere(scenario)
    checker = reachability_checker(scenario)
    grid = sphere_grid(sphere.limits, 20, 20)
    checker.check(sphere.sensor_pose(*grid[0]))  # warm-up
    results = []
    for index, (phi, theta) in enumerate(grid):
        results.append(checker.check(sphere.sensor_pose(phi, theta)))
        if args.only == "render" and sum(r.reachable for r in results) == args.renders:
            break
        if (index + 1) % 100 == 0:
            _log.info("reachability: %d/%d", index + 1, len(grid))
    times = np.array([r.time_s for r in results]) * 1000
    reasons = collections.Counter(r.reason for r in results)
    reach_times = np.array([r.time_s for r in results if r.reachable]) * 1000
    unreach_times = np.array([r.time_s for r in results if not r.reachable]) * 1000

    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    panda = plant.GetModelInstanceByName("panda")
    depth_port = diagram.GetOutputPort("camera.depth_image_ideal")
    effects_port = diagram.GetOutputPort("camera.depth_image")
    cloud_port = diagram.GetOutputPort("camera.point_cloud")
    render_ms, effects_ms, cloud_ms, total_ms, points = [], [], [], [], []
    reachable = [r for r in results if r.reachable][: args.renders]
    if reachable:  # Warm-up: the renderer's first image, the effects' compiled code.
        plant.SetPositions(plant_context, panda, reachable[-1].q)
        cloud_port.Eval(context)
    for r in reachable:
        plant.SetPositions(plant_context, panda, r.q)
        start = time.perf_counter()
        depth_port.Eval(context)
        rendered = time.perf_counter()
        effects_port.Eval(context)
        effected = time.perf_counter()
        xyzs = cloud_port.Eval(context).xyzs()
        done = time.perf_counter()
        render_ms.append(1000 * (rendered - start))
        effects_ms.append(1000 * (effected - rendered))
        cloud_ms.append(1000 * (done - effected))
        total_ms.append(1000 * (done - start))
        points.append(int(np.isfinite(xyzs[0]).sum()))

    camera = diagram.GetSubsystemByName("camera").default_depth_render_camera().core().intrinsics()
    reach_rows = [
        ("reachability check, all 400 grid views", f"{np.median(times):.1f}", f"{np.percentile(times, 90):.1f}", "<= 10"),
        ("reachability check, reachable views", _median(reach_times), _p90(reach_times), ""),
        ("reachability check, unreachable views", _median(unreach_times), _p90(unreach_times), ""),
    ]
    render_rows = [
        (f"render depth ({camera.width()}x{camera.height()})", _median(render_ms), _p90(render_ms), ""),
        ("D400 effects", _median(effects_ms), _p90(effects_ms), ""),
        ("world cloud (from the effects' depth)", _median(cloud_ms), _p90(cloud_ms), ""),
        ("render + effects + world cloud", _median(total_ms), _p90(total_ms), "<= 80"),
    ]
    rows = render_rows if args.only == "render" else reach_rows + render_rows
    command = "bench/foundation.py" + (" --only render" if args.only == "render" else "") + (
        f" --out {args.out}" if args.out else "")
    lines = [
        "# Foundation benchmark",
        "",
        f"Command: `.venv/bin/python {command}` "
        f"(scenario `{os.path.relpath(args.scenario)}`, 20 x 20 grid of table 6.1).",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}; "
        f"load average (1 min) at the start {load_start:.1f}, at the end {os.getloadavg()[0]:.1f}.",
        "",
        "| step | median ms | p90 ms | budget ms |",
        "|---|---|---|---|",
        *[f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows],
        "",
        f"Grid views{' checked' if args.only == 'render' else ''}: {len(results)}; "
        + ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items())) + ".",
        f"Rendered views: {len(total_ms)}, valid points per cloud: median {int(np.median(points)) if points else 0}.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


def _median(values) -> str:
    return f"{np.median(values):.1f}" if len(values) else "-"


def _p90(values) -> str:
    return f"{np.percentile(values, 90):.1f}" if len(values) else "-"


if __name__ == "__main__":
    sys.exit(main())
