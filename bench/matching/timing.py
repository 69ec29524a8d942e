"""Match times of ours (and OpenCV's PPF), for the views of run.py's views.csv that see >= 30 %.

    .venv/bin/python bench/matching/timing.py --views bench/matching/views.csv --out bench/matching/timing.md

Timing is measured apart from the accuracy run (run.py takes half an hour, and other work shares
the cores): each selected demo view is scanned again (the scan is deterministic for the scenario's
seed), by the scenario's D415 at 1280 x 720 and by the same camera at 640 x 480, and matched by
each variant `--repeats` times, keeping the fastest per view: ours on the region of interest of the
1280 x 720 scan (the offline planner's use), ours on the whole 1280 x 720 and 640 x 480 scans, and
optionally OpenCV's PPF on the region of interest. The tables give, over the views, the median and
the 10th / 90th percentiles of the wall time, the median of the process's CPU time (all threads),
and the recall (ADD < 0.1 d against the nominal pose) of the timed matches. The load average is
sampled before, after each view and after the run: when other work shares the cores, the wall
times are inflated.

The first match of a process is timed apart (it is not in the tables): the compiled kernels
(numba) are loaded from their on-disk cache, or compiled when the cache is empty; a child process
times both, with the package's cache and with an empty NUMBA_CACHE_DIR.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bestview_drake.io.meshes import load_mesh
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception import metrics
from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.matcher import match_surface, nominal_roi
from bestview_drake.perception.model import build_model
from bestview_drake.planning.reachability import ReachabilityChecker
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.sensing.scan import take_scan
from bestview_drake.station.builder import make_station
from bestview_drake.views import view_sphere

# (label, backend, resolution, region of interest)
VARIANTS = [("ours, region of interest, 1280 x 720", "ppf", (1280, 720), True),
            ("ours, whole scan, 1280 x 720", "ppf", (1280, 720), False),
            ("ours, whole scan, 640 x 480", "ppf", (640, 480), False)]
OPENCV = ("OpenCV PPF, region of interest, 1280 x 720", "opencv", (1280, 720), True)

# The child process that times a first match (region of interest): argv = cloud .npz; prints the seconds.
_FIRST_CALL = """
import sys, time, numpy as np
from pathlib import Path
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.io.meshes import load_mesh
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.matcher import match_surface, nominal_roi
from bestview_drake.perception.model import build_model
scenario = load_scenario(SCENES_DIR / "demo.yaml")
mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=None)
model = build_model(mesh, scenario.matching)
roi = nominal_roi(model, pose(scenario.part.X_WP).GetAsMatrix4(), scenario.matching)
data = np.load(sys.argv[1])
start = time.perf_counter()
match_surface(model, data["p"], None, data["v"], scenario.matching, roi)
print(time.perf_counter() - start)
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=Path, default=Path("bench/matching/views.csv"), help="run.py's views.csv")
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    parser.add_argument("--title", default="Surface matching: times", help="heading of the Markdown section")
    parser.add_argument("--repeats", type=int, default=3, help="matches per view and variant, fastest kept (default 3)")
    parser.add_argument("--max-views", type=int, default=15, help="views to time (default 15)")
    parser.add_argument("--opencv", action="store_true", help="time OpenCV's PPF too (slow)")
    args = parser.parse_args()
    loads = [os.getloadavg()[0]]
    with args.views.open() as f:
        rows = [r for r in csv.DictReader(f) if r["part"] == "demo_part" and r["backend"] == "ppf"
                and float(r["visible"]) >= 0.3]
    rows = rows[:: max(1, len(rows) // args.max_views)][: args.max_views]
    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=None)
    X_WP = pose(scenario.part.X_WP).GetAsMatrix4()
    variants = VARIANTS + ([OPENCV] if args.opencv else [])
    stations = {}
    for resolution in {v[2] for v in variants}:
        sensor = dataclasses.replace(scenario.sensor, width=resolution[0], height=resolution[1])
        diagram = make_station(dataclasses.replace(scenario, sensor=sensor))
        stations[resolution] = (diagram, diagram.CreateDefaultContext())
    diagram, _ = stations[(1280, 720)]
    checker = ReachabilityChecker(diagram, scenario.reachability, scenario.robot.q_home, scenario.seed)
    sphere = view_sphere(scenario)
    train, backends = {}, {}
    for name in {v[1] for v in variants}:
        config = dataclasses.replace(scenario.matching, backend=name)
        start = time.perf_counter()
        model = build_model(mesh, config)
        built = time.perf_counter() - start
        backends[name] = (model, config, make_backend(model, config))
        train[name] = getattr(backends[name][2], "train_time_s", built)
    wall = {v[0]: [] for v in variants}
    cpu = {v[0]: [] for v in variants}
    ok = {v[0]: [] for v in variants}
    points = {resolution: [] for resolution in stations}
    first_call_s = math.nan
    for row in rows:
        X_WS = sphere.sensor_pose(math.radians(float(row["phi_deg"])), math.radians(float(row["theta_deg"])))
        reach = checker.check(X_WS)
        if not reach.reachable:
            continue
        scans = {resolution: take_scan(d, c, reach.q) for resolution, (d, c) in stations.items()}
        for resolution, scan in scans.items():
            points[resolution].append(len(scan.p_WQ))
        for label, name, resolution, crop in variants:
            model, config, backend = backends[name]
            scan = scans[resolution]
            roi = nominal_roi(model, X_WP, config) if crop else None
            if math.isnan(first_call_s):  # loads (or compiles) the kernels: kept out of the tables
                first_call_s = match_surface(model, scan.p_WQ, None, scan.X_WS.translation(), config, roi,
                                             backend).time_s
            runs = []
            for _ in range(args.repeats if name == "ppf" else 1):
                start = time.process_time()
                match = match_surface(model, scan.p_WQ, None, scan.X_WS.translation(), config, roi, backend)
                runs.append((match.time_s, time.process_time() - start, match.X_CP))
            fastest = min(runs, key=lambda r: r[0])
            wall[label].append(fastest[0])
            cpu[label].append(fastest[1])
            ok[label].append(metrics.add(fastest[2], X_WP, model.p_PD) < 0.1 * model.diameter_m)
        loads.append(os.getloadavg()[0])
    cold, warm = _first_calls(scans[(1280, 720)])
    command = ".venv/bin/python bench/matching/timing.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    during = loads[1:-1] or loads
    lines = [f"## {args.title}", "", f"Command: `{command}`", "",
             f"{len(wall[variants[0][0]])} demo views that see >= 30 % of the part (D415 scans: 1280 x 720 with "
             f"about {int(np.median(points[(1280, 720)]) / 1000)}k valid points, 640 x 480 with about "
             f"{int(np.median(points[(640, 480)]) / 1000)}k); each variant {args.repeats} times per view, the fastest "
             f"kept. Machine: {os.cpu_count()} cores, shared with other agents working at the same time; load average "
             f"(1 min) {loads[0]:.2f} before, {np.mean(during):.2f} mean and {np.max(during):.2f} max during the run, "
             f"{loads[-1]:.2f} after.", "",
             "| variant | median wall s | p10 wall s | p90 wall s | max wall s | median CPU s | recall |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {label} | {np.median(t):.3f} | {np.percentile(t, 10):.3f} | {np.percentile(t, 90):.3f} | "
              f"{np.max(t):.3f} | {np.median(cpu[label]):.3f} | {sum(ok[label])} of {len(ok[label])} |"
              for label, t in wall.items() if t]
    lines += ["", f"First match of a process, region of interest (not in the table above): {first_call_s:.2f} s in this "
              f"run; in a child process, {warm:.2f} s with the compiled kernels' on-disk cache and {cold:.2f} s with "
              "an empty cache (numba compiles them).", "", "| backend | training s |", "|---|---|"]
    lines += [f"| {name} | {t:.2f} |" for name, t in sorted(train.items())]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


def _first_calls(scan) -> tuple[float, float]:
    """Seconds of a first match (region of interest) in a fresh process: (empty numba cache, the cache on disk)."""
    with tempfile.TemporaryDirectory() as folder:
        cloud = Path(folder) / "scan.npz"
        np.savez(cloud, p=scan.p_WQ, v=scan.X_WS.translation())
        times = []
        for cache in (str(Path(folder) / "numba"), None):
            env = dict(os.environ)
            if cache:
                env["NUMBA_CACHE_DIR"] = cache
            result = subprocess.run([sys.executable, "-c", _FIRST_CALL, str(cloud)], env=env, check=True,
                                    capture_output=True, text=True)
            times.append(float(result.stdout.split()[-1]))
    return times[0], times[1]


if __name__ == "__main__":
    sys.exit(main())
