"""`bestview sense`: one simulated scan from a view on the sphere; reachability printed, PLY + JSON (X_WS) written.

Exit status: 0 scanned, 1 the robot cannot put the sensor at the view (no PLY; the JSON says why),
2 for an input error.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from bestview_drake.cli.args import finite_float, in_place, output_dir, polar_angle
from bestview_drake.io.atomic import write_text_atomic


def add_sense_parser(commands) -> argparse.ArgumentParser:
    """Adds `sense` to the CLI's subparsers; returns its parser."""
    sense = commands.add_parser("sense", help="simulate one scan from a view on the sphere")
    sense.add_argument("scenario", type=Path, help="scenario YAML file")
    sense.add_argument("--phi", type=polar_angle, required=True,
                       help="polar angle from the world z axis, degrees, 0 (above the centre) to 180")
    sense.add_argument("--theta", type=finite_float, required=True,
                       help="azimuth from the world x axis, degrees; any value, wrapped into (-180, 180] (244 is -116)")
    sense.add_argument("--roll", type=finite_float, default=None,
                       help="roll about the optical axis, degrees (default: scenario)")
    sense.add_argument("--out", type=Path, default=Path("out/sense"), help="output folder (default out/sense)")
    noise = sense.add_mutually_exclusive_group()
    noise.add_argument("--noise", dest="noise", action="store_true", default=None, help="D400 effects on")
    noise.add_argument("--no-noise", dest="noise", action="store_false", help="D400 effects off")
    sense.add_argument(
        "--view-model", choices=("render", "hpr"), default="render",
        help="render: RgbdSensor depth + D400 effects; hpr: the thesis's hidden point removal "
        "on a uniformly sampled scene",
    )
    sense.set_defaults(run=run_sense)
    return sense


def run_sense(args: argparse.Namespace) -> int:
    from bestview_drake.geometry.transforms import xyz_quat
    from bestview_drake.geometry.viewpoints import wrap_angle
    from bestview_drake.io.pointclouds import save_ply, save_scan_pose
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.scenario import load_scenario, overlay_of
    from bestview_drake.sensing.scan import take_scan
    from bestview_drake.station.assets import prepare_assets
    from bestview_drake.station.builder import make_station
    from bestview_drake.station.hpr_scene import hpr_scan
    from bestview_drake.views import view_sphere

    with output_dir(args.out) as out:
        overlay = overlay_of({"sensor.noise.enabled": args.noise, "view_sphere.roll_deg": args.roll})
        scenario = load_scenario(args.scenario, [overlay], "the command line")
        sphere = view_sphere(scenario)
        phi, theta = math.radians(args.phi), wrap_angle(math.radians(args.theta))
        X_WS = sphere.sensor_pose(phi, theta)
        assets = prepare_assets(scenario)  # once for both stations
        diagram = make_station(scenario, assets=assets)
        checker = reachability_checker(scenario, assets=assets)
        reach = checker.check(X_WS)
        xyzq = xyz_quat(X_WS)
        print(
            f"view phi={args.phi:.1f} deg theta={math.degrees(theta):.1f} deg: sensor at "
            f"({xyzq[0]:.4f}, {xyzq[1]:.4f}, {xyzq[2]:.4f}) m; "
            f"reachable: {'yes' if reach.reachable else 'no (' + reach.reason + ')'} "
            f"[{reach.solves} IK solves, {1000 * reach.time_s:.1f} ms]"
        )
        record = {
            "scenario": str(args.scenario), "phi_deg": args.phi, "theta_deg": math.degrees(theta),
            "sensor_pose": dict(zip(("x", "y", "z", "qx", "qy", "qz", "qw"), map(float, xyzq))),
            "reachable": reach.reachable, "reason": reach.reason,
            "q": None if reach.q is None else [float(v) for v in reach.q],
            "view_model": args.view_model, "noise": scenario.sensor.noise.enabled, "seed": scenario.seed,
        }
        stem = f"scan_phi{args.phi:g}_theta{math.degrees(theta):g}"
        if not reach.reachable:
            _write_json(out / f"{stem}.json", record)
            print(f"nothing scanned: the robot cannot put the sensor there ({reach.reason})")
            return 1
        start = time.perf_counter()
        if args.view_model == "render":
            context = diagram.CreateDefaultContext()
            scan = take_scan(diagram, context, reach.q)
            p_WQ, X_WS = scan.p_WQ, scan.X_WS
        else:
            p_WQ = hpr_scan(scenario, X_WS)
        ply = save_ply(out / f"{stem}.ply", p_WQ)
        record.update(points=int(len(p_WQ)), ply=str(in_place(ply, out, args.out)),
                      scan_time_s=time.perf_counter() - start, frame="world")
        # X_WS beside the cloud: `bestview match --scene` turns the scan's normals towards this sensor.
        save_scan_pose(ply, X_WS.GetAsMatrix4(), record)
        print(f"scan: {len(p_WQ)} points in the world frame written to {in_place(ply, out, args.out)}")
        return 0


def _write_json(path: Path, record: dict) -> None:
    write_text_atomic(path, json.dumps(record, indent=2) + "\n")
