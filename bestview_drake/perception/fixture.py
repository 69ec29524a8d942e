"""Measuring against the fixture: the scan registered on the assembly's known surfaces.

A scan is put into the world with the pose the robot reports, X_RS (R: the world as the robot
believes it, from its kinematic model and the hand-eye calibration). The calibration's and the
arm's errors move the whole scan, part and fixture alike, by a few millimetres. The fixture (the
scene's CAD without the part) is where the CAD says it is, so registering the scan on it gives
the correction X_WR, the reported world in the true one, and with it the corrected sensor pose
X_WS = X_WR X_RS: a part measured in the corrected cloud is measured relative to the assembly it
is mounted in, as a metrologist would, and those errors cancel.

    fixture_model   points sampled on the scene's CAD (p_WF, n_WF), less those within a margin of
                    the part's nominal surface (the part's region cut out)
    scene_fixture   the fixture model of a scenario (its scene's CAD sampled near the part; the
                    inspection's and the planner's `offline.view_pipeline.Detectability`)
    register_fixture  point-to-plane ICP (Chen and Medioni 1992) of the scan, the part's region
                    cut out likewise, onto the model's faces that face the sensor, from X_RS:
                    Gauss-Newton with Tukey biweights (iteratively reweighted least squares),
                    correspondence distances shrinking from `max_correction_m` to the inlier
                    distance; optionally a 7th parameter, the depth's scale error (a scaling
                    about the sensor's position: z_measured = (1 + scale) z moves each point
                    along its ray from the sensor, which a rigid correction cannot undo; its
                    residual column is n . (p - p_V)); its information matrix says whether the
                    fixture constrains the correction (`FixtureFit.constrained`)
    information_matrix, fit_covariance   the point-to-plane fit's 6x6 information and covariance
                    (shared with the part's fit, `perception.measure`)

The information of a point-to-plane fit: a small motion xi = (omega, v) about a point c (rotation
omega in rad, translation v in m; p -> p + omega x (p - c) + v) changes the residual of a point p
with normal n by J xi, J = [(p - c) x n, n] (Gelfand et al., 3DIM 2003). H = sum w J J^T (the
weights w of the final IRLS step); the fit's covariance is sigma^2 H^-1 with sigma^2 the weighted
residual variance (sum w r^2 / (sum w - 6)). Whether the fixture constrains the correction is
judged on H normalized to be free of the point count and of units: the mean of w J' J'^T with
J' = [(p - c) x n / L, n], L a lever (the part's radius): its smallest eigenvalue is about 0 where
some motion leaves every residual unchanged (one plane seen: 3 free motions; two planes: sliding
along their edge), and up to 1/3 for three orthogonal planes seen alike.

Shapes: points and normals (N, 3), metres, unit normals; poses (4, 4); twists (6,) as (omega, v).
"""

import dataclasses
import logging
import math
from dataclasses import dataclass, field

import numpy as np

from bestview_drake.geometry.poses import apply, rotation_error_deg
from bestview_drake.scenario.inspection import RegistrationSettings

_log = logging.getLogger(__name__)

#: Fewer inliers than this never constrain a correction (6 unknowns, and a margin).
MIN_FIT_POINTS = 12


@dataclass(frozen=True)
class FixtureModel:
    """The fixture's surface: the scene's CAD sampled, the part's region cut out.

    Fields:
        p_WF, n_WF: (M, 3) points in the world frame (metres) and their unit outward normals.
        part_tree: KD-tree of the part's nominal surface points (world), that cut the region out.
        margin_m: points within this distance of the part's nominal surface are cut out.
    """

    p_WF: np.ndarray
    n_WF: np.ndarray
    part_tree: "cKDTree" = field(repr=False, compare=False)  # noqa: F821 (scipy, imported where used)
    margin_m: float

    def outside_part(self, p_WQ: np.ndarray) -> np.ndarray:
        """Mask (N,) of the points p_WQ (N, 3) farther than margin_m from the part's nominal surface."""
        if len(p_WQ) == 0:
            return np.zeros(0, dtype=bool)
        gap, _ = self.part_tree.query(p_WQ, distance_upper_bound=self.margin_m)
        return ~np.isfinite(gap)


def fixture_model(p_WF: np.ndarray, n_WF: np.ndarray, p_WP: np.ndarray, margin_m: float) -> FixtureModel:
    """The fixture model of the scene's CAD samples less the part's region.

    Args:
        p_WF, n_WF: (M, 3) points sampled on the scene's CAD in the world frame, unit normals.
        p_WP: (K, 3) points on the part's surface at its nominal pose (world), dense enough that
            every point of the surface is within a sampling step of one.
        margin_m: the cut-out's distance from the part's surface, metres (more than the part's
            largest expected displacement plus the sensor pose's error).
    """
    from scipy.spatial import cKDTree  # here: the inspection's config imports this module

    part_tree = cKDTree(np.asarray(p_WP, dtype=float))
    model = FixtureModel(np.asarray(p_WF, dtype=float), np.asarray(n_WF, dtype=float), part_tree, float(margin_m))
    keep = model.outside_part(model.p_WF)
    return FixtureModel(model.p_WF[keep], model.n_WF[keep], part_tree, float(margin_m))


def scene_fixture(scenario, model, X_WP_nominal: np.ndarray, config) -> FixtureModel:
    """The fixture model of a scenario: its scene's CAD sampled at config.spacing_m (within
    config.radius_m + registration.max_correction_m of the part's nominal centre), the part's
    region cut out.

    Args:
        scenario: the cell as designed (`config.Scenario`: its scene's CAD and pose, the matcher's seed).
        model: the part's surface model (`perception.model.SurfaceModel`).
        X_WP_nominal: (4, 4) the part's nominal pose.
        config: the fixture referencing (`InspectionConfig.fixture`).
    """
    from pathlib import Path

    from bestview_drake.io.meshes import load_mesh
    from bestview_drake.perception.sampling import cached_samples

    source = Path(scenario.source) if scenario.source else None
    scene_file = Path(scenario.scene.file)
    p_AF, n_AF = cached_samples(
        scene_file, scenario.scene.units,
        lambda: load_mesh(scene_file, units=scenario.scene.units, field="scene.file", source=source),
        config.spacing_m, scenario.matching.seed)
    X_WA = scenario.scene.X_WA.GetDeterministicValue().GetAsMatrix4()
    p_WF, n_WF = apply(X_WA, p_AF), n_AF @ X_WA[:3, :3].T
    p_Wc = apply(X_WP_nominal, model.p_PO[None])[0]
    keep = np.linalg.norm(p_WF - p_Wc, axis=1) < config.radius_m + config.registration.max_correction_m
    fixture = fixture_model(p_WF[keep], n_WF[keep], apply(X_WP_nominal, model.p_PD), config.margin_m)
    _log.info("fixture: %d points of the scene's CAD within %.0f mm of the part (%d cut out with the part's region)",
              len(fixture.p_WF), 1000 * config.radius_m, int(keep.sum()) - len(fixture.p_WF))
    return fixture


@dataclass(frozen=True)
class FixtureFit:
    """The registration of a scan on the fixture.

    Fields:
        X_WR: (4, 4) the correction: the reported world frame R in the true one W (points of the
            scan p_RQ go to p_WQ = X_WR p_RQ, the sensor to X_WS = X_WR X_RS). With the depth
            scale estimated it is a similarity [k R, t] (k: the scale about the sensor,
            `pose_in_reported` maps a pose back); else rigid.
        p_Wc: (3,) the point the twists are taken about (the part's nominal centre).
        information: (6, 6) H = sum w J J^T of the final step, J = [(p - c) x n, n] (1/m^2 in
            the rotation block, dimensionless in the translation block); with the depth scale,
            the scale marginalized out (the Schur complement).
        covariance: (6, 6) sigma^2 H^-1 of the twist (omega rad, v m) about p_Wc (inf where
            the fit has too few inliers or H is singular); with the depth scale, its marginal.
        constraint: the smallest eigenvalue of the normalized information (module docstring).
        inliers: points with a non-zero weight in the final step.
        rms_m: the weighted rms of the final residuals, metres.
        constrained: constraint >= min_constraint and inliers >= min_inliers.
        reason: why not constrained ("" when it is).
        depth_scale: the sensor's depth scale error the fit found (measured = (1 + scale) true;
            0 when not estimated).
        scale_estimated: whether the fit estimated the depth scale.
    """

    X_WR: np.ndarray
    p_Wc: np.ndarray
    information: np.ndarray
    covariance: np.ndarray
    constraint: float
    inliers: int
    rms_m: float
    constrained: bool
    reason: str = ""
    depth_scale: float = 0.0
    scale_estimated: bool = False

    def correction(self) -> tuple[float, float]:
        """(mm, deg) the size of the correction at p_Wc: how far it moves that point, its angle."""
        moved = self.X_WR[:3, :3] @ self.p_Wc + self.X_WR[:3, 3] - self.p_Wc
        return float(1000 * np.linalg.norm(moved)), rotation_error_deg(np.eye(3), self.rigid()[:3, :3])

    def rigid(self) -> np.ndarray:
        """(4, 4) the correction's rigid part (the scale taken out of the rotation): the sensor
        pose's correction, X_WS = rigid() X_RS (to a translation of the scale times a few mm)."""
        X = self.X_WR.copy()
        X[:3, :3] /= np.cbrt(np.linalg.det(X[:3, :3]))
        return X


def register_fixture(p_RQ: np.ndarray, p_RV: np.ndarray, model: FixtureModel, p_Wc: np.ndarray,
                     settings: RegistrationSettings | None = None, lever_m: float = 0.05) -> FixtureFit:
    """Registers a scan on the fixture: the correction X_WR (see the module docstring).

    Args:
        p_RQ: (N, 3) the scan in the reported world frame R, metres (the part's region and the
            far cell may be left in: they are cut here, `model.outside_part`, and down-weighted).
        p_RV: (3,) the sensor's reported position (the model's faces turned away from it are
            left out of the correspondences).
        model: the fixture (`fixture_model`).
        p_Wc: (3,) the point the twists are taken about (the part's nominal centre).
        settings: the stages, weights and thresholds (default RegistrationSettings()).
        lever_m: L of the normalized information (module docstring; the part's radius), metres.

    Returns:
        The fit; identity X_WR and not constrained when too few points correspond. With the
        depth scale, a fit that the scale leaves unconstrained (the fixture seen with too little
        depth to tell a scaling from a translation) is done again without it.
    """
    settings = settings or RegistrationSettings()
    fit = _register(p_RQ, p_RV, model, p_Wc, settings, lever_m)
    if settings.depth_scale and not fit.constrained and fit.inliers >= settings.min_inliers:
        rigid = _register(p_RQ, p_RV, model, p_Wc, dataclasses.replace(settings, depth_scale=False), lever_m)
        if rigid.constrained:
            _log.info("fixture: the depth scale left the correction free (constraint %.4f); registered without it "
                      "(constraint %.4f)", fit.constraint, rigid.constraint)
            return rigid
    return fit


def _register(p_RQ, p_RV, model: FixtureModel, p_Wc, settings: RegistrationSettings, lever_m: float) -> FixtureFit:
    """`register_fixture`'s one fit with the given settings."""
    p_Wc = np.asarray(p_Wc, dtype=float).reshape(3)
    p_RV = np.asarray(p_RV, dtype=float).reshape(3)
    p_RQ = np.asarray(p_RQ, dtype=float)
    p = p_RQ[model.outside_part(p_RQ)] if len(p_RQ) else p_RQ
    facing = np.einsum("ij,ij->i", model.n_WF, p_RV - model.p_WF) > 0
    p_F, n_F = model.p_WF[facing], model.n_WF[facing]
    if len(p) < MIN_FIT_POINTS or len(p_F) < MIN_FIT_POINTS:
        return _unconstrained(p_Wc, f"{len(p)} scan points and {len(p_F)} fixture points facing the sensor")
    from scipy.spatial import cKDTree

    tree = cKDTree(p_F)
    M = np.eye(4)  # the correction so far: a similarity (s R, t) with the depth scale, else rigid

    def residuals(distance):
        q = p @ M[:3, :3].T + M[:3, 3]
        gap, nearest = tree.query(q, distance_upper_bound=distance)
        found = np.isfinite(gap)
        q, n = q[found], n_F[nearest[found]]
        r = np.einsum("ij,ij->i", q - p_F[nearest[found]], n)
        J = jacobian(q, n, p_Wc)
        if settings.depth_scale:
            J = np.hstack([J, np.einsum("ij,ij->i", q - (M[:3, :3] @ p_RV + M[:3, 3]), n)[:, None]])
        return q, n, r, J, tukey_weights(r, distance)

    stages = (np.geomspace(settings.max_correction_m, settings.inlier_m, 3)
              if settings.max_correction_m > settings.inlier_m else [settings.inlier_m])
    for distance in stages:
        for _ in range(settings.iterations):
            q, n, r, J, w = residuals(distance)
            if len(q) < MIN_FIT_POINTS:
                return _unconstrained(p_Wc, f"{len(q)} scan points within {1000 * distance:.1f} mm of the fixture", M)
            xi = _gauss_newton_step(J, r, w)
            if xi is None:
                break
            step = _twist_pose(xi[:6], p_Wc)
            if settings.depth_scale:
                step = step @ _scaling(M[:3, :3] @ p_RV + M[:3, 3], 1.0 + xi[6])
            M = step @ M
            if np.linalg.norm(xi[:3]) < 1e-6 and np.linalg.norm(xi[3:6]) < 1e-6 and np.all(np.abs(xi[6:]) < 1e-6):
                break
    q, n, r, J, w = residuals(settings.inlier_m)  # the final residuals, at the final correction
    inliers = int(np.count_nonzero(w > 0))
    H_all = (J * w[:, None]).T @ J
    H = _marginal_information(H_all)
    covariance = fit_covariance(H_all, r, w)[:6, :6]
    constraint = normalized_constraint(q, n, p_Wc, w, lever_m, J[:, 6:])
    rms = float(math.sqrt(np.sum(w * r**2) / np.sum(w))) if inliers else math.nan
    k = float(np.cbrt(np.linalg.det(M[:3, :3])))
    reasons = []
    if inliers < settings.min_inliers:
        reasons.append(f"{inliers} fixture inliers < {settings.min_inliers}")
    if constraint < settings.min_constraint:
        reasons.append(f"the fixture's surfaces seen leave the correction free (constraint {constraint:.4f} "
                       f"< {settings.min_constraint:g})")
    return FixtureFit(M, p_Wc, H, covariance, constraint, inliers, rms, not reasons, "; ".join(reasons), 1.0 / k - 1.0,
                      settings.depth_scale)


def pose_in_reported(X_WR: np.ndarray, X_WP: np.ndarray) -> np.ndarray:
    """(4, 4) the rigid pose in the reported frame R of a pose X_WP (4, 4) found in the corrected
    cloud, under a correction X_WR (4, 4; a similarity s R, t with the depth scale): the origin
    mapped back exactly, the rotation by R^T."""
    X = np.eye(4)
    k = float(np.cbrt(np.linalg.det(X_WR[:3, :3])))
    X[:3, :3] = (X_WR[:3, :3] / k).T @ X_WP[:3, :3]
    X[:3, 3] = np.linalg.solve(X_WR[:3, :3], X_WP[:3, 3] - X_WR[:3, 3])
    return X


def tukey_weights(r: np.ndarray, width: float) -> np.ndarray:
    """(N,) Tukey's biweights (1 - (r / width)^2)^2 of the residuals r (N,), 0 beyond width."""
    u = np.asarray(r, dtype=float) / float(width)
    return np.where(np.abs(u) < 1.0, (1.0 - u**2) ** 2, 0.0)


def jacobian(p: np.ndarray, n: np.ndarray, p_c: np.ndarray) -> np.ndarray:
    """(N, 6) the point-to-plane residuals' derivatives [(p - c) x n, n] by the twist (omega, v) about p_c."""
    return np.hstack([np.cross(p - np.asarray(p_c, dtype=float).reshape(3), n), n])


def information_matrix(p: np.ndarray, n: np.ndarray, p_c: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """(6, 6) H = sum w J J^T of points p (N, 3) with unit normals n (N, 3) about p_c (3,); w (N,) default 1."""
    J = jacobian(p, n, p_c)
    w = np.ones(len(J)) if w is None else np.asarray(w, dtype=float)
    return (J * w[:, None]).T @ J


def normalized_constraint(p: np.ndarray, n: np.ndarray, p_c: np.ndarray, w: np.ndarray, lever_m: float,
                          extra: np.ndarray | None = None) -> float:
    """The smallest eigenvalue of sum w J' J'^T / sum w, J' = [(p - c) x n / lever_m, n]; 0 with
    fewer than MIN_FIT_POINTS weighted points (see the module docstring). extra: (N, k) columns
    of further parameters (the depth scale), marginalized out (the Schur complement)."""
    w = np.asarray(w, dtype=float)
    if np.count_nonzero(w > 0) < MIN_FIT_POINTS:
        return 0.0
    J = jacobian(p, n, p_c)
    J[:, :3] /= lever_m
    if extra is not None and extra.shape[1]:
        J = np.hstack([J, extra])
    return float(np.linalg.eigvalsh(_marginal_information((J * w[:, None]).T @ J / w.sum()))[0])


def deviation_covariances(covariance: np.ndarray, X_WPn: np.ndarray, X_WPe: np.ndarray,
                          p_Wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) mm^2 and (3, 3) deg^2: the covariances of a part pose deviation's translation and
    rotation in the nominal part frame Pn, from the covariance (6, 6) of the estimate X_WPe's
    error as a twist (omega rad, v m) about p_Wc (3,) in W.

    The twist moves the part origin p_WPe by omega x (p_WPe - c) + v and turns it by omega, so
    d p_PnPe = R_WPn^T [-[p_WPe - c]x, I] xi and d theta_Pn = R_WPn^T [I, 0] xi.
    """
    R = np.asarray(X_WPn, dtype=float)[:3, :3]
    a = np.asarray(X_WPe, dtype=float)[:3, 3] - np.asarray(p_Wc, dtype=float).reshape(3)
    skew = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    J_t = 1000.0 * R.T @ np.hstack([-skew, np.eye(3)])
    J_r = np.degrees(R.T @ np.hstack([np.eye(3), np.zeros((3, 3))]))
    return J_t @ covariance @ J_t.T, J_r @ covariance @ J_r.T


def _marginal_information(H: np.ndarray) -> np.ndarray:
    """(6, 6) the information about the first 6 parameters of H (n, n), the others marginalized
    out: H_aa - H_ab H_bb^-1 H_ba (H itself when n = 6)."""
    if len(H) == 6:
        return H
    H_bb = H[6:, 6:]
    if np.linalg.cond(H_bb) > 1e12:
        return H[:6, :6]
    return H[:6, :6] - H[:6, 6:] @ np.linalg.solve(H_bb, H[6:, :6])


def fit_covariance(H: np.ndarray, r: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(n, n) sigma^2 H^-1, sigma^2 = sum w r^2 / (sum w - n), of a point-to-plane fit with
    information H (n, n; n = 6 for a pose), residuals r (N,) (metres) and weights w (N,); all inf
    when H is singular or the weights sum to n or less."""
    w = np.asarray(w, dtype=float)
    size = len(H)
    dof = float(w.sum()) - size
    if dof <= 0:
        return np.full((size, size), np.inf)
    sigma2 = float(np.sum(w * np.asarray(r, dtype=float) ** 2)) / dof
    try:
        if np.linalg.cond(H) > 1e12:
            return np.full((size, size), np.inf)
        return sigma2 * np.linalg.inv(H)
    except np.linalg.LinAlgError:
        return np.full((size, size), np.inf)


def _gauss_newton_step(J, r, w) -> np.ndarray | None:
    """The parameters xi (n,) that minimize sum w (r + J xi)^2, J (N, n), with no step along the
    directions the points leave free (H's eigenvalues under 1e-9 of its largest: a pseudo-inverse,
    so that an unconstrained fit stays where it starts instead of drifting); None when H is 0."""
    H = (J * w[:, None]).T @ J
    g = (J * w[:, None]).T @ r
    values, vectors = np.linalg.eigh(H)
    if values[-1] <= 0:
        return None
    keep = values > 1e-9 * values[-1]
    return -vectors[:, keep] @ ((vectors[:, keep].T @ g) / values[keep])


def _scaling(p_V: np.ndarray, factor: float) -> np.ndarray:
    """(4, 4) the scaling by factor about the point p_V (3,): p -> p_V + factor (p - p_V)."""
    X = np.eye(4)
    X[:3, :3] *= factor
    X[:3, 3] = (1.0 - factor) * p_V
    return X


def _twist_pose(xi: np.ndarray, p_c: np.ndarray) -> np.ndarray:
    """(4, 4) the rigid motion of the twist xi = (omega, v) about p_c: p -> R (p - c) + c + v."""
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.from_rotvec(xi[:3]).as_matrix()
    X[:3, 3] = p_c - X[:3, :3] @ p_c + xi[3:]
    return X


def _unconstrained(p_Wc: np.ndarray, reason: str, X_WR: np.ndarray | None = None) -> FixtureFit:
    return FixtureFit(np.eye(4) if X_WR is None else X_WR, p_Wc, np.zeros((6, 6)), np.full((6, 6), np.inf), 0.0, 0,
                      math.nan, False, f"too few points to register: {reason}")
