"""`bestview view`: Meshcat (browser) with the robot at home, the scene, the part and the candidate
views, green where reachable and red where not."""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

from bestview_drake.cli.args import duration, port, positive_int

_log = logging.getLogger(__name__)


def add_view_parser(commands) -> argparse.ArgumentParser:
    """Adds `view` to the CLI's subparsers; returns its parser."""
    view = commands.add_parser("view", help="show the cell and the candidate views in Meshcat")
    view.add_argument("scenario", type=Path, help="scenario YAML file")
    view.add_argument("--n-phi", type=positive_int, default=20, help="grid rows in phi (default 20)")
    view.add_argument("--n-theta", type=positive_int, default=20, help="grid columns in theta (default 20)")
    view.add_argument("--port", type=port, default=None, help="Meshcat port (default: first free of 7000-7099)")
    view.add_argument(
        "--duration", type=duration, default=math.inf,
        help="seconds to keep the page served (default: until Ctrl-C)",
    )
    view.set_defaults(run=run_view)
    return view


def run_view(args: argparse.Namespace) -> int:
    from bestview_drake.offline.meshcat_view import show_candidates
    from bestview_drake.scenario import load_scenario
    from bestview_drake.station.meshcats import open_meshcat

    scenario = load_scenario(args.scenario)
    meshcat = open_meshcat(args.port)
    reachable, total = show_candidates(meshcat, scenario, args.n_phi, args.n_theta)
    print(f"{reachable} of {total} candidate views reachable (green), {total - reachable} not (red)")
    print(f"Meshcat: {meshcat.web_url()}", flush=True)
    deadline = time.monotonic() + args.duration
    while time.monotonic() < deadline:
        time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
    return 0
