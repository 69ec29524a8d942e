"""The cell the page shows: one station (built once per cell by `station.builder.make_station`,
drawn in the page's Meshcat), the project's reachability checker and the part's matcher, and
what one view gives (`look`): the IK answer, the scan and the match, judged as the offline
evaluator judges it.

A `Cell` is built for one scenario; the page builds a new one only when the scene's pose
changes (the station welds the scene and the part). The sphere and the view change without
rebuilding: `ViewSphere` is plain data.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.lifetimes import owned
from bestview_drake.offline.evaluation import Outcome, judge_match
from bestview_drake.perception.model import part_model
from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.matcher import Match, match_surface, nominal_roi
from bestview_drake.planning.reachability import Reachability, reachability_checker
from bestview_drake.planning.reachability_cache import ReachabilityCache, cache_for
from bestview_drake.scenario import Scenario, pose
from bestview_drake.station.builder import camera_model, make_station
from bestview_drake.views import ViewSphere

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Look:
    """What one view gives. Lengths metres, angles radians unless named.

    Fields:
        X_WS: the sensor pose asked for.
        reach: the reachability answer (q, reason).
        p_WQ: (N, 3) the scan in the world frame (None when unreachable).
        match: the matcher's answer on it (None when unreachable).
        outcome: the match judged against the part's pose in the cell (ADD, errors, objective).
        times_s: seconds per stage: "ik", "scan" (render, D400 effects, cloud), "match".
    """

    X_WS: RigidTransform
    reach: Reachability
    p_WQ: np.ndarray | None
    match: Match | None
    outcome: Outcome | None
    times_s: dict[str, float]

    @property
    def total_s(self) -> float:
        return float(sum(self.times_s.values()))


class Cell:
    """The station, checker and matcher of one scenario's cell.

    Args:
        scenario: the loaded, checked scenario.
        meshcat: the page's Meshcat; the station draws the robot, scene and part in it.
        reach_cache: keep the reachability answers on disk (`planning.reachability_cache`).
    """

    def __init__(self, scenario: Scenario, meshcat=None, reach_cache: bool = True):
        tic = time.perf_counter()
        self.scenario = scenario
        self.station = make_station(scenario, meshcat)
        self.context = owned(self.station.CreateDefaultContext())
        self._plant = self.station.GetSubsystemByName("plant")
        self._panda = self._plant.GetModelInstanceByName("panda")
        self.checker = reachability_checker(scenario)
        self.cache: ReachabilityCache = cache_for(scenario, None) if reach_cache else ReachabilityCache(None)
        self.model = part_model(scenario)
        self._backend = make_backend(self.model, scenario.matching)
        self.X_WP = pose(scenario.part.X_WP).GetAsMatrix4()
        self._roi = nominal_roi(self.model, self.X_WP, scenario.matching) if scenario.planner.use_roi else None
        self.camera = camera_model(scenario)
        self.build_time_s = time.perf_counter() - tic
        _log.info("cell built in %.2f s", self.build_time_s)

    def show(self, q: np.ndarray | None = None) -> None:
        """Puts the arm at q (home when None) and publishes the station to Meshcat."""
        q = np.asarray(self.scenario.robot.q_home if q is None else q, dtype=float)
        self._plant.SetPositions(self._plant.GetMyMutableContextFromRoot(self.context), self._panda, q)
        self.station.ForcedPublish(self.context)

    def warm_up(self) -> float:
        """Renders and matches the home view once (the renderer's and the matcher's first calls
        are slow: compiled code loaded, buffers made), so the page's first update is not;
        returns the seconds it took."""
        tic = time.perf_counter()
        self.show()
        self.station.GetOutputPort("camera.point_cloud").Eval(self.context)
        # The part's own samples at its nominal pose, seen from above it: every stage of the
        # matcher runs (the home view may not see the part at all).
        X = self.X_WP
        p_WM = self.model.p_PD @ X[:3, :3].T + X[:3, 3]
        p_WV = p_WM.mean(axis=0) + np.array([0.0, 0.0, 0.5])
        match_surface(self.model, p_WM, None, p_WV, self.scenario.matching, self._roi, self._backend)
        return time.perf_counter() - tic

    def reach(self, X_WS: RigidTransform) -> Reachability:
        """The project's reachability check of X_WS, through the disk cache."""
        answer = self.cache.get(X_WS)
        if answer is None:
            answer = self.checker.check(X_WS)
            self.cache.put(X_WS, answer)
        return answer

    def look(self, X_WS: RigidTransform) -> Look:
        """IK to X_WS; where reachable the arm is moved there, the station's camera.point_cloud
        read (as `bestview sense`) and the part matched near its nominal pose (as the offline
        evaluator: `planner.use_roi`), the match judged against the part's pose."""
        times = {}
        tic = time.perf_counter()
        reach = self.reach(X_WS)
        times["ik"] = time.perf_counter() - tic
        if not reach.reachable:
            return Look(X_WS, reach, None, None, None, times)
        tic = time.perf_counter()
        self._plant.SetPositions(self._plant.GetMyMutableContextFromRoot(self.context), self._panda, reach.q)
        xyzs = self.station.GetOutputPort("camera.point_cloud").Eval(self.context).xyzs()
        X_WS_scan = self.station.GetOutputPort("camera.body_pose_in_world").Eval(self.context)
        p_WQ = np.ascontiguousarray(xyzs[:, np.all(np.isfinite(xyzs), axis=0)].T)
        times["scan"] = time.perf_counter() - tic
        tic = time.perf_counter()
        config, planner = self.scenario.matching, self.scenario.planner
        match = match_surface(self.model, p_WQ, None, X_WS_scan.translation(), config, self._roi, self._backend)
        outcome = judge_match(match, self.X_WP, self.model, planner)
        times["match"] = time.perf_counter() - tic
        return Look(X_WS_scan, reach, p_WQ, match, outcome, times)

    def sensor_pose(self, sphere: ViewSphere, phi_deg: float, theta_deg: float, roll_deg: float,
                    radius_m: float) -> RigidTransform:
        """X_WS of a view in degrees and metres on `sphere`."""
        return sphere.sensor_pose(math.radians(phi_deg), math.radians(theta_deg), math.radians(roll_deg), radius_m)

    def close(self) -> None:
        """Keeps the reachability answers found (the disk cache)."""
        self.cache.save()
