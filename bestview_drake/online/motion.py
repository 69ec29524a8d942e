"""Joint-space motion planning with OMPL (the library MoveIt plans with).

`plan_motion` plans from q_start to q_goal in the Panda's 7-D joint box:
1. the start and the goal must be valid (else "start in collision" / "goal blocked");
2. the straight segment, if valid, is the path;
3. else OMPL's planner (RRT-Connect by default, Kuffner and LaValle, ICRA 2000) searches within
   the time limit, every edge checked at a fixed joint-space resolution (OMPL's discrete motion
   validator: segments no longer than `resolution_rad`);
4. the path is shortcut (`PathSimplifier.reduceVertices`: random pairs of vertices joined when
   the segment between them is valid).

OMPL samples with its global RNG; `ompl.util.RNG.setSeed(seed)` before each plan resets the seed
generator, so the samplers made for that plan draw the same numbers every time. A plan is then
deterministic for a seed as long as it finishes within the time limit (RRT-Connect stops at its
first path). The asymptotically optimal planners run until the time limit and are not.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bestview_drake.hardware.interfaces import interpolate_path  # the robot's joint-space line, defined with it
from bestview_drake.scenario.inspection import PLANNERS, MotionConfig

_log = logging.getLogger(__name__)

FOUND = "found"
START_INVALID = "start in collision"
GOAL_BLOCKED = "goal blocked"
NO_PATH = "no path within the time limit"


@dataclass(frozen=True)
class MotionPlan:
    """The answer of one planning query.

    Fields:
        found: whether a valid path was found.
        reason: FOUND, START_INVALID, GOAL_BLOCKED or NO_PATH.
        path: (K, 7) waypoints, radians, start and goal included (None when not found); linear
            in joint space between them, every segment checked at the resolution.
        planning_time_s: wall time of the search and the shortcutting.
        planner_waypoints: waypoints of the planner's path before shortcutting (2 for the
            straight segment, 0 when not found).
        checks: validity checks the query made.
    """

    found: bool
    reason: str
    path: np.ndarray | None
    planning_time_s: float
    planner_waypoints: int
    checks: int

    @property
    def length_rad(self) -> float:
        """The joint-space length of the path (0 when not found)."""
        return path_length(self.path) if self.path is not None else 0.0


def path_length(path: np.ndarray) -> float:
    """Sum of the Euclidean joint-space lengths of the segments of a (K, 7) path, radians."""
    path = np.asarray(path, dtype=float)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def segment_valid(is_valid: Callable[[np.ndarray], bool], a: np.ndarray, b: np.ndarray, resolution_rad: float) -> bool:
    """Whether every configuration of the segment a-b at the resolution is valid (ends included)."""
    return all(is_valid(q) for q in interpolate_path(np.array([a, b]), resolution_rad))


def plan_motion(is_valid: Callable[[np.ndarray], bool], lower: np.ndarray, upper: np.ndarray,
                q_start: np.ndarray, q_goal: np.ndarray, config: MotionConfig, seed: int) -> MotionPlan:
    """A valid joint-space path from q_start to q_goal (see the module docstring).

    Args:
        is_valid: validity of a configuration (7,), e.g. `PlanningScene.is_valid`.
        lower, upper: (7,) joint limits, radians.
        q_start, q_goal: (7,) configurations, radians.
        config: planner, time limit, resolution, shortcutting.
        seed: seeds OMPL's sampling.
    """
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_WARN)  # OMPL writes its info messages to stdout
    try:
        return _plan(ob, og, ou, is_valid, lower, upper, q_start, q_goal, config, seed)
    finally:
        ou.setLogLevel(level)


def _plan(ob, og, ou, is_valid, lower, upper, q_start, q_goal, config: MotionConfig, seed: int) -> MotionPlan:
    start_time = time.perf_counter()
    checks = [0]

    def check(q) -> bool:
        checks[0] += 1
        return bool(is_valid(np.asarray(q, dtype=float)))

    def answer(found, reason, path=None, waypoints=0) -> MotionPlan:
        return MotionPlan(found, reason, path, time.perf_counter() - start_time, waypoints, checks[0])

    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    if not check(q_start):
        return answer(False, START_INVALID)
    if not check(q_goal):
        return answer(False, GOAL_BLOCKED)
    if segment_valid(check, q_start, q_goal, config.resolution_rad):
        return answer(True, FOUND, np.array([q_start, q_goal]), 2)

    dimension = len(q_start)
    space = ob.RealVectorStateSpace(dimension)
    bounds = ob.RealVectorBounds(dimension)
    for i in range(dimension):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda state: check([state[i] for i in range(dimension)]))
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(config.resolution_rad / space.getMaximumExtent())
    _seed_ompl(ou, seed)
    planner = _planner(og, info, config.planner)
    planner.setRange(config.range_rad)
    setup.setPlanner(planner)
    start, goal = info.allocState(), info.allocState()
    for i in range(dimension):
        start[i], goal[i] = float(q_start[i]), float(q_goal[i])
    setup.setStartAndGoalStates(start, goal)
    setup.solve(config.time_limit_s)
    if not setup.haveExactSolutionPath():
        return answer(False, NO_PATH)
    path = setup.getSolutionPath()
    waypoints = path.getStateCount()
    simplifier = og.PathSimplifier(info)
    if config.shortcut_steps > 0:
        simplifier.reduceVertices(path, config.shortcut_steps, 0, 0.33)
    states = np.array([[path.getState(k)[i] for i in range(dimension)] for k in range(path.getStateCount())])
    states[0], states[-1] = q_start, q_goal
    return answer(True, FOUND, states, waypoints)


def _planner(og, info, name: str):
    if name not in PLANNERS:
        raise ValueError(f"unknown planner {name!r}: expected one of {', '.join(PLANNERS)}")
    return getattr(og, name)(info)


def _seed_ompl(ou, seed: int) -> None:
    """Resets OMPL's seed generator (it logs an error once sampling has started: silenced here)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)  # OMPL reads 0 as "pick a seed"
    finally:
        ou.setLogLevel(level)
