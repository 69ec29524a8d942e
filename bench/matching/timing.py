"""Match and training times on a quiet machine, for the views of run.py's views.csv that see >= 30 %.

    /tmp/venv/bin/python bench/matching/timing.py --views bench/matching/views.csv --out bench/matching/timing.md

Timing needs a machine without other load (run.py takes half an hour, others share the cores), so
it is measured apart from the accuracy: each selected demo view is scanned again (the scan is
deterministic for the scenario's seed) and matched by each backend (ours with the region of
interest `--repeats` times, keeping the fastest). The table gives medians over the views of the
wall time and of the process's CPU time (all threads; Open3D's normals and ICP use both cores), with
the load average before and after: when other work shares the cores, the CPU time is the better
guide.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.config import load_scenario, pose
from bestview_drake.io.meshes import load_mesh
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.matcher import match_surface, nominal_roi
from bestview_drake.perception.model import build_model
from bestview_drake.planning.reachability import ReachabilityChecker
from bestview_drake.sensing.scan import take_scan
from bestview_drake.station.builder import make_station
from bestview_drake.views import view_sphere


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=Path, default=Path("bench/matching/views.csv"), help="run.py's views.csv")
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    parser.add_argument("--repeats", type=int, default=3, help="matches per view and backend (default 3)")
    parser.add_argument("--max-views", type=int, default=15, help="views to time (default 15)")
    parser.add_argument("--opencv", action="store_true", help="time OpenCV's PPF too (slow)")
    args = parser.parse_args()
    load_before = os.getloadavg()
    with args.views.open() as f:
        rows = [r for r in csv.DictReader(f) if r["part"] == "demo_part" and r["backend"] == "ppf"
                and float(r["visible"]) >= 0.3]
    rows = rows[:: max(1, len(rows) // args.max_views)][: args.max_views]
    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=None)
    X_WP = pose(scenario.part.X_WP).GetAsMatrix4()
    diagram = make_station(scenario)
    context = diagram.CreateDefaultContext()
    checker = ReachabilityChecker(diagram, scenario.reachability, scenario.robot.q_home, scenario.seed)
    sphere = view_sphere(scenario)
    variants = [("ours, region of interest", "ppf", True), ("ours, whole scan", "ppf", False)]
    if args.opencv:
        variants.append(("OpenCV PPF, region of interest", "opencv", True))
    train = {}
    times = {label: [] for label, _, _ in variants}
    cpu = {label: [] for label, _, _ in variants}
    backends = {}
    for name in {b for _, b, _ in variants}:
        config = dataclasses.replace(scenario.matching, backend=name)
        start = time.perf_counter()
        model = build_model(mesh, config)
        built = time.perf_counter() - start
        backends[name] = (model, config, make_backend(model, config))
        train[name] = getattr(backends[name][2], "train_time_s", built)
    for row in rows:
        X_WS = sphere.sensor_pose(math.radians(float(row["phi_deg"])), math.radians(float(row["theta_deg"])))
        reach = checker.check(X_WS)
        if not reach.reachable:
            continue
        scan = take_scan(diagram, context, reach.q)
        for label, name, crop in variants:
            model, config, backend = backends[name]
            roi = nominal_roi(model, X_WP, config) if crop else None
            runs = []
            for _ in range(args.repeats if name == "ppf" and crop else 1):
                start = time.process_time()
                wall = match_surface(model, scan.p_WQ, None, scan.X_WS.translation(), config, roi, backend).time_s
                runs.append((wall, time.process_time() - start))
            wall, used = min(runs)
            times[label].append(wall)
            cpu[label].append(used)
    load_after = os.getloadavg()
    command = "/tmp/venv/bin/python bench/matching/timing.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    lines = ["# Surface matching: times", "", f"Command: `{command}`",
             f"{len(times[variants[0][0]])} demo views that see >= 30 % of the part (1280 x 720 D415 scans, "
             f"about {int(len(scan.p_WQ) / 1000)}k valid points); {os.cpu_count()} cores; load average "
             f"{load_before[0]:.2f} before, {load_after[0]:.2f} after (1 min).", "",
             "| backend | median wall s | max wall s | median CPU s |", "|---|---|---|---|"]
    lines += [f"| {label} | {np.median(t):.3f} | {np.max(t):.3f} | {np.median(cpu[label]):.3f} |"
              for label, t in times.items() if t]
    lines += ["", "| backend | training s |", "|---|---|"]
    lines += [f"| {name} | {t:.2f} |" for name, t in train.items()]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
