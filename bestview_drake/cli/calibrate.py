"""The `bestview calibrate` subcommand: hand-eye calibration with an AprilTag.

    bestview calibrate SCENARIO --simulate [--poses 15] --out out/calib
        plans poses around the tag board in the scenario's cell, renders them on the digital twin
        (true mounting: equation 5.4), calibrates, and writes out/calib/calibration.yaml with the
        errors against the truth, plus the data in out/calib/recorded/ (the recorded-files layout);
    bestview calibrate --images DIR --robot-poses poses.csv --intrinsics cam.yaml --tag-size 0.06 --out out/calib
        calibrates from recorded files (see calibration/io.py for their layout);
    bestview calibrate SCENARIO --replay DIR [--pixel-noise 0.3] --out out/calib
        plans the same poses and takes them from a recorded cell (`--simulate --record DIR` writes
        one; hardware/record.py gives its format; or a ROS 1 / ROS 2 bag) instead of the twin;
    bestview calibrate SCENARIO --robot franka:HOST --camera realsense [--record DIR [--bag]] --out out/calib
        the same poses on a real cell (cli/cells.py: --camera twin, --dry-run, --yes).

Either way calibration.yaml holds X_ES (translation, quaternion x y z w) and the residuals of
every method; a scenario uses it with `sensor: {calibration_file: out/calib/calibration.yaml}`.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from bestview_drake.cli.cells import add_cell_options, open_cell, real_cell_asked
from bestview_drake.errors import CalibrationError
from bestview_drake.cli.args import (
    finite_float,
    in_place,
    nonnegative_float,
    nonnegative_int,
    output_dir,
    positive_float,
    positive_int,
)
from bestview_drake.io.atomic import check_output_dir

_log = logging.getLogger(__name__)

CALIBRATION_FILE = "calibration.yaml"
RECORDED_DIR = "recorded"


def add_calibrate_parser(subparsers) -> argparse.ArgumentParser:
    """Adds `calibrate` to the CLI's subparsers; returns its parser."""
    parser = subparsers.add_parser(
        "calibrate", help="hand-eye calibration of the sensor mounting with an AprilTag (AX = XB)",
        description=__doc__.split("\n\n")[0].splitlines()[0],
    )
    parser.add_argument("scenario", type=Path, nargs="?", help="scenario YAML file (with --simulate)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--simulate", action="store_true", help="calibrate the scenario's digital twin")
    source.add_argument("--images", type=Path, help="folder of recorded colour images")
    source.add_argument("--replay", type=Path, metavar="DIR",
                        help="take the planned poses from a recorded cell (a folder of --record, or a ROS 1 / "
                        "ROS 2 bag) instead of the twin")
    parser.add_argument("--record", type=Path, metavar="DIR",
                        help="with --simulate: record the twin's moves and images into DIR (for --replay)")
    parser.add_argument("--bag", action="store_true",
                        help="with --record: also write the session as a ROS 2 bag, DIR/bag "
                        "(--replay DIR/bag replays it)")
    add_cell_options(parser, source)
    parser.add_argument("--robot-poses", type=Path, help="CSV: image,x,y,z,qx,qy,qz,qw (X_BE per image)")
    parser.add_argument("--intrinsics", type=Path, help="YAML: width, height, fx, fy, cx, cy, distortion, X_SC")
    parser.add_argument("--config", type=Path,
                        help="calibration settings YAML: the scenario's `calibration` section's keys, merged onto it "
                        "(scenario/calibration.py)")
    parser.add_argument("--poses", type=positive_int, help="number of robot poses to plan (default 15)")
    parser.add_argument("--tag-id", type=nonnegative_int, help="tag36h11 id (default 0)")
    parser.add_argument("--tag-size", type=positive_float,
                        help="side of the tag's black square, metres (default 0.08 in simulation)")
    parser.add_argument(
        "--pixel-noise", type=nonnegative_float,
        help="Gaussian noise added to each corner coordinate, pixels (default 0.3 with --simulate, "
        "0 for recorded images)",
    )
    parser.add_argument("--min-rotation-deg", type=finite_float,
                        help="rotation needed about two axes between poses (default 5)")
    parser.add_argument("--tilt-deg", type=finite_float, nargs=2, metavar=("MIN", "MAX"),
                        help="view tilt from the tag normal (default 15 45)")
    parser.add_argument("--render-size", type=positive_int, nargs=2, metavar=("WIDTH", "HEIGHT"),
                        help="twin camera image size, pixels")
    parser.add_argument("--seed", type=nonnegative_int, help="seed of the poses and the pixel noise (default 0)")
    parser.add_argument("--out", type=Path, default=Path("out/calib"), help="output folder (default out/calib)")
    parser.set_defaults(run=run_calibrate)
    return parser


def run_calibrate(args: argparse.Namespace) -> int:
    """Runs `bestview calibrate`; returns the exit status. Raises CalibrationError or ScenarioError
    (BestviewErrors) for bad input."""
    check_output_dir(args.out)
    if args.record is not None:
        check_output_dir(args.record, "--record")
    scenario, config = _settings(args)
    if (args.simulate or args.replay is not None) and config.poses.num_poses < config.solve.min_poses:
        where = f"--poses {args.poses}" if args.poses is not None else "calibration.poses.num_poses"
        raise CalibrationError(f"{where}: the solve needs at least {config.solve.min_poses} poses with the tag seen "
                               f"(solve.min_poses; AX = XB needs two motions): plan {config.solve.min_poses} or more")
    with output_dir(args.out) as out:
        return _calibrate(args, scenario, config, out)


def _settings(args: argparse.Namespace):
    """(the scenario or None, its calibration section): the scenario's `calibration`, with the
    --config file and then the options merged on as overlays (`scenario.calibration`)."""
    from bestview_drake.errors import ScenarioError
    from bestview_drake.io.typed_yaml import read_yaml_file
    from bestview_drake.scenario import apply_overlay, load_scenario, overlay_of
    from bestview_drake.scenario.calibration import calibration_settings

    file = read_yaml_file(args.config, error=ScenarioError, what="calibration settings file") if args.config else {}
    # Recorded images carry their own noise: none is added unless asked for.
    pixel_noise = 0.0 if args.pixel_noise is None and not args.simulate else args.pixel_noise
    if args.scenario is None or args.images is not None:
        if args.scenario is not None:
            _log.info("calibrate --images: the scenario %s is not used", args.scenario)
        scenario = None
        base = calibration_settings([file], str(args.config) if args.config else "the calibration settings")
    else:
        scenario = load_scenario(args.scenario, [{"calibration": file}] if file else [], where=str(args.config))
        base = scenario.calibration
    options = overlay_of({
        "poses.num_poses": args.poses, "target.tag_id": args.tag_id, "target.size_m": args.tag_size,
        "detection.pixel_noise_px": pixel_noise, "solve.min_rotation_deg": args.min_rotation_deg,
        "poses.tilt_deg": None if args.tilt_deg is None else list(args.tilt_deg), "seed": args.seed,
        "render_width": None if args.render_size is None else args.render_size[0],
        "render_height": None if args.render_size is None else args.render_size[1],
        # More poses asked for than candidates to try: six candidates per pose.
        "poses.max_candidates": 6 * args.poses if args.poses and base.poses.max_candidates < args.poses else None,
    })
    if scenario is None:
        where = f"{args.config} with the command line" if args.config else "the command line"
        return None, calibration_settings([file, options], where)
    scenario = apply_overlay(scenario, {"calibration": options}, "the command line")
    return scenario, scenario.calibration


def _calibrate(args: argparse.Namespace, scenario, config, out: Path) -> int:
    """The calibration of `run_calibrate`, its outputs written into `out` (the temporary --out)."""
    from bestview_drake.calibration.io import calibration_file, load_recorded, save_calibration, save_recorded
    from bestview_drake.calibration.workflow import acquire, calibrate_observations, simulate_observations
    from bestview_drake.scenario import pose

    X_ES_true = None
    real = real_cell_asked(args)
    if args.record is not None and not (args.simulate or real):
        raise CalibrationError("calibrate --record: records the twin; give --simulate too")
    if real and (args.simulate or args.replay is not None or args.images is not None):
        raise CalibrationError("calibrate --robot/--camera calibrates a real cell: leave --simulate, --replay and "
                               "--images out")
    if args.bag and args.record is None:
        raise CalibrationError("calibrate --bag writes the recording as a ROS 2 bag: give --record DIR too")
    if args.simulate or args.replay is not None or real:
        form = "--simulate" if args.simulate else "--replay DIR" if args.replay is not None else "--robot franka:HOST"
        if args.scenario is None:
            raise CalibrationError(
                f"calibrate {form}: give the scenario YAML file (bestview calibrate SCENARIO {form})")
        for name in ("robot_poses", "intrinsics"):
            if getattr(args, name) is not None:
                raise CalibrationError(
                    f"calibrate {form}: --{name.replace('_', '-')} is for recorded data (--images); leave it out")
        recording = None

        def through(robot, camera):
            """The cell's interfaces, recorded into --record DIR when asked."""
            nonlocal recording
            if args.record is None:
                return robot, camera
            from bestview_drake.hardware.record import Recording

            recording = Recording(args.record, robot, camera)
            return recording.robot, recording.camera

        if args.simulate:
            acquired = simulate_observations(scenario, config, through=through)
            X_ES_true = acquired.X_ES_true
        elif real:
            from bestview_drake.calibration.simulation import twin

            cell = open_cell(args, scenario, lambda: twin(scenario, config))
            try:
                acquired = acquire(scenario, config, *through(cell.robot, cell.camera))
            finally:
                cell.close()
        else:
            from bestview_drake.hardware.replay import open_replay

            cell = open_replay(args.replay, pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES))
            acquired = acquire(scenario, config, *through(cell.robot, cell.camera))
        if recording is not None:
            from bestview_drake.hardware.rosbag import close_recording

            print(f"the cell's moves and images recorded into {close_recording(recording, args.bag).parent}")
        if args.replay is not None:
            cell.finish()
        observations, intrinsics, X_SC = acquired.observations, acquired.intrinsics, pose(config.X_SC)
        recorded = in_place(save_recorded(out / RECORDED_DIR, observations, intrinsics, X_SC), out, args.out)
    else:
        missing = [f"--{n.replace('_', '-')}" for n in ("robot_poses", "intrinsics") if getattr(args, n) is None]
        if missing:
            raise CalibrationError(f"calibrate --images: also give {' and '.join(missing)}")
        if args.tag_size is None and not args.config:
            raise CalibrationError("calibrate --images: give --tag-size, the side of the tag's black square in metres")
        observations, intrinsics, X_SC = load_recorded(args.images, args.robot_poses, args.intrinsics)

    result = calibrate_observations(observations, intrinsics, config, X_SC)
    record = calibration_file(
        result, tag_id=config.target.tag_id, tag_size_m=config.target.size_m,
        pixel_noise_px=config.detection.pixel_noise_px, seed=config.seed, X_ES_true=X_ES_true,
    )
    path = in_place(save_calibration(out / CALIBRATION_FILE, record), out, args.out)
    print(_summary(record, len(observations)))
    print(f"calibration written to {path}")
    if args.simulate or args.replay is not None:
        print(
            f"data written to {recorded}; the same calibration from the files:\n"
            f"  bestview calibrate --images {recorded / 'images'} --robot-poses {recorded / 'robot_poses.csv'} "
            f"--intrinsics {recorded / 'intrinsics.yaml'} --tag-id {config.target.tag_id} "
            f"--tag-size {config.target.size_m:g} "
            f"--pixel-noise {config.detection.pixel_noise_px:g} --seed {config.seed} --out OUT"
        )
    return 0


def _summary(record, num_images: int) -> str:
    """The methods' results as a text table."""
    simulated = record.X_ES_true is not None
    lines = [
        f"{len(record.used)} of {num_images} images used"
        + (f" (tag not seen in: {', '.join(record.skipped)})" if record.skipped else ""),
        f"{'method':<11} {'x':>9} {'y':>9} {'z':>9} {'qx':>9} {'qy':>9} {'qz':>9} {'qw':>9} {'reproj px':>9}"
        + (f" {'err mm':>8} {'err deg':>8}" if simulated else ""),
    ]
    for name, estimate in record.methods.items():
        values = [*estimate.X_ES.translation, *estimate.X_ES.quaternion_xyzw]
        line = f"{name:<11} " + " ".join(f"{v:9.6f}" for v in values) + f" {estimate.rms_reprojection_px:9.3f}"
        if simulated:
            line += f" {1000 * estimate.error_translation_m:8.3f} {estimate.error_rotation_deg:8.4f}"
        lines.append(line)
    return "\n".join(lines)
