"""An online inspection of a cell: build everything, run the sequence, write the outputs.

    plan folder (views.csv) ─► reader ─┐
    scenario (the CAD) ─► planning scene, IK, part model ─► sequence ─► verdict
    a cell's Robot and Camera (`hardware.interfaces`) ─┘
        the twin: scenario + truth ─► real_cell ─► SimCell        (`run_inspection`, optionally recorded)
        a replay of a recorded folder ─► ReplayCell               (`replay_inspection`)

`inspect_cell` is the workflow; it takes the cell's Robot and Camera and never knows which.
Outputs, written atomically into the output folder: verdict.json (`verdict.save_verdict_json`),
scan.ply (the last scan, world frame), octomap.bt (the OctoMap, for octovis), and with Meshcat
replay.html (the recorded motion, the obstacles and the scans, a page that plays offline).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from bestview_drake.hardware.interfaces import Camera, Robot
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.online.reader import load_plan, plan_seed
from bestview_drake.online.sequence import Inspection, inspect
from bestview_drake.online.verdict_file import save_verdict_json
from bestview_drake.perception.model import part_model
from bestview_drake.scenario import Scenario
from bestview_drake.scenario.inspection import InspectionConfig, check_inspection_config
from bestview_drake.twin.cell import real_cell
from bestview_drake.twin.truth import TruthConfig

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InspectionRun:
    """An inspection and the files it wrote (by name: verdict, scan, octomap, replay)."""

    inspection: Inspection
    files: dict[str, Path]


def inspection_config(scenario: Scenario) -> InspectionConfig:
    """The scenario's `inspection` settings, checked (InspectionConfigError names the field)."""
    check_inspection_config(scenario.inspection, scenario.source)
    return scenario.inspection


def inspect_cell(scenario: Scenario, plan_dir: str | Path, robot: Robot, camera: Camera,
                 out_dir: str | Path | None = None, meshcat=None, cache_dir: Path | None = None) -> InspectionRun:
    """Inspects a cell (its Robot and Camera) from the plan's views.

    Args:
        scenario: the loaded scenario (the cell as designed).
        plan_dir: a folder with views.csv (`bestview plan --out`, or `manual_plan.write_manual_plan`).
        robot, camera: the cell (the twin's, a replay's, a driver's).
        out_dir: where to write the outputs (verdict.json, scan.ply, octomap.bt; the callers add
            replay.html); None writes nothing.
        meshcat: optional Meshcat to show the map and the scans in.
        cache_dir: the station's cache folder.
    """
    from bestview_drake.online.planning_scene import PlanningScene
    from bestview_drake.planning.reachability import ReachabilityChecker

    config = inspection_config(scenario)
    views = load_plan(plan_dir)
    scene = PlanningScene(scenario, config.motion.margin_m, cache_dir)
    # One station of the known cell: the planning scene's collision queries and the IK share it.
    # The plan's seed: the same IK program, restarts and collision geometry as the plan's check.
    seed = plan_seed(plan_dir)
    checker = ReachabilityChecker(scene.station, scenario.reachability, scenario.robot.q_home,
                                  scenario.seed if seed is None else seed)
    model = part_model(scenario)

    on_map = on_scan = None
    if meshcat is not None:
        from bestview_drake.online.display import show_obstacle_map, show_scan

        def on_map(obstacle_map):
            show_obstacle_map(meshcat, obstacle_map)

        def on_scan(view, capture, match):
            show_scan(meshcat, f"view_{view.rank}", capture.p_WQ)

    inspection = inspect(scenario, views, robot, camera, config=config, scene=scene,
                         reach_check=checker.check, model=model, on_map=on_map, on_scan=on_scan)
    files = _write_outputs(Path(out_dir), inspection) if out_dir is not None else {}
    return InspectionRun(inspection, files)


def run_inspection(scenario: Scenario, plan_dir: str | Path, truth: TruthConfig | None = None,
                   out_dir: str | Path | None = None, meshcat=None, cache_dir: Path | None = None, *,
                   record: str | Path | None = None, bag: bool = False) -> InspectionRun:
    """Inspects the twin of the real cell from the plan's views (`inspect_cell` on a `SimCell`).

    Args:
        truth: the real cell (`twin.truth.load_truth`: part pose, obstacles, errors); None = the
            cell exactly as designed.
        meshcat: optional Meshcat to replay the inspection in (the twin's motion is recorded).
        record: a folder to record the twin's motions and captures into (`hardware.record`), for
            `replay_inspection`; bag: also as a ROS 2 bag (RECORD/bag).
        The other arguments: `inspect_cell`'s.
    """
    from bestview_drake.twin.sim import SimCell

    config = inspection_config(scenario)
    cell = SimCell(real_cell(scenario, truth, cache_dir), config.motion.resolution_rad, config.motion.speed_rad_s,
                   meshcat)
    robot, camera, recording = cell.robot, cell.camera, None
    if record is not None:
        from bestview_drake.hardware.record import Recording

        recording = Recording(record, robot, camera)
        robot, camera = recording.robot, recording.camera
    cell.start_recording()
    run = inspect_cell(scenario, plan_dir, robot, camera, out_dir, meshcat, cache_dir)
    cell.publish_recording()
    if recording is not None:
        from bestview_drake.hardware.rosbag import close_recording

        close_recording(recording, bag)
    return write_replay(run, out_dir, meshcat)


def replay_inspection(scenario: Scenario, plan_dir: str | Path, folder: str | Path, out_dir: str | Path | None = None,
                      meshcat=None, cache_dir: Path | None = None) -> InspectionRun:
    """Inspects a recorded cell (`hardware.replay.open_replay`: a recorded folder or a ROS bag) from
    the plan's views: the recording's motions and captures served in order (`inspect_cell`'s
    arguments otherwise).

    Raises:
        ReplayError: the inspection asks for another motion than the recording holds.
    """
    from bestview_drake.hardware.replay import open_replay
    from bestview_drake.scenario import pose

    cell = open_replay(folder, pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES))
    run = inspect_cell(scenario, plan_dir, cell.robot, cell.camera, out_dir, meshcat, cache_dir)
    cell.finish()
    return write_replay(run, out_dir, meshcat)


def _write_outputs(out_dir: Path, inspection: Inspection) -> dict[str, Path]:
    from bestview_drake.io.pointclouds import save_ply

    out_dir.mkdir(parents=True, exist_ok=True)
    files = {"verdict": save_verdict_json(out_dir / "verdict.json", inspection.verdict)}
    if inspection.capture is not None and len(inspection.capture.p_WQ):
        files["scan"] = save_ply(out_dir / "scan.ply", inspection.capture.p_WQ)
    files["octomap"] = inspection.obstacle_map.occupancy.write(out_dir / "octomap.bt")
    return files


def write_replay(run: InspectionRun, out_dir: str | Path | None, meshcat) -> InspectionRun:
    """Adds replay.html (what Meshcat shows, a page that plays offline) to the run's files."""
    if meshcat is not None and out_dir is not None:
        run.files["replay"] = write_text_atomic(Path(out_dir) / "replay.html", meshcat.StaticHtml())
    return run
