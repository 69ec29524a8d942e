"""`bestview plan`: the offline planner (BO, grid or random): ranked views (views.csv), summary.json, the report.

It starts no server: scene.html is written without one. `--meshcat` draws the plan in a live
Meshcat too and serves it until Ctrl-C.

Exit status: 0 planned, 1 no view reachable (one line: the reasons counted), 2 for an input error.
A scenario with more than one part (`parts:`) is planned as an assembly (`cli/plan_assembly.py`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from bestview_drake.cli.args import add_parallel_options, finite_float, nonnegative_int, port, workers
from bestview_drake.cli.plan_assembly import add_assembly_options, check_one_part_options, run_assembly_plan
from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import check_output_dir, output_lock
from bestview_drake.scenario.planner import COST_FUNCTIONS, METHODS


def add_plan_parser(commands) -> argparse.ArgumentParser:
    """Adds `plan` to the CLI's subparsers; returns its parser."""
    plan = commands.add_parser("plan", help="search the best views offline (BO, grid or random)")
    plan.add_argument("scenario", type=Path, help="scenario YAML file")
    plan.add_argument("--method", choices=METHODS, default=None,
                      help="search method (default: the scenario's planner.method)")
    plan.add_argument("--out", type=Path, required=True, help="output folder")
    plan.add_argument("--seed", type=nonnegative_int, default=None, help="seed (default: the scenario's)")
    plan.add_argument("--thesis", action="store_true",
                      help="BO with the thesis's penalty for unreachable views instead of the known constraint")
    plan.add_argument("--cost", choices=COST_FUNCTIONS, default=None, help="cost function (default: the scenario's)")
    plan.add_argument("--alpha", type=finite_float, default=None,
                      help="the thesis's UCB alpha (default: the scenario's)")
    plan.add_argument("--surface-from", type=Path, default=None,
                      help="a grid run's folder to draw the report's score surface from")
    plan.add_argument("--meshcat", action="store_true",
                      help="also draw the plan in a live Meshcat server and keep serving it until Ctrl-C (default: "
                           "no server; scene.html holds the same scene as a page that opens offline)")
    plan.add_argument("--port", type=port, default=None,
                      help="with --meshcat: its port (default: first free of 7000-7099)")
    add_parallel_options(plan)
    add_assembly_options(plan)
    plan.add_argument("--no-reach-cache", dest="reach_cache", action="store_false",
                      help="check every view's reachability anew (default: answers are kept in the cache folder "
                           "by the scenario's content and reused)")
    plan.set_defaults(run=run_plan)
    return plan


def run_plan(args: argparse.Namespace) -> int:
    from bestview_drake.offline.run import plan
    from bestview_drake.offline.workers import RayPool, connect_ray
    from bestview_drake.scenario import load_scenario, overlay_of
    from bestview_drake.station.assets import prepare_assets

    check_output_dir(args.out)
    if args.surface_from is not None and not (args.surface_from / "views.csv").is_file():
        raise BestviewError(f"--surface-from {args.surface_from}: no views.csv there; expected the output folder "
                            "of a `bestview plan --method grid` run")
    overlay = overlay_of({"planner.method": args.method, "planner.cost.function": args.cost,
                          "planner.bo.alpha": args.alpha, "planner.bo.thesis_mode": True if args.thesis else None,
                          "seed": args.seed})
    scenario = load_scenario(args.scenario, [overlay], "the command line")
    if len(scenario.parts) > 1:  # an assembly: cli/plan_assembly.py
        return run_assembly_plan(args, scenario)
    check_one_part_options(args, len(scenario.parts))
    planner = scenario.planner
    count = workers(args)
    meshcat = _meshcat(args.port) if args.meshcat else None
    with output_lock(args.out):  # a second plan into --out is refused while this one runs
        pool = assets = None
        if args.ray:
            assets = prepare_assets(scenario)  # here, before the actors build their stations
            pool = RayPool(scenario, count, connect_ray(args.ray))
        try:
            result = plan(scenario, planner.method, args.out, surface_from=args.surface_from, workers=count or 1,
                          pool=pool, reachability_cache=args.reach_cache, meshcat=meshcat, assets=assets)
        finally:
            if pool is not None:
                pool.close()
    best = result.summary["best_view"]
    if result.summary["reachable_views"] == 0:
        print(f"bestview: {args.scenario}: the part is unreachable from every view checked "
              f"({_reasons(result.records)}): move the part or widen view_sphere; {result.csv} lists the views",
              file=sys.stderr)
        return 1
    if best is None:
        print(f"no view found a correct match ({result.summary['evaluations']} evaluated, "
              f"{result.summary['reachable_views']} reachable): {result.csv} lists them")
    else:
        print(f"best view: phi {best['phi_deg']:.1f} deg, theta {best['theta_deg']:.1f} deg, score {best['score']:.3f} "
              f"(pose error {best['translation_error_mm']:.2f} mm, {best['rotation_error_deg']:.2f} deg); "
              f"{result.summary['evaluations']} views evaluated in {result.summary['wall_time_s']:.1f} s")
    print(_where_the_time_went(result.summary))
    from bestview_drake.offline.twins import warning_line

    warning = warning_line(result.summary.get("twin", {}))
    if warning is not None:
        print(f"bestview: {args.scenario}: {warning}", file=sys.stderr)
    print(f"ranked views: {result.csv}")
    print(f"report: {result.report.resolve().as_uri()}")
    if meshcat is not None:
        print(f"Meshcat: {meshcat.web_url()} shows the plan; Ctrl-C to stop serving it", flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return 0


def _meshcat(port: int | None):
    """A live Meshcat server for --meshcat (its URL printed once the plan is drawn)."""
    from bestview_drake.station.meshcats import open_meshcat

    return open_meshcat(port)


def _reasons(records) -> str:
    """The unreachable views counted by the reachability check's reason, most frequent first."""
    from collections import Counter

    counts = Counter(record.reason or "unreachable" for record in records)
    return f"{len(records)} views: " + ", ".join(f"{n} {reason}" for reason, n in counts.most_common())


def _where_the_time_went(summary: dict) -> str:
    """One line: the wall time, the set-up and the view loop, and the stages (summed over workers)."""
    stages = sorted(summary.get("stage_time_s", {}).items(), key=lambda item: -item[1])
    return (f"time: {summary['wall_time_s']:.1f} s wall: set-up {summary.get('setup_time_s', 0):.1f} s, views "
            f"{summary.get('loop_time_s', 0):.1f} s on {summary.get('workers', 1)} worker(s); stages (summed over "
            f"workers): " + ", ".join(f"{name} {seconds:.1f} s" for name, seconds in stages if seconds >= 0.05))
