"""What the page's controls set, as plain values, and the scenario they make (no Meshcat here).

The controls hold three groups of settings:

    cell    the assembly's pose: X_WA's translation (x, y, z, metres) and yaw (degrees) of the
            scene; the part stays mounted in it (X_WP moves with X_WA), extra models stay put;
    sphere  the view sphere: centre (None: the part's bounding-box centre), radius, phi and theta
            limits and, in the 4-D view space, the radius range (metres);
    view    the view looked at: phi, theta, roll (degrees) and radius (metres).

`settings_of(scenario)` reads them from a scenario, `overlay(settings, scenario)` turns them into a
scenario overlay (the file's form: `scenario.apply_overlay` merges it and runs every section's
check, so a bad setting is the one-line ScenarioError a bad file gives), `save_scenario` writes the
result as a YAML file that `load_scenario` reads back equal.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from bestview_drake.geometry.transforms import schema_transform
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.scenario import Scenario, apply_overlay, dump_scenario, overlay_of, pose

#: What `apply_overlay` names as the overlay's origin in its messages.
WHERE = "the GUI's settings"


@dataclass(frozen=True)
class CellPose:
    """The scene's pose X_WA as the controls set it: translation (metres), yaw about z (degrees);
    X_WA's roll and pitch are kept from the scenario."""

    x: float
    y: float
    z: float
    yaw_deg: float


@dataclass(frozen=True)
class SphereSettings:
    """The view sphere. Lengths metres, angles degrees.

    Fields:
        center: (x, y, z) or None (the part's bounding-box centre, which follows the part).
        radius: the sphere's radius (the grid's and the 2-D space's).
        phi_deg, theta_deg: (min, max) limits.
        radius_range: (min, max) in the 4-D view space, else None.
    """

    center: tuple[float, float, float] | None
    radius: float
    phi_deg: tuple[float, float]
    theta_deg: tuple[float, float]
    radius_range: tuple[float, float] | None = None


@dataclass(frozen=True)
class ViewSettings:
    """One view: phi, theta and roll in degrees, radius in metres."""

    phi_deg: float
    theta_deg: float
    roll_deg: float
    radius_m: float


@dataclass(frozen=True)
class Settings:
    """Everything the controls set."""

    cell: CellPose
    sphere: SphereSettings
    view: ViewSettings


def cell_pose_of(X_WA: RigidTransform) -> CellPose:
    """The controls' part of a scene pose: its translation and yaw, rounded to 1e-9 (m, deg): the
    rounding noise of a rotation written as roll-pitch-yaw and read back is no setting."""
    p = X_WA.translation()
    yaw_deg = math.degrees(RollPitchYaw(X_WA.rotation()).yaw_angle())
    return CellPose(*(round(float(v), 9) + 0.0 for v in (p[0], p[1], p[2], yaw_deg)))


def scene_pose(cell: CellPose, X_WA_old: RigidTransform) -> RigidTransform:
    """X_WA of the controls: their translation and yaw, X_WA_old's roll and pitch."""
    rpy = RollPitchYaw(X_WA_old.rotation())
    return RigidTransform(RollPitchYaw(rpy.roll_angle(), rpy.pitch_angle(), math.radians(cell.yaw_deg)),
                          [cell.x, cell.y, cell.z])


def moved_part(X_WA_old: RigidTransform, X_WA_new: RigidTransform, X_WP_old: RigidTransform) -> RigidTransform:
    """The part's pose when its scene moves from X_WA_old to X_WA_new: X_AP kept,
    X_WP = X_WA_new X_AP with X_AP = X_WA_old^-1 X_WP_old."""
    return X_WA_new @ (X_WA_old.inverse() @ X_WP_old)


def settings_of(scenario: Scenario, view: ViewSettings | None = None) -> Settings:
    """The settings a scenario holds; the view defaults to the middle of the sphere's limits."""
    sphere = scenario.view_sphere
    center = tuple(float(c) for c in sphere.center) if sphere.center else None
    radius_range = tuple(float(r) for r in sphere.radius_range) if sphere.radius_range else None
    if view is None:
        roll = (float(np.mean(sphere.roll_range_deg)) if sphere.roll_range_deg else float(sphere.roll_deg))
        view = ViewSettings(float(np.mean(sphere.phi_deg)), float(np.mean(sphere.theta_deg)), roll,
                            float(sphere.radius))
    return Settings(
        cell_pose_of(pose(scenario.scene.X_WA)),
        SphereSettings(center, float(sphere.radius), tuple(map(float, sphere.phi_deg)),
                       tuple(map(float, sphere.theta_deg)), radius_range),
        view,
    )


def overlay(settings: Settings, scenario: Scenario) -> dict:
    """The scenario overlay of the settings' cell and sphere (the view is no scenario field).

    The scene goes to the cell pose and the part moves with it (`moved_part`); a sphere whose
    centre is None keeps the scenario's `center: []`."""
    X_WA_old = pose(scenario.scene.X_WA)
    X_WA = scene_pose(settings.cell, X_WA_old)
    X_WP = moved_part(X_WA_old, X_WA, pose(scenario.part.X_WP))
    sphere = settings.sphere
    return overlay_of({
        "scene.X_WA": schema_transform(X_WA),
        "part.X_WP": schema_transform(X_WP),
        "view_sphere.center": list(sphere.center) if sphere.center is not None else [],
        "view_sphere.radius": sphere.radius,
        "view_sphere.phi_deg": list(sphere.phi_deg),
        "view_sphere.theta_deg": list(sphere.theta_deg),
        "view_sphere.radius_range": list(sphere.radius_range) if sphere.radius_range is not None else None,
    })


def apply_settings(scenario: Scenario, settings: Settings) -> Scenario:
    """The scenario with the settings applied and checked.

    Raises:
        ScenarioError: a bad setting (limits out of order, a radius range outside the sensor's
            depth range, ...), naming the dotted field as for a file.
    """
    return apply_overlay(scenario, overlay(settings, scenario), WHERE)


def changed_groups(old: Settings, new: Settings) -> set[str]:
    """Which of "cell", "sphere", "view" differ."""
    return {name for name in ("cell", "sphere", "view") if getattr(old, name) != getattr(new, name)}


def scenario_yaml(scenario: Scenario, path: Path) -> str:
    """The scenario as YAML text for a file at `path`: the mesh and calibration paths written
    relative to its folder (absolute where no relative path exists, e.g. another drive)."""
    folder = Path(path).resolve().parent

    def relative(name: str) -> str:
        if not name:
            return name
        try:
            return Path(os.path.relpath(name, folder)).as_posix()
        except ValueError:
            return name

    relocated = dataclasses.replace(
        scenario,
        scene=dataclasses.replace(scenario.scene, file=relative(scenario.scene.file),
                                  collision_file=relative(scenario.scene.collision_file)),
        part=dataclasses.replace(scenario.part, file=relative(scenario.part.file)),
        sensor=dataclasses.replace(scenario.sensor, calibration_file=relative(scenario.sensor.calibration_file)),
        extra_models=[dataclasses.replace(m, file=relative(m.file)) if not m.file.startswith("package://") else m
                      for m in scenario.extra_models],
    )
    return "# Written by `bestview gui` (the scenario with the page's settings).\n" + dump_scenario(relocated)


def save_scenario(path: str | Path, scenario: Scenario) -> Path:
    """Writes the scenario to `path` (atomically); `load_scenario(path)` gives it back (the same
    `dump_scenario` text)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, scenario_yaml(scenario, path))

