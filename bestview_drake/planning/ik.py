"""The one inverse-kinematics program: the sensor frame S at a target pose X_WS.

Drake's `InverseKinematics` on the station's plant, solved with SNOPT:
- the joint limits;
- S's origin in a box around p_WS whose half diagonal is 90% of the position tolerance, and
  (optionally) R_WS within 90% of the orientation tolerance: the solver meets constraints only to
  its feasibility tolerance, so it aims inside them, and the caller confirms a solution by forward
  kinematics against the full tolerances;
- optionally a minimum distance between every unfiltered pair of geometries (the robot against
  the cell and itself; Drake's `MinimumDistanceLowerBoundConstraint`);
- at most `MAJOR_ITERATIONS` major iterations: a feasible target converges in a few tens, and
  the cap bounds the time spent on infeasible ones.

One program is built once and its target updated in place between solves (the reachability
check solves thousands); the planning scene builds one per target, on a context whose scene
graph holds the OctoMap's obstacles.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver

#: SNOPT's major iterations per solve.
MAJOR_ITERATIONS = 60

#: The IK aims this fraction inside each tolerance.
AIM_INSIDE = 0.9


class IkProgram:
    """The IK program for the sensor frame at targets X_WS.

    Args:
        plant: the station's MultibodyPlant.
        plant_context: its context (the program evaluates distances through it, so geometry
            added to the scene graph's context counts).
        sensor_frame: the frame S placed at the target.
        position_tolerance_m, orientation_tolerance_deg: how closely the target must be met.
        orientation: False: the position alone (tells "joint limits" from "out of workspace").
        min_distance_m: the clearance every pair keeps, metres; None: no clearance constraint.
        influence_distance_m: pairs farther apart than this are left out of the clearance
            constraint (Drake's influence distance; must exceed min_distance_m).
    """

    def __init__(self, plant, plant_context, sensor_frame, position_tolerance_m: float,
                 orientation_tolerance_deg: float, *, orientation: bool = True,
                 min_distance_m: float | None = None, influence_distance_m: float = 0.01):
        self._ik = InverseKinematics(plant, plant_context, with_joint_limits=True)
        self._plant, self._frame = plant, sensor_frame
        self._half = AIM_INSIDE * position_tolerance_m / np.sqrt(3.0)
        self._angle_rad = AIM_INSIDE * np.deg2rad(orientation_tolerance_deg)
        self._position = self._ik.AddPositionConstraint(
            sensor_frame, np.zeros(3), plant.world_frame(), -self._half * np.ones(3), self._half * np.ones(3)
        )
        self._orientation = None
        self._use_orientation = orientation
        if min_distance_m is not None:
            self._ik.AddMinimumDistanceLowerBoundConstraint(min_distance_m, influence_distance_m)
        self._solver = SnoptSolver()
        self._ik.prog().SetSolverOption(self._solver.solver_id(), "Major iterations limit", MAJOR_ITERATIONS)

    def solve(self, X_WS: RigidTransform, q0: np.ndarray) -> tuple[bool, np.ndarray]:
        """(whether SNOPT succeeded, the joint vector (nq,)) for the target X_WS from the initial
        guess q0 (nq,), radians."""
        prog = self._ik.prog()
        p = X_WS.translation()
        self._position.evaluator().UpdateLowerBound(p - self._half)
        self._position.evaluator().UpdateUpperBound(p + self._half)
        if self._use_orientation:
            if self._orientation is not None:
                prog.RemoveConstraint(self._orientation)
            self._orientation = self._ik.AddOrientationConstraint(
                self._plant.world_frame(), X_WS.rotation(), self._frame, RotationMatrix(), self._angle_rad,
            )
        prog.SetInitialGuess(self._ik.q(), np.asarray(q0, dtype=float))
        result = self._solver.Solve(prog)
        return result.is_success(), result.GetSolution(self._ik.q())
