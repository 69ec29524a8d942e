"""Reachability of a sensor pose: Drake inverse kinematics with joint limits and clearance.

A sensor pose X_WS is reachable when some joint vector q within the Panda's joint limits puts
the sensor frame S within `position_tolerance_m` and `orientation_tolerance_deg` of X_WS while
every pair of robot and scene geometries (robot links, flange and camera housing against the
scene, the part and each other, minus the SRDF's disabled pairs) stays at least
`min_distance_m` apart.

The check, cheapest first:
1. a sound reach bound: the sensor can be no farther from the shoulder (panda_joint2) than
   the sum of the arm's link offsets plus |p_ES|; beyond it -> "out of workspace";
2. IK (`planning.ik`) without the clearance constraint from the home configuration, then from `restarts`
   random initial guesses, until one succeeds. If none does, the pose cannot be met even
   through collisions: IK on the position alone tells "joint limits" (the orientation cannot be
   met) from "out of workspace";
3. a solution is accepted only after forward kinematics and an exact distance query confirm it
   (pose within the tolerances, clearance at least `min_distance_m`);
4. else the IK with the clearance constraint, from that collision-blind solution and from the
   other initial guesses; if all fail -> "collision".
Random initial guesses are seeded by the scenario seed and the target pose, so the answer does
not depend on the order of the calls.
"""

from __future__ import annotations

import logging
import time
import zlib
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram

from bestview_drake.geometry.poses import pose_error
from bestview_drake.lifetimes import owned
from bestview_drake.planning.ik import IkProgram
from bestview_drake.scenario import ReachabilityConfig
from bestview_drake.station.panda import ARM_JOINTS

_log = logging.getLogger(__name__)

REACHABLE = "reachable"
OUT_OF_WORKSPACE = "out of workspace"
COLLISION = "collision"
JOINT_LIMITS = "joint limits"


@dataclass(frozen=True)
class Reachability:
    """The answer of one reachability check.

    Fields:
        reachable: whether a valid joint vector was found.
        reason: REACHABLE, OUT_OF_WORKSPACE, COLLISION or JOINT_LIMITS.
        q: the Panda's 7 joint angles (radians) when reachable, else None.
        position_error_m, orientation_error_deg: |X_WS(q) - target| of the solution (NaN if none).
        min_distance_m: the smallest signed distance between checked geometry pairs at q (NaN if none).
        solves: how many IK programs were solved.
        time_s: wall time of the check.
    """

    reachable: bool
    reason: str
    q: np.ndarray | None
    position_error_m: float
    orientation_error_deg: float
    min_distance_m: float
    solves: int
    time_s: float


class ReachabilityChecker:
    """Checks sensor poses against the station's plant.

    Args:
        diagram: the station (`make_station`); its plant and scene graph answer the queries.
            A station without renderer is much faster: see `reachability_checker`.
        config: tolerances, clearance and restarts.
        q_home: the first initial guess, 7 angles in radians.
        seed: seeds the random restarts (combined with each target pose).
    """

    def __init__(self, diagram: Diagram, config: ReachabilityConfig, q_home, seed: int = 0):
        if diagram.HasInputPort("panda.position"):
            raise ValueError("ReachabilityChecker needs a station built without position_input")
        self._diagram = diagram
        self._plant: MultibodyPlant = diagram.GetSubsystemByName("plant")
        self._context: Context = owned(diagram.CreateDefaultContext())
        self._plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._config = config
        self._q_home = np.asarray(q_home, dtype=float)
        self._seed = seed
        self._sensor_frame = self._plant.GetFrameByName("depth")
        self._lower = self._plant.GetPositionLowerLimits()
        self._upper = self._plant.GetPositionUpperLimits()
        self._p_W_shoulder, self._reach_bound = self._reach_sphere()
        args = (self._plant, self._plant_context, self._sensor_frame, config.position_tolerance_m,
                config.orientation_tolerance_deg)
        self._full = IkProgram(*args, min_distance_m=config.min_distance_m)
        self._no_clearance = IkProgram(*args)
        self._position_only = IkProgram(*args, orientation=False)

    @property
    def reach_bound_m(self) -> float:
        """The largest possible distance of the sensor origin from the shoulder, metres."""
        return self._reach_bound

    def check(self, X_WS: RigidTransform) -> Reachability:
        """Whether the sensor can be placed at X_WS; see the module docstring."""
        start = time.perf_counter()
        distance = np.linalg.norm(X_WS.translation() - self._p_W_shoulder)
        if distance > self._reach_bound:
            return self._unreachable(OUT_OF_WORKSPACE, 0, start)
        guesses = self._initial_guesses(X_WS)
        # The pose without clearance first: cheap, and most solutions clear the scene anyway.
        # If the pose cannot be met even through collisions, the full program is pointless, and
        # the position alone tells workspace from joint limits.
        q_free, solves = None, 0
        for q0 in guesses:
            ok, q = self._no_clearance.solve(X_WS, q0)
            solves += 1
            if ok:
                q_free = q
                break
        if q_free is None:
            reached = False
            for q0 in guesses[:2]:
                solves += 1
                if self._position_only.solve(X_WS, q0)[0]:
                    reached = True
                    break
            return self._unreachable(JOINT_LIMITS if reached else OUT_OF_WORKSPACE, solves, start)
        figures = self._accept(q_free, X_WS)
        if figures is not None:
            return Reachability(True, REACHABLE, q_free, *figures, solves, time.perf_counter() - start)
        for q0 in [q_free, *guesses]:  # Near the collision-blind solution first.
            ok, q = self._full.solve(X_WS, q0)
            solves += 1
            figures = self._accept(q, X_WS) if ok else None
            if figures is not None:
                return Reachability(True, REACHABLE, q, *figures, solves, time.perf_counter() - start)
        return self._unreachable(COLLISION, solves, start)

    def sensor_pose_at(self, q: np.ndarray) -> RigidTransform:
        """X_WS by forward kinematics at the joint vector q."""
        self._plant.SetPositions(self._plant_context, q)
        return self._sensor_frame.CalcPoseInWorld(self._plant_context)

    def min_distance_at(self, q: np.ndarray) -> float:
        """The smallest signed distance between unfiltered geometry pairs at q, metres."""
        self._plant.SetPositions(self._plant_context, q)
        query = self._plant.get_geometry_query_input_port().Eval(self._plant_context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=1.0)
        return min((pair.distance for pair in pairs), default=np.inf)

    def _initial_guesses(self, X_WS: RigidTransform) -> list[np.ndarray]:
        key = np.round(np.concatenate([X_WS.translation(), X_WS.rotation().matrix().ravel()]), 6)
        rng = np.random.default_rng([self._seed, zlib.crc32(key.tobytes())])
        randoms = [rng.uniform(self._lower, self._upper) for _ in range(self._config.restarts)]
        return [self._q_home, *randoms]

    def _accept(self, q: np.ndarray, X_WS: RigidTransform) -> tuple[float, float, float] | None:
        """(position error m, angle error deg, clearance m) of a solution that meets every
        constraint by forward kinematics and an exact distance query, else None."""
        if np.any(q < self._lower - 1e-6) or np.any(q > self._upper + 1e-6):
            return None
        position_error, angle_error = pose_error(self.sensor_pose_at(q), X_WS)
        if position_error > self._config.position_tolerance_m or angle_error > self._config.orientation_tolerance_deg:
            return None
        min_distance = self.min_distance_at(q)
        if min_distance < self._config.min_distance_m * 0.99:
            return None
        return position_error, angle_error, min_distance

    def _unreachable(self, reason: str, solves: int, start: float) -> Reachability:
        nan = float("nan")
        return Reachability(False, reason, None, nan, nan, nan, solves, time.perf_counter() - start)

    def _reach_sphere(self) -> tuple[np.ndarray, float]:
        """The shoulder (origin of panda_joint2) in W and the sound reach bound (metres)."""
        plant, context = self._plant, self._plant_context
        plant.SetPositions(context, self._q_home)
        joint2 = plant.GetJointByName(ARM_JOINTS[1])
        p_W_shoulder = joint2.frame_on_child().CalcPoseInWorld(context).translation()
        bound = 0.0
        for name in ARM_JOINTS[2:]:
            bound += np.linalg.norm(
                plant.GetJointByName(name).frame_on_parent().GetFixedPoseInBodyFrame().translation())
        link7 = plant.GetBodyByName("panda_link7").body_frame()
        bound += np.linalg.norm(self._sensor_frame.CalcPose(context, link7).translation())
        return p_W_shoulder, bound + self._config.position_tolerance_m


def reachability_checker(scenario, cache_dir=None, *, assets=None) -> ReachabilityChecker:
    """A checker on its own station without renderer or camera, built from `assets` (the
    station's files, `station.assets.prepare_assets`; None: prepared here).

    A renderer makes every pose update of the scene graph dearer (the render engine's poses are
    updated with the proximity ones), so IK on a render-free station is about 3x faster.
    """
    from bestview_drake.station.builder import make_station

    diagram = make_station(scenario, assets=assets, cache_dir=cache_dir, render=False)
    return ReachabilityChecker(diagram, scenario.reachability, scenario.robot.q_home, scenario.seed)

