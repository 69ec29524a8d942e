"""The inspection sequence (thesis figure 5.1): map, then views best first until one can be judged.

    reader ─► mapping (OctoMap along the scan trajectory) ─► for each view, best first:
        IK of the view (known cell)  ─ unreachable ─► next view
        goal clear of the OctoMap? else IK with the OctoMap ─ none: blocked ─► next view
        OMPL path from the current joints ─ none ───► next view
        execute (the robot stops on contact) ─ stopped ─► undetermined, stop
        capture; measure (`measure.Measurer`): register on the fixture (or fall back to the
            base frame), the nominal search and the free search (in the nominal region)
        the scan's rules (`verdict.view_ruling`, a pure function), in order:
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
        (`verdict.conclusion`)

The sequence talks to the cell through the `Robot` and `Camera` interfaces (for the twin, a
diagram of JointPathPlayer, station and CollisionMonitor) and measures each scan with the pure
perception cores (`perception.measure`). It knows the cell only as the scenario describes it (the
CAD) and through those interfaces: it never sees the truth.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bestview_drake.geometry.poses import pose_list
from bestview_drake.hardware.interfaces import Camera, Capture, Execution, Robot
from bestview_drake.online.mapping import ObstacleMap, build_obstacle_map
from bestview_drake.online.motion import plan_motion
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import PlannedView
from bestview_drake.online.verdict import conclusion, part_facts, view_ruling
from bestview_drake.online.verdict_file import (
    ABSENT,
    BLOCKED,
    NO_PATH,
    STOPPED,
    TWIN,
    UNDETERMINED,
    UNREACHABLE,
    Attempt,
    Verdict,
)
from bestview_drake.scenario import Scenario
from bestview_drake.scenario.inspection import InspectionConfig

_log = logging.getLogger(__name__)

@dataclass(frozen=True)
class Inspection:
    """What an inspection produced: the verdict, the map, the last scan and every motion."""

    verdict: Verdict
    obstacle_map: ObstacleMap
    capture: Capture | None
    executions: list[Execution]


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
        model: the part's surface model (`perception.model.part_model`).
        on_map, on_scan: called with the map once it is built, and with each scan and its match.
    """
    from bestview_drake.perception.measure import Measurer

    start = time.perf_counter()
    measurer = Measurer(scenario, model, config.fixture, config.use_roi)
    facts = part_facts(measurer, model, scenario.matching)
    tol = config.tolerance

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
            score=float(score), view_rank=rank, X_WP_nominal=pose_list(facts.X_WP_nominal),
            X_WP_estimated=judged.pop("X_WP_estimated", []), attempts=attempts,
            octomap=obstacle_map.summary, contacts=sum(e.contacts for e in executions),
            executed_configurations=sum(e.configurations for e in executions),
            wall_time_s=time.perf_counter() - start, uncertainty_sigmas=config.uncertainty_sigmas, **judged,
        )
        _log.info("verdict: %s", result.summary())
        return Inspection(result, obstacle_map, capture, executions)

    stopped = obstacle_map.stopped
    if stopped is not None:
        return verdict(UNDETERMINED, f"the robot stopped on the scan trajectory ({stopped.reason}); nothing inspected")

    absences = 0
    ambiguous: list[tuple[int, object, float]] = []  # (rank, twin, margin) of the views that cannot tell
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
        ruling = view_ruling(measurement, facts, config, lambda X_WP: measurer.estimate(measurement, X_WP), absences)
        attempt.outcome, attempt.detail = ruling.outcome, ruling.detail
        if ruling.X_WP_estimated:
            attempt.X_WP_estimated = ruling.X_WP_estimated
        if ruling.outcome == ABSENT:
            absences += 1
        if ruling.outcome == TWIN:
            ambiguous.append((view.rank, ruling.twin, ruling.margin))
        if ruling.status:
            rank = view.rank if ruling.of_view else 0
            return verdict(ruling.status, ruling.reason, ruling.score, rank, **ruling.judged)
        _log.info("view %s: %s", view.label, attempt.detail)

    status, reason, twin = conclusion(attempts, ambiguous, absences, config, facts)
    return verdict(status, reason, twin=twin)
