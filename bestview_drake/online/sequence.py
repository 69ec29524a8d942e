"""The inspection sequence (thesis figure 5.1): map, then views best first until one can be judged.

    reader ─► mapping (OctoMap along the scan trajectory) ─► for each view, best first:
        IK of the view (known cell)  ─ unreachable ─► next view
        goal clear of the OctoMap? else IK with the OctoMap ─ none: blocked ─► next view
        OMPL path from the current joints ─ none ───► next view
        execute (the robot stops on contact) ─ stopped ─► undetermined, stop
        capture, match the part      ─ score < min_score ─► next view ("a further scan is necessary")
        deviation from the nominal pose ─► pass / fail
    no view left (or max_views tried) ─► undetermined

The sequence is a loop over Drake systems: the cell behind the `Robot` and `Camera` interfaces
(for the twin, a diagram of JointPathPlayer, station and CollisionMonitor) and the SurfaceMatcher,
whose inputs each scan is fixed on. It knows the cell only as the scenario describes it (the CAD)
and through those interfaces: it never sees the truth.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from bestview_drake.config import Scenario, pose
from bestview_drake.online.config import InspectionConfig
from bestview_drake.online.mapping import ObstacleMap, build_obstacle_map
from bestview_drake.online.motion import plan_motion
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import PlannedView
from bestview_drake.online.twin import Camera, Capture, Execution, Robot
from bestview_drake.online.verdict import (
    BLOCKED, FAIL, LOW_SCORE, MATCHED, NO_PATH, PASS, STOPPED, UNDETERMINED, UNREACHABLE,
    Attempt, Verdict, deviation, pose_list, within_tolerance,
)

_log = logging.getLogger(__name__)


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


def _match(matcher, context, capture: Capture):
    """The SurfaceMatcher's match of a capture (the world-frame cloud and the sensor pose fixed on its inputs)."""
    from pydrake.perception import PointCloud

    cloud = PointCloud(len(capture.p_WQ))
    cloud.mutable_xyzs()[:] = capture.p_WQ.T
    matcher.GetInputPort("point_cloud").FixValue(context, cloud)
    matcher.GetInputPort("X_WS").FixValue(context, capture.X_WS)
    return matcher.GetOutputPort("match").Eval(context)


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
    from bestview_drake.systems.surface_matcher import SurfaceMatcher

    start = time.perf_counter()
    X_WP_nominal = pose(scenario.part.X_WP).GetAsMatrix4()
    matcher = SurfaceMatcher(model, scenario.matching, X_WP_nominal if config.use_roi else None)
    matcher_context = matcher.CreateDefaultContext()
    tol = config.tolerance

    obstacle_map = build_obstacle_map(robot, camera, scene, config)
    executions = list(obstacle_map.executions)
    if on_map is not None:
        on_map(obstacle_map)
    attempts: list[Attempt] = []
    capture = None

    def verdict(status: str, reason: str, dev=None, score=math.nan, rank=0, X_WP_est=None) -> Inspection:
        result = Verdict(
            status=status, reason=reason, deviation=dev,
            translation_tolerance_mm=tol.translation_mm, rotation_tolerance_deg=tol.rotation_deg,
            score=float(score), view_rank=rank, X_WP_nominal=pose_list(X_WP_nominal),
            X_WP_estimated=[] if X_WP_est is None else pose_list(X_WP_est), attempts=attempts,
            octomap=obstacle_map.summary, contacts=sum(e.contacts for e in executions),
            executed_configurations=sum(e.configurations for e in executions),
            wall_time_s=time.perf_counter() - start,
        )
        _log.info("verdict: %s", result.summary())
        return Inspection(result, obstacle_map, capture, executions)

    stopped = obstacle_map.stopped
    if stopped is not None:
        return verdict(UNDETERMINED, f"the robot stopped on the scan trajectory ({stopped.reason}); nothing inspected")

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
        match = _match(matcher, matcher_context, capture)
        if on_scan is not None:
            on_scan(view, capture, match)
        attempt.score, attempt.match_time_s = float(match.score), float(match.time_s)
        if not match.found or match.score < config.min_score:
            attempt.outcome = LOW_SCORE
            attempt.detail = f"match score {match.score:.3f} < {config.min_score:g}: a further scan is necessary"
            _log.info("view %s: %s", view.label, attempt.detail)
            continue
        attempt.outcome, attempt.X_WP_estimated = MATCHED, pose_list(match.X_CP)
        dev = deviation(X_WP_nominal, match.X_CP)
        ok = within_tolerance(dev, tol.translation_mm, tol.rotation_deg)
        attempt.detail = f"deviation {dev.distance_mm:.2f} mm, {dev.angle_deg:.2f} deg"
        reason = (f"the part is within {tol.translation_mm:g} mm and {tol.rotation_deg:g} deg of its nominal pose"
                  if ok else f"the part is off its nominal pose by {dev.distance_mm:.2f} mm and {dev.angle_deg:.2f} deg "
                             f"(tolerances {tol.translation_mm:g} mm, {tol.rotation_deg:g} deg)")
        return verdict(PASS if ok else FAIL, reason, dev, match.score, view.rank, match.X_CP)

    tried = len(attempts)
    return verdict(UNDETERMINED, f"none of the {tried} views tried gave a match scoring at least {config.min_score:g} "
                                 f"({', '.join(f'#{a.rank}: {a.outcome}' for a in attempts) or 'no views'})")
