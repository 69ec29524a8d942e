"""The scenario's view sphere: its centre, radius and limits, and the sensor pose of a view."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.config import Scenario, pose
from bestview_drake.geometry.viewpoints import SphereLimits, sensor_pose
from bestview_drake.io.meshes import load_mesh


@dataclass(frozen=True)
class ViewSphere:
    """The sphere of candidate views: centre p_WC (3,) and radius rho in metres, limits and roll in radians."""

    p_WC: np.ndarray
    rho: float
    limits: SphereLimits
    roll: float

    def sensor_pose(self, phi: float, theta: float) -> RigidTransform:
        """X_WS of the view (phi, theta), radians."""
        return sensor_pose(phi, theta, self.p_WC, self.rho, self.roll)


def part_center(scenario: Scenario) -> np.ndarray:
    """The centre of the part's bounding box in the world frame at its nominal pose, metres."""
    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=source)
    p_PC = mesh.bounds.mean(axis=0)
    return pose(scenario.part.X_WP) @ p_PC


def view_sphere(scenario: Scenario) -> ViewSphere:
    """The scenario's view sphere (centre defaults to the part's centre)."""
    config = scenario.view_sphere
    p_WC = np.array(config.center, dtype=float) if config.center else part_center(scenario)
    limits = SphereLimits(*np.deg2rad([*config.phi_deg, *config.theta_deg]))
    return ViewSphere(p_WC, config.radius, limits, np.deg2rad(config.roll_deg))
