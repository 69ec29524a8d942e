"""Checks of a suite scene on a coarse grid of views: reachable, and how much of the part they see.

A view's visible part pixels are the valid pixels of the ideal depth image (no sensor noise) whose
world point lies within `ON_PART_M` of the part's surface at its nominal pose and nearer to the
part than to the scene: the part as the camera sees it, occlusions included.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import trimesh

from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.lifetimes import owned
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import Scenario, pose
from bestview_drake.sensing.scan import take_scan
from bestview_drake.station.builder import make_station
from bestview_drake.views import view_sphere

ON_PART_M = 0.0015


@dataclass(frozen=True)
class ViewCheck:
    """One view: (phi, theta) in degrees, the reachability answer and the visible part pixels."""

    phi_deg: float
    theta_deg: float
    reachable: bool
    reason: str
    part_pixels: int


def _without_noise(scenario: Scenario) -> Scenario:
    noise = dataclasses.replace(scenario.sensor.noise, enabled=False)
    return dataclasses.replace(scenario, sensor=dataclasses.replace(scenario.sensor, noise=noise))


class _Distance:
    """Distances of points to a mesh (Open3D's raycasting scene)."""

    def __init__(self, mesh: trimesh.Trimesh):
        import open3d as o3d

        self._o3d = o3d
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                                  o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))

    def __call__(self, p: np.ndarray) -> np.ndarray:
        return self._scene.compute_distance(self._o3d.core.Tensor(p.astype(np.float32))).numpy()


class SceneChecker:
    """Reachability and visible part pixels of views of one scenario.

    Args:
        scenario: a loaded scenario (`load_scenario`).
    """

    def __init__(self, scenario: Scenario):
        self._scenario = scenario
        self._sphere = view_sphere(scenario)
        self._reach = reachability_checker(scenario)
        self._station = make_station(_without_noise(scenario))
        self._context = owned(self._station.CreateDefaultContext())
        part = trimesh.load(scenario.part.file, force="mesh").apply_transform(pose(scenario.part.X_WP).GetAsMatrix4())
        scene = trimesh.load(scenario.scene.file, force="mesh").apply_transform(
            pose(scenario.scene.X_WA).GetAsMatrix4())
        self._to_part, self._to_scene = _Distance(part), _Distance(scene)

    def home_clearance_m(self) -> float:
        """The smallest distance between the robot and the scene (or itself) at q_home, metres."""
        return self._reach.min_distance_at(np.asarray(self._scenario.robot.q_home, float))

    def view(self, phi_deg: float, theta_deg: float, *, render: bool = True) -> ViewCheck:
        """Checks one view; renders it only when it is reachable (and `render`)."""
        X_WS = self._sphere.sensor_pose(np.radians(phi_deg), np.radians(theta_deg))
        reach = self._reach.check(X_WS)
        pixels = 0
        if reach.reachable and render:
            scan = take_scan(self._station, self._context, reach.q)
            d_part = self._to_part(scan.p_WQ)
            d_scene = self._to_scene(scan.p_WQ)
            pixels = int(np.count_nonzero((d_part < ON_PART_M) & (d_part < d_scene)))
        return ViewCheck(float(phi_deg), float(theta_deg), reach.reachable, reach.reason, pixels)

    def grid(self, n_phi: int, n_theta: int) -> list[ViewCheck]:
        """Checks the n_phi x n_theta grid of the scenario's sphere limits (table 6.1's grid, coarser)."""
        views = np.degrees(sphere_grid(self._sphere.limits, n_phi, n_theta))
        return [self.view(round(float(phi), 3), round(float(theta), 3)) for phi, theta in views]
