"""Settings of the online inspection (scenario key `inspection`), typed for `yaml_load_typed`.

The OctoMap parameters are the four the thesis lists in section 5.4 (sampling number, refresh
rate, occupied volume size, maximum sample depth) plus the two filters that keep the map to what
the CAD does not contain. Lengths are metres, angles degrees unless the name says rad, speeds in
rad/s are Euclidean norms of the joint velocity (7 joints).

This module must not use `from __future__ import annotations`: `yaml_load_typed` reads the
annotations as types.
"""

from dataclasses import dataclass, field

from bestview_drake.errors import InspectionConfigError
from bestview_drake.scenario.checks import Where, check_positive, fail, finite

#: The OMPL planners `MotionConfig.planner` may name. RRTConnect returns its first path; the
#: asymptotically optimal ones (AORRTC, RRTstar) improve their path until the time limit.
PLANNERS = ("RRTConnect", "AORRTC", "RRTstar")

#: The default scan trajectory of the mapping (section 5.4: "robot is moved through joints
#: trajectory previously decided and surely collision-free"): from wherever the arm is, up and
#: back so that the camera looks down over the cell from 0.84 m, a pan to the robot's right and
#: left (joint 1 at -0.6 and +0.6 rad), and back to the home configuration. Radians. From home the
#: camera stays 0.54 to 0.84 m high and within 0.3 m of the robot's base axis, behind the cell.
DEFAULT_SCAN_WAYPOINTS = [
    [0.0, -0.9, 0.0, -1.6, 0.0, 1.2, 0.785398],
    [-0.6, -0.9, 0.0, -1.6, 0.0, 1.2, 0.785398],
    [0.6, -0.9, 0.0, -1.6, 0.0, 1.2, 0.785398],
    [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398],
]


@dataclass
class RegistrationSettings:
    """How the scan is registered on the fixture (the inspection's `fixture.registration`).

    Fields:
        max_correction_m: the first ICP stage's correspondence distance: the largest sensor pose
            error the registration recovers, metres.
        inlier_m: the last stage's correspondence distance and Tukey width, metres (a few times
            the depth noise at the part's range).
        iterations: Gauss-Newton steps per stage (three stages; fewer once a step is below
            1 um / 1 urad).
        min_constraint: the smallest eigenvalue of the normalized information (module
            docstring; rotations over the part's radius) that constrains the correction; less:
            the fixture is not seen well enough (the inspection falls back to the base frame).
        min_inliers: the fewest fixture inliers that constrain the correction.
        depth_scale: estimate the depth's scale error too (a scaling about the sensor's
            position: a depth sensor's scale error moves each point along its ray, which a rigid
            correction cannot undo: of a 0.3 % error it leaves a few tenths of a mm at the part).
    """

    max_correction_m: float = 0.02
    inlier_m: float = 0.002
    iterations: int = 10
    min_constraint: float = 0.01
    min_inliers: int = 200
    depth_scale: bool = True


@dataclass
class ToleranceConfig:
    """How far the measured part pose may be from the nominal one and still pass.

    Fields:
        translation_mm: the largest distance between the estimated and the nominal origin of
            the part frame P.
        rotation_deg: the largest angle of the rotation between the two part frames.
    """

    translation_mm: float = 2.0
    rotation_deg: float = 1.0


@dataclass
class OctomapConfig:
    """The OctoMap of unexpected obstacles (thesis section 5.4).

    Fields:
        subsample: the sampling number: every k-th point of a cloud is inserted (5 = a fifth).
        resolution_m: the occupied volume size, the side of an OctoMap voxel.
        max_depth_m: the maximum sample depth: points farther along the optical axis are dropped.
        update_rate_hz: the refresh rate: clouds inserted per second of the scan trajectory.
        known_filter_m: occupied voxels whose centre is this close to the known cell (scene,
            part, extra models of the scenario) are explained by the CAD and left out of the
            obstacles (the part may sit a few mm off its nominal pose).
        self_filter_m: voxels this close to the robot (camera included) at the configuration a
            cloud was taken from are the robot seeing itself, and are left out too.
        shadow_depth_m: each obstacle voxel is extended this far behind itself, along the ray it
            was seen on, through space no ray has cleared (the obstacle's inside and back, which
            the camera cannot see; `occupancy.fill_shadows`); 0 takes unknown space for free,
            as MoveIt does.
    """

    subsample: int = 5
    resolution_m: float = 0.01
    max_depth_m: float = 1.5
    update_rate_hz: float = 2.0
    known_filter_m: float = 0.02
    self_filter_m: float = 0.02
    shadow_depth_m: float = 0.05


@dataclass
class MotionConfig:
    """Joint-space motion planning (OMPL) and execution.

    Fields:
        planner: one of PLANNERS.
        time_limit_s: planning time per view; no path by then -> the next view.
        margin_m: the clearance a configuration keeps from the known cell and from the OctoMap's
            occupied voxels (and between non-adjacent links); match the scenario's
            reachability.min_distance_m so that its IK solutions are valid goals.
        resolution_rad: joint-space distance between the configurations checked along an edge,
            and between those executed.
        range_rad: the planner's longest tree extension (OMPL's range); shorter steps keep the
            path near the straight segment, in space the OctoMap has seen.
        shortcut_steps: attempts of OMPL's random shortcutting (PathSimplifier.reduceVertices).
        speed_rad_s: the joint speed of every commanded motion.
    """

    planner: str = "RRTConnect"
    time_limit_s: float = 5.0
    margin_m: float = 0.01
    resolution_rad: float = 0.02
    range_rad: float = 0.5
    shortcut_steps: int = 100
    speed_rad_s: float = 0.5


@dataclass
class ScanConfig:
    """The scan trajectory that builds the OctoMap before the first view.

    Fields:
        waypoints: joint configurations (7 angles each, radians) visited in order from the
            arm's current configuration; linear in joint space between them. [] = no mapping.
    """

    waypoints: list[list[float]] = field(default_factory=lambda: [list(q) for q in DEFAULT_SCAN_WAYPOINTS])


@dataclass
class FixtureConfig:
    """Measuring against the fixture (`perception.fixture`, `perception.measure`): each scan is
    registered on the scene's CAD (the part's region cut out) before the part is measured.

    Fields:
        enabled: register on the fixture; false: the part is measured in the base frame.
        radius_m: the scan and the CAD within this distance of the part's nominal centre are used.
        voxel_m: the scan is voxelized at this size for the registration.
        spacing_m: the CAD's sampling distance.
        margin_m: the part's region: points of the CAD and of the scan within this distance of the
            part's nominal surface are cut out (more than the part's largest expected offset plus
            the sensor pose's error).
        registration: the ICP's stages and the thresholds that say whether the fixture
            constrains the correction (`perception.fixture.RegistrationSettings`).
        sensor_pose_sigma_mm, sensor_pose_sigma_deg: the standard deviations of the reported
            sensor pose's error (the hand-eye calibration's and the arm's absolute accuracy;
            defaults: a good calibration, issue 13's 1 mm / 0.2 deg): the base-frame deviation
            carries them (propagated from the sensor to the part), the fixture-referenced one
            does not (the registration measures that error).
        depth_scale_sigma: the standard deviation of the sensor's depth scale error (measured =
            (1 + scale) true; default the realistic level's 0.3 %, a calibrated D400): where the
            registration did not estimate the scale, the deviation carries it times the range
            between the part and the fixture along the ray (in the base frame, the part's range).
    """

    enabled: bool = True
    radius_m: float = 0.2
    voxel_m: float = 0.002
    spacing_m: float = 0.002
    margin_m: float = 0.01
    registration: RegistrationSettings = field(default_factory=RegistrationSettings)
    sensor_pose_sigma_mm: float = 1.0
    sensor_pose_sigma_deg: float = 0.2
    depth_scale_sigma: float = 0.003


@dataclass
class InspectionConfig:
    """The online inspection (thesis chapter 5).

    Fields:
        tolerance: pass/fail tolerances of the part pose.
        min_score: a match scoring less than this asks for the next view (section 5.1: the
            algorithm "decides if a further scan is necessary").
        max_views: the most views tried before the verdict is "undetermined".
        use_roi: the part is searched near its nominal pose (`matcher.match_near`), and a free
            search (for a part far off in rotation, a flipped or turned one; judged where the
            nominal search finds nothing good enough, or where it fits better) looks in the
            region of interest around the nominal (`matcher.nominal_roi`) when true, else in the
            whole scan within fixture.radius_m.
        fixture: the fixture referencing of each scan.
        uncertainty_sigmas: the deviation's interval is its value +- this many standard
            deviations (the fit's covariance); an interval that straddles a tolerance is
            "undetermined".
        systematic_mm, systematic_deg: the standard deviations of what the fit's covariance
            cannot see (it holds the random depth noise only): the D400's effects at edges, the
            CAD's sampling, what the fixture registration cannot model; added in quadrature to
            the fit's. Defaults: about the largest error bench/inspection/fixture_check.py
            measured on correct parts at the realistic level (0.11 mm). The angle's is at least
            systematic_mm over the part's radius (a surface displacement turns a small part more).
        absent_views: this many scanned views with nothing that is the part near its nominal
            pose make the verdict "missing".
        octomap: the map of unexpected obstacles.
        motion: the motion planner and the execution speed.
        scan: the mapping trajectory.
    """

    tolerance: ToleranceConfig = field(default_factory=ToleranceConfig)
    min_score: float = 0.2
    max_views: int = 5
    use_roi: bool = True
    fixture: FixtureConfig = field(default_factory=FixtureConfig)
    uncertainty_sigmas: float = 3.0
    systematic_mm: float = 0.1
    systematic_deg: float = 0.05
    absent_views: int = 2
    octomap: OctomapConfig = field(default_factory=OctomapConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)


def check_inspection(config: InspectionConfig, where: Where) -> None:
    """Checks the values types cannot express."""
    check_positive(config.tolerance, ("translation_mm", "rotation_deg"), where.at("tolerance"), "a tolerance > 0")
    if not 0 <= config.min_score <= 1:
        fail(where, "min_score", "a score in [0, 1]", config.min_score)
    if config.max_views < 1:
        fail(where, "max_views", "an integer >= 1", config.max_views)
    if not 0 <= config.uncertainty_sigmas <= 10:
        fail(where, "uncertainty_sigmas", "a number of standard deviations in [0, 10]", config.uncertainty_sigmas)
    _check_sigmas(config, ("systematic_mm", "systematic_deg"), where)
    if config.absent_views < 1:
        fail(where, "absent_views", "an integer >= 1", config.absent_views)
    _check_fixture(config.fixture, where.at("fixture"))
    octo, at = config.octomap, where.at("octomap")
    if octo.subsample < 1:
        fail(at, "subsample", "an integer >= 1", octo.subsample)
    check_positive(octo, ("resolution_m", "max_depth_m", "update_rate_hz"), at)
    for name in ("known_filter_m", "self_filter_m", "shadow_depth_m"):
        if not (finite(getattr(octo, name)) and getattr(octo, name) >= 0):
            fail(at, name, "a distance >= 0", getattr(octo, name))
    motion, at = config.motion, where.at("motion")
    if motion.planner not in PLANNERS:
        fail(at, "planner", f"one of {', '.join(PLANNERS)}", motion.planner)
    check_positive(motion, ("time_limit_s", "resolution_rad", "range_rad", "speed_rad_s"), at)
    if not (finite(motion.margin_m) and motion.margin_m >= 0):
        fail(at, "margin_m", "a distance >= 0", motion.margin_m)
    if motion.shortcut_steps < 0:
        fail(at, "shortcut_steps", "an integer >= 0", motion.shortcut_steps)
    for index, q in enumerate(config.scan.waypoints):
        if len(q) != 7 or not all(finite(v) for v in q):
            fail(where.at("scan"), f"waypoints[{index}]", "7 joint angles in radians", q)


def _check_sigmas(section: object, names: tuple[str, ...], where: Where) -> None:
    for name in names:
        value = getattr(section, name)
        if not (finite(value) and value >= 0):
            fail(where, name, "a standard deviation >= 0", value)


def _check_fixture(fixture: FixtureConfig, where: Where) -> None:
    check_positive(fixture, ("radius_m", "voxel_m", "spacing_m", "margin_m"), where, "a distance > 0 in metres")
    _check_sigmas(fixture, ("sensor_pose_sigma_mm", "sensor_pose_sigma_deg"), where)
    if not (finite(fixture.depth_scale_sigma) and 0 <= fixture.depth_scale_sigma < 0.2):
        fail(where, "depth_scale_sigma", "a relative scale error in [0, 0.2)", fixture.depth_scale_sigma)
    registration, at = fixture.registration, where.at("registration")
    check_positive(registration, ("max_correction_m", "inlier_m"), at, "a distance > 0 in metres")
    if registration.inlier_m > registration.max_correction_m:
        fail(at, "inlier_m", f"a distance <= fixture.registration.max_correction_m ({registration.max_correction_m:g})",
             registration.inlier_m)
    if registration.iterations < 1:
        fail(at, "iterations", "an integer >= 1", registration.iterations)
    if not 0 <= registration.min_constraint < 1:
        fail(at, "min_constraint", "a value in [0, 1)", registration.min_constraint)
    if registration.min_inliers < 12:
        fail(at, "min_inliers", "an integer >= 12", registration.min_inliers)


def check_inspection_config(config: InspectionConfig, source: str = "") -> None:
    """Checks an inspection section outside a scenario (load_scenario checks a scenario's); raises
    InspectionConfigError."""
    check_inspection(config, Where(source, "inspection", InspectionConfigError))
