"""The truth file: the real cell that the digital twin stands in for.

A truth file says what the CAD of the scenario does not: where the part actually sits (it may be
mis-mounted, or missing), which obstacles stand in the cell, and how the real robot, sensor and
part differ from their models (`errors`):

    part_present: true
    part_X_WP: {translation: [0.503, 0.024, 0.0205], rotation: !Rpy {deg: [0, 0, 33]}}
    obstacles:
      - {name: cable_tray, box: [0.10, 0.08, 0.08], X_WO: {translation: [0.38, -0.2, 0.47]}}
      - {name: lamp, file: meshes/lamp.obj, units: mm, X_WO: {translation: [0.1, 0.4, 0.3]}}
    errors:
      level: realistic                  # none (default), realistic or severe (twin.error_model.LEVELS)
      mounting: {translation_m: 0.002}  # each magnitude given here replaces the level's
      joints: {offsets_rad: [0.0005, 0, 0, 0, 0, 0, 0]}
    seed: 7

An assembly's truth (a scenario with `parts:`) gives each part by its name instead; a part it
does not name sits at its nominal pose:

    parts:
      - {name: bolt_2, present: false}
      - {name: bolt_3, X_WP: {translation: [0.452, 0.05, 0.021]}}

`part_present` and `part_X_WP` are the one-part shorthand (the scenario's first part); a truth
gives one form or the other (`part_poses`).

Lengths in metres, angles in degrees unless a field's name says `_rad`. The errors' magnitudes are
drawn into one cell's errors from the seed (`cell_errors`, see twin/error_model.py): each error
has exactly its magnitude, the seed picks its direction or sign. A box obstacle is written as an
SDFormat model into the cache folder; a mesh or model file is added as the scenario's
`extra_models` are (twin/cell.py). This module must not use `from __future__ import annotations`
(its dataclasses are read by `yaml_load_typed`).
"""

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.geometry.transforms import rpy_transform as _transform
from bestview_drake.io.typed_yaml import load_typed_yaml
from bestview_drake.scenario import Scenario, with_parts
from bestview_drake.scenario.checks import Where, fail
from bestview_drake.twin.error_model import LEVELS, NUM_JOINTS, CellErrors, Magnitudes, draw_cell_errors

#: Where the twin puts a part that `part_present: false` leaves out: the station always holds the
#: part, so it is moved this far below the cell, beyond every camera's far clipping plane (at
#: most depth_max_m + 1 = 11 m) and every reach.
ABSENT_PART_DEPTH_M = 100.0
#: The D400 effects of `errors.d400`: the scenario's, or their worst realistic values.
D400_CHOICES = ("nominal", "worst")


class TruthError(BestviewError):
    """A truth file is invalid."""


@dataclass
class ObstacleConfig:
    """An obstacle of the real cell that the CAD does not contain.

    Fields:
        name: a model instance name, unique in the twin.
        box: [x, y, z] sides of a box, metres, centred on its frame O; or empty, then:
        file: a mesh (OBJ, STL, PLY) or an SDFormat/URDF model, relative to the truth file.
        units: "m" or "mm", for a mesh.
        X_WO: pose of the obstacle frame O (box centre, mesh or model frame) in the world.
        color: RGBA in [0, 1].
    """

    name: str = ""
    box: list[float] = field(default_factory=list)
    file: str = ""
    units: str = "m"
    X_WO: Transform = field(default_factory=_transform)
    color: list[float] = field(default_factory=lambda: [0.85, 0.2, 0.2, 1.0])


@dataclass
class MountingErrorsConfig:
    """The sensor's true mounting on the flange (the hand-eye calibration's error).

    Fields:
        calibration_file: a calibration file written by `bestview calibrate`, relative to the
            truth file: its X_ES is the true mounting; empty: the scenario's sensor.X_ES.
        translation_m: the true sensor origin lies this far from that mounting (a seeded
            direction), metres; null: the level's.
        rotation_deg: and the true sensor frame is turned by this angle (a seeded axis), degrees;
            null: the level's.
    """

    calibration_file: str = ""
    translation_m: typing.Optional[float] = None
    rotation_deg: typing.Optional[float] = None


@dataclass
class JointErrorsConfig:
    """Joint offsets: the robot reports q, its links are at q + offsets.

    Fields:
        offsets_rad: 7 fixed offsets, radians (empty: none); added to the drawn ones.
        offset_rad: each joint's drawn offset is +-this (a seeded sign), radians; null: the level's.
    """

    offsets_rad: list[float] = field(default_factory=list)
    offset_rad: typing.Optional[float] = None


@dataclass
class KinematicErrorsConfig:
    """The arm's kinematic errors: each of the 7 joint frames (URDF joint origins) is moved.

    Fields:
        translation_m: each joint frame's origin moves this far (a seeded direction), metres;
            null: the level's.
        rotation_rad: and it turns by this angle (a seeded axis), radians; null: the level's.
    """

    translation_m: typing.Optional[float] = None
    rotation_rad: typing.Optional[float] = None


@dataclass
class DepthErrorsConfig:
    """The depth sensor's scale and bias: z_measured = (1 + scale) z + bias, along each ray.

    Fields:
        scale: the size of the relative scale error (0.003 = 0.3 %; a seeded sign); null: the level's.
        bias_m: the size of the depth offset (a seeded sign), metres; null: the level's.
    """

    scale: typing.Optional[float] = None
    bias_m: typing.Optional[float] = None


@dataclass
class PartErrorsConfig:
    """The real part against its CAD.

    Fields:
        tolerance_m: the part is scaled per axis (a seeded direction) so that its bounding box's
            corners move by this much and no vertex by more, metres; null: the level's.
    """

    tolerance_m: typing.Optional[float] = None


@dataclass
class ErrorsConfig:
    """The errors of the real cell (twin/error_model.py), all seeded from the truth's seed.

    Fields:
        level: the magnitudes to start from: "none" (an exact cell), "realistic" or "severe".
        mounting, joints, kinematics, depth, part: see their classes; a magnitude given there
            replaces the level's.
        d400: "nominal" (the scenario's D400 effects) or "worst" (their worst realistic values);
            null: the level's.
    """

    level: str = "none"
    mounting: MountingErrorsConfig = field(default_factory=MountingErrorsConfig)
    joints: JointErrorsConfig = field(default_factory=JointErrorsConfig)
    kinematics: KinematicErrorsConfig = field(default_factory=KinematicErrorsConfig)
    depth: DepthErrorsConfig = field(default_factory=DepthErrorsConfig)
    part: PartErrorsConfig = field(default_factory=PartErrorsConfig)
    d400: typing.Optional[str] = None


@dataclass
class PartTruthConfig:
    """One part of the real assembly.

    Fields:
        name: the scenario's name of the part (`parts[i].name`).
        present: whether it is mounted at all.
        X_WP: its actual pose in the world; null: the nominal pose.
    """

    name: str = ""
    present: bool = True
    X_WP: typing.Optional[Transform] = None


@dataclass
class TruthConfig:
    """The real cell.

    Fields:
        part_present: whether the part is mounted at all.
        part_X_WP: the actual pose of the part frame P in the world; null = the nominal pose.
        parts: an assembly's parts by name (PartTruthConfig), instead of part_present and
            part_X_WP; a part not named is present at its nominal pose.
        obstacles: what stands in the cell beside the scenario's scene and extra models.
        errors: how the real robot, sensor and part differ from their models.
        seed: seeds the twin's sensor noise and its errors; null = the scenario's seed.
    """

    part_present: bool = True
    part_X_WP: typing.Optional[Transform] = None
    parts: list[PartTruthConfig] = field(default_factory=list)
    obstacles: list[ObstacleConfig] = field(default_factory=list)
    errors: ErrorsConfig = field(default_factory=ErrorsConfig)
    seed: typing.Optional[int] = None
    # The file this truth was read from, set by load_truth (not a YAML key).
    source: str = ""


#: The magnitude fields of ErrorsConfig: (dotted field, Magnitudes field, unit, largest plausible value).
#: A larger value is refused: it is most likely in the wrong unit.
_MAGNITUDES = (
    ("mounting.translation_m", "mounting_translation_m", "metres", 0.05),
    ("mounting.rotation_deg", "mounting_rotation_deg", "degrees", 10.0),
    ("joints.offset_rad", "joint_offset_rad", "radians", 0.05),
    ("kinematics.translation_m", "kinematic_translation_m", "metres", 0.01),
    ("kinematics.rotation_rad", "kinematic_rotation_rad", "radians", 0.05),
    ("depth.scale", "depth_scale", "(a fraction)", 0.2),
    ("depth.bias_m", "depth_bias_m", "metres", 0.05),
    ("part.tolerance_m", "part_tolerance_m", "metres", 0.01),
)


def load_truth(path: str | Path) -> TruthConfig:
    """Reads and checks a truth file; relative obstacle and calibration files are made absolute.

    Raises:
        TruthError: missing file, bad YAML, unknown key, wrong type or bad value, a calibration
            file that does not parse (the message names the file and the dotted field).
    """
    path = Path(path)
    truth = load_typed_yaml(path, TruthConfig, error=TruthError, what="truth file")
    truth = dataclasses.replace(truth, source=str(path))
    check_truth(truth)
    base = path.resolve().parent
    obstacles = []
    for index, obstacle in enumerate(truth.obstacles):
        if obstacle.file:
            resolved = (base / obstacle.file).resolve()
            if not resolved.is_file():
                raise TruthError(f"{path}: obstacles[{index}].file: file '{obstacle.file}' not found "
                                 f"(looked at {resolved})")
            obstacle = dataclasses.replace(obstacle, file=str(resolved))
        obstacles.append(obstacle)
    truth = dataclasses.replace(truth, obstacles=obstacles)
    mounting = truth.errors.mounting
    if mounting.calibration_file:
        resolved = str((base / mounting.calibration_file).resolve())
        mounting = dataclasses.replace(mounting, calibration_file=resolved)
        truth = dataclasses.replace(truth, errors=dataclasses.replace(truth.errors, mounting=mounting))
        calibrated_X_ES(truth)  # refuse a file that does not parse now, naming the field
    return truth


def check_truth(truth: TruthConfig) -> None:
    """Checks the values types cannot express. Raises TruthError naming the field."""
    at = Where(truth.source, error=TruthError)
    if truth.part_X_WP is not None and not _deterministic(truth.part_X_WP):
        fail(at, "part_X_WP", "a fixed pose", got="a random one")
    if truth.seed is not None and truth.seed < 0:
        fail(at, "seed", "an integer >= 0", truth.seed)
    if truth.parts and (not truth.part_present or truth.part_X_WP is not None):
        fail(at, "parts", "either parts: (by name) or part_present / part_X_WP (one part)", got="both")
    part_names: dict[str, int] = {}
    for index, part in enumerate(truth.parts):
        if not part.name or part.name in part_names:
            fail(at, f"parts[{index}].name", "a part's name, given once", part.name)
        part_names[part.name] = index
        if part.X_WP is not None and not _deterministic(part.X_WP):
            fail(at, f"parts[{index}].X_WP", "a fixed pose", got="a random one")
        if not part.present and part.X_WP is not None:
            fail(at, f"parts[{index}].X_WP", "no pose for a part that is not present (present: false)",
                 got="a pose")
    names = set()
    for index, obstacle in enumerate(truth.obstacles):
        field_name = f"obstacles[{index}]"
        if not obstacle.name or obstacle.name in names:
            fail(at, f"{field_name}.name", "a unique, non-empty name", obstacle.name)
        names.add(obstacle.name)
        if bool(obstacle.box) == bool(obstacle.file):
            fail(at, field_name, "exactly one of box: [x, y, z] (metres) and file:",
                 got="both" if obstacle.box else "neither")
        if obstacle.box and (len(obstacle.box) != 3 or not all(math.isfinite(s) and s > 0 for s in obstacle.box)):
            fail(at, f"{field_name}.box", "three sides > 0 in metres", obstacle.box)
        if obstacle.units not in ("m", "mm"):
            fail(at, f"{field_name}.units", "'m' or 'mm'", obstacle.units)
        if len(obstacle.color) != 4 or not all(0 <= c <= 1 for c in obstacle.color):
            fail(at, f"{field_name}.color", "[r, g, b, a] in [0, 1]", obstacle.color)
        if not _deterministic(obstacle.X_WO):
            fail(at, f"{field_name}.X_WO", "a fixed pose", got="a random one")
    errors = truth.errors
    if errors.level not in LEVELS:
        fail(at, "errors.level", f"one of {', '.join(LEVELS)}", errors.level)
    for dotted, _, unit, largest in _MAGNITUDES:
        value = _section_value(errors, dotted)
        if value is not None and not (math.isfinite(value) and 0 <= value <= largest):
            fail(at, f"errors.{dotted}", f"a magnitude >= 0 and <= {largest:g} {unit}", value)
    offsets = errors.joints.offsets_rad
    if offsets and (len(offsets) != NUM_JOINTS or not all(math.isfinite(v) and abs(v) <= 0.05 for v in offsets)):
        fail(at, "errors.joints.offsets_rad", f"{NUM_JOINTS} finite offsets of at most 0.05 rad each (or none)",
             got=f"{len(offsets)}: {offsets}")
    if errors.d400 is not None and errors.d400 not in D400_CHOICES:
        fail(at, "errors.d400", f"one of {', '.join(D400_CHOICES)} (or null: the level's)", errors.d400)


def magnitudes_of(errors: ErrorsConfig) -> Magnitudes:
    """The magnitudes of an errors section: the level's, with the ones the section gives instead."""
    values = {}
    for dotted, name, _, _ in _MAGNITUDES:
        value = _section_value(errors, dotted)
        if value is not None:
            values[name] = float(value)
    if errors.d400 is not None:
        values["d400_worst"] = errors.d400 == "worst"
    return dataclasses.replace(LEVELS[errors.level], **values)


def truth_seed(scenario: Scenario, truth: TruthConfig) -> int:
    """The seed of the twin: the truth's, or the scenario's if the truth gives none."""
    return scenario.seed if truth.seed is None else int(truth.seed)


def cell_errors(scenario: Scenario, truth: TruthConfig) -> CellErrors:
    """The real cell's errors, drawn from the truth's seed (`error_model.draw_cell_errors`)."""
    return draw_cell_errors(magnitudes_of(truth.errors), truth_seed(scenario, truth), truth.errors.joints.offsets_rad)


def calibrated_X_ES(truth: TruthConfig) -> RigidTransform | None:
    """X_ES of the truth's calibration file (errors.mounting.calibration_file), None without one.

    Raises:
        TruthError: the file is missing or does not parse (naming the truth file and the field).
    """
    file = truth.errors.mounting.calibration_file
    if not file:
        return None
    from bestview_drake.io.calibration_file import load_calibrated_X_ES  # only truths that use one pay for it

    try:
        return load_calibrated_X_ES(file)
    except BestviewError as e:
        message = " ".join(line.strip() for line in str(e).splitlines() if line.strip())  # one line
        raise TruthError(f"{truth.source or 'truth'}: errors.mounting.calibration_file: {message}") from None


def actual_part_pose(scenario: Scenario, truth: TruthConfig) -> RigidTransform | None:
    """X_WP of the real part (the scenario's first): the truth's pose, the nominal one if it gives
    none, None if absent."""
    if not truth.parts:
        if not truth.part_present:
            return None
        transform = truth.part_X_WP if truth.part_X_WP is not None else scenario.part.X_WP
        return transform.GetDeterministicValue()
    return next(iter(part_poses(scenario, truth).values()))


def part_poses(scenario: Scenario, truth: TruthConfig) -> dict[str, RigidTransform | None]:
    """X_WP of each real part by the scenario's name (in the scenario's order): the truth's pose,
    the nominal one where it gives none, None where the part is absent.

    Raises:
        TruthError: the truth names a part the scenario does not have (naming `parts[i].name`).
    """
    parts = scenario.parts or with_parts(scenario).parts  # a scenario built in code may have no parts yet
    poses = {part.name: part.X_WP.GetDeterministicValue() for part in parts}
    if not truth.parts:
        first = parts[0].name
        poses[first] = None if not truth.part_present else (
            truth.part_X_WP.GetDeterministicValue() if truth.part_X_WP is not None else poses[first])
        return poses
    for index, part in enumerate(truth.parts):
        if part.name not in poses:
            fail(Where(truth.source, error=TruthError), f"parts[{index}].name",
                 f"one of the scenario's parts ({', '.join(poses)})", part.name)
        if not part.present:
            poses[part.name] = None
        elif part.X_WP is not None:
            poses[part.name] = part.X_WP.GetDeterministicValue()
    return poses


def _section_value(errors: ErrorsConfig, dotted: str):
    section, name = dotted.split(".")
    return getattr(getattr(errors, section), name)


def _deterministic(transform: Transform) -> bool:
    try:
        transform.GetDeterministicValue()
    except (RuntimeError, ValueError):
        return False
    return bool(np.all(np.isfinite(transform.translation)))
