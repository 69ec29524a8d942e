"""The evaluation of one view (thesis figure 4.1): its match judged against the truth, its cost.

In simulation the part's true pose is known, so every match is judged: a match is correct when
its ADD (Hinterstoisser et al. 2012: the mean distance between the model points under the
estimated and the true pose) is below `correct_add_rel` x the model diameter. The objective
counts only correct matches: a wrong match scores 0, however high the matcher's own score (the
thesis's objective could reward such false positives, its "red zones" of figures 6.15 and 6.16).

`detectable_errors` says how well a view constrains the part's pose (issue 13): from the
point-to-plane information of the part's seen points, each weighted by the depth noise at its
range (sigma(r) = sigma_1m r^2, `perception.noise`), H = sum J J^T / sigma^2 with
J = [(p - c) x n, n] (`perception.fixture.information_matrix`), the pose's covariance H^-1, plus
the fixture correction's (the fixture's seen points alike) when the inspection is
fixture-referenced, propagated to the part frame (`fixture.deviation_covariances`); the smallest
mounting error the view detects along or about an axis is `sigmas` (3) standard deviations.

`RunLog` is a run's record keeping (the `systems.view_controller.RunLog` its controller keeps in
the Context): the rows of the views, the evaluations counted, the best correct score, the time
of each stage and the workers' peak memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from bestview_drake.geometry.transforms import xyz_quat
from bestview_drake.io.views_csv import DETECTABLE_COLUMNS, ViewRecord
from bestview_drake.offline.policies import View
from bestview_drake.optimization.costs import cost, reach_code
from bestview_drake.perception.metrics import add, rotation_error_deg, translation_error
from bestview_drake.scenario.planner import CostConfig


@dataclass(frozen=True)
class Outcome:
    """A judged match. Lengths in mm, angles in degrees.

    Fields:
        score: the matcher's score in [0, 1].
        correct: ADD below the threshold.
        translation_error_mm, rotation_error_deg, add_mm: errors against the true pose.
        match_time_s: the matcher's time.
        found: the matcher returned a pose (false: empty scan or no hypothesis; the pose is then
            the identity and the errors are against it).
        margin: the matcher's score margin over the best pose far from its answer (`Match.margin`).
        min_margin: the margin below which the view cannot tell the part from its twin (a
            symmetry flip): the objective is scaled down by margin / min_margin (0: no scaling).
        telling: the share of the telling samples on the scan (`Match.telling`; NaN: the part has
            no near-symmetry).
        margin_sigma: the margin's noise (`Match.margin_sigma`; NaN: not known).
    """

    score: float
    correct: bool
    translation_error_mm: float
    rotation_error_deg: float
    add_mm: float
    match_time_s: float
    found: bool = True
    margin: float = math.nan
    min_margin: float = 0.0
    telling: float = math.nan
    margin_sigma: float = math.nan

    @property
    def objective_score(self) -> float:
        """The score that counts: the matcher's score if the match is correct, else 0; scaled
        down where the view cannot tell the part from a flipped one (not a good inspection view).

        For a near-symmetric part (`telling` known) the scale is a count and a test: the telling
        samples on the scan over min_margin, clipped to [0, 1] (how much of the telling feature
        the view shows: it varies smoothly from view to view, where a difference of two fits jumps
        by its noise), times the probability that the margin's sign is not noise,
        P(|N(0, 1)| < z) = erf(z / sqrt 2) with z = margin / margin_sigma (0 for z <= 0; 0.95 at
        z = 2): flat where a view tells clearly, so the margin's noise stays out of the objective.
        Otherwise the margin over min_margin, clipped.
        """
        if not self.correct:
            return 0.0
        if self.min_margin <= 0 or not math.isfinite(self.margin):
            return self.score
        if math.isfinite(self.telling):
            shown = min(1.0, max(0.0, self.telling / self.min_margin))
            sure = 1.0
            if math.isfinite(self.margin_sigma) and self.margin_sigma > 0:
                sure = math.erf(max(0.0, self.margin / self.margin_sigma) / math.sqrt(2.0))
            elif self.margin <= 0:
                sure = 0.0
            return self.score * shown * sure
        return self.score * min(1.0, max(0.0, self.margin / self.min_margin))


def judge(X_WP_est: np.ndarray, score: float, match_time_s: float, X_WP_true: np.ndarray, p_PM: np.ndarray,
          diameter_m: float, correct_add_rel: float, found: bool | None = None, margin: float = math.nan,
          min_margin: float = 0.0, telling: float = math.nan, margin_sigma: float = math.nan) -> Outcome:
    """Judges an estimated part pose (4x4) against the true one (4x4), with model points p_PM (N, 3).

    `found`: whether the matcher returned a pose (`Match.found`); None infers it from the pose,
    which the matcher sets to exactly the identity when it finds nothing.
    """
    if found is None:
        found = not np.array_equal(X_WP_est, np.eye(4))
    add_m = add(X_WP_est, X_WP_true, p_PM)
    return Outcome(
        score=float(score),
        correct=bool(add_m < correct_add_rel * diameter_m),
        translation_error_mm=1000.0 * translation_error(X_WP_est[:3, 3], X_WP_true[:3, 3]),
        rotation_error_deg=rotation_error_deg(X_WP_est[:3, :3], X_WP_true[:3, :3]),
        add_mm=1000.0 * add_m,
        match_time_s=float(match_time_s),
        found=bool(found),
        margin=float(margin),
        min_margin=float(min_margin),
        telling=float(telling),
        margin_sigma=float(margin_sigma),
    )


def judge_match(match, X_WP_true: np.ndarray, model, planner) -> Outcome:
    """`judge` of a matcher's `Match` against the true pose X_WP_true (4x4), with the part's model
    (`perception.model.SurfaceModel`: its points p_PD and diameter) and the planner's settings
    (`correct_add_rel`, `min_margin`); the match's margin, telling samples and margin noise
    carried along, so a near-symmetric part's objective is the same wherever it is judged."""
    return judge(match.X_CP, match.score, match.time_s, X_WP_true, model.p_PD, model.diameter_m,
                 planner.correct_add_rel, found=match.found, margin=match.margin, min_margin=planner.min_margin,
                 telling=match.telling, margin_sigma=match.margin_sigma)


def detectable_errors(p_WM: np.ndarray, n_WM: np.ndarray, p_WS: np.ndarray, X_WP: np.ndarray, sigma_1m_m: float,
                      p_WF: np.ndarray | None = None, n_WF: np.ndarray | None = None,
                      sigmas: float = 3.0) -> np.ndarray:
    """The smallest mounting error a view detects per axis of the part frame (module docstring).

    Args:
        p_WM, n_WM: (M, 3) the part's surface points the view sees (the scan's points on it:
            `view_pipeline.Detectability`) and their unit normals, world frame, metres.
        p_WS: (3,) the sensor's position.
        X_WP: (4, 4) the part's nominal pose (the twists are taken about its origin).
        sigma_1m_m: the depth noise at 1 m, metres (> 0).
        p_WF, n_WF: (F, 3) the fixture's seen points and normals (None: base-frame referenced).
        sigmas: how many standard deviations make a detectable error.

    Returns:
        (6,) [x, y, z] mm and [rx, ry, rz] deg (`records.DETECTABLE_COLUMNS`); inf along or
        about an axis that has a part in a motion the seen points leave free (one face seen: the
        in-plane slides and the turn about its normal; its normal and the tilts stay finite);
        all inf with fewer than 6 points (of the part, or of the fixture when given).
    """
    from bestview_drake.perception.fixture import deviation_covariances, information_matrix

    X_WP = np.asarray(X_WP, dtype=float)
    p_Wc = X_WP[:3, 3]

    def covariance(p, n):
        if len(p) < 6:
            return None
        sigma = sigma_1m_m * np.sum((np.asarray(p) - np.asarray(p_WS)) ** 2, axis=1)  # sigma_1m r^2
        H = information_matrix(np.asarray(p, float), np.asarray(n, float), p_Wc, 1.0 / sigma**2)
        # A motion the points leave free gets a variance far beyond FREE_MM / FREE_DEG; an axis
        # with no part in such a motion keeps its own.
        return np.linalg.inv(H + FREE_REGULARIZATION * max(float(np.trace(H)), 1e-30) * np.eye(6))

    total = covariance(p_WM, n_WM)
    if p_WF is not None:
        fixture = covariance(p_WF, n_WF)
        total = None if total is None or fixture is None else total + fixture
    if total is None:
        return np.full(6, np.inf)
    cov_t, cov_r = deviation_covariances(total, X_WP, X_WP, p_Wc)
    errors = sigmas * np.sqrt(np.clip(np.concatenate([np.diag(cov_t), np.diag(cov_r)]), 0.0, None))
    errors[:3][errors[:3] > FREE_MM] = np.inf
    errors[3:][errors[3:] > FREE_DEG] = np.inf
    return errors


#: `detectable_errors`: H's regularization (x its trace) and the errors beyond which an axis is
#: free (inf): a part's whole size, a half turn.
FREE_REGULARIZATION, FREE_MM, FREE_DEG = 1e-12, 1000.0, 180.0


def seen_surface(p_FQ: np.ndarray, p_FS: np.ndarray, n_FM: np.ndarray, tree,
                 distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The scan points that lie on a surface, with the surface's normals: what a view sees of it.

    Args:
        p_FQ: (N, 3) scan points (finite), in a frame F.
        p_FS: (3,) the sensor's position in F.
        n_FM: (M, 3) the unit normals of the surface's samples p_FM, in F.
        tree: a KD-tree of the samples p_FM (scipy cKDTree).
        distance_m: a scan point lies on the surface when a sample is this close.

    Returns:
        (K, 3) the scan points within distance_m of a sample whose normal faces the sensor, and
        those samples' normals, in F.
    """
    if len(p_FQ) == 0 or len(n_FM) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    gap, nearest = tree.query(p_FQ, distance_upper_bound=distance_m)
    hit = np.isfinite(gap)
    p, n = p_FQ[hit], n_FM[nearest[hit]]
    facing = np.einsum("ij,ij->i", n, np.asarray(p_FS) - p) > 0
    return p[facing], n[facing]


def view_record(view: View, outcome: Outcome | None, iteration: int, method: str, costs: CostConfig,
                detectable: np.ndarray | None = None) -> tuple[ViewRecord, float]:
    """The output row of a view and its cost. `outcome` None: not rendered (unreachable);
    `detectable`: the view's `detectable_errors` (6,), None: not computed (empty columns)."""
    reach = reach_code(view.reach.reachable)
    score = outcome.objective_score if outcome is not None else 0.0
    value = cost(reach, score, costs)
    x, y, z, qx, qy, qz, qw = (float(v) for v in xyz_quat(view.X_WS))  # plain floats, not np.float64
    nan = math.nan
    record = ViewRecord(
        x=x, y=y, z=z, qx=qx, qy=qy, qz=qz, qw=qw,
        reach=1 if view.reach.reachable else -1,
        score=outcome.score if outcome is not None else 0.0,
        phi_deg=math.degrees(view.phi), theta_deg=math.degrees(view.theta),
        cost=float(value), iteration=iteration, method=method, reason=view.reach.reason,
        translation_error_mm=outcome.translation_error_mm if outcome else nan,
        rotation_error_deg=outcome.rotation_error_deg if outcome else nan,
        add_mm=outcome.add_mm if outcome else nan,
        correct=int(bool(outcome and outcome.correct)),
        match_time_s=outcome.match_time_s if outcome else nan,
        found=int(bool(outcome and outcome.found)),
        roll_deg=math.degrees(view.roll), radius_m=float(view.rho),
        margin=outcome.margin if outcome else nan,
        objective=float(score),
        telling=outcome.telling if outcome else nan,
        margin_sigma=outcome.margin_sigma if outcome else nan,
        **({} if detectable is None else {name: float(v) for name, v in zip(DETECTABLE_COLUMNS, detectable)}),
    )
    return record, value


@dataclass(frozen=True)
class RunLog:
    """A run's record keeping (module docstring); immutable: each method gives a new log.

    Fields:
        record: `record(view, outcome, iteration) -> (ViewRecord, cost)`: the row and cost of a
            view (`view_record` with the run's judge); outcome is the matcher's Match, None for a
            view not rendered (unreachable); iteration is the number of views evaluated before it.
        records: the rows so far, in the order the views came.
        evaluations: the views evaluated (rendered, or observed unrendered by the policy).
        best_score: the best score of a correct match so far.
        stage_time_s: the wall time of each stage so far, s (summed over views and workers).
        worker_peak_rss_mb: the workers' peak resident memory, MB.
    """

    record: Callable
    records: tuple = ()
    evaluations: int = 0
    best_score: float = 0.0
    stage_time_s: dict = field(default_factory=dict)
    worker_peak_rss_mb: float = 0.0

    def evaluated(self, view, outcome, stages: dict, rss_mb: float, observed: bool) -> tuple["RunLog", float]:
        """(the log with the view's row, stage times and memory, the view's cost); `observed`: it
        counts as an evaluation (and its correct score towards the best)."""
        stage_time_s = dict(self.stage_time_s)
        for name, seconds in stages.items():
            stage_time_s[name] = stage_time_s.get(name, 0.0) + seconds
        row, cost = self.record(view, outcome, self.evaluations)
        evaluations, best = self.evaluations, self.best_score
        if observed:
            evaluations += 1
            if row.correct:
                best = max(best, row.score)
        return replace(self, records=self.records + (row,), evaluations=evaluations, best_score=best,
                       stage_time_s=stage_time_s, worker_peak_rss_mb=max(self.worker_peak_rss_mb, rss_mb)), cost

    def skipped(self, views) -> "RunLog":
        """The log with the rows of unreachable views that were neither rendered nor observed."""
        if not views:
            return self
        rows = tuple(self.record(view, None, self.evaluations)[0] for view in views)
        return replace(self, records=self.records + rows)
