"""The `bestview reconstruct` subcommand: a scene cloud from scans (thesis section 5.3).

    bestview reconstruct SCENARIO --truth TRUTH --auto --scans 5 --out out/recon
    bestview reconstruct [SCENARIO] --scans-dir DIR --poses poses.csv --calibration calibration.yaml --out out/recon
    bestview reconstruct SCENARIO --replay DIR --auto --scans 5 --out out/recon
    bestview reconstruct SCENARIO --robot franka:HOST --camera realsense --auto --scans 5 --out out/recon

The first form scans the digital twin of the real cell (the scenario plus the truth file) along a
spherical path around the part (--auto) or from the scenario's reconstruction.sensor_poses; the
second reads recorded scans (PLY files in the sensor frame) and the poses the robot reported; the
third plans the first form's poses and takes them from a recorded cell (`--record DIR` of the
first form writes one; hardware/record.py gives its format).
Both merge the scans with X_BE X_ES into scene.ply (robot base frame). With a scenario, the part's
nominal region is cut out and OUT/scenario.yaml is the scenario on the reconstructed scene, for
`bestview plan`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bestview_drake.cli.args import finite_float, in_place, nonnegative_int, output_dir, positive_float, positive_int
from bestview_drake.cli.cells import add_cell_options, open_cell, real_cell_asked
from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import check_output_dir, write_text_atomic


def add_reconstruct_parser(subparsers) -> argparse.ArgumentParser:
    """Adds `reconstruct` to the CLI's subparsers; returns its parser."""
    parser = subparsers.add_parser(
        "reconstruct", help="reconstruct the scene as a point cloud from scans (twin or recorded)",
        description="A scene cloud from scans (thesis section 5.3): scanned on the digital twin, or recorded.",
    )
    parser.add_argument("scenario", type=Path, nargs="?", default=None,
                        help="scenario YAML file (required for the twin; optional with --scans-dir)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    twin = parser.add_argument_group("scanning the twin")
    twin.add_argument("--truth", type=Path, default=None,
                      help="truth YAML of the real cell (part pose, obstacles); default: the cell as designed")
    twin.add_argument("--auto", action="store_true",
                      help="spherical path around the part (else the scenario's reconstruction.sensor_poses)")
    twin.add_argument("--scans", type=positive_int, default=None,
                      help="scans of the spherical path (default: reconstruction.path.scans)")
    twin.add_argument("--center", type=finite_float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                      help="rough object position in the world, metres (default: the part's centre)")
    twin.add_argument("--record", type=Path, default=None, metavar="DIR",
                      help="record the twin's moves and scans into DIR (for --replay)")
    twin.add_argument("--bag", action="store_true",
                      help="with --record: also write the session as a ROS 2 bag, DIR/bag "
                      "(--replay DIR/bag replays it)")
    twin.add_argument("--replay", type=Path, default=None, metavar="DIR",
                      help="take the scans from a recorded cell (a folder of --record, or a ROS 1 / ROS 2 bag) "
                      "instead of the twin; --truth then only measures the result")
    add_cell_options(parser)
    recorded = parser.add_argument_group("recorded scans")
    recorded.add_argument("--scans-dir", type=Path, default=None, help="folder of the scans (PLY, sensor frame)")
    recorded.add_argument("--poses", type=Path, default=None, help="CSV image,x,y,z,qx,qy,qz,qw of X_BE per scan")
    recorded.add_argument("--scan-units", choices=("m", "mm"), default="m", help="units of the scans (default m)")
    parser.add_argument("--calibration", type=Path, default=None,
                        help="calibration.yaml of `bestview calibrate`: its X_ES merges the scans "
                        "(default: the scenario's sensor.X_ES)")
    parser.add_argument("--voxel", type=positive_float, default=None,
                        help="voxel size, metres (default: reconstruction.voxel_size_m)")
    parser.add_argument("--icp", action="store_true", help="refine the alignment between scans with ICP")
    parser.add_argument("--seed", type=nonnegative_int, default=None,
                        help="seed of the twin's execution error (default: reconstruction.seed)")
    parser.add_argument("--no-mesh", dest="mesh", action="store_false", help="do not write scene_mesh.obj")
    parser.set_defaults(run=run_reconstruct)
    return parser


def _reconstruct_real_cell(args: argparse.Namespace, scenario, truth, config, out: Path, X_ES):
    """The reconstruction of a real cell (`cli.cells.open_cell`), recorded with --record."""
    from bestview_drake.reconstruction.workflow import reconstruct_cell, twin

    cell = open_cell(args, scenario, lambda: twin(scenario, truth, config))
    recording = None
    try:
        robot, camera = cell.robot, cell.camera
        if args.record is not None:
            from bestview_drake.hardware.record import Recording

            recording = Recording(args.record, robot, camera)
            robot, camera = recording.robot, recording.camera
        return reconstruct_cell(scenario, config, robot, camera, out, auto=args.auto, X_ES=X_ES, mesh=args.mesh,
                                source=f"franka:{args.robot}")
    finally:
        cell.close()
        if recording is not None:
            from bestview_drake.hardware.rosbag import close_recording

            close_recording(recording, args.bag)


def run_reconstruct(args: argparse.Namespace) -> int:
    from bestview_drake.errors import CalibrationError
    from bestview_drake.io.calibration_file import load_calibrated_X_ES
    from bestview_drake.errors import ReconstructionError
    from bestview_drake.io.typed_yaml import load_typed_data
    from bestview_drake.reconstruction.workflow import reconstruct_recorded, reconstruct_replay, reconstruct_twin
    from bestview_drake.scenario import ReconstructionConfig, load_scenario, overlay_of

    check_output_dir(args.out)
    if args.record is not None:
        check_output_dir(args.record, "--record")
    overlay = overlay_of({
        "reconstruction.path.scans": args.scans, "reconstruction.path.center": args.center and list(args.center),
        "reconstruction.icp.enabled": True if args.icp else None, "reconstruction.voxel_size_m": args.voxel,
        "reconstruction.seed": args.seed,
    })
    if args.scenario is not None:
        scenario = load_scenario(args.scenario, [overlay], "the command line")
        config = scenario.reconstruction
    else:  # recorded scans without a scenario: the defaults and the options (checked by the workflow)
        scenario = None
        config = load_typed_data(overlay.get("reconstruction", {}), ReconstructionConfig, "the command line",
                                 error=ReconstructionError)
    X_ES = load_calibrated_X_ES(args.calibration, CalibrationError) if args.calibration is not None else None
    if args.scans_dir is not None:
        if args.poses is None:
            raise BestviewError("--scans-dir needs --poses: the robot's pose for every scan")
        if (args.truth is not None or args.auto or args.record is not None or args.replay is not None
                or real_cell_asked(args)):
            raise BestviewError("--scans-dir reads recorded scans: --truth, --auto, --record, --replay, --robot and "
                                "--camera are for scanning a cell")
        if X_ES is None:
            if scenario is None:
                raise BestviewError("recorded scans need --calibration (or a scenario whose sensor.X_ES to use)")
            from bestview_drake.scenario import pose

            X_ES = pose(scenario.sensor.X_ES)

        def reconstruct(out):
            return reconstruct_recorded(args.scans_dir, args.poses, X_ES, config, out, scenario=scenario,
                                        units=args.scan_units, mesh=args.mesh)
    else:
        if scenario is None:
            raise BestviewError(
                "scanning the twin needs a SCENARIO (or pass --scans-dir and --poses for recorded scans)")
        from bestview_drake.twin.truth import load_truth

        truth = load_truth(args.truth) if args.truth is not None else None
        if args.bag and args.record is None:
            raise BestviewError("reconstruct --bag writes the recording as a ROS 2 bag: give --record DIR too")
        if args.replay is not None and real_cell_asked(args):
            raise BestviewError("--replay reads a recording: --robot and --camera are for scanning a live cell")
        if real_cell_asked(args):
            def reconstruct(out):
                return _reconstruct_real_cell(args, scenario, truth, config, out, X_ES)
        elif args.replay is not None:
            if args.record is not None:
                raise BestviewError("--replay reads a recording: --record is for scanning the twin")

            def reconstruct(out):
                return reconstruct_replay(scenario, args.replay, config, out, auto=args.auto, X_ES=X_ES,
                                          mesh=args.mesh, truth=truth)
        else:
            def reconstruct(out):
                return reconstruct_twin(scenario, truth, config, out, auto=args.auto, X_ES=X_ES, mesh=args.mesh,
                                        record=args.record, bag=args.bag)
    with output_dir(args.out) as out:
        result = reconstruct(out)
        if "scenario" in result.files:
            _repoint(result.files["scenario"], out, args.out)
    files = {name: in_place(path, out, args.out) for name, path in result.files.items()}
    summary = result.summary
    print(f"{len(result.scans)} scans, {summary['points_merged']} points merged into {summary['points']} "
          f"(voxel {1000 * config.voxel_size_m:g} mm, {summary['part_points_cut']} cut near the part, "
          f"{summary['outliers_removed']} outliers): {files['scene']}")
    error = summary.get("error_vs_true_surface")
    if error:
        print(f"distance to the true surface: median {error['median_mm']:.2f} mm, 90% {error['p90_mm']:.2f} mm; "
              f"{100 * error['coverage']:.0f}% of the designed scene covered within "
              f"{error['coverage_distance_mm']:g} mm")
    if "scenario" in files:
        print(f"scenario on the reconstructed scene: {files['scenario']}")
    return 0


def _repoint(scenario_yaml: Path, tmp: Path, out: Path) -> None:
    """OUT/scenario.yaml names the cloud by its absolute path, which the workflow wrote in the
    temporary folder `tmp`: made the path the cloud has once `tmp` is renamed to `out`."""
    text = Path(scenario_yaml).read_text()
    write_text_atomic(scenario_yaml, text.replace(str(Path(tmp).resolve()), str(Path(out).resolve())))
