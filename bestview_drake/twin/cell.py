"""The simulated real cell: one builder for the twin of inspect, calibrate and reconstruct.

`real_cell(scenario, truth)` gives a `RealCell`: the real cell as a scenario for the station
(the part at its actual pose and shape, or far below; the obstacles added; the sensor at its
true mounting; the D400 effects at the truth's values; the truth's seed), the arm with its
kinematic errors (a URDF) and the drawn errors. The three workflows use it alike:

    the robot reports q          and X_BE = FK_model(q)          (`ArmModel`, the exact Panda)
    its links are at             q + joint offsets               (`errors.joint_offsets_rad`)
    on the true arm              FK_true                         (`RealCell.robot_urdf`)
    the camera is at             X_WB FK_true(q + offsets) X_ES_true   (the station renders there)
    the sensor gives             depth with its scale and bias   (`RealCell.sensor_depth`)

so that a back end that turns the sensor's cloud into the world with the reported pose
(X_WB FK_model(q) X_ES, the scenario's X_ES) sees the part move in the base frame as in a real cell.
`twin.sim.SimCell` runs the cell's station as the Robot and Camera of the hardware seam.

Layering: below the workflows (online/, calibration/, reconstruction/), above station/; the truth
file's schema is twin/truth.py, the errors' draws twin/error_model.py.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.io.atomic import atomic_path, write_text_atomic
from bestview_drake.scenario import FixedModelConfig, NoiseConfig, Scenario, pose
from bestview_drake.twin.error_model import CellErrors, part_scale
from bestview_drake.twin.truth import (
    ABSENT_PART_DEPTH_M,
    TruthConfig,
    TruthError,
    actual_part_pose,
    calibrated_X_ES,
    cell_errors,
    check_truth,
    truth_seed,
)

_log = logging.getLogger(__name__)

#: The D400 effects at their worst realistic values (`errors.d400: worst`). Intel's tuning white
#: paper gives a subpixel RMS of 0.05-0.1 px on well-textured surfaces (the scenario's default
#: 0.08); 0.15 px stands for poor texture or light, and dropout from 65 deg of incidence (fully at
#: 85) for dark or shiny surfaces. Assumptions: no D400 frame was at hand to measure them.
WORST_NOISE = NoiseConfig(enabled=True, sigma_disparity_px=0.15, left_band=True, grazing_dropout=True,
                          grazing_start_deg=65.0, grazing_full_deg=85.0)


@dataclass(frozen=True)
class RealCell:
    """The twin of a real cell (see the module docstring).

    Fields:
        scenario: the real cell as a scenario, for the station (`station`).
        nominal: the scenario as designed: the robot's model of itself and the mounting it believes.
        errors: the drawn errors.
        X_ES_true: the sensor frame S's true mounting on the flange E.
        robot_urdf: the arm with its kinematic errors; None: the exact Panda.
        cache_dir: the station's cache folder (None: the default).
    """

    scenario: Scenario
    nominal: Scenario
    errors: CellErrors
    X_ES_true: RigidTransform
    robot_urdf: Path | None = None
    cache_dir: Path | None = None

    def station(self, meshcat=None, *, render: bool = True, position_input: bool = False):
        """The station of the real cell (`station.builder.make_station`)."""
        from bestview_drake.station.builder import make_station

        return make_station(self.scenario, meshcat, cache_dir=self.cache_dir, render=render,
                            position_input=position_input, robot_urdf=self.robot_urdf)

    def arm_model(self):
        """The robot's model of itself (`kinematics.ArmModel`, at the scenario's X_WB)."""
        from bestview_drake.twin.kinematics import ArmModel

        return ArmModel(pose(self.nominal.robot.X_WB), self.cache_dir, model=self.nominal.robot.model)

    def sensor_depth(self, depth: np.ndarray) -> np.ndarray:
        """The depth image the sensor gives, (H, W) float32 metres: the rendered depth (H, W) with
        the depth scale and bias, z' = (1 + scale) z + bias where there is a return (z > 0,
        finite), which moves each point along its pixel's ray (`error_model.measured_depth`);
        elsewhere as it is."""
        depth = np.array(depth, dtype=np.float32)
        scale, bias = self.errors.depth_scale, self.errors.depth_bias_m
        if scale == 0.0 and bias == 0.0:
            return depth
        ahead = np.isfinite(depth) & (depth > 0)
        depth[ahead] = ((1.0 + scale) * depth[ahead].astype(float) + bias).astype(np.float32)
        return depth


def real_cell(scenario: Scenario, truth: TruthConfig | None = None, cache_dir: Path | None = None, *,
              X_ES_base: RigidTransform | None = None, X_SC: RigidTransform | None = None) -> RealCell:
    """The twin of the real cell that a truth describes.

    Args:
        scenario: the loaded (nominal) scenario; not changed.
        truth: the real cell (`truth.load_truth`); None: the cell as designed, without errors.
        cache_dir: the station's cache folder (box models, the twin's arm and part).
        X_ES_base: the mounting the truth's mounting offset applies to (the calibration's
            config.X_ES_true); default: the truth's calibration file's, else the scenario's X_ES.
        X_SC: the camera the station renders, C, in the true sensor frame S (the calibration's
            colour camera); default identity (the depth camera).

    Raises:
        TruthError: a truth with a bad value (`truth.check_truth`; one built in code, too).
    """
    truth = truth or TruthConfig()
    check_truth(truth)
    errors = cell_errors(scenario, truth)
    if X_ES_base is None:
        X_ES_base = calibrated_X_ES(truth)
    if X_ES_base is None:
        X_ES_base = pose(scenario.sensor.X_ES)
    X_ES_true = X_ES_base @ errors.X_SSt
    twin = twin_scenario(scenario, truth, cache_dir)
    X_EC = X_ES_true @ (X_SC if X_SC is not None else RigidTransform())
    sensor = dataclasses.replace(twin.sensor, X_ES=Transform(X_EC), calibration_file="")
    if errors.d400_worst:
        sensor = dataclasses.replace(sensor, noise=WORST_NOISE)
    twin = dataclasses.replace(twin, sensor=sensor)
    if errors.part_tolerance_m > 0 and truth.part_present:
        twin = dataclasses.replace(twin, part=deformed_part(twin, errors, cache_dir))
    robot_urdf = None
    if not errors.kinematics_exact():
        from bestview_drake.twin.kinematics import perturbed_arm_urdf

        robot_urdf = perturbed_arm_urdf(errors.X_JJt, cache_dir, scenario.robot.model)
    if not errors.exact():
        _log.info("twin (seed %d): %s", truth_seed(scenario, truth), errors.describe())
    return RealCell(twin, scenario, errors, X_ES_true, robot_urdf, cache_dir)


def exact_cell(twin: Scenario, cache_dir: Path | None = None) -> RealCell:
    """A twin without errors of a scenario that already is the real cell's (`twin_scenario`'s)."""
    return RealCell(twin, twin, CellErrors(), pose(twin.sensor.X_ES), None, cache_dir)


def twin_scenario(scenario: Scenario, truth: TruthConfig, cache_dir: Path | None = None) -> Scenario:
    """The scenario of the real cell's geometry: the part at its actual pose (or far away), the
    obstacles added, the truth's seed. The errors are `real_cell`'s.

    Args:
        scenario: the loaded (nominal) scenario; not changed.
        truth: the loaded truth.
        cache_dir: where the box models are written (default: the station's cache folder).
    """
    folder = _cache(cache_dir) / "obstacles"
    taken = {"scene", "part", "panda", "flange"} | {extra.name for extra in scenario.extra_models}
    extras = list(scenario.extra_models)
    for index, obstacle in enumerate(truth.obstacles):
        if obstacle.name in taken:
            raise TruthError(
                f"{truth.source or 'truth'}: obstacles[{index}].name: {obstacle.name!r} is taken by the scenario; "
                f"expected a name other than {sorted(taken)}"
            )
        file = str(box_model(folder, obstacle.box, obstacle.color)) if obstacle.box else obstacle.file
        extras.append(FixedModelConfig(name=obstacle.name, file=file, units=obstacle.units,
                                       X_WM=obstacle.X_WO, color=list(obstacle.color), collision=True))
    X_WP = actual_part_pose(scenario, truth)
    if X_WP is None:
        X_WP = RigidTransform([0.0, 0.0, -ABSENT_PART_DEPTH_M])
    part = dataclasses.replace(scenario.part, X_WP=Transform(X_WP))
    return dataclasses.replace(scenario, part=part, extra_models=extras, seed=truth_seed(scenario, truth))


def deformed_part(scenario: Scenario, errors: CellErrors, cache_dir: Path | None = None):
    """The scenario's part section with its mesh scaled per axis within errors.part_tolerance_m
    (`error_model.part_scale`, about the bounding-box centre in the part frame), written as an
    OBJ in metres into the cache folder."""
    from bestview_drake.io.meshes import load_mesh

    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=source)
    low, high = mesh.bounds
    centre = (low + high) / 2
    factors = part_scale(errors.part_direction, high - low, errors.part_tolerance_m)
    mesh.vertices = centre + (mesh.vertices - centre) * factors
    key = hashlib.sha256(np.ascontiguousarray(mesh.vertices).tobytes() + np.ascontiguousarray(mesh.faces).tobytes())
    path = _cache(cache_dir) / "twin_parts" / f"part_{key.hexdigest()[:16]}.obj"
    if not path.is_file():
        with atomic_path(path, suffix=".obj") as tmp:
            mesh.export(tmp)
    _log.info("twin: the part is scaled by %s about its centre (within %.3g mm of its CAD)",
              np.round(factors, 6).tolist(), 1000 * errors.part_tolerance_m)
    return dataclasses.replace(scenario.part, file=str(path), units="m")


def box_model(folder: Path, size: list[float], color: list[float]) -> Path:
    """An SDFormat model of a box (sides in metres, centred on its frame), written once into folder."""
    sx, sy, sz = (float(s) for s in size)
    r, g, b, a = (float(c) for c in color)
    mass = 1.0
    inertia = [mass / 12.0 * (y * y + z * z) for y, z in ((sy, sz), (sx, sz), (sx, sy))]
    geometry = f"<geometry><box><size>{sx:.9g} {sy:.9g} {sz:.9g}</size></box></geometry>"
    text = (
        '<?xml version="1.0"?>\n<!-- An obstacle of a truth file (bestview_drake/twin/truth.py). -->\n'
        '<sdf version="1.9">\n  <model name="obstacle">\n    <link name="body">\n'
        f"      <inertial><mass>{mass}</mass><inertia><ixx>{inertia[0]:.9g}</ixx><iyy>{inertia[1]:.9g}</iyy>"
        f"<izz>{inertia[2]:.9g}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>\n"
        f'      <visual name="visual">{geometry}<material><diffuse>{r:.4g} {g:.4g} {b:.4g} {a:.4g}</diffuse>'
        "</material></visual>\n"
        f'      <collision name="collision">{geometry}</collision>\n'
        "    </link>\n  </model>\n</sdf>\n"
    )
    path = folder / f"box_{hashlib.sha256(text.encode()).hexdigest()[:16]}.sdf"
    if not path.is_file():
        write_text_atomic(path, text)
    return path


def _cache(cache_dir: Path | None) -> Path:
    from bestview_drake.station.panda import default_cache_dir

    return Path(cache_dir or default_cache_dir())
