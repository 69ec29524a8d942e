"""The cell's models (scenario keys `scene`, `part`, `extra_models`) and the robot (`robot`,
`reachability`).

Lengths are metres, angles degrees unless the name says rad. This module must not use
`from __future__ import annotations`: `yaml_load_typed` reads the annotations as types.
"""

from dataclasses import dataclass, field

from pydrake.common.schema import Transform

from bestview_drake.geometry.transforms import rpy_transform
from bestview_drake.scenario.checks import Where, check_pose, check_positive, fail, finite

UNITS = ("m", "mm")

#: The arms `robot.model` may name (their limits and URDFs: `station.arms`).
ROBOT_MODELS = ("panda", "fr3")

#: Model instance names the station gives itself; an extra model may not take one.
STATION_NAMES = ("scene", "part", "panda", "flange")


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
    X_WA: Transform = field(default_factory=rpy_transform)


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
    X_WP: Transform = field(default_factory=rpy_transform)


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
    X_WM: Transform = field(default_factory=rpy_transform)
    color: list[float] = field(default_factory=lambda: [0.6, 0.6, 0.6, 1.0])
    collision: bool = True


@dataclass
class RobotConfig:
    """The robot.

    Fields:
        model: "panda" (Franka Emika Panda, from example-robot-data) or "fr3" (Franka Research 3:
            the same kinematics, its own joint limits; `station.arms`).
        X_WB: pose of the robot base (panda_link0) in the world.
        q_home: the home configuration, 7 joint angles in radians.
    """

    model: str = "panda"
    X_WB: Transform = field(default_factory=rpy_transform)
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


def _check_units(units: str, where: Where) -> None:
    if units not in UNITS:
        fail(where, "units", "'m' or 'mm'", units)


def check_scene(scene: SceneConfig, where: Where) -> None:
    _check_units(scene.units, where)
    check_pose(scene.X_WA, where, "X_WA")


def check_part(part: PartConfig, where: Where) -> None:
    _check_units(part.units, where)
    check_pose(part.X_WP, where, "X_WP")


def check_extra_models(models: list[FixedModelConfig], where: Where) -> None:
    """Each extra model: a unique name (none of the station's own), units, pose and colour."""
    names = set(STATION_NAMES)
    for index, model in enumerate(models):
        at = where.at(f"[{index}]")
        if not model.name or model.name in names:
            fail(at, "name", f"a unique name other than {sorted(STATION_NAMES)}", model.name)
        names.add(model.name)
        _check_units(model.units, at)
        check_pose(model.X_WM, at, "X_WM")
        if len(model.color) != 4 or not all(finite(c) and 0 <= c <= 1 for c in model.color):
            fail(at, "color", "[r, g, b, a] in [0, 1]", model.color)


def check_robot(robot: RobotConfig, where: Where) -> None:
    if robot.model not in ROBOT_MODELS:
        fail(where, "model", " or ".join(repr(m) for m in ROBOT_MODELS), robot.model)
    check_pose(robot.X_WB, where, "X_WB")
    if len(robot.q_home) != 7 or not all(finite(q) for q in robot.q_home):
        fail(where, "q_home", "7 joint angles in radians", got=f"{len(robot.q_home)} values: {robot.q_home}")


def check_reachability(reach: ReachabilityConfig, where: Where) -> None:
    check_positive(reach, ("position_tolerance_m", "orientation_tolerance_deg"), where)
    if not (finite(reach.min_distance_m) and reach.min_distance_m >= 0):
        fail(where, "min_distance_m", "a clearance >= 0 in metres", reach.min_distance_m)
    if reach.restarts < 0:
        fail(where, "restarts", "an integer >= 0", reach.restarts)
