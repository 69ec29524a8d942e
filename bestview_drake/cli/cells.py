"""The real-cell flags a workflow command shares: `--robot`, `--camera`, `--dry-run`, `--yes`.

    --robot franka:HOST          a Franka arm through libfranka (`hardware.franka`); default the twin
    --camera twin                the twin renders from the joints the robot reports (default)
    --camera realsense[:SERIAL]  a RealSense on the flange (`hardware.realsense`; the only one if no serial)
    --dry-run                    the real robot is only read: the twin, started where it stands, plans
                                 and plays every motion (Meshcat shows them); nothing moves
    --yes                        move without asking before the first motion

`open_cell` connects (an input error, exit 2, if the robot does not answer within 5 s, is not
ready to move, or the camera's serial is not found) and gives the Robot and Camera the workflow
drives, the twin (or None) and a closer.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
from dataclasses import dataclass

from bestview_drake.errors import BestviewError

_log = logging.getLogger(__name__)


def robot_spec(text: str) -> str:
    """`franka:HOST`: the host."""
    kind, _, host = text.partition(":")
    if kind != "franka" or not host:
        raise argparse.ArgumentTypeError(f"expected franka:HOST (a Franka arm's address), got {text!r}")
    return host


def camera_spec(text: str) -> tuple[str, str]:
    """`twin` or `realsense[:SERIAL]`: (kind, serial or "")."""
    kind, _, serial = text.partition(":")
    if kind == "twin" and not serial:
        return ("twin", "")
    if kind == "realsense":
        return ("realsense", serial)
    raise argparse.ArgumentTypeError(f"expected twin or realsense[:SERIAL], got {text!r}")


def add_cell_options(parser: argparse.ArgumentParser, source=None) -> None:
    """The flags, `--robot` into `source` where the command's sources are mutually exclusive."""
    group = parser.add_argument_group("a real cell")
    (source or group).add_argument("--robot", type=robot_spec, default=None, metavar="franka:HOST",
                       help="a Franka arm (libfranka; pip install 'bestview_drake[franka]'); default: the twin")
    group.add_argument("--camera", type=camera_spec, default=("twin", ""), metavar="twin|realsense[:SERIAL]",
                       help="the camera: the twin rendering at the robot's reported joints (default), or a RealSense "
                            "(pip install 'bestview_drake[realsense]')")
    group.add_argument("--dry-run", action="store_true",
                       help="plan and show every motion in Meshcat (the twin, from where the robot is); nothing moves")
    group.add_argument("--yes", action="store_true", help="move the real robot without asking first")


def real_cell_asked(args: argparse.Namespace) -> bool:
    """The flags name real hardware."""
    return args.robot is not None or args.camera[0] != "twin"


@dataclass
class OpenCell:
    """What `open_cell` gives: the workflow's Robot and Camera, the twin (None without one)."""

    robot: object
    camera: object
    twin: object
    close: object


def open_cell(args: argparse.Namespace, scenario, twin_factory) -> OpenCell:
    """The cell the flags name (module docstring).

    Args:
        args: the parsed flags (`add_cell_options`).
        scenario: the loaded scenario (robot.model, hardware, sensor).
        twin_factory: a function of no arguments giving the twin (`twin.sim.SimCell`).
    """
    from bestview_drake.hardware.confirm import ConfirmedRobot
    from bestview_drake.scenario import pose
    from bestview_drake.station.arms import ARMS

    stack = contextlib.ExitStack()
    kind, serial = args.camera
    if args.robot is None:
        raise BestviewError("--camera realsense needs a real robot (--robot franka:HOST): the capture's pose is "
                            "the robot's")
    from bestview_drake.hardware.franka import FrankaRobot

    config = scenario.hardware.franka
    robot = FrankaRobot(args.robot, ARMS[scenario.robot.model], config)
    stack.callback(robot.close)
    twin = None
    if args.dry_run or kind == "twin":
        twin = twin_factory()
        twin.place(robot.joints())
    if args.dry_run:
        _log.info("dry run: franka:%s is only read; the twin plans and plays every motion", args.robot)
        return OpenCell(twin.robot, twin.camera, twin, stack.close)
    what = f"franka:{args.robot} ({scenario.robot.model}, speed factor {config.speed_factor:g})"
    moving = robot if args.yes else ConfirmedRobot(robot, what)
    if kind == "twin":
        camera = twin.following_camera(moving)
    else:
        from bestview_drake.hardware.realsense import REALSENSE_RECORDING, RealSenseCamera

        record = getattr(args, "record", None)  # --record DIR: the camera's own frames into DIR/realsense.db3
        camera = RealSenseCamera.open(serial, scenario.sensor, scenario.hardware.realsense, moving,
                                      pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES),
                                      record_to=None if record is None else record / REALSENSE_RECORDING)
        stack.callback(camera.close)
    return OpenCell(moving, camera, twin, stack.close)
