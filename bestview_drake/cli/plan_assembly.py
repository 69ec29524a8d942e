"""`bestview plan` on an assembly (a scenario with more than one part in `parts:`): the fewest
verdict-grade views, their route and cycle (`offline.assembly_run`), reported in a few lines.

`cli/plan.py` dispatches here once the scenario is loaded. Exit status: 0 every part judged
within the budget; 1 planned, but some part has no verdict-grade view (named, one line, the
others planned) or the cycle exceeds `--cycle-budget-s`; 2 an input error (one line: duplicate
part names, overlapping parts, a budget shorter than one view, an option the assembly plan does
not take).
"""

from __future__ import annotations

import argparse
import sys

from bestview_drake.cli.args import positive_float, positive_int, workers
from bestview_drake.errors import BestviewError

#: The single-part planner's options an assembly plan refuses (flag, attribute, its default).
_ONE_PART_OPTIONS = (("--thesis", "thesis", False), ("--cost", "cost", None), ("--alpha", "alpha", None),
                     ("--surface-from", "surface_from", None), ("--meshcat", "meshcat", False),
                     ("--port", "port", None), ("--ray", "ray", None))
#: The assembly plan's own options (flag, attribute).
_ASSEMBLY_OPTIONS = (("--grid-phi", "grid_phi"), ("--grid-theta", "grid_theta"), ("--views-per-part", "views_per_part"),
                     ("--cycle-budget-s", "cycle_budget_s"))


def add_assembly_options(plan: argparse.ArgumentParser) -> None:
    """The options of `bestview plan` on an assembly."""
    group = plan.add_argument_group("an assembly (a scenario with parts:)")
    group.add_argument("--grid-phi", type=positive_int, default=None,
                       help="candidates (--method grid): this many polar angles on each part's view sphere "
                            "(default: the scenario's assembly.grid_n_phi)")
    group.add_argument("--grid-theta", type=positive_int, default=None,
                       help="candidates (--method grid): this many azimuths per polar angle (default: "
                            "assembly.grid_n_theta)")
    group.add_argument("--views-per-part", type=positive_int, default=None,
                       help="candidates (--method bo, the default): at most this many views of each part's BO "
                            "(default: the scenario's assembly.search.views_per_part)")
    group.add_argument("--cycle-budget-s", type=positive_float, default=None,
                       help="the cycle time the route must fit, seconds (default: the scenario's "
                            "assembly.cycle.budget_s; exit 1 when it does not; shorter than one view: an input error)")


def check_one_part_options(args: argparse.Namespace, parts: int) -> None:
    """Refuses the assembly's options on a one-part scenario."""
    for flag, name in _ASSEMBLY_OPTIONS:
        if getattr(args, name, None) is not None:
            raise BestviewError(f"{flag}: plans an assembly (a scenario with parts:); {args.scenario} has {parts} part")


def run_assembly_plan(args: argparse.Namespace, scenario) -> int:
    """Plans the assembly of the loaded `scenario` into `args.out`; prints the plan; the exit status."""
    from bestview_drake.io.atomic import output_lock
    from bestview_drake.offline.assembly_run import REPORT_HTML, SCENE_HTML, check_cycle_budget, plan_assembly_run
    from bestview_drake.scenario import apply_overlay, overlay_of

    parts = len(scenario.parts)
    for flag, name, default in _ONE_PART_OPTIONS:
        if getattr(args, name, default) != default:
            raise BestviewError(f"{flag}: plans one part; {args.scenario} is an assembly of {parts} parts "
                                "(its candidates: --method bo --views-per-part, or --method grid --grid-phi "
                                "--grid-theta)")
    if args.method not in (None, "bo", "grid"):
        raise BestviewError(f"--method {args.method}: an assembly ({args.scenario}, {parts} parts) takes its "
                            "candidates from one BO per part or from a grid per part; expected --method bo or grid")
    method = args.method or scenario.assembly.search.method
    for flag, name, wants in (("--grid-phi", "grid_phi", "grid"), ("--grid-theta", "grid_theta", "grid"),
                              ("--views-per-part", "views_per_part", "bo")):
        if getattr(args, name) is not None and method != wants:
            raise BestviewError(f"{flag}: sets the candidates of --method {wants}; this plan's method is {method} "
                                f"({'--method' if args.method else 'assembly.search.method'})")
    check_cycle_budget(args.cycle_budget_s, scenario.assembly.cycle)  # the flag named, before any work
    overlay = overlay_of({"assembly.search.method": args.method, "assembly.grid_n_phi": args.grid_phi,
                          "assembly.grid_n_theta": args.grid_theta,
                          "assembly.search.views_per_part": args.views_per_part,
                          # a smaller budget takes its initial design along
                          "assembly.search.initial_views": (min(args.views_per_part,
                                                                scenario.assembly.search.initial_views)
                                                            if args.views_per_part else None),
                          "assembly.cycle.budget_s": args.cycle_budget_s})
    if overlay:
        scenario = apply_overlay(scenario, overlay, "the command line")
    count = workers(args) if method == "bo" else 1
    with output_lock(args.out):
        result = plan_assembly_run(scenario, args.out, count)
    s = result.summary
    cover = s["set_cover"]
    breakdown = s["cycle_breakdown_s"]
    views = s["views_chosen"]
    print(f"{len(s['parts'])} parts, {len(s['parts']) - len(s['unjudged'])} judged by {views} "
          f"view{'' if views == 1 else 's'} "
          f"({cover['method']}{', optimal' if cover['optimal'] else ''}; lower bound {cover['lower_bound']}): "
          f"route {' -> '.join(map(str, s['route']))}")
    print(f"cycle {s['cycle_s']:.2f} s: motion {breakdown['motion_s']:.2f}, settle {breakdown['settle_s']:.2f}, "
          f"capture {breakdown['capture_s']:.2f}, match {breakdown['match_s']:.2f} (naive plan: "
          f"{_seconds(s['naive']['cycle_s'])}); {s['evaluations']['candidates']} candidates, "
          f"{s['evaluations']['renders']} renders, {s['evaluations']['matches']} matches in "
          f"{s['time_s']['wall_s']:.1f} s")
    print(f"plan: {result.plan_csv}; parts: {result.parts_csv}; summary: {result.summary_json}; "
          f"route: {result.summary_json.parent / SCENE_HTML}; report: {result.summary_json.parent / REPORT_HTML}")
    status = 0
    unjudged = [row for row in result.parts if row["reason"]]
    if unjudged:
        print(f"bestview: {args.scenario}: no verdict-grade view for "
              + "; ".join(f"{row['part']} ({row['reason']})" for row in unjudged)
              + f"; the other parts are planned ({result.parts_csv})", file=sys.stderr)
        status = 1
    if s["within_budget"] is False:
        print(f"bestview: {args.scenario}: the cycle {s['cycle_s']:.2f} s exceeds its budget "
              f"{s['cycle_budget_s']:g} s; {result.plan_csv} times each stop", file=sys.stderr)
        status = 1
    return status


def _seconds(value) -> str:
    return "no route" if value is None else f"{value:.2f} s"
