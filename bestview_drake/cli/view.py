"""`bestview view`: Meshcat (browser) with the robot at home, the scene, the part and the candidate
views, green where reachable and red where not."""

from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

import numpy as np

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
    from pydrake.geometry import Meshcat, MeshcatParams, Rgba
    from pydrake.perception import PointCloud

    from bestview_drake.geometry.viewpoints import sphere_grid
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.scenario import load_scenario
    from bestview_drake.station.builder import make_station
    from bestview_drake.views import view_sphere

    scenario = load_scenario(args.scenario)
    params = MeshcatParams()
    if args.port is not None:
        params.port = args.port
    meshcat = Meshcat(params)
    diagram = make_station(scenario, meshcat, render=False)
    context = diagram.CreateDefaultContext()
    diagram.ForcedPublish(context)
    sphere = view_sphere(scenario)
    checker = reachability_checker(scenario)
    grid = sphere_grid(sphere.limits, args.n_phi, args.n_theta)
    reachable, unreachable = [], []
    for index, (phi, theta) in enumerate(grid):
        X_WS = sphere.sensor_pose(phi, theta)
        (reachable if checker.check(X_WS).reachable else unreachable).append(X_WS.translation())
        if (index + 1) % 50 == 0 or index + 1 == len(grid):
            _log.info("reachability %d/%d views checked", index + 1, len(grid))
    for name, points, color in (
        ("reachable", reachable, Rgba(0.1, 0.8, 0.2, 1.0)),
        ("unreachable", unreachable, Rgba(0.9, 0.1, 0.1, 1.0)),
    ):
        cloud = PointCloud(len(points))
        if points:
            cloud.mutable_xyzs()[:] = np.array(points).T
        meshcat.SetObject(f"/candidate_views/{name}", cloud, point_size=0.02, rgba=color)
    meshcat.SetCameraPose(sphere.p_WC + np.array([-0.9, -1.2, 0.9]), sphere.p_WC)
    print(f"{len(reachable)} of {len(grid)} candidate views reachable (green), {len(unreachable)} not (red)")
    print(f"Meshcat: {meshcat.web_url()}", flush=True)
    deadline = time.monotonic() + args.duration
    while time.monotonic() < deadline:
        time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
    return 0
