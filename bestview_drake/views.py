"""The scenario's view sphere: its centre, radius and limits, and the sensor pose of a view."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.geometry.viewpoints import SphereLimits, sensor_pose
from bestview_drake.io.meshes import load_mesh
from bestview_drake.scenario import Scenario, pose


@dataclass(frozen=True)
class ViewSphere:
    """The sphere of candidate views: centre p_WC (3,) and radius rho in metres, limits and roll in
    radians. `roll_range` (radians) and `rho_range` (metres), when not None, make roll and radius
    dimensions of the search (the 4-D view space); `roll` and `rho` are then the grid's values."""

    p_WC: np.ndarray
    rho: float
    limits: SphereLimits
    roll: float
    roll_range: tuple[float, float] | None = None
    rho_range: tuple[float, float] | None = None

    @property
    def dimensions(self) -> int:
        """2 (direction), 3 or 4 (with roll and/or radius)."""
        return 2 + (self.roll_range is not None) + (self.rho_range is not None)

    def sensor_pose(self, phi: float, theta: float, roll: float | None = None,
                    rho: float | None = None) -> RigidTransform:
        """X_WS of the view (phi, theta[, roll, rho]), radians and metres (default: the fixed ones)."""
        return sensor_pose(phi, theta, self.p_WC, self.rho if rho is None else rho,
                           self.roll if roll is None else roll)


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
    roll_range = tuple(np.deg2rad(config.roll_range_deg)) if config.roll_range_deg else None
    rho_range = tuple(config.radius_range) if config.radius_range else None
    return ViewSphere(p_WC, config.radius, limits, np.deg2rad(config.roll_deg), roll_range, rho_range)
