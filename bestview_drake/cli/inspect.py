"""The `bestview inspect` subcommand: the online inspection against the digital twin.

    bestview inspect SCENARIO --plan out/demo --truth scenes/demo_truth.yaml --out out/inspect
    bestview inspect SCENARIO --plan out/demo --truth scenes/demo_truth.yaml --record out/rec --out out/inspect
    bestview inspect SCENARIO --plan out/demo --replay out/rec --out out/inspect2
    bestview inspect SCENARIO --plan out/demo --robot franka:HOST --camera realsense --record out/rec --out out/real

reads the plan's views (OUT/views.csv of `bestview plan`), builds the twin of the real cell (the
scenario plus the truth file: the part's actual pose, unknown obstacles), maps the cell with the
OctoMap along the scan trajectory, plans and executes collision-free motions to the views best
first, scans, registers the scan on the fixture (the scene's CAD, the part's region cut out: the
part is measured relative to the assembly), matches the part near its nominal pose and prints the
verdict with both deviations (fixture-referenced and in the base frame) and their uncertainty.
Outputs in --out: verdict.json, scan.ply, octomap.bt and, with Meshcat (the default), replay.html,
a page that replays the motion and the scans offline.

With --record DIR the twin's motions and captures are recorded into DIR (hardware/record.py);
--replay DIR inspects such a recording instead of the twin (hardware/replay.py: the same plan must
ask for the recorded motions). --robot franka:HOST and --camera twin|realsense[:SERIAL] inspect a
real cell (cli/cells.py: --dry-run, --yes); --record records it too.

Exit status: 0 pass, 1 fail, 3 undetermined, 4 missing (nothing that is the part near its nominal
pose); 2 for bad input (as every subcommand).

On an assembly (a scenario with more than one part; `--plan` the folder of `bestview plan` on it,
with assembly_plan.csv) the plan's route runs on the twin and every part gets its verdict
(`online.assembly_inspect`): verdict.json and verdicts.csv in --out; rescans of the parts left
undetermined within --cycle-budget-s (default: the scenario's assembly.cycle.budget_s). Its exit
status is the worst part's: 1 if any fails, else 4 if any is missing, else 3 if any is
undetermined, else 0. --record, --replay, --robot, --camera and Meshcat are the one-part
inspection's (Meshcat is not opened on an assembly).
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from bestview_drake.cli.args import duration, in_place, nonnegative_int, output_dir, port, positive_float
from bestview_drake.cli.cells import add_cell_options, open_cell, real_cell_asked
from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import check_output_dir

_log = logging.getLogger(__name__)

#: Exit status of each verdict.
EXIT_STATUS = {"pass": 0, "fail": 1, "undetermined": 3, "missing": 4}


def add_inspect_parser(subparsers) -> argparse.ArgumentParser:
    """Adds `inspect` to the CLI's subparsers; returns its parser."""
    parser = subparsers.add_parser(
        "inspect", help="inspect the part online: OctoMap, motion planning, scan, pass/fail verdict",
        description=__doc__.split("\n\n")[0].splitlines()[0],
    )
    parser.add_argument("scenario", type=Path, help="scenario YAML file (the cell as designed)")
    parser.add_argument("--plan", type=Path, required=True, help="the offline plan's folder (with views.csv)")
    parser.add_argument("--truth", type=Path, default=None,
                        help="truth YAML of the real cell (part pose, obstacles); default: the cell as designed")
    parser.add_argument("--out", type=Path, default=Path("out/inspect"), help="output folder (default out/inspect)")
    parser.add_argument("--record", type=Path, default=None, metavar="DIR",
                        help="record the cell's motions and captures into DIR (for --replay)")
    parser.add_argument("--bag", action="store_true",
                        help="with --record: also write the session as a ROS 2 bag, DIR/bag "
                        "(--replay DIR/bag replays it)")
    parser.add_argument("--replay", type=Path, default=None, metavar="DIR",
                        help="inspect a recorded cell (a folder of --record, or a ROS 1 / ROS 2 bag) instead of the "
                        "twin; the same plan must ask for the recorded motions")
    parser.add_argument("--seed", type=nonnegative_int, default=None,
                        help="seed of the planner (default: the scenario's)")
    parser.add_argument("--no-meshcat", dest="meshcat", action="store_false",
                        help="no Meshcat (and no replay.html)")
    parser.add_argument("--port", type=port, default=None, help="Meshcat port (default: first free of 7000-7099)")
    parser.add_argument("--duration", type=duration, default=0.0,
                        help="seconds to keep Meshcat served after the run (default 0; replay.html stays)")
    parser.add_argument("--cycle-budget-s", type=positive_float, default=None,
                        help="an assembly: the cycle the rescans must fit, seconds (default: the scenario's "
                             "assembly.cycle.budget_s; shorter than one view: an input error)")
    add_cell_options(parser)
    parser.set_defaults(run=run_inspect)
    return parser


def run_inspect(args: argparse.Namespace) -> int:
    from bestview_drake.online.reader import load_plan
    from bestview_drake.online.run import replay_inspection, run_inspection
    from bestview_drake.scenario import load_scenario, overlay_of
    from bestview_drake.twin.truth import load_truth

    check_output_dir(args.out)
    if args.replay is not None and (args.truth is not None or args.record is not None or real_cell_asked(args)):
        raise BestviewError("inspect --replay DIR inspects a recording: --truth, --record, --robot and --camera "
                            "are for a live cell")
    if args.dry_run and args.robot is None:
        raise BestviewError("inspect --dry-run reads a real robot and moves the twin: give --robot franka:HOST")
    if args.bag and args.record is None:
        raise BestviewError("inspect --bag writes the recording as a ROS 2 bag: give --record DIR too")
    if args.record is not None:
        check_output_dir(args.record, "--record")
    scenario = load_scenario(args.scenario, [overlay_of({"seed": args.seed})], "the command line")
    truth = load_truth(args.truth) if args.truth is not None else None
    if len(scenario.parts) > 1:
        return _inspect_assembly(args, scenario, truth)
    if args.cycle_budget_s is not None:
        raise BestviewError(f"--cycle-budget-s: inspects an assembly (a scenario with parts:); {args.scenario} has "
                            "one part")
    load_plan(args.plan)  # a missing or broken views.csv is an input error before any work
    with output_dir(args.out) as out:
        meshcat = _meshcat(args.port) if args.meshcat else None
        if args.replay is not None:
            run = replay_inspection(scenario, args.plan, args.replay, out, meshcat)
        elif real_cell_asked(args):
            run = _inspect_real_cell(args, scenario, truth, out, meshcat)
        else:
            run = run_inspection(scenario, args.plan, truth, out, meshcat, record=args.record, bag=args.bag)
    files = {name: in_place(path, out, args.out) for name, path in run.files.items()}
    verdict = run.inspection.verdict
    for attempt in verdict.attempts:
        print(f"view #{attempt.rank} (phi {attempt.phi_deg:.1f}, theta {attempt.theta_deg:.1f} deg): "
              f"{attempt.outcome}{': ' + attempt.detail if attempt.detail else ''}")
    octo = verdict.octomap
    print(f"octomap: {octo.clouds} clouds, {octo.unexpected_voxels} unexpected voxels; "
          f"{verdict.executed_configurations} configurations executed, {verdict.contacts} in contact")
    print(verdict.summary())
    for name, path in files.items():
        print(f"{name}: {path}")
    if meshcat is not None:
        print(f"Meshcat: {meshcat.web_url()}", flush=True)
        deadline = time.monotonic() + args.duration
        while time.monotonic() < deadline:
            time.sleep(min(0.5, max(0.0, deadline - time.monotonic())))
    return EXIT_STATUS[verdict.status]


def _inspect_assembly(args: argparse.Namespace, scenario, truth) -> int:
    """`inspect` on an assembly (`online.assembly_inspect`): the route on the twin, a verdict per part."""
    from bestview_drake.offline.assembly_run import check_cycle_budget
    from bestview_drake.online.assembly_inspect import load_assembly_plan, run_assembly_inspection, \
        write_assembly_verdicts

    if args.replay is not None or args.record is not None or real_cell_asked(args) or args.dry_run:
        raise BestviewError(f"inspect: {args.scenario} is an assembly of {len(scenario.parts)} parts, inspected on the "
                            "twin; --record, --replay, --robot, --camera and --dry-run inspect one part")
    check_cycle_budget(args.cycle_budget_s, scenario.assembly.cycle)  # one line, before any work
    load_assembly_plan(args.plan, [p.name for p in scenario.parts])  # a missing or broken plan: input error
    with output_dir(args.out) as out:
        result = run_assembly_inspection(scenario, args.plan, truth, args.cycle_budget_s)
        files = write_assembly_verdicts(out, result, scenario, args.plan)
    for name, verdict in result.verdicts.items():
        print(f"{name}: {verdict.summary()}")
    c = result
    breakdown = {key: sum(getattr(s, key) for s in c.stops) for key in ("motion_s", "settle_s", "capture_s", "match_s")}
    planned = "" if c.planned_cycle_s is None else f" (planned {c.planned_cycle_s:.2f} s)"
    print(f"{c.status.upper()}: cycle {c.cycle_s:.2f} s measured{planned}: motion {breakdown['motion_s']:.2f}, "
          f"settle {breakdown['settle_s']:.2f}, capture {breakdown['capture_s']:.2f}, "
          f"match {breakdown['match_s']:.2f}; "
          f"{_count(len([s for s in c.stops if s.kind != 'home']), 'stop')}, {_count(c.rescans, 'rescan')}")
    for name, path in files.items():
        print(f"{name}: {in_place(path, out, args.out)}")
    return EXIT_STATUS[result.status]


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _inspect_real_cell(args: argparse.Namespace, scenario, truth, out: Path, meshcat):
    """The inspection of a real cell (`cli.cells.open_cell`), recorded with --record."""
    from bestview_drake.online.run import inspect_cell, inspection_config, write_replay
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell

    motion = inspection_config(scenario).motion
    cell = open_cell(args, scenario, lambda: SimCell(real_cell(scenario, truth), motion.resolution_rad,
                                                     motion.speed_rad_s, meshcat))
    try:
        robot, camera, recording = cell.robot, cell.camera, None
        if args.record is not None:
            from bestview_drake.hardware.record import Recording

            recording = Recording(args.record, robot, camera)
            robot, camera = recording.robot, recording.camera
        if cell.twin is not None:
            cell.twin.start_recording()
        run = inspect_cell(scenario, args.plan, robot, camera, out, meshcat)
        if cell.twin is not None:
            cell.twin.publish_recording()
        if recording is not None:
            from bestview_drake.hardware.rosbag import close_recording

            close_recording(recording, args.bag)
    finally:
        cell.close()
    return write_replay(run, out, meshcat)


def _meshcat(port: int | None):
    from bestview_drake.station.meshcats import open_meshcat

    return open_meshcat(port)

