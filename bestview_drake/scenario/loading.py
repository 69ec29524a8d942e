"""The whole scenario: `Scenario`, read from a file (`load_scenario`), changed by an overlay
(`apply_overlay`), written back (`dump_scenario`) and checked section by section
(`check_scenario`).

Loading goes in a fixed order, the same for a file and for a file with overlays:

1. read the YAML (`io.typed_yaml.read_yaml_file`: UTF-8, no key given twice);
2. merge the overlays onto its mapping, in order (`io.typed_yaml.merge_yaml`);
3. check the keys and the scalar types, then build the dataclasses (`yaml_load_typed`);
4. make the mesh and calibration paths absolute (relative to the file) and read X_ES from the
   calibration file when the sensor names one;
5. run every section's check;
6. normalise the parts (`scenario.assembly`): `part:` alone becomes the one-element `parts`,
   `parts:` alone sets `part` to its first element (`with_parts`).

Any failure is a ScenarioError whose one line names the file (and its overlays) and the dotted
field.
"""

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError, ScenarioError
from bestview_drake.io.calibration_file import load_calibrated_X_ES
from bestview_drake.io.typed_yaml import TaggedMapping, load_typed_data, merge_yaml, parse_yaml, read_yaml_file
from bestview_drake.scenario.assembly import (
    SHORTHAND_NAME,
    AssemblyConfig,
    AssemblyPartConfig,
    check_assembly,
    check_parts,
)
from bestview_drake.scenario.cell import (
    FixedModelConfig,
    PartConfig,
    ReachabilityConfig,
    RobotConfig,
    SceneConfig,
    check_extra_models,
    check_part,
    check_reachability,
    check_robot,
    check_scene,
)
from bestview_drake.scenario.calibration import CalibrationConfig, check_calibration
from bestview_drake.scenario.checks import Where, fail
from bestview_drake.scenario.hardware import HardwareConfig, check_hardware
from bestview_drake.scenario.inspection import InspectionConfig, check_inspection
from bestview_drake.scenario.matching import MatcherConfig, check_matching
from bestview_drake.scenario.planner import PlannerConfig, check_planner
from bestview_drake.scenario.reconstruction import ReconstructionConfig, check_reconstruction
from bestview_drake.scenario.sensor import SensorConfig, ViewSphereConfig, check_sensor, check_view_sphere


@dataclass
class Scenario:
    """A whole inspection scenario. See scenes/demo.yaml for an example."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    part: PartConfig = field(default_factory=PartConfig)
    parts: list[AssemblyPartConfig] = field(default_factory=list)
    assembly: AssemblyConfig = field(default_factory=AssemblyConfig)
    view_sphere: ViewSphereConfig = field(default_factory=ViewSphereConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    reachability: ReachabilityConfig = field(default_factory=ReachabilityConfig)
    extra_models: list[FixedModelConfig] = field(default_factory=list)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    matching: MatcherConfig = field(default_factory=MatcherConfig)
    inspection: InspectionConfig = field(default_factory=InspectionConfig)
    reconstruction: ReconstructionConfig = field(default_factory=ReconstructionConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    hardware: HardwareConfig = field(default_factory=HardwareConfig)
    seed: int = 0
    # The file this scenario was read from, set by load_scenario (not a YAML key).
    source: str = ""


def check_scenario(scenario: Scenario, where: Where) -> None:
    """Runs every section's check (the sensor before the view sphere, whose radius range lies in
    the sensor's depth range; `parts` when given, else the shorthand `part`). Raises where.error
    naming the dotted field."""
    check_scene(scenario.scene, where.at("scene"))
    if scenario.parts:
        check_parts(scenario.parts, where, taken=[model.name for model in scenario.extra_models])
    else:
        check_part(scenario.part, where.at("part"))
    check_assembly(scenario.assembly, where.at("assembly"))
    check_sensor(scenario.sensor, where.at("sensor"))
    check_view_sphere(scenario.view_sphere, where.at("view_sphere"), scenario.sensor)
    check_robot(scenario.robot, where.at("robot"))
    check_reachability(scenario.reachability, where.at("reachability"))
    check_extra_models(scenario.extra_models, where.at("extra_models"))
    check_planner(scenario.planner, where.at("planner"))
    check_matching(scenario.matching, where.at("matching"))
    check_inspection(scenario.inspection, where.at("inspection"))
    check_reconstruction(scenario.reconstruction, where.at("reconstruction"))
    check_calibration(scenario.calibration, where.at("calibration"))
    check_hardware(scenario.hardware, where.at("hardware"))
    if scenario.seed < 0:
        fail(where, "seed", "an integer >= 0", scenario.seed)


def load_scenario(path: str | Path, overlays: Sequence[Mapping] = (), where: str = "its overlays") -> Scenario:
    """Reads and checks a scenario file, with optional overlays merged on top.

    Args:
        path: the scenario YAML file.
        overlays: nested mappings in the file's form, merged onto it in order before anything is
            checked, e.g. {"planner": {"bo": {"alpha": 1e4}}} (relative paths in them are relative
            to the file, like the file's own).
        where: what the overlays are, for the messages ("the command line").

    The file is checked alone first, so that a mistake in it is reported as the file's; then
    with the overlays (empty ones are left out).

    Raises:
        ScenarioError: naming the file (and `where`, with overlays) and the dotted field.
    """
    path = Path(path)
    data = read_yaml_file(path, error=ScenarioError, what="scenario file")
    scenario = _load(data, path, str(path))  # the file's own mistakes name the file alone
    overlays = [overlay for overlay in overlays if overlay]
    if not overlays:
        return scenario
    for overlay in overlays:
        data = merge_yaml(data, _yaml_value(overlay))
    return _load(data, path, f"{path} with {where}")


def apply_overlay(scenario: Scenario, overlay: Mapping, where: str) -> Scenario:
    """The loaded `scenario` with a nested mapping merged onto its YAML form, loaded and checked
    as a file would be (as Drake's hardware_sim merges its scenario overlays).

    Args:
        scenario: a scenario from `load_scenario` (its `source` names the file).
        overlay: e.g. {"planner": {"method": "grid"}, "seed": 3}; numpy values and typed objects
            (a schema Transform) are written in their YAML form.
        where: what the overlay is, for the messages ("the command line").
    """
    data = parse_yaml(dump_scenario(scenario), scenario.source, error=ScenarioError)
    return _load(merge_yaml(data, _yaml_value(overlay)), Path(scenario.source), f"{scenario.source} with {where}")


def overlay_of(fields: Mapping[str, object]) -> dict:
    """A nested overlay from dotted fields, leaving out the None values (options not given):
    overlay_of({"planner.bo.alpha": 1e4, "seed": None}) == {"planner": {"bo": {"alpha": 1e4}}}.

    A value is a YAML scalar or list, or a typed object (a schema Transform, a section's
    dataclass), which is written in its YAML form."""
    result: dict = {}
    for dotted, value in fields.items():
        if value is None:
            continue
        *sections, name = dotted.split(".")
        node = result
        for section in sections:
            node = node.setdefault(section, {})
        node[name] = _yaml_value(value)
    return result


def _yaml_value(value: object) -> object:
    """A value as PyYAML writes it: plain numbers, strings and lists; a typed object as a mapping."""
    if isinstance(value, (np.ndarray, np.generic)):
        return value.tolist()
    if isinstance(value, (bool, TaggedMapping)):
        return value
    for kind in (float, int, str):  # a subclass (an IntEnum, a str subclass) as the plain type
        if isinstance(value, kind):
            return kind(value)
    if isinstance(value, (list, tuple)):
        return [_yaml_value(item) for item in value]
    if isinstance(value, Mapping):
        return {key: _yaml_value(item) for key, item in value.items()}
    return parse_yaml(yaml_dump_typed(value), "an overlay value")


def _load(data: dict, path: Path, label: str) -> Scenario:
    scenario = load_typed_data(data, Scenario, label, error=ScenarioError, reserved=("source",))
    if scenario.parts and yaml_dump_typed(scenario.part) != yaml_dump_typed(PartConfig()):
        raise ScenarioError(f"{label}: part: expected either part: (one part) or parts: (an assembly), got both")
    scenario = _resolve_paths(scenario, path, label)
    check_scenario(scenario, Where(label))
    return with_parts(scenario)


def with_parts(scenario: Scenario) -> Scenario:
    """The scenario with both forms of its parts set (`scenario.assembly`): the shorthand `part`
    as the one-element `parts` named SHORTHAND_NAME (its tolerance the inspection's), or `part`
    as the first of `parts`."""
    if not scenario.parts:
        part = scenario.part
        shorthand = AssemblyPartConfig(name=SHORTHAND_NAME, file=part.file, units=part.units, X_WP=part.X_WP)
        return dataclasses.replace(scenario, parts=[shorthand])
    first = scenario.parts[0]
    return dataclasses.replace(scenario, part=PartConfig(file=first.file, units=first.units, X_WP=first.X_WP))


def is_one_part(scenario: Scenario) -> bool:
    """Whether the scenario is the one-part shorthand: one part, named SHORTHAND_NAME, with the
    inspection's tolerance (its `part` is then the one that counts: code that moves the part
    changes `part`)."""
    parts = scenario.parts
    return not parts or (len(parts) == 1 and parts[0].name == SHORTHAND_NAME and parts[0].tolerance is None)


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text (round-trips through load_scenario; `source` is left out). A one-part
    scenario is written as `part:`, an assembly as `parts:` (`is_one_part`)."""
    if is_one_part(scenario):
        scenario = dataclasses.replace(scenario, parts=[])
    else:
        scenario = dataclasses.replace(scenario, part=PartConfig())
    text = yaml_dump_typed(scenario)
    return re.sub(r"^source: .*\n", "", text, flags=re.MULTILINE)


def scenario_from_text(text: str, source: str) -> Scenario:
    """A scenario from `dump_scenario`'s text (paths already absolute, values already checked),
    e.g. in a worker process: Drake's schema types do not pickle, so a scenario travels as text."""
    scenario = yaml_load_typed(schema=Scenario, data=text, retain_map_defaults=True)
    return with_parts(dataclasses.replace(scenario, source=source))


def pose(transform: Transform) -> RigidTransform:
    """The RigidTransform of a schema Transform (which must be deterministic)."""
    return transform.GetDeterministicValue()


def _resolve_paths(scenario: Scenario, path: Path, label: str) -> Scenario:
    """A copy with the file paths made absolute (relative to `path`) and `source` set."""
    base = path.resolve().parent

    def resolve(value: str, field_name: str, required: bool = False) -> str:
        if not value:
            if required:
                raise ScenarioError(f"{label}: {field_name}: expected a mesh file, got nothing")
            return ""
        resolved = (base / value).resolve()
        if resolved.is_dir():
            raise ScenarioError(f"{label}: {field_name}: '{value}' is a directory (at {resolved}); expected a file")
        if not resolved.is_file():
            raise ScenarioError(f"{label}: {field_name}: file '{value}' not found (looked at {resolved})")
        return str(resolved)

    scene = dataclasses.replace(
        scenario.scene, file=resolve(scenario.scene.file, "scene.file", required=True),
        collision_file=resolve(scenario.scene.collision_file, "scene.collision_file"),
    )
    part = scenario.part
    if not scenario.parts:
        part = dataclasses.replace(part, file=resolve(part.file, "part.file", required=True))
    parts = [dataclasses.replace(p, file=resolve(p.file, f"parts[{i}].file", required=True))
             for i, p in enumerate(scenario.parts)]
    extras = [
        dataclasses.replace(extra, file=resolve(extra.file, f"extra_models[{i}].file", required=True))
        for i, extra in enumerate(scenario.extra_models)
    ]
    sensor = scenario.sensor
    if sensor.calibration_file:
        file = resolve(sensor.calibration_file, "sensor.calibration_file")
        try:
            X_ES = load_calibrated_X_ES(file)
        except BestviewError as e:
            raise ScenarioError(f"{label}: sensor.calibration_file: {e}") from None
        sensor = dataclasses.replace(sensor, calibration_file=file, X_ES=Transform(X_ES))
    return dataclasses.replace(scenario, scene=scene, part=part, parts=parts, sensor=sensor, extra_models=extras,
                               source=str(path))
