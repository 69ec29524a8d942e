"""`bestview reconstruct`: scans (on the twin, or recorded) to a scene cloud, and its output files.

Outputs, written atomically into the output folder:

    scene.ply        the reconstructed scene: points and normals in the robot base B, metres
    scans/*.ply      the scans in the sensor frame, metres (twin mode: what the camera gave)
    poses.csv        the robot's reported end-effector pose X_BE per scan (`scans_io`), so that
                     `--scans-dir scans --poses poses.csv` reproduces the cloud
    summary.json     settings, points per scan, ICP corrections and, on the twin, the error
                     against the true surface
    scenario.yaml    (with a scenario) the scenario with its scene replaced by scene.ply: ready
                     for `bestview plan`
    scene_mesh.obj   the mesh the station renders for scene.ply (also cached)

The reconstruction is in the robot base frame B: the new scenario places it at X_WA = X_WB.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.geometry.transforms import xyz_quat
from bestview_drake.hardware.interfaces import Camera, Robot
from bestview_drake.io.atomic import atomic_path, write_text_atomic
from bestview_drake.io.meshes import load_mesh
from bestview_drake.io.pointclouds import save_ply
from bestview_drake.reconstruction.acquisition import ScanPose, acquire, manual_poses, spherical_path
from bestview_drake.reconstruction.merging import MergedCloud, SensorScan, merge_scans
from bestview_drake.reconstruction.scans_io import POSES_CSV, save_scans
from bestview_drake.scenario import Scenario, dump_scenario, pose
from bestview_drake.scenario.reconstruction import ReconstructionConfig, check_reconstruction_config
from bestview_drake.twin.sim import SimCell

_log = logging.getLogger(__name__)

SCENE_PLY = "scene.ply"
SCANS_DIR = "scans"
#: Spacing of the samples of the part's nominal surface that the part cut measures against, metres.
PART_SAMPLE_SPACING_M = 0.001
#: The twin's path resolution and speed: `move_to` places the arm at each scan pose (no motion
#: is planned between them), so they only set the simulated time step.
PLACE_RESOLUTION_RAD = 0.02
PLACE_SPEED_RAD_S = 1.0


@dataclass(frozen=True)
class Reconstruction:
    """What a reconstruction produced.

    Fields:
        cloud: the merged scene, in the robot base B.
        scans: the scans, with the reported poses.
        poses: the planned scans (twin mode; empty for recorded scans).
        X_ES: the sensor mounting the scans were merged with.
        summary: what summary.json holds.
        files: the output files by name ("scene", "poses", "summary", "scenario", "mesh").
    """

    cloud: MergedCloud
    scans: list[SensorScan]
    poses: list[ScanPose]
    X_ES: RigidTransform
    summary: dict
    files: dict[str, Path]


def robot_base(scenario: Scenario | None) -> RigidTransform:
    """X_WB of the scenario's robot (identity without a scenario)."""
    return pose(scenario.robot.X_WB) if scenario is not None else RigidTransform()


def part_samples_in_base(scenario: Scenario) -> np.ndarray:
    """(M, 3) samples of the part's nominal surface in the robot base B, metres (for the part cut)."""
    from bestview_drake.sensing.hpr import sample_surface_uniform

    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=source)
    X_BP = robot_base(scenario).inverse() @ pose(scenario.part.X_WP)
    mesh.apply_transform(X_BP.GetAsMatrix4())
    p, _ = sample_surface_uniform(mesh, PART_SAMPLE_SPACING_M, scenario.seed)
    return np.vstack([p, mesh.vertices])


def twin(scenario: Scenario, truth, config: ReconstructionConfig, cache_dir=None) -> SimCell:
    """The twin of the real cell as a Robot and a Camera (`twin.sim.SimCell`): the scenario with the
    truth's part pose, obstacles and errors; the joints land config.twin_joint_error_rad off each
    command (seeded by config.seed)."""
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell

    return SimCell(real_cell(scenario, truth, cache_dir), PLACE_RESOLUTION_RAD, PLACE_SPEED_RAD_S,
                   execution_error_rad=config.twin_joint_error_rad, seed=config.seed)


def scan_cell(scenario: Scenario, config: ReconstructionConfig, robot: Robot, camera: Camera, *, auto: bool,
              checker=None) -> tuple[list[ScanPose], list[SensorScan], list[np.ndarray]]:
    """The scans of a cell (its Robot and Camera): the spherical path (auto) or the manual list,
    each pose checked for reachability on the scenario's cell (what is known) and taken
    (`acquisition.acquire`: a protective stop there moves the path on to the next view of its
    slot). Returns (the poses taken, their scans, the joints the robot reported)."""
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.views import part_center

    checker = checker or reachability_checker(scenario)
    if auto:
        p_WC = np.array(config.path.center, dtype=float) if config.path.center else part_center(scenario)
        return acquire(robot, camera, checker.check, lambda check: spherical_path(check, p_WC, config.path))
    sensor_poses = [t.GetDeterministicValue() for t in config.sensor_poses]
    return acquire(robot, camera, checker.check, lambda check: manual_poses(check, sensor_poses))


def reconstructed_scenario(scenario: Scenario, cloud: Path) -> Scenario:
    """The scenario with its scene replaced by a cloud in the robot base (render and collision)."""
    scene = dataclasses.replace(scenario.scene, file=str(Path(cloud).resolve()),
                                collision_file=str(Path(cloud).resolve()), units="m",
                                X_WA=Transform(robot_base(scenario)))
    return dataclasses.replace(scenario, scene=scene)


def write_reconstruction(out_dir: Path, cloud: MergedCloud, scans: list[SensorScan], summary: dict,
                         scenario: Scenario | None = None, *, write_scans: bool = True,
                         mesh: bool = True) -> dict[str, Path]:
    """Writes the output files (see the module docstring); returns them by name."""
    out_dir = Path(out_dir)
    files = {"scene": save_ply(out_dir / SCENE_PLY, cloud.p_BQ, cloud.n_BQ)}
    if write_scans:
        files["poses"] = save_scans(out_dir / SCANS_DIR, scans, out_dir / POSES_CSV)
    if scenario is not None:
        files["scenario"] = write_text_atomic(
            out_dir / "scenario.yaml",
            "# Written by `bestview reconstruct`: the scenario with the reconstructed scene.\n"
            + dump_scenario(reconstructed_scenario(scenario, files["scene"])),
        )
    if mesh:
        from bestview_drake.station.cloud_meshes import cloud_obj
        from bestview_drake.station.panda import default_cache_dir

        obj, _ = cloud_obj(files["scene"], units="m", field="scene.file", source=None, cache_dir=default_cache_dir())
        with atomic_path(out_dir / "scene_mesh.obj") as tmp:
            shutil.copyfile(obj, tmp)
        files["mesh"] = out_dir / "scene_mesh.obj"
    files["summary"] = write_text_atomic(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return files


def summary_of(cloud: MergedCloud, scans: list[SensorScan], config: ReconstructionConfig, X_ES: RigidTransform,
               mode: str, poses: list[ScanPose] | None = None) -> dict:
    """The summary.json of a reconstruction."""
    from pydrake.common.yaml import yaml_dump_typed

    scans_info = []
    for i, scan in enumerate(scans):
        info = {"name": scan.name, "points": cloud.points_per_scan[i],
                "X_BE": dict(zip(("x", "y", "z", "qx", "qy", "qz", "qw"), map(float, xyz_quat(scan.X_BE))))}
        if poses:
            info.update(phi_deg=poses[i].phi_deg, theta_deg=poses[i].theta_deg)
        scans_info.append(info)
    return {
        "mode": mode,
        "scans": scans_info,
        "points_merged": cloud.points_merged,
        "points": int(len(cloud.p_BQ)),
        "voxel_size_m": config.voxel_size_m,
        "part_points_cut": cloud.part_points_cut,
        "outliers_removed": cloud.outliers_removed,
        "X_ES": dict(zip(("x", "y", "z", "qx", "qy", "qz", "qw"), map(float, xyz_quat(X_ES)))),
        "icp": [{"scan": c.name, "fitness": c.fitness, "rmse_mm": 1000 * c.rmse_m, "applied": c.applied,
                 "centroid_shift_mm": 1000 * c.shift_m} for c in cloud.icp],
        "config": yaml_dump_typed(config),
    }


def reconstruct_cell(scenario: Scenario, config: ReconstructionConfig, robot: Robot, camera: Camera, out_dir: Path,
                     *, auto: bool, X_ES: RigidTransform | None = None, mesh: bool = True, source: str = "twin",
                     true_cell=None) -> Reconstruction:
    """Scans a cell (its Robot and Camera) and reconstructs its scene (the first form of the command).

    Args:
        scenario: the cell as designed (reachability, the part's nominal pose, the sensor).
        config: the reconstruction settings.
        robot, camera: the cell (the twin's, a replay's, a driver's).
        out_dir: the output folder.
        auto: the spherical path (else config.sensor_poses).
        X_ES: the mounting to merge with (default: the scenario's sensor.X_ES, which is the
            calibrated one when the scenario names a calibration file).
        mesh: also write scene_mesh.obj.
        source: what the cell is, for the summary ("twin", "replay of DIR").
        true_cell: the real cell's truth (`twin.truth.TruthConfig`) to measure the result against
            (the twin's: its surface without the part); None: not measured.
    """
    where = f"{scenario.source}: reconstruction" if scenario.source else "reconstruction"
    check_reconstruction_config(config, where)
    X_ES = X_ES if X_ES is not None else pose(scenario.sensor.X_ES)
    poses, scans, _ = scan_cell(scenario, config, robot, camera, auto=auto)
    part = part_samples_in_base(scenario) if config.crop_part else None
    cloud = merge_scans(scans, X_ES, config, part)
    summary = summary_of(cloud, scans, config, X_ES, f"{source}, {'automatic path' if auto else 'manual poses'}", poses)
    if true_cell is not None:
        from bestview_drake.reconstruction.evaluation import scene_mesh_in_world, surface_error, true_scene_mesh
        from bestview_drake.sensing.hpr import sample_surface_uniform

        if true_cell.source:
            summary["truth"] = true_cell.source
        # The error against the real cell's surface (without the part), in the world.
        X_WB = robot_base(scenario).GetAsMatrix4()
        p_WQ = cloud.p_BQ @ X_WB[:3, :3].T + X_WB[:3, 3]
        reference, _ = sample_surface_uniform(scene_mesh_in_world(scenario), 0.002, scenario.seed)
        summary["error_vs_true_surface"] = surface_error(p_WQ, true_scene_mesh(scenario, true_cell),
                                                         reference).as_dict()
    files = write_reconstruction(out_dir, cloud, scans, summary, scenario, mesh=mesh)
    return Reconstruction(cloud, scans, poses, X_ES, summary, files)


def reconstruct_twin(scenario: Scenario, truth, config: ReconstructionConfig, out_dir: Path, *, auto: bool,
                     X_ES: RigidTransform | None = None, mesh: bool = True, record: Path | None = None,
                     bag: bool = False) -> Reconstruction:
    """Scans the twin of the real cell (`twin`) and reconstructs its scene, measured against the
    truth's surface (`reconstruct_cell`).

    Args:
        truth: the real cell (`twin.truth.load_truth`), or None for the cell as designed.
        record: a folder to record the twin's moves and scans into (`hardware.record`), for a replay;
            bag: also as a ROS 2 bag (RECORD/bag).
    """
    from bestview_drake.twin.truth import TruthConfig

    check_reconstruction_config(config, f"{scenario.source}: reconstruction" if scenario.source else "reconstruction")
    cell = twin(scenario, truth, config)
    robot, camera = cell.robot, cell.camera
    recording = None
    if record is not None:
        from bestview_drake.hardware.record import Recording

        recording = Recording(record, robot, camera)
        robot, camera = recording.robot, recording.camera
    result = reconstruct_cell(scenario, config, robot, camera, out_dir, auto=auto, X_ES=X_ES, mesh=mesh,
                              true_cell=truth or TruthConfig())
    if recording is not None:
        from bestview_drake.hardware.rosbag import close_recording

        close_recording(recording, bag)
    return result


def reconstruct_replay(scenario: Scenario, folder: Path, config: ReconstructionConfig, out_dir: Path, *, auto: bool,
                       X_ES: RigidTransform | None = None, mesh: bool = True, truth=None) -> Reconstruction:
    """Reconstructs from a recorded cell (`hardware.replay.open_replay`: a folder or a ROS bag): the same poses planned,
    the recorded scans served in order (`reconstruct_cell`).

    Args:
        folder: the recording (`--record`'s folder).
        truth: optional: the truth of the recorded twin, to measure the result against.
    """
    from bestview_drake.hardware.replay import open_replay
    from bestview_drake.scenario import pose

    cell = open_replay(folder, pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES))
    result = reconstruct_cell(scenario, config, cell.robot, cell.camera, out_dir, auto=auto, X_ES=X_ES, mesh=mesh,
                              source=f"replay of {folder}", true_cell=truth)
    cell.finish()
    return result


def reconstruct_recorded(scans_dir: Path, poses_csv: Path, X_ES: RigidTransform, config: ReconstructionConfig,
                         out_dir: Path, *, scenario: Scenario | None = None, units: str = "m",
                         mesh: bool = True) -> Reconstruction:
    """Reconstructs a scene from recorded scans (the second form of the command).

    Args:
        scans_dir, poses_csv: the recorded scans (`scans_io`).
        X_ES: the calibrated sensor mounting.
        config: the reconstruction settings.
        out_dir: the output folder.
        scenario: optional: the part's nominal pose to cut, and the scenario to write.
        units: the units of the scans.
    """
    from bestview_drake.reconstruction.scans_io import load_scans

    where = f"{scenario.source}: reconstruction" if scenario is not None and scenario.source else "reconstruction"
    check_reconstruction_config(config, where)
    scans = load_scans(scans_dir, poses_csv, units)
    part = part_samples_in_base(scenario) if scenario is not None and config.crop_part else None
    cloud = merge_scans(scans, X_ES, config, part)
    summary = summary_of(cloud, scans, config, X_ES, "recorded scans")
    summary.update(scans_dir=str(scans_dir), poses=str(poses_csv))
    files = write_reconstruction(out_dir, cloud, scans, summary, scenario, write_scans=False, mesh=mesh)
    return Reconstruction(cloud, scans, [], X_ES, summary, files)
