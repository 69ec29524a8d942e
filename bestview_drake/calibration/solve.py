"""Hand-eye calibration, AX = XB (thesis section 5.2, equations 5.1 to 5.3).

Each usable pose i gives the end-effector pose X_BE_i in the robot base B (forward kinematics,
the thesis's T_o-ee) and the tag pose X_CT_i in the colour camera C (detection, T_sens-QR). The
tag does not move, so for the unknown mounting X = X_EC (equation 5.1)

    X_BT = X_BE_i X_EC X_CT_i   for every i,

and for every pair (i, j), with A = X_BE_j^-1 X_BE_i and B = X_CT_j X_CT_i^-1 (equation 5.2),

    A X = X B.

`hand_eye_opencv` solves it from all pairs with `cv2.calibrateHandEye`: Tsai and Lenz (1989),
Park and Martin (1994), Horaud and Dornaika (1995), Andreff et al. (1999), Daniilidis (1999).
`refine` then does the thesis's "square minimization" over all poses at once: it minimises, over
X_EC and the tag pose X_BT, the reprojection error of the tag's four corners in every image,

    sum_i sum_k || pi(K, (X_BE_i X_EC)^-1 X_BT p_TQk) - c_ik ||^2,

the maximum-likelihood estimate for Gaussian corner noise (scipy's least_squares, started from the
closed-form method with the lowest reprojection error). Finally, the colour camera's mounting is
turned into the sensor's with the factory transform X_SC (equation 5.3):

    X_ES = X_EC X_SC^-1.

Units: metres, radians inside, degrees in the reported residuals; pixels for corners.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from bestview_drake.calibration.detection import CameraIntrinsics
from bestview_drake.calibration.target import tag_corners
from bestview_drake.errors import CalibrationError

_log = logging.getLogger(__name__)

#: cv2.calibrateHandEye's methods, by the name used in reports.
METHODS = ("tsai", "park", "horaud", "andreff", "daniilidis")
REFINED = "refined"


@dataclass(frozen=True)
class HandEyeSample:
    """One usable pose.

    Fields:
        name: the pose's (or image's) name.
        X_BE: pose of the end effector E (panda_link8) in the robot base B.
        X_CT: pose of the tag T in the colour camera C.
        corners_px: (4, 2) the tag's corners in the image, pixels (target.tag_corners order).
    """

    name: str
    X_BE: RigidTransform
    X_CT: RigidTransform
    corners_px: np.ndarray


@dataclass(frozen=True)
class Estimate:
    """One estimate of the mounting and how well it explains the data.

    Fields:
        X_EC: the colour camera C in the end effector E.
        X_ES: the sensor (depth) frame S in E, X_EC X_SC^-1 (equation 5.3).
        X_BT: the tag in the base, the mean of X_BE_i X_EC X_CT_i (refined: estimated jointly).
        rms_translation_m, rms_rotation_deg: spread of X_BE_i X_EC X_CT_i about X_BT (0 when the
            data are exact): the AX = XB consistency.
        rms_reprojection_px: RMS distance of the detected corners from their projections
            through X_BE_i, X_EC and X_BT.
    """

    X_EC: RigidTransform
    X_ES: RigidTransform
    X_BT: RigidTransform
    rms_translation_m: float
    rms_rotation_deg: float
    rms_reprojection_px: float


@dataclass(frozen=True)
class CalibrationResult:
    """The calibration.

    Fields:
        X_ES: the recovered sensor mounting (the refinement's), pose of S in E.
        X_SC: the factory transform used (equation 5.3).
        estimates: Estimate by method name: the METHODS and REFINED.
        used: names of the samples solved with.
        skipped: names of the images where the tag was not detected.
    """

    X_ES: RigidTransform
    X_SC: RigidTransform
    estimates: dict[str, Estimate]
    used: tuple[str, ...]
    skipped: tuple[str, ...] = field(default=())

    @property
    def refined(self) -> Estimate:
        return self.estimates[REFINED]


def rotation_diversity_deg(X_BE: list[RigidTransform]) -> tuple[float, float]:
    """(largest, second) rotation of the end-effector motions about two different axes, degrees.

    The rotation vectors (axis times angle) of the relative rotations R_BE_i^T R_BE_j of all pairs
    are stacked into a (P, 3) matrix; its singular values over sqrt(P) are the RMS rotation about
    the principal axes. AX = XB determines X only when the second one is not small (two motions
    with non-parallel rotation axes, Tsai and Lenz 1989).
    """
    R = np.array([X.rotation().matrix() for X in X_BE])
    vectors = [
        Rotation.from_matrix(R[i].T @ R[j]).as_rotvec() for i in range(len(R)) for j in range(i + 1, len(R))
    ]
    if not vectors:
        return 0.0, 0.0
    s = np.linalg.svd(np.array(vectors), compute_uv=False) / np.sqrt(len(vectors))
    s = np.pad(s, (0, 3))
    return float(np.degrees(s[0])), float(np.degrees(s[1]))


def check_samples(samples: list[HandEyeSample], min_poses: int = 3, min_rotation_deg: float = 5.0) -> None:
    """Raises CalibrationError, saying what to change, when the samples cannot determine X_EC."""
    if len(samples) < max(3, min_poses):
        raise CalibrationError(
            f"only {len(samples)} usable poses (tag detected) but the calibration needs at least "
            f"{max(3, min_poses)}: add poses (--poses), or make the tag visible in more images "
            "(closer, larger, better lit)"
        )
    first, second = rotation_diversity_deg([s.X_BE for s in samples])
    if second < min_rotation_deg:
        raise CalibrationError(
            f"the poses rotate the end effector too little: {first:.1f} deg RMS about one axis and "
            f"{second:.1f} deg about a second (need >= {min_rotation_deg:g} deg about two different "
            "axes). Tilt the camera about two different axes between poses (a wider --tilt-deg "
            "range or --roll-deg), not only translate it"
        )


def hand_eye_opencv(samples: list[HandEyeSample], method: str) -> RigidTransform:
    """X_EC by cv2.calibrateHandEye from all pairs of samples, with one of METHODS."""
    import cv2

    flags = {
        "tsai": cv2.CALIB_HAND_EYE_TSAI,
        "park": cv2.CALIB_HAND_EYE_PARK,
        "horaud": cv2.CALIB_HAND_EYE_HORAUD,
        "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
        "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
    }
    R_BE = [s.X_BE.rotation().matrix() for s in samples]
    p_BE = [s.X_BE.translation().reshape(3, 1) for s in samples]
    R_CT = [s.X_CT.rotation().matrix() for s in samples]
    p_CT = [s.X_CT.translation().reshape(3, 1) for s in samples]
    R_EC, p_EC = cv2.calibrateHandEye(R_BE, p_BE, R_CT, p_CT, method=flags[method])
    return RigidTransform(RotationMatrix(_orthonormal(R_EC)), np.asarray(p_EC, dtype=float).ravel())


def tag_in_base(samples: list[HandEyeSample], X_EC: RigidTransform) -> RigidTransform:
    """The mean of X_BT_i = X_BE_i X_EC X_CT_i: chordal rotation mean, arithmetic translation mean."""
    X_BT = [s.X_BE @ X_EC @ s.X_CT for s in samples]
    R = Rotation.from_matrix(np.array([X.rotation().matrix() for X in X_BT])).mean().as_matrix()
    p = np.mean([X.translation() for X in X_BT], axis=0)
    return RigidTransform(RotationMatrix(_orthonormal(R)), p)


def evaluate(
    samples: list[HandEyeSample], X_EC: RigidTransform, X_BT: RigidTransform, X_SC: RigidTransform,
    intrinsics: CameraIntrinsics, size_m: float,
) -> Estimate:
    """The Estimate of X_EC with the tag at X_BT: consistency and reprojection residuals."""
    dp, dr = [], []
    for s in samples:
        X = s.X_BE @ X_EC @ s.X_CT
        dp.append(np.linalg.norm(X.translation() - X_BT.translation()))
        dr.append((X_BT.rotation().inverse() @ X.rotation()).ToAngleAxis().angle())
    corners = np.array([s.corners_px for s in samples])
    r = _reprojection(corners, [s.X_BE for s in samples], X_EC, X_BT, intrinsics, size_m)
    return Estimate(
        X_EC, X_EC @ X_SC.inverse(), X_BT,
        rms_translation_m=float(np.sqrt(np.mean(np.square(dp)))),
        rms_rotation_deg=float(np.degrees(np.sqrt(np.mean(np.square(dr))))),
        rms_reprojection_px=float(np.sqrt(np.mean(np.sum(r.reshape(-1, 2) ** 2, axis=1)))),
    )


def refine(
    samples: list[HandEyeSample], X_EC0: RigidTransform, X_BT0: RigidTransform,
    intrinsics: CameraIntrinsics, size_m: float,
) -> tuple[RigidTransform, RigidTransform]:
    """(X_EC, X_BT) minimising the corners' reprojection error over all samples (least squares).

    The corners are undistorted once; the residuals are in the undistorted image, pixels.
    """
    import cv2

    K = intrinsics.K
    corners = np.array([s.corners_px for s in samples], dtype=float)  # (N, 4, 2)
    undistorted = cv2.undistortPoints(corners.reshape(-1, 1, 2), K, intrinsics.distortion, P=K).reshape(corners.shape)
    pinhole = CameraIntrinsics.pinhole(intrinsics.width, intrinsics.height, K)
    X_BE = [s.X_BE for s in samples]
    R_EC0, R_BT0 = X_EC0.rotation().matrix(), X_BT0.rotation().matrix()

    def unpack(x):
        X_EC = RigidTransform(RotationMatrix(R_EC0 @ Rotation.from_rotvec(x[0:3]).as_matrix()),
                              X_EC0.translation() + x[3:6])
        X_BT = RigidTransform(RotationMatrix(R_BT0 @ Rotation.from_rotvec(x[6:9]).as_matrix()),
                              X_BT0.translation() + x[9:12])
        return X_EC, X_BT

    def residuals(x):
        return _reprojection(undistorted, X_BE, *unpack(x), pinhole, size_m)

    # x_scale: 1 pixel of motion is roughly 1 mrad of rotation or 0.3 mm of translation at 0.35 m.
    scale = np.r_[np.full(3, 1e-3), np.full(3, 3e-4), np.full(3, 1e-3), np.full(3, 3e-4)]
    solution = least_squares(residuals, np.zeros(12), method="lm", x_scale=scale, xtol=1e-12, ftol=1e-12)
    if not solution.success:
        _log.warning("refinement did not converge: %s", solution.message)
    return unpack(solution.x)


def calibrate(
    samples: list[HandEyeSample],
    intrinsics: CameraIntrinsics,
    size_m: float,
    X_SC: RigidTransform = RigidTransform(),
    *,
    min_poses: int = 3,
    min_rotation_deg: float = 5.0,
    skipped: tuple[str, ...] = (),
) -> CalibrationResult:
    """All of METHODS, then the refinement, then equation 5.3.

    Args:
        samples: the usable poses (tag detected).
        intrinsics: the colour camera's; size_m: the tag's side, metres.
        X_SC: the colour camera C in the sensor frame S (factory transform, eq. 5.3).
        min_poses, min_rotation_deg: see check_samples.
        skipped: names of images without the tag, recorded in the result.

    Raises:
        CalibrationError: too few samples or too little rotation between them.
    """
    check_samples(samples, min_poses, min_rotation_deg)
    estimates: dict[str, Estimate] = {}
    for method in METHODS:
        X_EC = hand_eye_opencv(samples, method)
        estimates[method] = evaluate(samples, X_EC, tag_in_base(samples, X_EC), X_SC, intrinsics, size_m)
    start = min(estimates.values(), key=lambda e: e.rms_reprojection_px)
    X_EC, X_BT = refine(samples, start.X_EC, start.X_BT, intrinsics, size_m)
    estimates[REFINED] = evaluate(samples, X_EC, X_BT, X_SC, intrinsics, size_m)
    refined = estimates[REFINED]
    _log.info(
        "hand-eye calibration from %d poses: reprojection RMS %.3f px, consistency %.2f mm / %.3f deg",
        len(samples), refined.rms_reprojection_px, 1000 * refined.rms_translation_m, refined.rms_rotation_deg,
    )
    return CalibrationResult(refined.X_ES, X_SC, estimates, tuple(s.name for s in samples), tuple(skipped))


def _reprojection(corners_px, X_BE, X_EC, X_BT, intrinsics, size_m) -> np.ndarray:
    """The flat residual vector (predicted - detected) of all corners, pixels; corners (N, 4, 2)."""
    from bestview_drake.calibration.detection import project

    p_TQ = np.c_[tag_corners(size_m), np.ones(4)].T  # (4, 4) homogeneous columns
    X_CE = X_EC.inverse().GetAsMatrix4()
    out = []
    for X, c in zip(X_BE, corners_px):
        X_CT = X_CE @ X.inverse().GetAsMatrix4() @ X_BT.GetAsMatrix4()
        p_CQ = (X_CT @ p_TQ)[:3].T
        if not np.any(intrinsics.distortion):
            uv = (intrinsics.K @ p_CQ.T).T
            uv = uv[:, :2] / uv[:, 2:3]
        else:
            uv = project(p_CQ, intrinsics)
        out.append(uv - c)
    return np.concatenate(out).ravel()


def _orthonormal(R: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(np.asarray(R, dtype=float))
    return u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
