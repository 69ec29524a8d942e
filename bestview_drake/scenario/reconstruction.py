"""Settings of the scene reconstruction (scenario key `reconstruction`), typed for `yaml_load_typed`.

Lengths are metres, angles degrees unless the name says rad. This module must not use
`from __future__ import annotations`: `yaml_load_typed` reads the annotations as types.
"""

from dataclasses import dataclass, field

from pydrake.common.schema import Transform

from bestview_drake.errors import ReconstructionError
from bestview_drake.scenario.checks import Where, check_pose, check_positive, fail, finite


@dataclass
class PathConfig:
    """The automatic mode's spherical path around a rough object position (thesis section 5.3).

    The scans are `scans` views evenly spaced in azimuth over `theta_deg` on the circle of polar
    angle `phi_deg` of a sphere of radius `radius` around `center`, the sensor looking at the centre.
    A view the robot cannot reach is replaced by the reachable view nearest to it on the sphere
    within its share of the circle, at its polar angle or higher up (searched every
    `search_step_deg` in both angles), or left out.

    Fields:
        center: the rough object position [x, y, z] in the world, metres; empty = the centre of
            the part's bounding box at its nominal pose.
        radius: metres.
        phi_deg: polar angle from the world z axis, degrees.
        theta_deg: [first, last] azimuth from the world x axis, degrees.
        scans: how many scans.
        search_step_deg: the angle step of the search for a reachable replacement, degrees.
    """

    center: list[float] = field(default_factory=list)
    radius: float = 0.45
    phi_deg: float = 45.0
    theta_deg: list[float] = field(default_factory=lambda: [-150.0, 150.0])
    scans: int = 5
    search_step_deg: float = 5.0


@dataclass
class IcpConfig:
    """Optional ICP refinement between scans, for residual misalignment (poses, calibration).

    Each scan in turn is aligned (point-to-plane ICP, Chen and Medioni 1992) to the scans before it;
    the correction is kept only when ICP's fitness (the fraction of the scan's points with a
    partner within `max_distance_m`) reaches `min_fitness`. It refines what is left after good
    poses (tenths of a millimetre); it cannot undo a wrong calibration, which moves every scan by
    the same offset in E (bench/reconstruction/results.md).

    Fields:
        enabled: run it.
        max_distance_m: the correspondence distance.
        iterations: ICP iterations per scan.
        min_fitness: the fitness below which a correction is refused.
    """

    enabled: bool = False
    max_distance_m: float = 0.003
    iterations: int = 30
    min_fitness: float = 0.5


@dataclass
class ReconstructionConfig:
    """Scene reconstruction from scans (thesis section 5.3).

    How the station meshes a cloud scene is not set here: the station sees only the cloud file,
    so `station/cloud_meshes.py` derives its parameters from the cloud's point spacing.

    Fields:
        voxel_size_m: side of the voxels the merged cloud is averaged in (figure 5.6: 1 to 3 mm).
        max_depth_m: points farther than this from the sensor are dropped from each scan.
        outlier_neighbors, outlier_std_ratio: statistical outlier removal: a point goes when its
            mean distance to its `outlier_neighbors` nearest neighbours exceeds the mean of
            those distances by `outlier_std_ratio` standard deviations.
        normal_neighbors: neighbours of the PCA normal estimate.
        crop_part: remove the points near the part's nominal surface (the reconstructed scene is
            the assembly without the part, which the station adds at X_WP).
        part_margin_m: how near: at least the part's expected pose error plus the noise.
        sensor_poses: manual mode: the sensor poses X_WS to scan from, in order.
        path: automatic mode: the spherical path.
        twin_joint_error_rad: the digital twin's execution error: each joint lands this far
            (standard deviation) from its command; the robot reports the executed joints.
        icp: optional refinement between scans.
        seed: seeds the twin's execution error.
    """

    voxel_size_m: float = 0.002
    max_depth_m: float = 1.0
    outlier_neighbors: int = 20
    outlier_std_ratio: float = 2.0
    normal_neighbors: int = 20
    crop_part: bool = True
    part_margin_m: float = 0.008
    sensor_poses: list[Transform] = field(default_factory=list)
    path: PathConfig = field(default_factory=PathConfig)
    twin_joint_error_rad: float = 1e-4
    icp: IcpConfig = field(default_factory=IcpConfig)
    seed: int = 0


def check_reconstruction(config: ReconstructionConfig, where: Where) -> None:
    """Checks the values types cannot express."""
    check_positive(config, ("voxel_size_m", "max_depth_m", "part_margin_m", "outlier_std_ratio"), where)
    if not 0.0002 <= config.voxel_size_m <= 0.05:
        fail(where, "voxel_size_m", "a voxel between 0.0002 and 0.05 m (figure 5.6 used 0.001 to 0.003)",
             config.voxel_size_m)
    for name in ("outlier_neighbors", "normal_neighbors"):
        if getattr(config, name) < 3:
            fail(where, name, "at least 3 neighbours", getattr(config, name))
    for index, transform in enumerate(config.sensor_poses):
        check_pose(transform, where, f"sensor_poses[{index}]")
    if not (finite(config.twin_joint_error_rad) and config.twin_joint_error_rad >= 0):
        fail(where, "twin_joint_error_rad", "a standard deviation >= 0 rad", config.twin_joint_error_rad)
    path, at = config.path, where.at("path")
    if path.center and (len(path.center) != 3 or not all(finite(x) for x in path.center)):
        fail(at, "center", "[x, y, z] in metres or []", path.center)
    check_positive(path, ("radius", "search_step_deg"), at)
    if not 0 <= path.phi_deg <= 180:
        fail(at, "phi_deg", "a polar angle in [0, 180] degrees", path.phi_deg)
    if len(path.theta_deg) != 2 or not path.theta_deg[0] <= path.theta_deg[1]:
        fail(at, "theta_deg", "[first, last] azimuths in degrees, first <= last", path.theta_deg)
    if path.scans < 1:
        fail(at, "scans", "at least 1 scan", path.scans)
    icp, at = config.icp, where.at("icp")
    check_positive(icp, ("max_distance_m",), at)
    if icp.iterations < 1:
        fail(at, "iterations", "at least 1", icp.iterations)
    if not 0 <= icp.min_fitness <= 1:
        fail(at, "min_fitness", "a fraction in [0, 1]", icp.min_fitness)


def check_reconstruction_config(config: ReconstructionConfig, where: str = "reconstruction") -> None:
    """Checks reconstruction settings outside a scenario (recorded scans; load_scenario checks a
    scenario's); `where` is "FILE: reconstruction" or "reconstruction". Raises ReconstructionError."""
    check_reconstruction(config, Where(key=where, error=ReconstructionError))
