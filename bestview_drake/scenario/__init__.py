"""The scenario: typed sections loaded from one YAML file, each with its own check.

A scenario names the scene and the part (mesh files, poses, units), the sensor and its sphere of
candidate views, the robot and its reachability settings, the settings of each workflow (the
planner, the matcher, the online inspection, the reconstruction) and the seed. Angles in the YAML
are degrees, lengths metres.

    loading.py         Scenario, load_scenario (file + overlays), apply_overlay, overlay_of, dump_scenario,
                       check_scenario (every section), pose
    checks.py          Where and fail: every check's message "FILE: dotted.field: expected ..., got ..."
    cell.py            scene, part, extra_models, robot, reachability
    assembly.py        parts (an assembly; `part` is the one-part shorthand), assembly (set cover, cycle time)
    sensor.py          sensor (D415/D435 presets, noise), view_sphere
    planner.py         planner (METHODS, COST_FUNCTIONS, ACQUISITIONS)
    matching.py        matching (BACKENDS)
    inspection.py      inspection (OctoMap, motion PLANNERS, scan trajectory, fixture)
    reconstruction.py  reconstruction (spherical path, ICP)
    hardware.py        hardware: the real cell's drivers (franka, realsense)

Every setting of the package is defined here, and this layer sits below the algorithms it
configures: it imports io/, geometry/ and errors only, never sensing/, perception/,
optimization/ or a workflow. Mesh files are checked when they are
loaded (`bestview_drake.io.meshes.load_mesh`), also naming the field.

Command-line options change a scenario through an overlay, a nested mapping in the file's form
merged onto it before it is checked, so a bad option reads like a bad file:

    overlay = overlay_of({"planner.bo.alpha": args.alpha, "seed": args.seed})  # None: not given
    scenario = load_scenario(args.scenario, [overlay], "the command line")
"""

from bestview_drake.scenario.assembly import AssemblyConfig, AssemblyPartConfig, part_tolerance
from bestview_drake.scenario.cell import FixedModelConfig, PartConfig, ReachabilityConfig, RobotConfig, SceneConfig
from bestview_drake.scenario.checks import Where, fail
from bestview_drake.scenario.inspection import InspectionConfig
from bestview_drake.scenario.loading import (
    Scenario,
    apply_overlay,
    check_scenario,
    dump_scenario,
    is_one_part,
    load_scenario,
    overlay_of,
    pose,
    scenario_from_text,
    with_parts,
)
from bestview_drake.scenario.matching import BACKENDS, MatcherConfig
from bestview_drake.scenario.planner import ACQUISITIONS, COST_FUNCTIONS, METHODS, PlannerConfig
from bestview_drake.scenario.reconstruction import ReconstructionConfig
from bestview_drake.scenario.sensor import NoiseConfig, SensorConfig, ViewSphereConfig

__all__ = [
    "ACQUISITIONS", "BACKENDS", "COST_FUNCTIONS", "METHODS", "AssemblyConfig", "AssemblyPartConfig", "FixedModelConfig",
    "InspectionConfig", "MatcherConfig", "NoiseConfig", "PartConfig", "PlannerConfig", "ReachabilityConfig",
    "ReconstructionConfig", "RobotConfig", "Scenario", "SceneConfig", "SensorConfig", "ViewSphereConfig", "Where",
    "apply_overlay", "check_scenario", "dump_scenario", "fail", "is_one_part", "load_scenario", "overlay_of",
    "part_tolerance", "pose", "scenario_from_text", "with_parts",
]
