"""Mapping before the first view (thesis section 5.4): the OctoMap along the scan trajectory.

The robot moves through the scan trajectory (linear in joint space between its waypoints, from
the configuration it is at) while the camera takes a cloud every 1 / update_rate_hz seconds of
motion, and at the start; each cloud is inserted into the OctoMap with its sensor origin. The
motion is cut into pieces of speed / update_rate radians, one `Robot.execute` each, so a back end
that cannot stream still gives the thesis's refresh rate.

What the map holds that the planner must avoid, the obstacles, is what the CAD does not explain:
the occupied voxels less those within `self_filter_m` of the robot at the configuration a cloud
was taken from (the camera seeing the arm: MoveIt's self filter) and those within
`known_filter_m` of the known cell. Those unexpected voxels are extended `shadow_depth_m` behind
themselves into unobserved space (`occupancy.fill_shadows`: the obstacle's unseen inside and back)
and merged into boxes for the planning scene.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from bestview_drake.geometry.voxels import merge_voxels
from bestview_drake.hardware.interfaces import Camera, Execution, Robot
from bestview_drake.online.motion import interpolate_path
from bestview_drake.online.occupancy import OccupancyMap, fill_shadows
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.verdict_file import MapSummary
from bestview_drake.scenario.inspection import InspectionConfig

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ObstacleMap:
    """The mapping's result.

    Fields:
        occupancy: the OctoMap.
        obstacle_voxels: (N, 3) integer indices of the voxels the CAD does not explain.
        lower_W, upper_W: (M, 3) corners of the boxes covering them, metres.
        executions: the motions of the scan trajectory.
        summary: counts and time.
    """

    occupancy: OccupancyMap
    obstacle_voxels: np.ndarray
    lower_W: np.ndarray
    upper_W: np.ndarray
    executions: list[Execution]
    summary: MapSummary

    @property
    def stopped(self) -> Execution | None:
        """The motion that did not complete (the robot stopped), or None."""
        return next((e for e in self.executions if not e.completed), None)


def scan_pieces(path: np.ndarray, resolution_rad: float, piece_rad: float) -> list[np.ndarray]:
    """The path (K, 7) interpolated at the resolution and cut into pieces of about piece_rad.

    Each piece starts at the configuration the previous one ended at.
    """
    dense = interpolate_path(path, resolution_rad)
    if len(dense) < 2:
        return []
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    count = max(int(np.ceil(arc[-1] / piece_rad - 1e-9)), 1)
    cuts = [int(np.searchsorted(arc, arc[-1] * k / count - 1e-12)) for k in range(count + 1)]
    cuts[-1] = len(dense) - 1
    return [dense[a:b + 1] for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def build_obstacle_map(robot: Robot, camera: Camera, scene: PlanningScene, config: InspectionConfig) -> ObstacleMap:
    """Runs the scan trajectory, builds the OctoMap and puts its obstacles into the planning scene.

    Stops early if a motion does not complete (see `ObstacleMap.stopped`).
    """
    start = time.perf_counter()
    octo, motion = config.octomap, config.motion
    occupancy = OccupancyMap(octo)
    self_voxels: set[tuple[int, int, int]] = set()
    executions: list[Execution] = []

    def take_cloud() -> None:
        capture = camera.capture()
        occupancy.insert(capture.p_WQ, capture.X_WS)
        if octo.self_filter_m > 0:
            voxels = occupancy.occupied_voxels()
            near = scene.near_robot(occupancy.voxel_centres(voxels), robot.joints(), octo.self_filter_m)
            self_voxels.update(map(tuple, voxels[near]))

    waypoints = np.asarray(config.scan.waypoints, dtype=float).reshape(-1, 7)
    if len(waypoints):
        path = np.vstack([robot.joints()[None], waypoints])
        take_cloud()
        for piece in scan_pieces(path, motion.resolution_rad, motion.speed_rad_s / octo.update_rate_hz):
            execution = robot.execute(piece)
            executions.append(execution)
            if not execution.completed:
                _log.warning("mapping: the robot stopped on the scan trajectory (%s)", execution.reason)
                break
            take_cloud()
    occupied = occupancy.occupied_voxels()
    keep = np.array([tuple(v) not in self_voxels for v in occupied], dtype=bool)
    candidates = occupied[keep] if len(occupied) else occupied
    if len(candidates) and octo.known_filter_m > 0:
        candidates = candidates[~scene.near_known(occupancy.voxel_centres(candidates), octo.known_filter_m)]
    seen = len(candidates)
    candidates = fill_shadows(occupancy, candidates, octo.shadow_depth_m)
    lower, upper = merge_voxels(candidates)
    res = occupancy.resolution_m
    lower_W, upper_W = lower * res, upper * res
    scene.set_obstacles(lower_W, upper_W)
    summary = MapSummary(occupancy.clouds, occupancy.points, len(occupied), seen, len(candidates), len(lower),
                         time.perf_counter() - start)
    _log.info("octomap: %d clouds, %d occupied voxels, %d unexpected, %d with their shadows "
              "(%d boxes), %.1f s", summary.clouds, summary.occupied_voxels, summary.unexpected_voxels,
              summary.obstacle_voxels, summary.obstacle_boxes, summary.time_s)
    return ObstacleMap(occupancy, candidates, lower_W, upper_W, executions, summary)
