"""The inspection sequence (thesis figure 5.1): map, then views best first until one can be judged.

    reader ─► mapping (OctoMap along the scan trajectory) ─► for each view, best first:
        IK of the view (known cell)  ─ unreachable ─► next view
        goal clear of the OctoMap? else IK with the OctoMap ─ none: blocked ─► next view
        OMPL path from the current joints ─ none ───► next view
        execute (the robot stops on contact) ─ stopped ─► undetermined, stop
        capture; measure (`measure.Measurer`): register on the fixture (or fall back to the
            base frame), the nominal search and the free search (in the nominal region)
        found near nominal, score >= min_score ─► judge (`verdict.judge`): pass / fail / undetermined,
            unless the free search's pose, far from it, fits better ─► judge that (a turned part)
        not near nominal, but the free search finds the part on its place ─► judge (a flipped part)
        the part's surface there, but its nominal pose ruled out (`measure.free_space_test`: the sensor
            saw through it, or the view would pin it and nothing near it fits) ─► fail, without a
            deviation (nothing pins the pose it is at)
        the part's surface there (`measure.Evidence`), but no match pins its pose ─► next view (not absent)
        nothing that is the part near its nominal pose ─► "absent"; absent_views of them ─► missing
        found near nominal, score < min_score ─► next view ("a further scan is necessary")
    no view left (or max_views tried) ─► missing if views were absent and none scored low, else undetermined

The sequence talks to the cell through the `Robot` and `Camera` interfaces (for the twin, a
diagram of JointPathPlayer, station and CollisionMonitor) and measures each scan with the pure
perception cores (`online.measure`). It knows the cell only as the scenario describes it (the
CAD) and through those interfaces: it never sees the truth.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from bestview_drake.geometry.poses import apply, pose_list
from bestview_drake.hardware.interfaces import Camera, Capture, Execution, Robot
from bestview_drake.online.mapping import ObstacleMap, build_obstacle_map
from bestview_drake.online.motion import plan_motion
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import PlannedView
from bestview_drake.online.verdict import (
    ABSENT,
    BLOCKED,
    FAIL,
    FIXTURE,
    LOW_SCORE,
    MATCHED,
    MISSING,
    NO_PATH,
    STOPPED,
    TWIN,
    UNDETERMINED,
    UNREACHABLE,
    Attempt,
    FixtureSummary,
    Verdict,
    deviation,
    judge,
    nearest_equivalent,
    within_tolerance,
)
from bestview_drake.perception.matcher import far_in_pose
from bestview_drake.perception.twins import tell_margin, told_apart
from bestview_drake.scenario import Scenario
from bestview_drake.scenario.inspection import InspectionConfig

_log = logging.getLogger(__name__)

#: A free match whose support is at least this share the fixture's CAD is a match on the fixture.
MAX_FIXTURE_SUPPORT = 0.5


@dataclass(frozen=True)
class Inspection:
    """What an inspection produced: the verdict, the map, the last scan and every motion."""

    verdict: Verdict
    obstacle_map: ObstacleMap
    capture: Capture | None
    executions: list[Execution]


def part_model(scenario: Scenario):
    """The surface model of the scenario's part (trained once, then cached)."""
    from bestview_drake.io.meshes import load_mesh
    from bestview_drake.perception.model import load_model

    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=source)
    return load_model(mesh, scenario.matching)


def _guesses(scenario: Scenario, q: np.ndarray, scene: PlanningScene, rank: int) -> list[np.ndarray]:
    """Initial guesses of the IK that clears the OctoMap: q, then seeded random configurations."""
    rng = np.random.default_rng([scenario.seed, rank])
    return [q, *(rng.uniform(scene.lower, scene.upper) for _ in range(scenario.reachability.restarts))]


def inspect(scenario: Scenario, views: list[PlannedView], robot: Robot, camera: Camera, *,
            config: InspectionConfig, scene: PlanningScene, reach_check: Callable, model,
            on_map: Callable[[ObstacleMap], None] | None = None,
            on_scan: Callable[[PlannedView, Capture, object], None] | None = None) -> Inspection:
    """Runs the inspection sequence (module docstring) and returns the verdict.

    Args:
        scenario: the cell as designed: the nominal part pose, the seed.
        views: the plan's views, best first (`reader.load_plan`).
        robot, camera: the cell's interfaces (the twin's, or hardware).
        config: the inspection settings.
        scene: the planning scene of the scenario (obstacles are added by the mapping).
        reach_check: X_WS -> Reachability (`ReachabilityChecker.check`, on the known cell).
        model: the part's surface model (`part_model`).
        on_map, on_scan: called with the map once it is built, and with each scan and its match.
    """
    from bestview_drake.online.measure import Measurer

    start = time.perf_counter()
    measurer = Measurer(scenario, model, config.fixture, config.use_roi)
    X_WP_nominal = measurer.X_WP_nominal
    tol = config.tolerance
    radius_m = float(np.max(np.linalg.norm(model.p_PD - model.p_PO, axis=1)))

    obstacle_map = build_obstacle_map(robot, camera, scene, config)
    executions = list(obstacle_map.executions)
    if on_map is not None:
        on_map(obstacle_map)
    attempts: list[Attempt] = []
    capture = None

    def verdict(status: str, reason: str, score=math.nan, rank=0, **judged) -> Inspection:
        """judged: the fields of a match judged (deviation, deviation_fixture, deviation_base,
        reference, fixture, X_WP_estimated)."""
        result = Verdict(
            status=status, reason=reason, deviation=judged.pop("deviation", None),
            translation_tolerance_mm=tol.translation_mm, rotation_tolerance_deg=tol.rotation_deg,
            score=float(score), view_rank=rank, X_WP_nominal=pose_list(X_WP_nominal),
            X_WP_estimated=judged.pop("X_WP_estimated", []), attempts=attempts,
            octomap=obstacle_map.summary, contacts=sum(e.contacts for e in executions),
            executed_configurations=sum(e.configurations for e in executions),
            wall_time_s=time.perf_counter() - start, uncertainty_sigmas=config.uncertainty_sigmas, **judged,
        )
        _log.info("verdict: %s", result.summary())
        return Inspection(result, obstacle_map, capture, executions)

    # The part's twins (near-symmetries that are not exact): a view must tell the part from them.
    twins = [t for t in measurer.twins if not t.exact]
    min_margin = tell_margin(twins)
    ambiguous: list[tuple[PlannedView, object, float]] = []  # (view, twin, margin) of views that cannot tell

    def twin_at(X_WP: np.ndarray):
        """The twin whose pose (X_WPn S) the estimate X_WP is at, within the tolerances; None if none."""
        return next((t for t in twins if within_tolerance(deviation(X_WP_nominal @ t.S, X_WP), tol.translation_mm,
                                                          tol.rotation_deg)), None)

    def judgement(view: PlannedView, measurement, X_WP: np.ndarray, score: float, what: str,
                  margin: float) -> Inspection | None:
        """The verdict of a pose X_WP found in the measurement's judged cloud: both deviations, the
        fixture-referenced one judged when the fixture constrained the correction. None when the
        view cannot tell the part from a twin (its match's margin under `twins.tell_margin`): the
        next view is tried."""
        turned = twin_at(X_WP) if twins else None
        if twins and not told_apart(margin, twins):
            twin = turned or min(twins, key=lambda t: t.telling)
            attempt = attempts[-1]
            attempt.outcome, attempt.X_WP_estimated = TWIN, pose_list(X_WP)
            attempt.detail = (f"this view cannot tell the part from its {twin.angle_deg:.0f} deg twin about "
                              f"{twin.axis_words()} (margin {margin:.3f} < {min_margin:.3f}; {what})")
            _log.info("view %s: %s", view.label, attempt.detail)
            ambiguous.append((view, twin, margin))
            return None
        estimate = measurer.estimate(measurement, X_WP)
        c = measurement.p_Wc

        def from_nominal(X_WPe: np.ndarray):
            """The deviation of X_WPe from the nominal pose the part cannot be told from (modulo its
            exact symmetries), the floor widened by that symmetry's residual."""
            X_eq = nearest_equivalent(X_WP_nominal, X_WPe, measurer.exact_symmetries)
            residual_m = next((t.residual_m for t in measurer.twins if t.exact and np.allclose(X_WP_nominal @ t.S, X_eq)),
                              0.0)
            # The matcher's bias is a surface displacement: over the part's radius, an angle too.
            systematic_deg = max(config.systematic_deg, math.degrees(1e-3 * config.systematic_mm / radius_m))
            floor = (math.hypot(config.systematic_mm, 1e3 * residual_m),
                     math.hypot(systematic_deg, math.degrees(residual_m / radius_m)))
            return X_eq, floor

        X_eq, floor = from_nominal(estimate.X_WP_base)
        base = deviation(X_eq, estimate.X_WP_base, estimate.covariance_base, c, *floor)
        fixture = None
        if estimate.X_WP_fixture is not None:
            X_eq, floor = from_nominal(estimate.X_WP_fixture)
            fixture = deviation(X_eq, estimate.X_WP_fixture, estimate.covariance_fixture, c, *floor)
        dev = fixture or base
        status, reason = judge(dev, tol.translation_mm, tol.rotation_deg, config.uncertainty_sigmas)
        if turned is not None:
            reason = (f"the part is turned {turned.words()}: it is its twin, which this view tells apart (margin "
                      f"{margin:.3f}); {reason}")
        if measurement.reference != FIXTURE and measurement.fixture is not None:
            reason += f"; measured in the base frame: {measurement.fixture.reason}"
        attempt = attempts[-1]
        attempt.outcome, attempt.X_WP_estimated = MATCHED, pose_list(X_WP)
        attempt.detail = f"{what}: deviation {dev.distance_mm:.2f} mm, {dev.angle_deg:.2f} deg ({measurement.reference})"
        return verdict(status, reason, score, view.rank, deviation=dev, deviation_fixture=fixture,
                       deviation_base=base, reference=measurement.reference,
                       fixture=fixture_summary(measurement.fixture),
                       X_WP_estimated=pose_list(X_WP if fixture is not None else estimate.X_WP_base),
                       twin="" if turned is None else turned.words())

    def unpinned(view: PlannedView, measurement, free, what: str) -> Inspection:
        """The verdict of a part on its place whose best pose, the free search's far from the
        nominal, does not beat its rivals (margin <= 0: another pose far from it, or its twin,
        lays as much of the part on the scan): fail, without a deviation (no number it cannot
        stand by: a turned bracket's half-fit 37.7 mm off where it is 25.5 mm and 180 deg off)."""
        attempt = attempts[-1]
        attempt.outcome, attempt.X_WP_estimated = MATCHED, pose_list(free.X_CP)
        attempt.detail = f"{what}; its pose does not beat its rivals (margin {free.margin:.3f})"
        return verdict(FAIL, f"the part is there but not at its nominal pose: {what}, but that pose does not beat "
                             f"its rivals (margin {free.margin:.3f} <= 0); no match pins the pose it is at (no "
                             f"deviation measured)", free.score, view.rank, reference=measurement.reference,
                       fixture=fixture_summary(measurement.fixture))

    def contradicted(view: PlannedView, measurement, score: float) -> Inspection:
        """The verdict of a part whose surface is there but whose nominal pose free space rules out:
        fail, without a deviation (the view that rules the pose out does not pin the pose there is)."""
        c = measurement.contradiction
        if c.contradicted:
            seen = (f"the sensor saw through {100 * c.share:.0f} % of {c.which} ({c.count} samples) at its nominal "
                    f"pose, beyond any pose within the tolerances")
        else:
            seen = (f"this view would pin its nominal pose (constraint {c.expected_constraint:.4f}), but nothing near "
                    f"that pose fits the scan (nominal search score {measurement.match.score:.3f})")
        attempt = attempts[-1]
        attempt.outcome, attempt.detail = MATCHED, seen
        return verdict(FAIL, f"the part is there but not at its nominal pose: {seen}; no match pins the pose it is "
                             f"at (no deviation measured)", score, view.rank, reference=measurement.reference,
                       fixture=fixture_summary(measurement.fixture))

    stopped = obstacle_map.stopped
    if stopped is not None:
        return verdict(UNDETERMINED, f"the robot stopped on the scan trajectory ({stopped.reason}); nothing inspected")

    absences = 0
    for view in views[: config.max_views]:
        record = view.record
        attempt = Attempt(view.rank, record.phi_deg, record.theta_deg, outcome="")
        attempts.append(attempt)
        reach = reach_check(view.X_WS)
        if not reach.reachable:
            attempt.outcome, attempt.detail = UNREACHABLE, f"the sensor cannot be placed there ({reach.reason})"
            _log.info("view %s: %s", view.label, attempt.detail)
            continue
        q_goal = reach.q
        blocking = scene.blocking_pair(q_goal)
        if blocking is not None:  # IK again, with the OctoMap's obstacles
            q_goal = scene.clear_configuration(view.X_WS, _guesses(scenario, reach.q, scene, view.rank),
                                               scenario.reachability.position_tolerance_m,
                                               scenario.reachability.orientation_tolerance_deg)
        if q_goal is None:
            attempt.outcome = BLOCKED
            attempt.detail = (f"no configuration of the view clears the OctoMap (IK solution: "
                              f"{blocking[0]} - {blocking[1]}, {1000 * blocking[2]:.1f} mm)")
            _log.info("view %s: %s", view.label, attempt.detail)
            continue
        plan = plan_motion(scene.is_valid, scene.lower, scene.upper, robot.joints(), q_goal, config.motion,
                           seed=scenario.seed + view.rank)
        attempt.planning_time_s = plan.planning_time_s
        if not plan.found:
            attempt.outcome, attempt.detail = NO_PATH, plan.reason
            _log.info("view %s: %s (%.2f s)", view.label, plan.reason, plan.planning_time_s)
            continue
        execution = robot.execute(plan.path)
        executions.append(execution)
        attempt.path_length_rad = plan.length_rad
        attempt.executed_configurations = execution.configurations
        attempt.min_clearance_m = execution.min_distance_m
        if not execution.completed:
            attempt.outcome, attempt.detail = STOPPED, execution.reason
            return verdict(UNDETERMINED, f"the robot stopped on its way to view #{view.rank}: {execution.reason}")
        capture = camera.capture()
        measured_at = time.perf_counter()
        measurement = measurer.measure(capture.p_WQ, capture.X_WS.GetAsMatrix4(), config.min_score)
        match = measurement.match
        if on_scan is not None:
            on_scan(view, capture, match)
        attempt.score, attempt.match_time_s = float(match.score), time.perf_counter() - measured_at
        attempt.reference = measurement.reference
        if measurement.fixture is not None:
            attempt.fixture_constraint = measurement.fixture.constraint
        free = measurement.free_match
        # The free match counts where it stands on the part's place and is not the fixture itself.
        free_here = (free is not None and free.found and free.score >= config.min_score and
                     np.linalg.norm(apply(free.X_CP, model.p_PO[None])[0] - measurement.p_Wc) <= radius_m and
                     measurement.free_on_fixture < MAX_FIXTURE_SUPPORT)
        if match.found and match.score >= config.min_score:
            if free_here and free.score > match.score and far_in_pose(free.X_CP, match.X_CP, model.diameter_m):
                # A pose far from the nominal one fits the scan better than the near-nominal fit
                # (a flipped or turned part whose mis-fit scores above min_score): a deviation.
                what = (f"the free search's pose fits better (score {free.score:.3f} against the nominal search's "
                        f"{match.score:.3f})")
                if not free.margin > 0 and not (twins and twin_at(free.X_CP) is not None):
                    return unpinned(view, measurement, free, what)
                # At a twin of the nominal pose (a six-bolt flange turned 60 deg) a margin this small
                # is a view that cannot tell: `judgement` passes it over, never a fail.
                judged = judgement(view, measurement, free.X_CP, free.score, what, free.margin)
            else:
                judged = judgement(view, measurement, match.X_CP, match.score, f"score {match.score:.3f}",
                                   match.margin)
            if judged is not None:
                return judged
            continue
        if free_here:
            # The part is on its place but far off in rotation (a flipped part): a deviation.
            what = f"not near its nominal pose; the free search's score {free.score:.3f}"
            if not free.margin > 0:
                return unpinned(view, measurement, free, what)
            judged = judgement(view, measurement, free.X_CP, free.score, what, free.margin)
            if judged is not None:
                return judged
            continue
        evidence = measurement.evidence
        present = evidence is not None and evidence.present(config.min_score)
        contradiction = measurement.contradiction
        if present and contradiction is not None and (
                contradiction.contradicted or
                (not match.found and contradiction.expected_constraint >= scenario.matching.min_constraint)):
            return contradicted(view, measurement, match.score)
        if not match.found and present:
            attempt.outcome = LOW_SCORE
            attempt.detail = (f"the part's surface is there ({100 * evidence.surface:.0f} % of what faces the sensor) "
                              f"but no match pins its pose (score {match.score:.3f}): a further scan is necessary")
            _log.info("view %s: %s", view.label, attempt.detail)
            continue
        if not match.found:
            absences += 1
            attempt.outcome = ABSENT
            attempt.detail = (f"nothing that is the part near its nominal pose (nominal search: score "
                              f"{match.score:.3f}, not found; free search: "
                              f"{'nothing' if free is None or not free.found else f'score {free.score:.3f} elsewhere'})")
            _log.info("view %s: %s", view.label, attempt.detail)
            if absences >= config.absent_views:
                return verdict(MISSING, f"the part is missing: {absences} views saw nothing that is the part near "
                                        f"its nominal pose")
            continue
        attempt.outcome = LOW_SCORE
        attempt.detail = f"match score {match.score:.3f} < {config.min_score:g}: a further scan is necessary"
        _log.info("view %s: %s", view.label, attempt.detail)

    tried = len(attempts)
    outcomes = ", ".join(f"#{a.rank}: {a.outcome}" for a in attempts) or "no views"
    if ambiguous:
        view, twin, margin = max(ambiguous, key=lambda a: a[2] if math.isfinite(a[2]) else -1.0)
        return verdict(UNDETERMINED, f"this view cannot tell the part from its {twin.angle_deg:.0f} deg twin about "
                                     f"{twin.axis_words()} (margin {margin:.3f}, view #{view.rank}; a view must reach "
                                     f"{min_margin:.3f}; {outcomes})", twin=twin.words())
    if absences and not any(a.outcome == LOW_SCORE for a in attempts):
        return verdict(MISSING, f"the part is missing: the views scanned saw nothing that is the part near its "
                                f"nominal pose ({outcomes})")
    return verdict(UNDETERMINED, f"none of the {tried} views tried gave a match scoring at least {config.min_score:g} "
                                 f"({outcomes})")


def fixture_summary(fit) -> FixtureSummary:
    """The verdict's summary of a fixture registration (`perception.fixture.FixtureFit`; None: off)."""
    if fit is None:
        return FixtureSummary()
    mm, deg = fit.correction()
    return FixtureSummary(status="registered" if fit.constrained else "fallback", reason=fit.reason,
                          inliers=fit.inliers, constraint=fit.constraint, rms_mm=1000 * fit.rms_m,
                          correction_mm=mm, correction_deg=deg, X_WR=pose_list(fit.rigid()) if fit.constrained else [],
                          depth_scale=fit.depth_scale if fit.constrained else math.nan)
