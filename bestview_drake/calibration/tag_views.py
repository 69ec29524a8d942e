"""Robot poses for the calibration: camera views of the tag, with rotation diversity.

Candidate view k first looks at the tag centre from the distance d_k, at the tilt alpha_k from the
tag normal z_T and the azimuth beta_k about it:

    p_WC = p_WT + d_k R_WT (sin a cos b, sin a sin b, cos a),   z_C = (p_WT - p_WC) / d_k,

then turns about its optical axis by the roll gamma_k, and about its centre so that the tag centre
moves off the image centre, to a pixel drawn in the middle `aim_fraction` of the image.

The azimuths follow the golden angle (beta_k = k * 137.5 deg + a random offset), the tilts are
stratified in cos(alpha) over [tilt_min, tilt_max] in a shuffled order, the distances are uniform
in [d_min, d_max] and the rolls in [-roll, roll]: the end-effector rotations between views are
spread about many axes, which AX = XB needs (Tsai and Lenz 1989: the error falls with the angle
between the motions' rotation axes). The varied distances and off-centre aims matter too: if every
view looked at the tag centre from one distance, a rotation of the mounting about the point at
that distance on the optical axis would leave every image nearly unchanged, and the mounting's
rotation would be poorly determined. The random numbers come from the seed alone.

`plan_poses` keeps the candidates, in order, whose camera pose the robot can reach
(`ReachabilityChecker`, with the colour camera at X_ES X_SC on the flange) and from which the
tag is visible (`tag_visible`), until it has N.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from bestview_drake.calibration.detection import CameraIntrinsics, project
from bestview_drake.calibration.target import tag_corners
from bestview_drake.scenario.calibration import PosesConfig

_log = logging.getLogger(__name__)

GOLDEN_ANGLE = np.pi * (3.0 - np.sqrt(5.0))
#: The largest angle between the viewing ray and the tag normal at which the tag counts as visible.
MAX_VIEW_ANGLE_DEG = 70.0


@dataclass(frozen=True)
class PlannedPose:
    """One calibration pose.

    Fields:
        name: e.g. "pose_003" (the image is named after it).
        X_WC: the planned colour camera pose in the world.
        q: the Panda's 7 joint angles (radians) that put the camera there (on the planning model).
    """

    name: str
    X_WC: RigidTransform
    q: np.ndarray


def look_at_tag(X_WT: RigidTransform, distance_m: float, tilt: float, azimuth: float, roll: float) -> RigidTransform:
    """X_WC of a camera at distance_m (m) from the tag centre, looking at it; angles in radians.

    At roll 0 the camera's x axis is the tangent of increasing azimuth.
    """
    sa, ca, sb, cb = np.sin(tilt), np.cos(tilt), np.sin(azimuth), np.cos(azimuth)
    direction_T = np.array([sa * cb, sa * sb, ca])
    z_T = -direction_T
    x_T = np.array([-sb, cb, 0.0])
    y_T = np.cross(z_T, x_T)
    R_TC = RotationMatrix(np.column_stack([x_T, y_T, z_T])) @ RotationMatrix.MakeZRotation(roll)
    return X_WT @ RigidTransform(R_TC, distance_m * direction_T)


def aim_at_pixel(X_WC: RigidTransform, uv: np.ndarray, K: np.ndarray) -> RigidTransform:
    """X_WC turned about the camera centre so that what was on its optical axis is seen at pixel uv.

    Args:
        X_WC: a camera pose; uv: (2,) the pixel; K: (3, 3) intrinsics (no distortion).
    """
    ray = np.linalg.solve(K, np.array([uv[0], uv[1], 1.0]))
    ray /= np.linalg.norm(ray)
    # The new camera C' must see the old optical axis z_C along ray: R_C'C z = ray, i.e. R_CC' ray = z.
    axis = np.cross(ray, [0.0, 0.0, 1.0])
    angle = np.arctan2(np.linalg.norm(axis), ray[2])
    if np.linalg.norm(axis) < 1e-12:
        return X_WC
    R_CCnew = RotationMatrix(Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix())
    return RigidTransform(X_WC.rotation() @ R_CCnew, X_WC.translation())


def candidate_views(
    X_WT: RigidTransform, config: PosesConfig, intrinsics: CameraIntrinsics, seed: int
) -> list[RigidTransform]:
    """config.max_candidates camera poses X_WC around the tag (see the module docstring)."""
    rng = np.random.default_rng([seed, 0x7A6])
    n = config.max_candidates
    cos_lo, cos_hi = np.cos(np.radians(config.tilt_deg[1])), np.cos(np.radians(config.tilt_deg[0]))
    strata = (rng.permutation(n) + rng.uniform(0.0, 1.0, n)) / n
    tilts = np.arccos(cos_lo + strata * (cos_hi - cos_lo))
    offset = rng.uniform(0.0, 2 * np.pi)
    rolls = np.radians(rng.uniform(-config.roll_deg, config.roll_deg, n))
    distances = rng.uniform(config.distance_m[0], config.distance_m[1], n)
    size = np.array([intrinsics.width - 1, intrinsics.height - 1], dtype=float)
    aims = size / 2 + size * config.aim_fraction * rng.uniform(-0.5, 0.5, (n, 2))
    views = []
    for k in range(n):
        X_WC = look_at_tag(X_WT, distances[k], tilts[k], offset + k * GOLDEN_ANGLE, rolls[k])
        views.append(aim_at_pixel(X_WC, aims[k], intrinsics.K))
    return views


def tag_visible(
    X_WC: RigidTransform, X_WT: RigidTransform, size_m: float, intrinsics: CameraIntrinsics, margin_px: float
) -> bool:
    """Whether the tag's corners project inside the image (margin_px from its edges), in front of
    the camera, and the tag faces the camera (viewing angle <= MAX_VIEW_ANGLE_DEG).

    Occlusion is not checked here: an occluded tag is not detected and its image is skipped.
    """
    X_CT = X_WC.inverse() @ X_WT
    p_CQ = (X_CT.GetAsMatrix4() @ np.c_[tag_corners(size_m), np.ones(4)].T)[:3].T
    if np.any(p_CQ[:, 2] <= 0.05):
        return False
    p_CT = X_CT.translation()
    z_T_in_C = X_CT.rotation().col(2)
    cos_view = float(np.dot(z_T_in_C, -p_CT) / np.linalg.norm(p_CT))
    if cos_view < np.cos(np.radians(MAX_VIEW_ANGLE_DEG)):
        return False
    uv = project(p_CQ, intrinsics)
    inside_x = (uv[:, 0] >= margin_px) & (uv[:, 0] <= intrinsics.width - 1 - margin_px)
    inside_y = (uv[:, 1] >= margin_px) & (uv[:, 1] <= intrinsics.height - 1 - margin_px)
    return bool(np.all(inside_x & inside_y))


def plan_poses(
    checker,
    X_WT: RigidTransform,
    size_m: float,
    intrinsics: CameraIntrinsics,
    X_SC: RigidTransform,
    config: PosesConfig,
    seed: int,
) -> list[PlannedPose]:
    """The first config.num_poses candidate views that are reachable and see the tag.

    Args:
        checker: a ReachabilityChecker on the planning model (the analytic mounting, the board
            in the scene); it places the sensor (depth) frame S, so the target is X_WS = X_WC X_SC^-1.
        X_WT: the tag's pose in the world; size_m: its side, metres.
        intrinsics: the colour camera's, for the visibility check.
        X_SC: the colour camera C in the sensor frame S (equation 5.3).
        config: how many poses, and how the candidates are spread.
        seed: the candidates' random numbers.

    Returns:
        Up to num_poses poses; fewer (with a warning) when the candidates run out.
    """
    poses: list[PlannedPose] = []
    rejected = {"not visible": 0, "unreachable": 0}
    for X_WC in candidate_views(X_WT, config, intrinsics, seed):
        if len(poses) == config.num_poses:
            break
        if not tag_visible(X_WC, X_WT, size_m, intrinsics, config.margin_px):
            rejected["not visible"] += 1
            continue
        reach = checker.check(X_WC @ X_SC.inverse())
        if not reach.reachable:
            rejected["unreachable"] += 1
            continue
        poses.append(PlannedPose(f"pose_{len(poses):03d}", X_WC, reach.q))
    _log.info(
        "calibration poses: %d found (%d candidates not visible, %d unreachable)",
        len(poses), rejected["not visible"], rejected["unreachable"],
    )
    if len(poses) < config.num_poses:
        _log.warning(
            "only %d of %d calibration poses are reachable and see the tag; raise "
            "poses.max_candidates, or move the tag (target.X_WT) closer to the robot",
            len(poses), config.num_poses,
        )
    return poses
