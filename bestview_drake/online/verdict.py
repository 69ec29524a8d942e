"""The verdict of an inspection: pass, fail, missing or undetermined, with the deviation and the attempts.

The part's estimated pose X_WP_est is compared with the nominal X_WP_nom through the deviation
X_PnPe = X_WP_nom^-1 X_WP_est, the estimated part frame in the nominal one: its translation
(the offset of the part origin, expressed in the nominal part frame) and its rotation angle and
axis, each with its standard deviation (`deviation`: the fit's covariance, a twist about the
part's nominal centre, propagated). The verdict says what it knows (`judge`), with the interval
value +- k sigma (k = `inspection.uncertainty_sigmas`) of the distance and of the angle:

    pass          both intervals within their tolerances (defaults 2 mm and 1 deg)
    fail          an interval wholly beyond its tolerance: the part is there, off its pose by
                  the deviation reported
    undetermined  an interval straddles a tolerance (the measurement cannot tell), or no view
                  gave a match good enough to judge (score under the threshold, no path, view
                  blocked): never a guess
    missing       nothing that is the part near its nominal pose (the nominal search found
                  nothing, and a free search nothing near its place): no deviation is reported

The deviation judged is fixture-referenced (`reference` "fixture": the scan registered on the
assembly's CAD first, `perception.measure`) when the fixture constrains the correction, else in the
robot's base frame ("base", the fallback, said in `fixture.status` and `fixture.reason`); both
deviations are reported (`deviation_fixture`, `deviation_base`).

`view_ruling` is what one view's scan says (a verdict, or the next view and why) and
`conclusion` the verdict when no view is left: pure functions of the measurement, the part's
facts (`PartFacts`) and the settings; the motion loop that feeds them is `online.sequence`. The
verdict's record and its file are `online.verdict_file`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bestview_drake.geometry.poses import apply, invert, pose_list, rotation_angle_axis
from bestview_drake.online.verdict_file import (
    ABSENT,
    FAIL,
    FIXTURE,
    LOW_SCORE,
    MATCHED,
    MISSING,
    PASS,
    TWIN,
    UNDETERMINED,
    Attempt,
    Deviation,
    FixtureSummary,
)
from bestview_drake.perception.matcher import far_in_pose
from bestview_drake.perception.twins import tell_margin, told_apart

#: A free match whose support is at least this share the fixture's CAD is a match on the fixture.
MAX_FIXTURE_SUPPORT = 0.5


def deviation(X_WP_nominal: np.ndarray, X_WP_estimated: np.ndarray, covariance: np.ndarray | None = None,
              p_Wc: np.ndarray | None = None, systematic_mm: float = 0.0, systematic_deg: float = 0.0) -> Deviation:
    """The deviation of an estimated part pose (4, 4) from the nominal one (4, 4), with its uncertainty.

    Args:
        X_WP_nominal, X_WP_estimated: (4, 4) the poses.
        covariance: (6, 6) of the estimate's error as a twist (omega rad, v m) about p_Wc in W:
            X_WP_est -> exp(omega) (p - c) + c + v; None: the sigmas are NaN.
        p_Wc: (3,) the twist's point (the part's nominal centre).
        systematic_mm, systematic_deg: standard deviations the fit cannot see, added in
            quadrature to each component's, the distance's and the angle's.

    The covariance is propagated to the deviation by `perception.fixture.deviation_covariances`.
    """
    from bestview_drake.perception.fixture import deviation_covariances

    X_WPn = np.asarray(X_WP_nominal, dtype=float)
    X_WPe = np.asarray(X_WP_estimated, dtype=float)
    X_PnPe = invert(X_WPn) @ X_WPe
    p = 1000.0 * X_PnPe[:3, 3]
    angle, axis = rotation_angle_axis(X_PnPe[:3, :3])
    result = Deviation([float(v) for v in p], float(np.linalg.norm(p)), float(np.degrees(angle)),
                       [float(v) for v in axis])
    if covariance is None or not np.all(np.isfinite(covariance)):
        return result
    cov_t, cov_r = deviation_covariances(covariance, X_WPn, X_WPe, p_Wc)
    cov_t = cov_t + systematic_mm**2 * np.eye(3)
    cov_r = cov_r + systematic_deg**2 * np.eye(3)
    u = p / np.linalg.norm(p) if np.linalg.norm(p) > 1e-9 else None
    sigma_d = (math.sqrt(max(0.0, u @ cov_t @ u)) if u is not None
               else math.sqrt(max(0.0, np.linalg.eigvalsh(cov_t)[-1])))
    sigma_a = (math.sqrt(max(0.0, np.asarray(axis) @ cov_r @ np.asarray(axis))) if angle > 1e-9
               else math.sqrt(max(0.0, np.linalg.eigvalsh(cov_r)[-1])))
    return dataclasses.replace(result,
                               translation_sigma_mm=[float(v) for v in np.sqrt(np.clip(np.diag(cov_t), 0, None))],
                               rotation_sigma_deg=[float(v) for v in np.sqrt(np.clip(np.diag(cov_r), 0, None))],
                               distance_sigma_mm=float(sigma_d), angle_sigma_deg=float(sigma_a))


def nearest_equivalent(X_WP_nominal: np.ndarray, X_WP_estimated: np.ndarray, symmetries) -> np.ndarray:
    """The nominal pose (4, 4) as the part's exact symmetries S (4, 4, in P) make it: of X_WPn and
    every X_WPn S, the one nearest the estimate (the smallest angle, then distance). A part that
    maps onto itself under S is at its nominal pose at X_WPn S too: the deviation is taken from
    there (S as `perception.symmetry` finds it: about the samples' principal axes, good to about
    0.1 deg and 0.1 mm; a part near X_WPn is never judged against X_WPn S, a turn of 90 deg or
    more away)."""
    X_WPn, X_WPe = np.asarray(X_WP_nominal, dtype=float), np.asarray(X_WP_estimated, dtype=float)

    def gap(X):
        X_rel = invert(X) @ X_WPe
        return round(rotation_angle_axis(X_rel[:3, :3])[0], 9), float(np.linalg.norm(X_rel[:3, 3]))

    return min([X_WPn] + [X_WPn @ np.asarray(S, dtype=float) for S in symmetries], key=gap)


def within_tolerance(dev: Deviation, translation_mm: float, rotation_deg: float) -> bool:
    """Whether a deviation's value passes: distance <= translation_mm and angle <= rotation_deg."""
    return dev.distance_mm <= translation_mm and dev.angle_deg <= rotation_deg


def judge(dev: Deviation, translation_mm: float, rotation_deg: float, sigmas: float) -> tuple[str, str]:
    """(PASS, FAIL or UNDETERMINED, the reason in words) of a deviation against the tolerances,
    with the intervals value +- sigmas x its standard deviation (a NaN sigma counts as 0)."""
    k_d = sigmas * (0.0 if math.isnan(dev.distance_sigma_mm) else dev.distance_sigma_mm)
    k_a = sigmas * (0.0 if math.isnan(dev.angle_sigma_deg) else dev.angle_sigma_deg)
    d, a = dev.distance_mm, dev.angle_deg
    measured = f"{d:.2f} +- {k_d:.2f} mm and {a:.2f} +- {k_a:.2f} deg"
    tolerances = f"tolerances {translation_mm:g} mm, {rotation_deg:g} deg"
    if d - k_d > translation_mm or a - k_a > rotation_deg:
        return FAIL, f"the part is off its nominal pose by {measured} ({tolerances})"
    if d + k_d <= translation_mm and a + k_a <= rotation_deg:
        return PASS, (f"the part is within {translation_mm:g} mm and {rotation_deg:g} deg of its nominal pose "
                      f"({measured})")
    return UNDETERMINED, (f"the deviation {measured} straddles the tolerance ({tolerances}, "
                          f"{sigmas:g} sigma): the measurement cannot tell")


def fixture_summary(fit) -> FixtureSummary:
    """The verdict's summary of a fixture registration (`perception.fixture.FixtureFit`; None: off)."""
    if fit is None:
        return FixtureSummary()
    mm, deg = fit.correction()
    return FixtureSummary(status="registered" if fit.constrained else "fallback", reason=fit.reason,
                          inliers=fit.inliers, constraint=fit.constraint, rms_mm=1000 * fit.rms_m,
                          correction_mm=mm, correction_deg=deg, X_WR=pose_list(fit.rigid()) if fit.constrained else [],
                          depth_scale=fit.depth_scale if fit.constrained else math.nan)


@dataclass(frozen=True)
class PartFacts:
    """What the rules know of the part and its cell (`part_facts`).

    Fields:
        X_WP_nominal: (4, 4) the part's nominal pose.
        twins: its near-symmetries (`perception.symmetry.Twin`): the exact ones (the deviation is
            taken modulo them) and the twins a view must tell it from.
        radius_m: the largest distance of a dense sample from the part's centre, metres.
        diameter_m: the part's diameter, metres.
        p_PO: (3,) the part's centre in its frame, metres.
        min_constraint: `matching.min_constraint` (a view that would pin the nominal pose).
    """

    X_WP_nominal: np.ndarray
    twins: tuple
    radius_m: float
    diameter_m: float
    p_PO: np.ndarray
    min_constraint: float

    @property
    def to_tell(self) -> list:
        """The twins that are not exact: a view must tell the part from them."""
        return [t for t in self.twins if not t.exact]

    @property
    def exact_symmetries(self) -> list[np.ndarray]:
        """(4, 4) transforms S in P of the exact twins."""
        return [t.S for t in self.twins if t.exact]


def part_facts(measurer, model, matching) -> PartFacts:
    """The facts of a `measure.Measurer`'s part (`model`, a SurfaceModel; `matching`, the
    scenario's MatcherConfig)."""
    return PartFacts(measurer.X_WP_nominal, tuple(measurer.twins), model.radius_m, model.diameter_m, model.p_PO,
                     matching.min_constraint)


@dataclass(frozen=True)
class Ruling:
    """What one view's scan says.

    Fields:
        outcome, detail: the view's attempt (MATCHED, TWIN, LOW_SCORE or ABSENT) and why.
        X_WP_estimated: the attempt's matched pose ([x y z qx qy qz qw]; empty: none).
        status: the verdict it gives (PASS, FAIL, UNDETERMINED or MISSING); "": the next view.
        reason: the verdict in words.
        score: the score of the match judged (NaN: none).
        of_view: whether the verdict is this view's (its rank reported); false for MISSING, which
            counts every view.
        judged: the verdict's fields of the match judged (deviation, deviation_fixture,
            deviation_base, reference, fixture, X_WP_estimated, twin).
        twin, margin: for TWIN, the twin this view could not tell the part from, and its margin.
    """

    outcome: str
    detail: str
    X_WP_estimated: list = field(default_factory=list)
    status: str = ""
    reason: str = ""
    score: float = math.nan
    of_view: bool = True
    judged: dict = field(default_factory=dict)
    twin: object = None
    margin: float = math.nan


def view_ruling(measurement, facts: PartFacts, config, estimate: Callable, absences: int) -> Ruling:
    """The rules of one scan (`online.sequence`'s module docstring), in order.

    Args:
        measurement: the scan measured (`measure.Measurement`).
        facts: the part's (`part_facts`).
        config: the inspection settings (`InspectionConfig`: min_score, tolerance, the intervals'
            sigmas and systematic terms, absent_views).
        estimate: X_WP (4, 4) -> `measure.Estimate`, the pose measured in both references
            (`Measurer.estimate` of this measurement).
        absences: the views before this one that saw nothing of the part.
    """
    match, free = measurement.match, measurement.free_match
    # The free match counts where it stands on the part's place and is not the fixture itself.
    free_here = (free is not None and free.found and free.score >= config.min_score and
                 np.linalg.norm(apply(free.X_CP, facts.p_PO[None])[0] - measurement.p_Wc) <= facts.radius_m and
                 measurement.free_on_fixture < MAX_FIXTURE_SUPPORT)
    if match.found and match.score >= config.min_score:
        if free_here and free.score > match.score and far_in_pose(free.X_CP, match.X_CP, facts.diameter_m):
            # A pose far from the nominal one fits the scan better than the near-nominal fit
            # (a flipped or turned part whose mis-fit scores above min_score): a deviation.
            what = (f"the free search's pose fits better (score {free.score:.3f} against the nominal search's "
                    f"{match.score:.3f})")
            # At a twin of the nominal pose (a six-bolt flange turned 60 deg) a margin this small is
            # a view that cannot tell (`_judgement` passes it over), never a fail.
            if not free.margin > 0 and _twin_at(facts, config, free.X_CP) is None:
                return _unpinned(measurement, free, what)
            return _judgement(measurement, facts, config, estimate, free.X_CP, free.score, what, free.margin)
        return _judgement(measurement, facts, config, estimate, match.X_CP, match.score, f"score {match.score:.3f}",
                          match.margin)
    if free_here:
        # The part is on its place but far off in rotation (a flipped part): a deviation.
        what = f"not near its nominal pose; the free search's score {free.score:.3f}"
        if not free.margin > 0:
            return _unpinned(measurement, free, what)
        return _judgement(measurement, facts, config, estimate, free.X_CP, free.score, what, free.margin)
    evidence, contradiction = measurement.evidence, measurement.contradiction
    present = evidence is not None and evidence.present(config.min_score)
    if present and contradiction is not None and (
            contradiction.contradicted or
            (not match.found and contradiction.expected_constraint >= facts.min_constraint)):
        return _contradicted(measurement)
    if not match.found and present:
        return Ruling(LOW_SCORE, f"the part's surface is there ({100 * evidence.surface:.0f} % of what faces the "
                                 f"sensor) but no match pins its pose (score {match.score:.3f}): a further scan is "
                                 f"necessary")
    if not match.found:
        detail = (f"nothing that is the part near its nominal pose (nominal search: score {match.score:.3f}, not "
                  f"found; free search: "
                  f"{'nothing' if free is None or not free.found else f'score {free.score:.3f} elsewhere'})")
        if absences + 1 >= config.absent_views:
            return Ruling(ABSENT, detail, status=MISSING, of_view=False,
                          reason=f"the part is missing: {absences + 1} views saw nothing that is the part near its "
                                 f"nominal pose")
        return Ruling(ABSENT, detail)
    return Ruling(LOW_SCORE, f"match score {match.score:.3f} < {config.min_score:g}: a further scan is necessary")


def conclusion(attempts: list[Attempt], ambiguous: list[tuple[int, object, float]], absences: int, config,
               facts: PartFacts) -> tuple[str, str, str]:
    """(status, reason, twin in words) of an inspection whose views gave no verdict.

    Args:
        attempts: every view tried.
        ambiguous: (rank, twin, margin) of the views that could not tell the part from a twin.
        absences: the views that saw nothing of the part.
    """
    outcomes = ", ".join(f"#{a.rank}: {a.outcome}" for a in attempts) or "no views"
    if ambiguous:
        rank, twin, margin = max(ambiguous, key=lambda a: a[2] if math.isfinite(a[2]) else -1.0)
        return UNDETERMINED, (f"this view cannot tell the part from its {twin.angle_deg:.0f} deg twin about "
                              f"{twin.axis_words()} (margin {margin:.3f}, view #{rank}; a view must reach "
                              f"{tell_margin(facts.to_tell):.3f}; {outcomes})"), twin.words()
    if absences and not any(a.outcome == LOW_SCORE for a in attempts):
        return MISSING, (f"the part is missing: the views scanned saw nothing that is the part near its nominal pose "
                         f"({outcomes})"), ""
    return UNDETERMINED, (f"none of the {len(attempts)} views tried gave a match scoring at least {config.min_score:g} "
                          f"({outcomes})"), ""


def _judgement(measurement, facts: PartFacts, config, estimate: Callable, X_WP: np.ndarray, score: float, what: str,
               margin: float) -> Ruling:
    """The ruling on a pose X_WP found in the measurement's judged cloud: both deviations, the
    fixture-referenced one judged when the fixture constrained the correction; TWIN (the next
    view) when the match's margin cannot tell the part from a twin (`twins.told_apart`)."""
    tol, twins = config.tolerance, facts.to_tell
    turned = _twin_at(facts, config, X_WP)
    if twins and not told_apart(margin, twins):
        twin = turned or min(twins, key=lambda t: t.telling)
        detail = (f"this view cannot tell the part from its {twin.angle_deg:.0f} deg twin about {twin.axis_words()} "
                  f"(margin {margin:.3f} < {tell_margin(twins):.3f}; {what})")
        return Ruling(TWIN, detail, pose_list(X_WP), twin=twin, margin=margin)
    measured = estimate(X_WP)
    base = _from_nominal(measured.X_WP_base, measured.covariance_base, measurement.p_Wc, facts, config)
    fixture = None
    if measured.X_WP_fixture is not None:
        fixture = _from_nominal(measured.X_WP_fixture, measured.covariance_fixture, measurement.p_Wc, facts, config)
    dev = fixture or base
    status, reason = judge(dev, tol.translation_mm, tol.rotation_deg, config.uncertainty_sigmas)
    if turned is not None:
        reason = (f"the part is turned {turned.words()}: it is its twin, which this view tells apart (margin "
                  f"{margin:.3f}); {reason}")
    if measurement.reference != FIXTURE and measurement.fixture is not None:
        reason += f"; measured in the base frame: {measurement.fixture.reason}"
    detail = f"{what}: deviation {dev.distance_mm:.2f} mm, {dev.angle_deg:.2f} deg ({measurement.reference})"
    judged = dict(deviation=dev, deviation_fixture=fixture, deviation_base=base, reference=measurement.reference,
                  fixture=fixture_summary(measurement.fixture),
                  X_WP_estimated=pose_list(X_WP if fixture is not None else measured.X_WP_base),
                  twin="" if turned is None else turned.words())
    return Ruling(MATCHED, detail, pose_list(X_WP), status, reason, score, judged=judged)


def _twin_at(facts: PartFacts, config, X_WP: np.ndarray):
    """The twin (not exact) whose pose X_WPn S the estimate X_WP (4, 4) is at, within the
    tolerances; None if none."""
    tol = config.tolerance
    return next((t for t in facts.to_tell if within_tolerance(deviation(facts.X_WP_nominal @ t.S, X_WP),
                                                              tol.translation_mm, tol.rotation_deg)), None)


def _from_nominal(X_WPe: np.ndarray, covariance, p_Wc, facts: PartFacts, config) -> Deviation:
    """The deviation of X_WPe from the nominal pose the part cannot be told from (modulo its exact
    symmetries), the floor widened by that symmetry's residual and by the matcher's bias."""
    X_eq = nearest_equivalent(facts.X_WP_nominal, X_WPe, facts.exact_symmetries)
    residual_m = next((t.residual_m for t in facts.twins if t.exact and np.allclose(facts.X_WP_nominal @ t.S, X_eq)),
                      0.0)
    # The matcher's bias is a surface displacement: over the part's radius, an angle too.
    systematic_deg = max(config.systematic_deg, math.degrees(1e-3 * config.systematic_mm / facts.radius_m))
    floor_mm = math.hypot(config.systematic_mm, 1e3 * residual_m)
    floor_deg = math.hypot(systematic_deg, math.degrees(residual_m / facts.radius_m))
    return deviation(X_eq, X_WPe, covariance, p_Wc, floor_mm, floor_deg)


def _unpinned(measurement, free, what: str) -> Ruling:
    """A part on its place whose best pose, the free search's far from the nominal, does not beat
    its rivals (margin <= 0: another pose far from it, or its twin, lays as much of the part on the
    scan): fail, without a deviation (no number it cannot stand by: a turned bracket's half-fit
    37.7 mm off where it is 25.5 mm and 180 deg off)."""
    return Ruling(MATCHED, f"{what}; its pose does not beat its rivals (margin {free.margin:.3f})",
                  pose_list(free.X_CP), FAIL,
                  f"the part is there but not at its nominal pose: {what}, but that pose does not beat its rivals "
                  f"(margin {free.margin:.3f} <= 0); no match pins the pose it is at (no deviation measured)",
                  free.score,
                  judged=dict(reference=measurement.reference, fixture=fixture_summary(measurement.fixture)))


def _contradicted(measurement) -> Ruling:
    """A part whose surface is there but whose nominal pose free space rules out: fail, without a
    deviation (the view that rules the pose out does not pin the pose there is)."""
    c = measurement.contradiction
    if c.contradicted:
        seen = (f"the sensor saw through {100 * c.share:.0f} % of {c.which} ({c.count} samples) at its nominal "
                f"pose, beyond any pose within the tolerances")
    else:
        seen = (f"this view would pin its nominal pose (constraint {c.expected_constraint:.4f}), but nothing near "
                f"that pose fits the scan (nominal search score {measurement.match.score:.3f})")
    return Ruling(MATCHED, seen, [], FAIL, f"the part is there but not at its nominal pose: {seen}; no match pins the "
                                           f"pose it is at (no deviation measured)", measurement.match.score,
                  judged=dict(reference=measurement.reference, fixture=fixture_summary(measurement.fixture)))
