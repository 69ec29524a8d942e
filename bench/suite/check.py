"""Checks every suite scene on a coarse grid: reachable views and the part's visible pixels.

    .venv/bin/python bench/suite/check.py --out bench/suite

writes `checks.md` (the table per scene) and `checks.csv` (one row per scene and view). A view is
checked with the project's reachability (Drake IK, clearance 10 mm) and, when reachable, rendered
without sensor noise; its visible part pixels are those whose point lies on the part, not on the
scene (bestview_drake/suite/check.py). A scene fails the check when no view is both reachable and
sees the part (exit status 1): the generator's placements keep every part in reach.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.scenario import load_scenario
from bestview_drake.suite.check import SceneChecker
from bestview_drake.suite.generate import SUITE_DIR, SUITE_FILE, load_suite

#: A view "sees the part" with at least this many part pixels (of 1280 x 720).
MIN_PIXELS = 500


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench/suite"))
    parser.add_argument("--n-phi", type=int, default=4)
    parser.add_argument("--n-theta", type=int, default=7)
    parser.add_argument("--only", nargs="+", metavar="NAME", help="check only these scenes (with another --out)")
    args = parser.parse_args(argv)
    if args.only and args.out.resolve() == (Path(__file__).parent).resolve():
        parser.error("--only would replace the committed table with a part of it: give another --out")
    suite = load_suite(SUITE_FILE)
    rows, table, failed = [], [], []
    start = time.perf_counter()
    for entry in suite.scenes:
        if args.only and entry.name not in args.only:
            continue
        path = SUITE_DIR / f"{entry.name}.yaml"
        scenario = load_scenario(path)
        checker = SceneChecker(scenario)
        views = checker.grid(args.n_phi, args.n_theta)
        for v in views:
            rows.append([entry.name, f"{v.phi_deg:.1f}", f"{v.theta_deg:.1f}", int(v.reachable), v.reason, v.part_pixels])
        reachable = [v for v in views if v.reachable]
        seeing = [v for v in reachable if v.part_pixels >= MIN_PIXELS]
        best = max(views, key=lambda v: v.part_pixels)
        faces = sum(len(trimesh.load(f, force="mesh").faces) for f in (scenario.part.file, scenario.scene.file))
        table.append(f"| {entry.name} | {entry.part} | {entry.fixture} | {entry.placement} | {entry.occluders} | "
                     f"{'box' if entry.obstacle else '-'} | {faces} | {len(reachable)} / {len(views)} | {len(seeing)} | "
                     f"{int(np.median([v.part_pixels for v in reachable])) if reachable else 0} | "
                     f"({best.phi_deg:.0f}, {best.theta_deg:.0f}) {best.part_pixels} | {checker.home_clearance_m() * 1000:.0f} |")
        if not seeing:
            failed.append(entry.name)
        print(table[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "checks.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["scene", "phi_deg", "theta_deg", "reachable", "reason", "part_pixels"])
        writer.writerows(rows)
    grid = f"{args.n_phi} x {args.n_theta}"
    text = f"""# The scene suite: reachable views and visible part pixels

`.venv/bin/python bench/suite/check.py --out bench/suite` ({time.perf_counter() - start:.0f} s on 2 cores).
Each scene of scenes/suite/ on a {grid} grid of its view sphere (radius 0.5 m, phi 5..90 deg, theta
-150..150 deg): reachable views (Drake IK with 10 mm clearance), those that see at least
{MIN_PIXELS} part pixels (ideal depth, 1280 x 720, points on the part and not on the scene), the
median part pixels over the reachable views, the best view (phi, theta) and its pixels, and the
robot's clearance at its home configuration. Triangles: part + assembly. Per view: checks.csv.

| scene | part | fixture | placement | occluders | truth obstacle | triangles | reachable | seeing the part | median px | best view, px | home clearance (mm) |
|---|---|---|---|---|---|---|---|---|---|---|---|
""" + "\n".join(table) + "\n"
    if failed:
        text += f"\nNo reachable view sees the part in: {', '.join(failed)}.\n"
    (args.out / "checks.md").write_text(text)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
