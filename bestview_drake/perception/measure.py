"""One scan measured: the fixture correction, the part's pose near its nominal one, their uncertainty.

    capture (p_RQ, X_RS: the reported pose) ─► register on the fixture (`perception.fixture`)
        constrained ─► corrected cloud p_WQ = X_WR p_RQ, sensor X_WS = X_WR X_RS ─► reference "fixture"
        not ───────► the reported cloud (the fallback, logged) ───────────────────► reference "base"
    ─► the nominal search (`perception.matcher.match_near`) ─► the part's fit covariance
    ─► the free search in the nominal region (`match_surface`), for a part that is there but far
       off in rotation (a flipped part, a quarter turn: its near-nominal mis-fit may still score
       above min_score)
    ─► the evidence at the nominal search's pose (`nominal_evidence`): whether the part's surface is
       there (not missing, even where no match pins its pose); what free space says of the nominal
       pose (`free_space_test`: the sensor saw through the part's surface there, beyond where any
       pose within the tolerances could put it: a part there but not at its nominal pose, even
       where no match pins its pose, as a keyed cylinder turned with its key to the back); the share of the free match's
       support that is the fixture's CAD (`fixture_support`: a false match on the fixture where
       the part is absent); the verdict's rules are `online.sequence`'s

The part's pose in the corrected cloud is the fixture-referenced estimate X_WP (the part relative
to the assembly, which the CAD puts at its nominal place); the same pose in the reported cloud,
X_WR^-1 X_WP (`fixture.pose_in_reported`: the correction may hold the depth's scale), is the
base-frame estimate. The covariances are twists (omega, v) about the part's nominal centre p_Wc:
the part fit's (`part_covariance`) plus, fixture-referenced, the correction's
(`FixtureFit.covariance`; independent: disjoint points), or, in the base frame, the reported
sensor pose's error (`sensor_pose_covariance`: the calibration's and the arm's accuracy,
`fixture.sensor_pose_sigma_mm` / `_deg`, propagated to the part), which the registration removes;
and where the depth scale was not estimated, its error (`fixture.depth_scale_sigma`) propagated
through the rigid registration (`scale_sensitivity`: the part's range against what the fit on the
fixture absorbs; in the base frame, the part's range: `depth_scale_covariance`).

Frames: W the world (the assembly's, as the CAD has it), R the world as the robot reports it,
P the part, S the sensor. Poses (4, 4), points (N, 3), metres.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.geometry.poses import apply, rotation_angle
from bestview_drake.perception.fixture import (
    FixtureFit,
    fit_covariance,
    information_matrix,
    pose_in_reported,
    register_fixture,
    scene_fixture,
    tukey_weights,
)
from bestview_drake.perception.matcher import Match, match_near, match_surface, nominal_roi
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.noise import inlier_distance_m
from bestview_drake.perception.scene import scan_noise, voxel_down
from bestview_drake.perception.score import pose_constraint
from bestview_drake.perception.twins import part_twins
from bestview_drake.perception.visibility import seen_through, visible_from
from bestview_drake.scenario import Scenario, pose
from bestview_drake.scenario.inspection import FixtureConfig

_log = logging.getLogger(__name__)

#: A measurement's reference (`Measurement.reference`): the fixture-referenced cloud, or the
#: reported (base-frame) one.
FIXTURE = "fixture"
BASE = "base"

#: `Evidence`'s touch distance, x the score's (score_distance_rel x d): twice it, for the noise
#: and the part's own tolerance.
EVIDENCE_DISTANCE_REL = 2.0


@dataclass(frozen=True)
class Estimate:
    """A pose of the part measured in a scan, in both references.

    Fields:
        X_WP_base: (4, 4) the part in the reported cloud (the base frame's measurement).
        X_WP_fixture: (4, 4) the part in the corrected cloud; None when not fixture-referenced.
        covariance_base: (6, 6) the base-frame pose's twist covariance about p_Wc (the part's fit).
        covariance_fixture: (6, 6) the fixture-referenced pose's (the part's fit plus the
            correction's); None when not referenced.
    """

    X_WP_base: np.ndarray
    X_WP_fixture: np.ndarray | None
    covariance_base: np.ndarray
    covariance_fixture: np.ndarray | None


@dataclass(frozen=True)
class Measurement:
    """One scan measured.

    Fields:
        match: the nominal search's match in the judged cloud (`p_WQ`).
        free_match: the free search's match there (in the nominal region of interest).
        reference: FIXTURE (measured in the corrected cloud) or BASE (in the reported one).
        fixture: the fixture registration (None when it is off).
        X_WR: (4, 4) the correction applied (identity for BASE; a similarity with the depth scale).
        p_WQ: (N, 3) the judged cloud (the scan near the part, corrected for FIXTURE).
        p_WV: (3,) the sensor's position in it.
        p_Wc: (3,) the part's nominal centre (the covariances' twist point).
        evidence: what the judged cloud shows at the nominal search's pose (`nominal_evidence`).
        free_on_fixture: the share of the free match's support that is the fixture's CAD
            (`fixture_support`; 0 without the fixture model).
        contradiction: what free space says of the nominal pose (`free_space_test`).
        fixture_range_m: the median range from p_WV of the judged cloud's fixture points (outside
            the part's region; NaN without the fixture): where an unestimated depth scale is
            absorbed by the correction (`Measurer.estimate`).
    """

    match: Match
    free_match: Match | None
    reference: str
    fixture: FixtureFit | None
    X_WR: np.ndarray
    p_WQ: np.ndarray
    p_WV: np.ndarray
    p_Wc: np.ndarray
    evidence: "Evidence | None" = None
    free_on_fixture: float = 0.0
    contradiction: "Contradiction | None" = None
    fixture_range_m: float = float("nan")


@dataclass(frozen=True)
class Evidence:
    """What the judged cloud shows at the nominal search's pose (the nominal pose when it found
    none), whatever the matcher's score made of it.

    Fields:
        surface: the fraction of the part's samples there facing the sensor that the cloud
            touches (a scan point within the tolerance): about 0 for an absent part, most of 1
            for a part there (occlusions aside), even where the matched points leave its pose
            free (a keyed cylinder turned so that its key is hidden: the score's constraint test
            zeroes every match, the part is not missing).
    """

    surface: float

    def present(self, min_surface: float) -> bool:
        """Whether the part's surface is there (at least min_surface of it)."""
        return self.surface >= min_surface


def samples_at(model: SurfaceModel, X_WP: np.ndarray, p_WV: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The part's dense samples at X_WP (4, 4): p_WD, n_WD (D, 3), and the mask (D,) of those facing p_WV (3,)."""
    p_WD, n_WD = apply(X_WP, model.p_PD), model.n_PD @ X_WP[:3, :3].T
    return p_WD, n_WD, np.einsum("ij,ij->i", n_WD, p_WV - p_WD) > 0


def touched(p_WD: np.ndarray, tree_Q: cKDTree, distance_m: float) -> np.ndarray:
    """Mask (D,) of the points p_WD (D, 3) with a cloud point (`tree_Q`, a KD-tree of it) within distance_m."""
    gap, _ = tree_Q.query(p_WD, distance_upper_bound=distance_m)
    return np.isfinite(gap)


def nominal_evidence(model: SurfaceModel, X_WP: np.ndarray, p_WQ: np.ndarray, p_WV: np.ndarray,
                     distance_m: float, tree_Q: cKDTree | None = None) -> Evidence:
    """The `Evidence` of a cloud p_WQ (N, 3) seen from p_WV (3,) at the part pose X_WP (4, 4): its
    dense samples (model.p_PD, n_PD) facing p_WV touched within distance_m (`tree_Q`: a KD-tree of
    p_WQ, built here when None)."""
    p_WD, _, facing = samples_at(model, X_WP, p_WV)
    if len(p_WQ) == 0 or not facing.any():
        return Evidence(0.0)
    return Evidence(float(touched(p_WD[facing], tree_Q or cKDTree(p_WQ), distance_m).mean()))


#: The nominal pose is contradicted by free space when the sensor saw through at least this share
#: of a set of the part's samples there (and at least CONTRADICTED_MIN of them): a correct part
#: shows 0-2 % (the D400's edge effects), a part turned off its pose 10-30 %.
CONTRADICTED_SHARE = 0.05
CONTRADICTED_MIN = 10
#: Samples tested: those facing the sensor squarely, within this angle of the ray (the grazing ones
#: sit on the silhouette, where shadows and mixed pixels see past any surface).
SQUARE_FACING_DEG = 60.0


@dataclass(frozen=True)
class Contradiction:
    """What free space says of the nominal pose (`free_space_test`).

    Fields:
        share: the largest share, over the sets tested, of their squarely facing samples that the
            sensor saw through (0 when no set had CONTRADICTED_MIN samples facing).
        count: the samples seen through in that set.
        which: that set in words ("the whole part", "what tells it from its 90 deg twin").
        expected_constraint: how well the samples the view would see of the part at its nominal
            pose pin that pose (`score.pose_constraint`; occluded only by what lies clearly in
            front, more than the tolerances' envelope): a view that would pin the nominal pose,
            where no match near it is pinned, shows a part that is not there (a keyed cylinder
            turned with its keyway away: the keyway's 3 mm are within the noise and the
            tolerances of free space, but nothing near the nominal pose fits).
    """

    share: float
    count: int
    which: str
    expected_constraint: float = 0.0

    @property
    def contradicted(self) -> bool:
        """Whether free space rules the nominal pose (and every pose within the tolerances) out."""
        return self.share >= CONTRADICTED_SHARE and self.count >= CONTRADICTED_MIN


def free_space_test(model: SurfaceModel, X_WPn: np.ndarray, telling, p_WQ: np.ndarray, p_WV: np.ndarray,
                    matching, envelope_m: float, p_WO: np.ndarray | None = None) -> Contradiction:
    """What free space says of the nominal pose X_WPn (4, 4) in the cloud p_WQ (N, 3) seen from p_WV (3,).

    A sample of the part at X_WPn that the sensor saw through by more than envelope_m (metres: the
    farthest a pose within the tolerances moves a surface point) plus the inlier tolerance, with
    nothing nearer within that distance sideways, rules every such pose out (`visibility.
    seen_through`). The share is counted over the squarely facing samples of each set: the whole
    part, and for each twin S the samples that tell it apart (`telling`: (S, mask) pairs of
    `telling_sets`). `expected_constraint` is that of the samples the view would see of the part at
    X_WPn in front of the known cell p_WO (M, 3; None: in front of the scan itself).
    """
    if not len(p_WQ):
        return Contradiction(0.0, 0, "")
    noise = scan_noise(p_WQ, p_WV, matching)
    range_m = float(np.linalg.norm(apply(X_WPn, model.p_PO[None])[0] - p_WV))
    tolerance = float(inlier_distance_m(range_m, noise, matching.score_distance_rel * model.diameter_m,
                                        matching.noise_sigmas))
    pixel_m = 2 * max(matching.scene_voxel_rel * model.diameter_m, noise.spacing_1m_m * range_m)
    behind = envelope_m + tolerance
    p_WD, n_WD, _ = samples_at(model, X_WPn, p_WV)
    ray = p_WV - p_WD
    square = np.einsum("ij,ij->i", n_WD, ray) > np.cos(np.radians(SQUARE_FACING_DEG)) * np.linalg.norm(ray, axis=1)
    through = seen_through(p_WD, n_WD, p_WQ, p_WV, pixel_m, tolerance, behind, behind)
    worst = Contradiction(0.0, 0, "the whole part")
    sets = [("the whole part", np.ones(len(p_WD), bool))] + [
        (f"what tells it from its {np.degrees(rotation_angle(np.eye(3), S[:3, :3])):.0f} deg twin", tells)
        for S, tells in telling]
    for which, mask in sets:
        tested = square & mask
        if tested.sum() < CONTRADICTED_MIN:
            continue
        count = int((through & tested).sum())
        if count / tested.sum() > worst.share:
            worst = Contradiction(float(count / tested.sum()), count, which)
    seen = (visible_from(p_WD, n_WD, p_WO, p_WV, pixel_m, tolerance) if p_WO is not None
            else visible_from(p_WD, n_WD, p_WQ, p_WV, pixel_m, tolerance, behind))
    return dataclasses.replace(worst, expected_constraint=pose_constraint(p_WD[seen], n_WD[seen], model.diameter_m / 2))


def telling_sets(model: SurfaceModel, matching) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each near-symmetry S (4, 4) of the part that is not exact (a twin the part cannot be
    told from: under 1 - EXACT_OVERLAP of the samples tell): (S, the mask (D,) of the dense samples
    that tell the part from its twin under S, `perception.symmetry.telling_samples`)."""
    from bestview_drake.perception.model import symmetry_distance_m
    from bestview_drake.perception.symmetry import telling_samples

    distance = symmetry_distance_m(model, matching)
    sets = []
    for S in model.symmetries:
        S = np.asarray(S, dtype=float)
        nominal = telling_samples(model.p_PD, model.n_PD, S, distance, matching.score_normal_deg)
        if nominal.mean() < 1 - EXACT_OVERLAP:
            continue
        sets.append((S, nominal))
    return sets


def fixture_support(model: SurfaceModel, X_WP: np.ndarray, p_WQ: np.ndarray, p_WV: np.ndarray,
                    fixture_tree, distance_m: float, tree_Q: cKDTree | None = None) -> float:
    """The share of a part pose's support that is the fixture's known surface: of the part's dense
    samples at X_WP (4, 4) facing p_WV (3,) that the cloud p_WQ (N, 3) touches (within
    distance_m; `tree_Q`: a KD-tree of p_WQ, built here when None), the fraction within
    distance_m of the fixture's CAD samples (`fixture_tree`, a KD-tree of them). A pose fitted to
    the fixture (a free search's false match where the part is absent) is mostly fixture; the part
    itself, wherever it stands, is not. 0 without a support."""
    p_WD, _, facing = samples_at(model, X_WP, p_WV)
    if len(p_WQ) == 0 or not facing.any():
        return 0.0
    support = p_WD[facing][touched(p_WD[facing], tree_Q or cKDTree(p_WQ), distance_m)]
    if not len(support):
        return 0.0
    return float(touched(support, fixture_tree, distance_m).mean())


class Measurer:
    """Measures scans of one part in one cell (the fixture model and the matcher backend built once).

    Args:
        scenario: the cell as designed (the scene's CAD, the part's nominal pose, the matcher).
        model: the part's surface model.
        config: the fixture referencing (`InspectionConfig.fixture`).
        use_roi: crop the free search to the nominal region of interest (`InspectionConfig.use_roi`).
    """

    def __init__(self, scenario: Scenario, model: SurfaceModel, config: FixtureConfig, use_roi: bool = True):
        from bestview_drake.perception.backends import make_backend

        self._model, self._matching, self._config, self._use_roi = model, scenario.matching, config, use_roi
        self._backend = make_backend(model, scenario.matching)
        self.X_WP_nominal = pose(scenario.part.X_WP).GetAsMatrix4()
        self.p_Wc = apply(self.X_WP_nominal, model.p_PO[None])[0]
        self.fixture = scene_fixture(scenario, model, self.X_WP_nominal, config) if config.enabled else None
        # The part's near-symmetries as the inspection sees them: the exact ones (the deviation is
        # taken modulo them, `verdict.nearest_equivalent`) and the twins to tell apart.
        self.twins = part_twins(scenario, model)
        self.exact_symmetries = [t.S for t in self.twins if t.exact]
        self._fixture_tree = cKDTree(self.fixture.p_WF) if self.fixture is not None and len(self.fixture.p_WF) else None
        self._telling = telling_sets(model, scenario.matching)
        tolerance = scenario.inspection.tolerance
        self._envelope_m = 1e-3 * tolerance.translation_mm + model.radius_m * np.radians(tolerance.rotation_deg)

    def measure(self, p_RQ: np.ndarray, X_RS: np.ndarray, min_score: float = 0.0) -> Measurement:
        """Measures one scan: p_RQ (N, 3) in the reported world, from the reported sensor pose X_RS
        (4, 4): the nominal search and the free search (`min_score` is not used any more: kept
        for callers)."""
        X_RS = np.asarray(X_RS, dtype=float)
        p_RV = X_RS[:3, 3]
        near = np.linalg.norm(p_RQ - self.p_Wc, axis=1) < self._config.radius_m
        fit = None
        if self.fixture is not None:
            p_fit, _ = voxel_down(p_RQ[near], None, self._config.voxel_m)
            fit = register_fixture(p_fit, p_RV, self.fixture, self.p_Wc, self._config.registration,
                                   lever_m=self._model.diameter_m / 2)
            mm, deg = fit.correction()
            if fit.constrained:
                _log.info("fixture: the scan registered on %d fixture points (constraint %.3f, rms %.2f mm): "
                          "the sensor pose corrected by %.2f mm, %.3f deg (depth scale %+.2f %%)", fit.inliers,
                          fit.constraint, 1000 * fit.rms_m, mm, deg, 100 * fit.depth_scale)
            else:
                _log.warning("fixture: not seen well enough to correct the sensor pose (%s): the part is "
                             "measured in the base frame", fit.reason)
        referenced = fit is not None and fit.constrained
        X_WR = fit.X_WR if referenced else np.eye(4)
        p_WQ, p_WV = apply(X_WR, p_RQ[near]), apply(X_WR, p_RV[None])[0]
        match = match_near(self._model, p_WQ, self.X_WP_nominal, p_CV=p_WV, config=self._matching,
                           backend=self._backend)
        # The free search always: a part turned far off (a flip, a quarter turn) can leave a
        # near-nominal mis-fit that scores above min_score, which only a better fit elsewhere
        # in pose reveals (`sequence.py` judges whichever fits better).
        roi = nominal_roi(self._model, self.X_WP_nominal, self._matching) if self._use_roi else None
        free = match_surface(self._model, p_WQ, None, p_WV, self._matching, roi, self._backend)
        distance = EVIDENCE_DISTANCE_REL * self._matching.score_distance_rel * self._model.diameter_m
        tree_Q = cKDTree(p_WQ) if len(p_WQ) else None
        evidence = nominal_evidence(self._model, match.X_CP if match.found else self.X_WP_nominal, p_WQ, p_WV, distance,
                                    tree_Q)
        on_fixture = (fixture_support(self._model, free.X_CP, p_WQ, p_WV, self._fixture_tree, distance, tree_Q)
                      if free.found and self._fixture_tree is not None else 0.0)
        contradiction = free_space_test(self._model, self.X_WP_nominal, self._telling, p_WQ, p_WV, self._matching,
                                        self._envelope_m, None if self.fixture is None else self.fixture.p_WF)
        fixture_range = float("nan")
        if self.fixture is not None and len(p_WQ):
            outside = self.fixture.outside_part(p_WQ)
            if outside.any():
                fixture_range = float(np.median(np.linalg.norm(p_WQ[outside] - p_WV, axis=1)))
        return Measurement(match, free, FIXTURE if referenced else BASE, fit, X_WR, p_WQ, p_WV, self.p_Wc, evidence,
                           on_fixture, contradiction, fixture_range)

    def warm_up(self) -> None:
        """One measurement of a synthetic scan (the part's dense samples at its nominal pose, seen
        from 0.5 m above), so that a cell's first timed scan does not pay for the compiled
        kernels' loading: what a station does once at start-up, not in its cycle."""
        X_WP = self.X_WP_nominal
        p_WV = self.p_Wc + np.array([0.0, 0.0, 0.5])
        p_WD, _, facing = samples_at(self._model, X_WP, p_WV)
        X_WS = np.eye(4)
        X_WS[:3, 3] = p_WV
        quiet = logging.getLogger(__name__)
        level = quiet.level
        quiet.setLevel(logging.ERROR)  # the synthetic scan has no fixture to register on: no warning
        try:
            measurement = self.measure(p_WD[facing], X_WS)
            self.estimate(measurement, measurement.match.X_CP if measurement.match.found else X_WP)
        finally:
            quiet.setLevel(level)

    def estimate(self, measurement: Measurement, X_WP: np.ndarray) -> Estimate:
        """The pose X_WP (4, 4), found in the measurement's judged cloud, in both references, with
        the covariances: the part's fit at X_WP (`part_covariance`), plus the correction's
        (fixture-referenced) or the reported sensor pose's (`sensor_pose_covariance`, base frame)."""
        m = measurement
        covariance = part_covariance(X_WP, self._model, m.p_WQ, m.p_WV, m.p_Wc, self._matching)
        X_WP_base = pose_in_reported(m.X_WR, X_WP)
        sigma_scale = self._config.depth_scale_sigma
        base = (covariance + sensor_pose_covariance(m.p_WV, m.p_Wc, 1e-3 * self._config.sensor_pose_sigma_mm,
                                                    np.radians(self._config.sensor_pose_sigma_deg))
                + depth_scale_covariance(m.p_WV, m.p_Wc, sigma_scale, 0.0))
        if m.reference != FIXTURE:
            return Estimate(X_WP_base, None, base, None)
        fixture = covariance + m.fixture.covariance
        if not m.fixture.scale_estimated:
            g = scale_sensitivity(self.fixture.p_WF, self.fixture.n_WF, m.p_WV, m.p_Wc, self._config.radius_m)
            fixture = fixture + sigma_scale**2 * np.outer(g, g)
        return Estimate(X_WP_base, np.asarray(X_WP, dtype=float), base, fixture)


#: A near-symmetry whose telling samples (at the score's distance) are fewer than 1 - this share
#: gives the free-space test no set of its own (`telling_sets`).
EXACT_OVERLAP = 0.98


def scale_sensitivity(p_WF: np.ndarray, n_WF: np.ndarray, p_WV: np.ndarray, p_Wc: np.ndarray,
                      radius_m: float) -> np.ndarray:
    """(6,) the part pose's error, a twist (omega, v) about p_Wc (3,), per unit of a depth scale
    error that a rigid registration on the fixture did not estimate: the scale moves each scan
    point q by s (q - p_WV); the point-to-plane fit on the fixture's CAD samples p_WF, n_WF (M, 3)
    that face p_WV within radius_m of p_Wc absorbs it as the twist xi = -H^-1 J^T r (a rotation
    where the fixture is tilted to the ray), and the part moves by s (p_Wc - p_WV) plus xi."""
    p_WF, n_WF = np.asarray(p_WF, dtype=float), np.asarray(n_WF, dtype=float)
    c, V = np.asarray(p_Wc, dtype=float), np.asarray(p_WV, dtype=float)
    use = (np.linalg.norm(p_WF - c, axis=1) < radius_m) & (np.einsum("ij,ij->i", n_WF, V - p_WF) > 0)
    g = np.concatenate([np.zeros(3), c - V])
    if use.sum() < 12:
        return g
    p, n = p_WF[use], n_WF[use]
    J = np.hstack([np.cross(p - c, n), n])
    r = np.einsum("ij,ij->i", n, p - V)
    xi = -np.linalg.lstsq(J.T @ J, J.T @ r, rcond=None)[0]
    return g + xi


def depth_scale_covariance(p_WV: np.ndarray, p_Wc: np.ndarray, sigma_scale: float,
                           reference_range_m: float) -> np.ndarray:
    """(6, 6) the covariance, as a twist (omega, v) about p_Wc (3,), of a depth scale error of
    standard deviation sigma_scale seen from p_WV (3,): it moves p_Wc along its ray by
    scale x (its range - reference_range_m), the reference being where a correction absorbed the
    scale (the fixture's range), or 0 where none did (the base frame)."""
    ray = np.asarray(p_Wc, dtype=float) - np.asarray(p_WV, dtype=float)
    r = float(np.linalg.norm(ray))
    u = ray / r
    C = np.zeros((6, 6))
    C[3:, 3:] = (sigma_scale * (r - reference_range_m)) ** 2 * np.outer(u, u)
    return C


def sensor_pose_covariance(p_WS: np.ndarray, p_Wc: np.ndarray, sigma_m: float, sigma_rad: float) -> np.ndarray:
    """(6, 6) the covariance, as a twist (omega, v) about p_Wc (3,), of a sensor pose error that is
    sigma_rad about each axis and sigma_m along each at the sensor's origin p_WS (3,): the twist
    about the sensor (omega, v_S) is (omega, v_S - [c - p_S]x omega) about c."""
    a = np.asarray(p_Wc, dtype=float) - np.asarray(p_WS, dtype=float)
    A = np.eye(6)
    A[3:, :3] = -np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return A @ np.diag([sigma_rad**2] * 3 + [sigma_m**2] * 3) @ A.T


def part_covariance(X_WP: np.ndarray, model: SurfaceModel, p_WQ: np.ndarray, p_WV: np.ndarray, p_Wc: np.ndarray,
                    matching) -> np.ndarray:
    """(6, 6) the covariance of the part's point-to-plane fit at X_WP: a twist (omega, v) about p_Wc.

    The scan (N, 3), voxelized as the matcher does (scene_voxel_rel x d), is put against the
    part's dense samples that face the viewpoint p_WV: each scan point within the score's inlier
    tolerance (`noise.inlier_distance_m` at its range, the scan's measured noise) of one has the
    residual n . (p - q), Tukey-weighted by that tolerance; the covariance is sigma^2 H^-1
    (`fixture.fit_covariance`). All inf with too few such points.
    """
    p, _ = voxel_down(np.asarray(p_WQ, dtype=float), None, matching.scene_voxel_rel * model.diameter_m)
    if len(p) < 12:
        return np.full((6, 6), np.inf)
    p_WD, n_WD = apply(X_WP, model.p_PD), model.n_PD @ X_WP[:3, :3].T
    facing = np.einsum("ij,ij->i", n_WD, p_WV - p_WD) > 0
    noise = scan_noise(np.asarray(p_WQ, dtype=float), p_WV, matching)
    tolerance = inlier_distance_m(np.linalg.norm(p - p_WV, axis=1), noise,
                                  matching.score_distance_rel * model.diameter_m, matching.noise_sigmas)
    gap, nearest = cKDTree(p_WD[facing]).query(p, distance_upper_bound=float(tolerance.max()))
    found = np.isfinite(gap)
    q, n = p_WD[facing][nearest[found]], n_WD[facing][nearest[found]]
    r = np.einsum("ij,ij->i", p[found] - q, n)
    w = tukey_weights(r / tolerance[found], 1.0)
    if np.count_nonzero(w) < 12:
        return np.full((6, 6), np.inf)
    return fit_covariance(information_matrix(p[found], n, p_Wc, w), r, w)

