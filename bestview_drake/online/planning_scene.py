"""The planning scene: the robot, the known cell (the scenario's CAD) and the OctoMap's obstacles.

A render-free station of the (nominal) scenario answers the collision queries of the motion
planner; the occupied voxels of the OctoMap, merged into boxes (`geometry.voxels.merge_voxels`), are
registered as anchored Box geometries in the scene graph's context, with their collisions
against the known cell filtered out (only the robot may collide with them). A configuration is
valid when it lies within the joint limits and every unfiltered pair of geometries involving the
robot (robot-cell, robot-obstacle, robot-robot minus the SRDF's disabled pairs) is at least the
margin apart (exact signed distances, Drake's `ComputeSignedDistancePairwiseClosestPoints`).

The same station tells which points are near the robot (the camera seeing the arm) and which are
near the known cell (`near_robot`, `near_known`), for the OctoMap's filters.
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.geometry import (
    Box,
    CollisionFilterDeclaration,
    GeometryInstance,
    GeometrySet,
    ProximityProperties,
    Role,
)
from pydrake.math import RigidTransform

from bestview_drake.geometry.poses import pose_error
from bestview_drake.lifetimes import owned
from bestview_drake.planning.ik import IkProgram
from bestview_drake.station.robot_geometry import robot_geometry_ids

_log = logging.getLogger(__name__)

#: A configuration whose clearance is within 1% under the margin still counts as clear, as in the
#: reachability check (its IK meets the clearance constraint to the solver's tolerance only).
MARGIN_SLACK = 0.99


class PlanningScene:
    """Collision queries on the known cell plus the obstacles of the OctoMap.

    Args:
        scenario: the scenario (the cell as designed; never the truth).
        margin_m: the clearance a valid configuration keeps, metres.
        cache_dir: the station's cache folder (default: the station's).
        assets: the station's files (`station.assets.prepare_assets`); None: prepared here.
    """

    def __init__(self, scenario, margin_m: float, cache_dir=None, *, assets=None):
        from bestview_drake.station.builder import make_station

        self._diagram = make_station(scenario, assets=assets, cache_dir=cache_dir, render=False)
        self._plant = self._diagram.GetSubsystemByName("plant")
        self._scene_graph = self._diagram.GetSubsystemByName("scene_graph")
        self._context = owned(self._diagram.CreateDefaultContext())
        self._plant_context = self._plant.GetMyMutableContextFromRoot(self._context)
        self._sg_context = self._scene_graph.GetMyMutableContextFromRoot(self._context)
        self._panda = self._plant.GetModelInstanceByName("panda")
        self._sensor_frame = self._plant.GetFrameByName("depth")
        self.margin_m = float(margin_m)
        self.lower = self._plant.GetPositionLowerLimits()
        self.upper = self._plant.GetPositionUpperLimits()
        self.checks = 0
        inspector = self._query().inspector()
        proximity = set(inspector.GetGeometryIds(GeometrySet(inspector.GetAllGeometryIds()), Role.kProximity))
        self._robot_ids = set(robot_geometry_ids(self._plant, inspector))
        self._known_ids = proximity - self._robot_ids
        self._obstacle_ids: list = []
        self._robot_spheres = _bounding_spheres(self._plant, inspector, self._robot_ids)

    @property
    def station(self):
        """The known cell's station (render-free), for other queries on it (IK: a
        `ReachabilityChecker` with its own context, which the OctoMap's boxes do not enter)."""
        return self._diagram

    @property
    def obstacle_count(self) -> int:
        """How many obstacle boxes are registered."""
        return len(self._obstacle_ids)

    def set_obstacles(self, lower_W: np.ndarray, upper_W: np.ndarray) -> None:
        """Replaces the obstacles by the axis-aligned boxes [lower_W, upper_W] (M, 3), metres."""
        source = self._plant.get_source_id()
        for geometry_id in self._obstacle_ids:
            self._scene_graph.RemoveGeometry(self._sg_context, source, geometry_id)
        self._obstacle_ids = []
        world = self._scene_graph.world_frame_id()
        for index, (lo, hi) in enumerate(zip(np.asarray(lower_W, float), np.asarray(upper_W, float))):
            size = hi - lo
            instance = GeometryInstance(RigidTransform((lo + hi) / 2.0), Box(*size), f"octomap_obstacle_{index}")
            instance.set_proximity_properties(ProximityProperties())
            self._obstacle_ids.append(self._scene_graph.RegisterGeometry(self._sg_context, source, world, instance))
        if self._obstacle_ids:
            declaration = CollisionFilterDeclaration().ExcludeBetween(
                GeometrySet(self._obstacle_ids), GeometrySet(list(self._known_ids)))
            self._scene_graph.collision_filter_manager(self._sg_context).Apply(declaration)
        _log.debug("planning scene: %d obstacle boxes", len(self._obstacle_ids))

    def clearance(self, q: np.ndarray, max_distance_m: float | None = None) -> float:
        """The smallest signed distance between unfiltered pairs at q (metres; inf beyond max_distance_m).

        Args:
            q: the Panda's 7 joint angles, radians.
            max_distance_m: pairs farther apart are not computed (default: the margin).
        """
        self._plant.SetPositions(self._plant_context, self._panda, np.asarray(q, dtype=float))
        limit = self.margin_m if max_distance_m is None else max_distance_m
        pairs = self._query().ComputeSignedDistancePairwiseClosestPoints(max_distance=limit)
        return min((pair.distance for pair in pairs), default=np.inf)

    def is_valid(self, q: np.ndarray) -> bool:
        """Within the joint limits and at least the margin (less `MARGIN_SLACK`) from everything."""
        self.checks += 1
        q = np.asarray(q, dtype=float)
        if np.any(q < self.lower - 1e-9) or np.any(q > self.upper + 1e-9):
            return False
        return self.clearance(q) >= MARGIN_SLACK * self.margin_m

    def blocking_pair(self, q: np.ndarray) -> tuple[str, str, float] | None:
        """The names and distance of the closest pair under the margin at q, or None if q is clear."""
        self._plant.SetPositions(self._plant_context, self._panda, np.asarray(q, dtype=float))
        query = self._query()
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=self.margin_m)
        pairs = [p for p in pairs if p.distance < MARGIN_SLACK * self.margin_m]
        if not pairs:
            return None
        pair = min(pairs, key=lambda p: p.distance)
        inspector = query.inspector()
        return inspector.GetName(pair.id_A), inspector.GetName(pair.id_B), float(pair.distance)

    def clear_configuration(self, X_WS: RigidTransform, guesses: list[np.ndarray], position_tolerance_m: float,
                            orientation_tolerance_deg: float) -> np.ndarray | None:
        """A configuration that puts the sensor at X_WS and is valid here (obstacles included), or None.

        Inverse kinematics on this scene (`planning.ik` with the minimum-distance constraint, on
        this scene's context, so the OctoMap's boxes count), from each initial guess in turn; a
        solution is kept only if forward kinematics and `is_valid` confirm it.

        Args:
            X_WS: the sensor pose.
            guesses: initial configurations (7,), e.g. the solution on the known cell first.
            position_tolerance_m, orientation_tolerance_deg: how closely the pose must be met.
        """
        ik = IkProgram(self._plant, self._plant_context, self._sensor_frame, position_tolerance_m,
                       orientation_tolerance_deg, min_distance_m=self.margin_m, influence_distance_m=0.02)
        for q0 in guesses:
            ok, q = ik.solve(X_WS, q0)
            if not ok:
                continue
            distance_m, angle_deg = pose_error(self.sensor_pose(q), X_WS)
            if distance_m <= position_tolerance_m and angle_deg <= orientation_tolerance_deg and self.is_valid(q):
                return q
        return None

    def near_robot(self, p_WQ: np.ndarray, q: np.ndarray, distance_m: float) -> np.ndarray:
        """(N,) bool: which points p_WQ (N, 3) lie within distance_m of the robot at q.

        Points outside every robot body's bounding sphere (grown by distance_m) are answered
        without a distance query.
        """
        self._plant.SetPositions(self._plant_context, self._panda, np.asarray(q, dtype=float))
        p_WQ = np.asarray(p_WQ, dtype=float).reshape(-1, 3)
        candidate = np.zeros(len(p_WQ), dtype=bool)
        for body, p_BC, radius in self._robot_spheres:
            p_WC = self._plant.EvalBodyPoseInWorld(self._plant_context, body) @ p_BC
            candidate |= np.linalg.norm(p_WQ - p_WC, axis=1) <= radius + distance_m
        result = np.zeros(len(p_WQ), dtype=bool)
        if candidate.any():
            result[candidate] = self._near(p_WQ[candidate], distance_m, self._robot_ids)
        return result

    def near_known(self, p_WQ: np.ndarray, distance_m: float) -> np.ndarray:
        """(N,) bool: which points p_WQ (N, 3) lie within distance_m of the known cell (scene, part, extras)."""
        return self._near(p_WQ, distance_m, self._known_ids)

    def sensor_pose(self, q: np.ndarray) -> RigidTransform:
        """X_WS at q by forward kinematics."""
        self._plant.SetPositions(self._plant_context, self._panda, np.asarray(q, dtype=float))
        return self._sensor_frame.CalcPoseInWorld(self._plant_context)

    def _near(self, p_WQ: np.ndarray, distance_m: float, ids: set) -> np.ndarray:
        query = self._query()
        result = np.zeros(len(p_WQ), dtype=bool)
        for index, p in enumerate(np.asarray(p_WQ, dtype=float).reshape(-1, 3)):
            hits = query.ComputeSignedDistanceToPoint(p, threshold=distance_m)
            result[index] = any(hit.id_G in ids and hit.distance <= distance_m for hit in hits)
        return result

    def _query(self):
        return self._plant.get_geometry_query_input_port().Eval(self._plant_context)


def _bounding_spheres(plant, inspector, geometry_ids) -> list:
    """(body, centre p_BC (3,), radius) of a sphere around each geometry, in its body's frame."""
    from pydrake.geometry import Capsule, Convex, Cylinder, Mesh, Sphere

    spheres = []
    for geometry_id in geometry_ids:
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        X_BG = inspector.GetPoseInFrame(geometry_id)
        shape = inspector.GetShape(geometry_id)
        centre, radius = np.zeros(3), None
        if isinstance(shape, (Convex, Mesh)):
            hull = shape.GetConvexHull()
            vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
            centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
            radius = float(np.max(np.linalg.norm(vertices - centre, axis=1)))
        elif isinstance(shape, Box):
            radius = float(np.linalg.norm(shape.size()) / 2)
        elif isinstance(shape, Sphere):
            radius = float(shape.radius())
        elif isinstance(shape, (Cylinder, Capsule)):
            radius = float(np.hypot(shape.radius(), shape.length() / 2)
                           + (shape.radius() if isinstance(shape, Capsule) else 0))
        if radius is None:  # an unusual shape: every point is a candidate
            radius = np.inf
        spheres.append((body, X_BG @ centre, radius))
    return spheres
