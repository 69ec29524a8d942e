"""Settings of a hand-eye calibration (scenario key `calibration`), typed for `yaml_load_typed`.

`CalibrationConfig` groups the target (which tag, how big, where on the table), the robot poses
(how many, how far and how tilted), the detection (pixel noise), the solve (which rotation is
too little) and, for the digital twin, the "true" mounting the calibration should recover.
Every key is optional. `bestview calibrate --config FILE` merges FILE (this section's keys) onto
the scenario's section as an overlay; `calibration_settings` gives the section alone (recorded
images need no scenario).

Two mountings of the sensor on the flange (thesis section 4.3 and 5.2), as poses of the sensor
(depth optical) frame S in the end-effector frame E (panda_link8):

    X_ES_ANALYTIC: equation 4.5, t = (-0.02, 0, 0.05285) m, q = identity (the CAD of the bracket),
    X_ES_TRUE:     equation 5.4, the thesis's calibrated value, t = (-0.0210606, 0.0004631,
                   0.0498742) m, q = (x, y, z, w) = (0.0066612, -0.0114342, 0.0115436, 0.999845).

The planner (IK) uses the scenario's sensor.X_ES (the analytic value by default); the twin renders
from X_ES_TRUE, so the error of the recovered transform is measurable.

The factory transform of equation 5.3, X_SC (pose of the colour camera C, whose image shows the
tag, in the depth frame S), is identity by default: in our station the colour camera shares the
depth camera's pose and intrinsics. The code path applies it anyway (X_ES = X_EC X_SC^-1), and
the twin renders its colour image from X_ES_TRUE X_SC, so a non-identity value is simulated too.

Lengths in metres, angles in degrees.
"""

import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.errors import ScenarioError
from bestview_drake.geometry.transforms import schema_transform
from bestview_drake.io.typed_yaml import load_typed_data, merge_yaml, parse_yaml
from bestview_drake.scenario.checks import Where, check_pose, fail, finite

X_ES_ANALYTIC = RigidTransform([-0.02, 0.0, 0.05285])
_q = np.array([0.999845, 0.0066612, -0.0114342, 0.0115436])  # (w, x, y, z)
X_ES_TRUE = RigidTransform(
    RotationMatrix(Quaternion(_q / np.linalg.norm(_q))), [-0.0210606, 0.0004631, 0.0498742]
)


@dataclass
class TargetConfig:
    """The AprilTag board.

    Fields:
        tag_id: tag36h11 id.
        size_m: side of the tag's black square, metres.
        X_WT: pose of the tag frame T (centre of the black square on the printed face, z out of
            it; see calibration/target.py) in the world. Default: flat on the table beside the
            robot, 0.42 m to its left, clear of the demo assembly.
    """

    tag_id: int = 0
    size_m: float = 0.08
    X_WT: Transform = field(default_factory=lambda: schema_transform(RigidTransform([0.30, 0.42, 0.0])))


@dataclass
class PosesConfig:
    """The robot poses around the tag (see calibration/tag_views.py).

    Fields:
        num_poses: how many reachable, visible poses to collect (N).
        distance_m: [min, max] distance of the colour camera from the tag centre, metres.
        tilt_deg: [min, max] angle between the optical axis and the tag normal, degrees.
        roll_deg: the camera turns about its optical axis by a random angle in [-roll, roll], degrees.
        aim_fraction: the tag centre is seen at a random pixel in the middle aim_fraction of the
            image's width and height (0: always at the centre).
        max_candidates: candidate poses tried (reachability, visibility) before giving up.
        margin_px: the tag's corners must lie this far inside the image, pixels.
    """

    num_poses: int = 15
    distance_m: list[float] = field(default_factory=lambda: [0.25, 0.50])
    tilt_deg: list[float] = field(default_factory=lambda: [15.0, 45.0])
    roll_deg: float = 60.0
    aim_fraction: float = 0.6
    max_candidates: int = 80
    margin_px: float = 20.0


@dataclass
class DetectionConfig:
    """Tag detection.

    Fields:
        pixel_noise_px: standard deviation of the Gaussian noise added to each detected corner
            coordinate (x and y), pixels; 0 for none.
    """

    pixel_noise_px: float = 0.3


@dataclass
class SolveConfig:
    """The AX = XB solve.

    Fields:
        min_rotation_deg: the end-effector rotations between poses must reach this much about two
            different axes (see solve.check_pose_diversity), degrees.
        min_poses: fewest usable poses (tag detected) for a solve; at least 3.
    """

    min_rotation_deg: float = 5.0
    min_poses: int = 3


@dataclass
class CalibrationConfig:
    """A hand-eye calibration. Every field is optional.

    Fields:
        target, poses, detection, solve: see their classes.
        X_ES_true: the twin's true mounting (default: equation 5.4).
        X_SC: the factory transform of equation 5.3, colour camera C in the depth frame S
            (default identity: the station's colour camera is the depth camera).
        render_width, render_height: optional image size for the twin's camera (unset: the
            scenario's sensor size).
        seed: seeds the poses' rolls and the pixel noise.
    """

    target: TargetConfig = field(default_factory=TargetConfig)
    poses: PosesConfig = field(default_factory=PosesConfig)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    solve: SolveConfig = field(default_factory=SolveConfig)
    X_ES_true: Transform = field(default_factory=lambda: schema_transform(X_ES_TRUE))
    X_SC: Transform = field(default_factory=lambda: schema_transform(RigidTransform()))
    render_width: typing.Optional[int] = None
    render_height: typing.Optional[int] = None
    seed: int = 0


def check_calibration(config: CalibrationConfig, at: Where) -> None:
    target, poses = config.target, config.poses
    if not 0 <= target.tag_id <= 586:
        fail(at, "target.tag_id", "a tag36h11 id in [0, 586]", target.tag_id)
    if not (finite(target.size_m) and target.size_m > 0):
        fail(at, "target.size_m", "a tag size > 0 m", target.size_m)
    check_pose(target.X_WT, at, "target.X_WT")
    if poses.num_poses < 1:
        fail(at, "poses.num_poses", "an integer >= 1", poses.num_poses)
    if len(poses.distance_m) != 2 or not (finite(poses.distance_m[0]) and finite(poses.distance_m[1])
                                          and 0 < poses.distance_m[0] <= poses.distance_m[1]):
        fail(at, "poses.distance_m", "[min, max] with 0 < min <= max metres", poses.distance_m)
    if not 0 <= poses.aim_fraction <= 1:
        fail(at, "poses.aim_fraction", "a fraction in [0, 1]", poses.aim_fraction)
    if len(poses.tilt_deg) != 2 or not 0 <= poses.tilt_deg[0] <= poses.tilt_deg[1] < 80:
        fail(at, "poses.tilt_deg", "[min, max] with 0 <= min <= max < 80 degrees", poses.tilt_deg)
    if not finite(poses.roll_deg):
        fail(at, "poses.roll_deg", "an angle in degrees", poses.roll_deg)
    if poses.max_candidates < poses.num_poses:
        fail(at, "poses.max_candidates", f"an integer >= poses.num_poses ({poses.num_poses})", poses.max_candidates)
    if not (finite(poses.margin_px) and poses.margin_px >= 0):
        fail(at, "poses.margin_px", "a margin >= 0 px", poses.margin_px)
    if not (finite(config.detection.pixel_noise_px) and config.detection.pixel_noise_px >= 0):
        fail(at, "detection.pixel_noise_px", "a standard deviation >= 0 px", config.detection.pixel_noise_px)
    if config.solve.min_poses < 3:
        fail(at, "solve.min_poses", ">= 3 (AX = XB needs two motions)", config.solve.min_poses)
    if not (finite(config.solve.min_rotation_deg) and config.solve.min_rotation_deg >= 0):
        fail(at, "solve.min_rotation_deg", "an angle >= 0 degrees", config.solve.min_rotation_deg)
    check_pose(config.X_ES_true, at, "X_ES_true")
    check_pose(config.X_SC, at, "X_SC")
    for name in ("render_width", "render_height"):
        value = getattr(config, name)
        if value is not None and value <= 0:
            fail(at, name, "a size > 0 px", value)
    if config.seed < 0:
        fail(at, "seed", "an integer >= 0", config.seed)


def calibration_settings(overlays: Sequence[Mapping] = (),
                         where: str = "the calibration settings") -> CalibrationConfig:
    """The calibration section alone (`calibrate --images` needs no scenario): the defaults with
    `overlays` (mappings in this section's form, e.g. a `--config` file's) merged on in order,
    loaded and checked. Raises ScenarioError naming `where` and the dotted field."""
    data = parse_yaml(yaml_dump_typed(CalibrationConfig()), where, error=ScenarioError)
    for overlay in overlays:
        data = merge_yaml(data, overlay)
    config = load_typed_data(data, CalibrationConfig, where, error=ScenarioError)
    check_calibration(config, Where(where))
    return config
