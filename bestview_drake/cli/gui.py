"""`bestview gui`: the cell, the views and the plans in the browser (Meshcat), with controls.

    bestview gui scenes/demo.yaml [--truth scenes/demo_truth.yaml] [--plan out/demo] [--out out/gui]

prints the page's URL (and opens it unless --no-browser), then serves until the page's `stop
server` button, --max-seconds or Ctrl-C. Exit status 0; 2 for an input error.
"""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

from bestview_drake.cli.args import duration, port, positive_int
from bestview_drake.io.atomic import check_output_dir

_log = logging.getLogger(__name__)


def add_gui_parser(commands) -> argparse.ArgumentParser:
    """Adds `gui` to the CLI's subparsers; returns its parser."""
    gui = commands.add_parser("gui", help="set up a cell, look through views, run and browse plans in the browser")
    gui.add_argument("scenario", type=Path, help="scenario YAML file")
    gui.add_argument("--out", type=Path, default=Path("out/gui"),
                     help="folder of the page's plans, inspection and saved scenario (default out/gui)")
    gui.add_argument("--truth", type=Path, default=None,
                     help="truth YAML of the inspection (part pose, obstacles); default: the cell as designed")
    gui.add_argument("--plan", type=Path, default=None, help="a plan folder (views.csv) to browse and inspect")
    gui.add_argument("--save", type=Path, default=None, help="where 'save scenario' writes (default OUT/scenario.yaml)")
    gui.add_argument("--workers", type=positive_int, default=1, help="worker processes of the page's plans (default 1)")
    gui.add_argument("--port", type=port, default=None, help="Meshcat port (default: first free of 7000-7099)")
    gui.add_argument("--no-browser", dest="browser", action="store_false", help="do not open the page")
    gui.add_argument("--max-seconds", type=duration, default=math.inf,
                     help="stop serving after this many seconds (default: until the stop button or Ctrl-C)")
    gui.add_argument("--no-reach-cache", dest="reach_cache", action="store_false",
                     help="check every view's reachability anew (default: the answers kept on disk)")
    gui.set_defaults(run=run_gui)
    return gui


def run_gui(args: argparse.Namespace) -> int:
    from bestview_drake.gui.server import HINT, GuiServer, ServerOptions
    from bestview_drake.station.meshcats import open_meshcat
    from bestview_drake.online.reader import load_plan
    from bestview_drake.scenario import load_scenario
    from bestview_drake.twin.truth import load_truth

    scenario = load_scenario(args.scenario)
    check_output_dir(args.out)
    if args.truth is not None:
        load_truth(args.truth)  # a bad truth file is an input error now, not at the button
    if args.plan is not None:
        load_plan(args.plan)
    meshcat = open_meshcat(args.port)
    print(f"Meshcat: {meshcat.web_url()}", flush=True)
    options = ServerOptions(out_dir=args.out, truth=args.truth, plan_dir=args.plan, save_path=args.save,
                            workers=args.workers, reach_cache=args.reach_cache)
    server = GuiServer(scenario, meshcat, options)
    page = server.page.write_page(HINT)
    print(f"page: {page.as_uri()} (open it; the controls are top right)", flush=True)
    if args.browser:
        import webbrowser

        webbrowser.open(page.as_uri())
    _log.info("serving %s", args.scenario)
    server.serve(args.max_seconds)
    return 0
