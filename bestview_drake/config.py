"""The scenario: typed dataclasses loaded from YAML with `pydrake.common.yaml.yaml_load_typed`.

A scenario names the scene and the part (mesh files, poses, units), the sphere of candidate
views, the sensor, the robot, the reachability settings and the seed. `load_scenario` reads a
file, rejects unknown keys and wrong types with a message that names the file and the dotted
field, resolves mesh paths relative to the YAML file and checks the values (files exist, radius
> 0, limits in order, known sensor preset). Meshes themselves are checked when they are loaded
(`bestview_drake.io.meshes.load_mesh`), also naming the field.

Angles in the YAML are degrees, lengths metres.
"""


import dataclasses
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Rotation, Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.errors import ScenarioError
from bestview_drake.io.typed_yaml import load_typed_yaml
from bestview_drake.perception.config import MatcherConfig, MatchingError, check_matcher_config
from bestview_drake.offline.config import METHODS, PlannerConfig
from bestview_drake.online.config import InspectionConfig
from bestview_drake.reconstruction.config import ReconstructionConfig
from bestview_drake.sensing.realsense import PRESETS


def _transform(xyz=(0.0, 0.0, 0.0), rpy_deg=(0.0, 0.0, 0.0)) -> Transform:
    result = Transform()
    result.translation = np.array(xyz, dtype=float)
    result.rotation = Rotation(RotationMatrix.MakeXRotation(0.0))
    result.rotation.set_rpy_deg(np.array(rpy_deg, dtype=float))
    return result


@dataclass
class SceneConfig:
    """The assembly, without the part.

    Fields:
        file: the mesh used for rendering (OBJ, STL, PLY, glTF), relative to the YAML file.
        collision_file: optional mesh whose connected components are convex pieces, used for
            collision queries. Empty: the render mesh is decomposed with CoACD (cached).
        units: "m" or "mm", the units of the mesh files.
        X_WA: pose of the scene mesh's frame A in the world W.
    """

    file: str = ""
    collision_file: str = ""
    units: str = "m"
    X_WA: Transform = field(default_factory=_transform)


@dataclass
class PartConfig:
    """The part to inspect.

    Fields:
        file: the part's CAD mesh, relative to the YAML file.
        units: "m" or "mm".
        X_WP: the nominal pose of the part frame P in the world W.
    """

    file: str = ""
    units: str = "m"
    X_WP: Transform = field(default_factory=_transform)


@dataclass
class ViewSphereConfig:
    """The sphere of candidate sensor positions (thesis figure 4.3, table 6.1).

    Fields:
        center: sphere centre in W, metres; empty = the centre of the part's bounding box.
        radius: rho, metres.
        phi_deg: [min, max] polar angle from the world z axis, degrees.
        theta_deg: [min, max] azimuth from the world x axis, degrees.
        roll_deg: rotation of the sensor about its optical axis, degrees.
        roll_range_deg: [min, max]: roll becomes a dimension of the search (BO, random), within
            these limits, degrees; empty = fixed at roll_deg. The grid stays at roll_deg.
        radius_range: [min, max]: the radius becomes a dimension of the search, metres, within
            the sensor's depth range; empty = fixed at radius. The grid stays at radius.
    """

    center: list[float] = field(default_factory=list)
    radius: float = 0.5
    phi_deg: list[float] = field(default_factory=lambda: [5.0, 90.0])
    theta_deg: list[float] = field(default_factory=lambda: [-150.0, 150.0])
    roll_deg: float = 0.0
    roll_range_deg: list[float] = field(default_factory=list)
    radius_range: list[float] = field(default_factory=list)


@dataclass
class NoiseConfig:
    """The D400 effects the thesis's hidden point removal leaves out (see sensing/d400.py).

    Fields:
        enabled: master switch; off gives the ideal rendered depth.
        sigma_disparity_px: subpixel disparity noise; sigma_z = z^2 sigma_d / (f_px B).
        left_band: blank the stereo non-overlap band at the left edge (f_px B / z pixels).
        grazing_dropout: drop returns at grazing incidence.
        grazing_start_deg, grazing_full_deg: dropout probability rises linearly from 0 to 1
            between these angles between the viewing ray and the surface normal.
    """

    enabled: bool = True
    sigma_disparity_px: float = 0.08
    left_band: bool = True
    grazing_dropout: bool = True
    grazing_start_deg: float = 75.0
    grazing_full_deg: float = 88.0


@dataclass
class SensorConfig:
    """The depth camera.

    Fields:
        preset: "D415" or "D435" (table 2.1).
        width, height, hfov_deg, vfov_deg, baseline_m, depth_min_m, depth_max_m: overrides of
            the preset; unset (null) keeps the preset's value.
        X_ES: pose of the sensor (depth optical) frame S in the end-effector frame E
            (panda_link8). Default: the analytic flange transform of equation 4.5.
        calibration_file: optional calibration file written by `bestview calibrate`, relative
            to the YAML file. When set, X_ES is read from it (and replaces any X_ES given here).
        noise: the D400 effects.
    """

    preset: str = "D415"
    width: typing.Optional[int] = None
    height: typing.Optional[int] = None
    hfov_deg: typing.Optional[float] = None
    vfov_deg: typing.Optional[float] = None
    baseline_m: typing.Optional[float] = None
    depth_min_m: typing.Optional[float] = None
    depth_max_m: typing.Optional[float] = None
    X_ES: Transform = field(default_factory=lambda: _transform((-0.02, 0.0, 0.05285)))
    calibration_file: str = ""
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def resolved(self, name: str) -> float:
        """The value of an overridable field: the override if set, else the preset's."""
        value = getattr(self, name)
        return getattr(PRESETS[self.preset], name) if value is None else value


@dataclass
class RobotConfig:
    """The robot.

    Fields:
        model: only "panda" (Franka Emika Panda, from example-robot-data).
        X_WB: pose of the robot base (panda_link0) in the world.
        q_home: the home configuration, 7 joint angles in radians.
    """

    model: str = "panda"
    X_WB: Transform = field(default_factory=_transform)
    q_home: list[float] = field(
        default_factory=lambda: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
    )


@dataclass
class ReachabilityConfig:
    """Inverse kinematics settings of the reachability check.

    Fields:
        position_tolerance_m: allowed distance of the sensor origin from the target.
        orientation_tolerance_deg: allowed angle between the sensor frame and the target.
        min_distance_m: required clearance between robot (camera included) and the scene,
            and between non-adjacent robot links.
        restarts: number of extra random initial guesses after the home configuration.
    """

    position_tolerance_m: float = 0.001
    orientation_tolerance_deg: float = 0.5
    min_distance_m: float = 0.01
    restarts: int = 3


@dataclass
class FixedModelConfig:
    """An extra model welded to the world: a fixture, a calibration target, an obstacle.

    Fields:
        name: the model instance name, unique in the station.
        file: an SDFormat/URDF model (its first body is welded at X_WM; `package://bestview_drake/`
            resolves to models/) or a mesh (OBJ, STL, PLY), relative to the YAML file.
        units: "m" or "mm", for a mesh.
        X_WM: pose of the model (or mesh) frame M in the world.
        color: RGBA in [0, 1] of a mesh.
        collision: whether a mesh takes part in collision queries (as convex pieces).
    """

    name: str = ""
    file: str = ""
    units: str = "m"
    X_WM: Transform = field(default_factory=_transform)
    color: list[float] = field(default_factory=lambda: [0.6, 0.6, 0.6, 1.0])
    collision: bool = True


@dataclass
class Scenario:
    """A whole inspection scenario. See scenes/demo.yaml for an example."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    part: PartConfig = field(default_factory=PartConfig)
    view_sphere: ViewSphereConfig = field(default_factory=ViewSphereConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)
    extra_models: list[FixedModelConfig] = field(default_factory=list)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    matching: MatcherConfig = field(default_factory=MatcherConfig)
    inspection: InspectionConfig = field(default_factory=InspectionConfig)
    reconstruction: ReconstructionConfig = field(default_factory=ReconstructionConfig)
    seed: int = 0
    # The file this scenario was read from, set by load_scenario (not a YAML key).
    source: str = ""


def load_scenario(path: str | Path) -> Scenario:
    """Reads and checks a scenario file. Raises ScenarioError naming the file and the field."""
    path = Path(path)
    scenario = load_typed_yaml(path, Scenario, error=ScenarioError, what="scenario file")
    return resolve_paths(scenario, path)


def resolve_paths(scenario: Scenario, path: Path) -> Scenario:
    """Returns a copy with mesh paths made absolute (relative to `path`) and all values checked."""
    base = path.resolve().parent
    scene = dataclasses.replace(
        scenario.scene,
        file=_resolve(base, scenario.scene.file, "scene.file", path, required=True),
        collision_file=_resolve(base, scenario.scene.collision_file, "scene.collision_file", path),
    )
    part = dataclasses.replace(
        scenario.part, file=_resolve(base, scenario.part.file, "part.file", path, required=True)
    )
    extras = [
        dataclasses.replace(extra, file=_resolve(base, extra.file, f"extra_models[{i}].file", path, required=True))
        for i, extra in enumerate(scenario.extra_models)
    ]
    sensor = _resolve_calibration(scenario.sensor, base, path)
    result = dataclasses.replace(
        scenario, scene=scene, part=part, sensor=sensor, extra_models=extras, source=str(path)
    )
    validate(result, path)
    return result


def _resolve_calibration(sensor: SensorConfig, base: Path, path: Path) -> SensorConfig:
    """The sensor with calibration_file made absolute and X_ES read from it (if it is set)."""
    if not sensor.calibration_file:
        return sensor
    from bestview_drake.calibration.io import load_calibrated_X_ES  # only scenarios that use one pay for it
    from bestview_drake.errors import BestviewError

    file = _resolve(base, sensor.calibration_file, "sensor.calibration_file", path)
    try:
        X_ES = load_calibrated_X_ES(file)
    except BestviewError as e:
        raise ScenarioError(f"{path}: sensor.calibration_file: {e}") from None
    return dataclasses.replace(sensor, calibration_file=file, X_ES=Transform(X_ES))


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text (round-trips through load_scenario; `source` is left out)."""
    text = yaml_dump_typed(scenario)
    return re.sub(r"^source: .*\n", "", text, flags=re.MULTILINE)


def scenario_from_text(text: str, source: str) -> Scenario:
    """A scenario from `dump_scenario`'s text (paths already absolute), e.g. in a worker process.

    Drake's schema types do not pickle, so a scenario travels to a worker as this text.
    """
    from pydrake.common.yaml import yaml_load_typed

    scenario = yaml_load_typed(schema=Scenario, data=text, retain_map_defaults=True)
    return dataclasses.replace(scenario, source=source)


def validate(scenario: Scenario, path: Path) -> None:
    """Checks values that types cannot express. Raises ScenarioError naming the field."""

    def fail(field_name: str, message: str) -> None:
        raise ScenarioError(f"{path}: {field_name}: {message}")

    for name, units in (("scene.units", scenario.scene.units), ("part.units", scenario.part.units)):
        if units not in ("m", "mm"):
            fail(name, f"expected 'm' or 'mm', got {units!r}")
    sphere = scenario.view_sphere
    if not (math.isfinite(sphere.radius) and sphere.radius > 0):
        fail("view_sphere.radius", f"expected a radius > 0 m, got {sphere.radius}")
    if sphere.center and len(sphere.center) != 3:
        fail("view_sphere.center", f"expected [x, y, z] in metres or [], got {sphere.center}")

    def check_range(name: str, limits: list[float], low: float, high: float, unit: str, where: str) -> None:
        if len(limits) != 2 or not all(math.isfinite(x) for x in limits):
            fail(name, f"expected [min, max] in {unit}, got {limits}")
        if not limits[0] < limits[1]:
            fail(name, f"limits out of order: expected min < max, got {limits}")
        if limits[0] < low or limits[1] > high:
            fail(name, f"expected limits within {where + ' ' if where else ''}[{low}, {high}] {unit}, got {limits}")

    check_range("view_sphere.phi_deg", sphere.phi_deg, 0.0, 180.0, "degrees", "")
    check_range("view_sphere.theta_deg", sphere.theta_deg, -360.0, 360.0, "degrees", "")
    if sphere.roll_range_deg:  # [] = roll fixed at roll_deg
        check_range("view_sphere.roll_range_deg", sphere.roll_range_deg, -180.0, 180.0, "degrees", "")
    sensor = scenario.sensor
    if sphere.radius_range:  # [] = radius fixed
        check_range("view_sphere.radius_range", sphere.radius_range, sensor.resolved("depth_min_m"),
                    sensor.resolved("depth_max_m"), "m", "the sensor's depth range")
    if sensor.preset not in PRESETS:
        fail("sensor.preset", f"expected one of {sorted(PRESETS)}, got {sensor.preset!r}")
    for name in ("width", "height", "hfov_deg", "vfov_deg", "baseline_m", "depth_min_m", "depth_max_m"):
        if sensor.resolved(name) <= 0:
            fail(f"sensor.{name}", f"expected a value > 0, got {sensor.resolved(name)}")
    if not sensor.resolved("depth_min_m") < sensor.resolved("depth_max_m"):
        fail("sensor.depth_min_m", "expected depth_min_m < depth_max_m")
    noise = sensor.noise
    if noise.sigma_disparity_px < 0:
        fail("sensor.noise.sigma_disparity_px", f"expected >= 0, got {noise.sigma_disparity_px}")
    if not 0 <= noise.grazing_start_deg < noise.grazing_full_deg <= 90:
        fail("sensor.noise.grazing_start_deg", "expected 0 <= grazing_start_deg < grazing_full_deg <= 90")
    robot = scenario.robot
    if robot.model != "panda":
        fail("robot.model", f"expected 'panda', got {robot.model!r}")
    if len(robot.q_home) != 7:
        fail("robot.q_home", f"expected 7 joint angles in radians, got {len(robot.q_home)} values")
    names = {"scene", "part", "panda", "flange"}
    for index, extra in enumerate(scenario.extra_models):
        if not extra.name or extra.name in names:
            fail(f"extra_models[{index}].name", f"expected a unique name other than {sorted(names)}, got {extra.name!r}")
        names.add(extra.name)
        if extra.units not in ("m", "mm"):
            fail(f"extra_models[{index}].units", f"expected 'm' or 'mm', got {extra.units!r}")
        if len(extra.color) != 4:
            fail(f"extra_models[{index}].color", f"expected [r, g, b, a] in [0, 1], got {extra.color}")
    planner = scenario.planner
    if planner.method not in METHODS:
        fail("planner.method", f"expected one of {', '.join(METHODS)}, got {planner.method!r}")
    if planner.cost.function not in ("J1", "J2"):
        fail("planner.cost.function", f"expected 'J1' or 'J2', got {planner.cost.function!r}")
    if planner.bo.acquisition not in ("ucb", "ei"):
        fail("planner.bo.acquisition", f"expected 'ucb' or 'ei', got {planner.bo.acquisition!r}")
    if planner.bo.initial_views < 1 or planner.bo.iterations < 0:
        fail("planner.bo", "expected initial_views >= 1 and iterations >= 0")
    if planner.grid_n_phi < 2 or planner.grid_n_theta < 2 or planner.random_views < 1:
        fail("planner", "expected grid_n_phi, grid_n_theta >= 2 and random_views >= 1")
    if not 0 < planner.correct_add_rel <= 1:
        fail("planner.correct_add_rel", f"expected a fraction of the diameter in (0, 1], got {planner.correct_add_rel}")
    reach = scenario.reachability
    if reach.position_tolerance_m <= 0 or reach.orientation_tolerance_deg <= 0:
        fail("reachability", "expected position_tolerance_m > 0 and orientation_tolerance_deg > 0")
    if reach.restarts < 0:
        fail("reachability.restarts", f"expected >= 0, got {reach.restarts}")
    try:
        check_matcher_config(scenario.matching)
    except MatchingError as e:
        fail("matching", str(e))


def pose(transform: Transform) -> RigidTransform:
    """The RigidTransform of a schema Transform (which must be deterministic)."""
    return transform.GetDeterministicValue()


def _resolve(base: Path, value: str, field_name: str, path: Path, required: bool = False) -> str:
    if not value:
        if required:
            raise ScenarioError(f"{path}: {field_name}: expected a mesh file, got nothing")
        return ""
    resolved = (base / value).resolve()
    if not resolved.is_file():
        raise ScenarioError(f"{path}: {field_name}: file '{value}' not found (looked at {resolved})")
    return str(resolved)
