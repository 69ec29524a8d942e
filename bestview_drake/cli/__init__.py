"""The `bestview` command line: one module per command, `main` here.

    bestview view      SCENARIO               Meshcat: robot, scene, part, candidate views by reachability  (view.py)
    bestview sense     SCENARIO --phi --theta one simulated scan from a view: PLY + JSON (X_WS), reachability (sense.py)
    bestview plan      SCENARIO --method --out the offline planner: ranked views, report                  (plan.py)
    bestview plan-batch SCENARIO... --out      many plans: a local process pool or a Ray cluster         (plan_batch.py)
    bestview compare   RUN [RUN ...]          table 6.3 of offline runs                                  (compare.py)
    bestview calibrate ...                    hand-eye calibration with an AprilTag                      (calibrate.py)
    bestview match --model MESH --scene PLY   the part's pose in a scan, its score and the time          (match.py)
    bestview inspect   SCENARIO --plan --out  the online inspection: pass / fail                          (inspect.py)
    bestview reconstruct SCENARIO --auto ...  the scene as a point cloud from twin or recorded scans  (reconstruct.py)
    bestview gui       SCENARIO               the cell, views and plans in the browser, with controls    (gui.py)

A command parses its flags, builds the scenario (or config) with the flags' overrides, calls its
workflow and reports; `args.py` holds what the commands share (typed flags, the --out check).
Logging is configured here, in `main`, only.

Errors caused by the input (bad scenario, broken mesh, bad flag) print one line and exit with
status 2.
"""

from __future__ import annotations

import argparse
import logging
import sys

from bestview_drake.cli.args import Parser
from bestview_drake.cli.calibrate import add_calibrate_parser
from bestview_drake.cli.compare import add_compare_parser
from bestview_drake.cli.gui import add_gui_parser
from bestview_drake.cli.inspect import add_inspect_parser
from bestview_drake.cli.match import add_match_parser
from bestview_drake.cli.plan import add_plan_parser
from bestview_drake.cli.plan_batch import add_plan_batch_parser
from bestview_drake.cli.reconstruct import add_reconstruct_parser
from bestview_drake.cli.sense import add_sense_parser
from bestview_drake.cli.view import add_view_parser
from bestview_drake.errors import BestviewError
from bestview_drake.lifetimes import collect_here

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Runs the command line; returns the exit status."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0) or a bad flag (2, one line printed)
        return e.code if isinstance(e.code, int) else 2
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    try:
        return args.run(args)
    except BestviewError as e:
        print(f"bestview: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        collect_here()  # the command's stations and Meshcats freed on this thread (lifetimes.py)


def _parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="bestview", description="Best-view planning for robotic visual quality inspection."
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (add_view_parser, add_sense_parser, add_calibrate_parser, add_match_parser, add_plan_parser,
                add_plan_batch_parser, add_compare_parser, add_inspect_parser, add_reconstruct_parser, add_gui_parser):
        add(commands)
    return parser
