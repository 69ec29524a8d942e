"""How long the arm takes between views: each transition a joint path timed under the arm's
velocity, acceleration and jerk limits (issue 27).

A transition is a joint path (K, 7) from one view's configuration to the next, collision-free as
its caller planned it (`path_between`: the straight line when it is clear, else a planned path).
Its time is that of `hardware.trajectory.JointTrajectory`, the trajectory a real Franka executes
(rest-to-rest Ruckig profiles along the path's straight segments, every joint limit scaled by
`speed_factor`, the FR3's velocity envelope applied), so the plan's motion times are the ones the cell will see.

    motion_times(q (V + 1, 7), arm, speed_factor, path_between)  -> (V + 1, V + 1) seconds, inf: no path
    path_time(path (K, 7), arm, speed_factor)                      -> seconds

Radians, seconds. Row and column 0 are home in the route's convention (`optimization.route`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bestview_drake.hardware.trajectory import JointTrajectory
from bestview_drake.station.arms import ArmSpec

#: A planner of collision-free joint paths: (q_a (7,), q_b (7,)) -> (K, 7) from q_a to q_b, or None.
PathPlanner = Callable[[np.ndarray, np.ndarray], "np.ndarray | None"]


def straight_path(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """The straight joint-space line from q_a to q_b, (2, 7) (no collision check)."""
    return np.vstack([np.asarray(q_a, dtype=float), np.asarray(q_b, dtype=float)])


def path_time(path: np.ndarray, arm: ArmSpec, speed_factor: float) -> float:
    """The time of a joint path (K, 7) executed as `JointTrajectory` does, seconds (0 for K = 1).

    Raises:
        JointLimitError: a waypoint beyond the arm's position limits.
    """
    trajectory = JointTrajectory(path, arm.velocity, arm.acceleration, arm.jerk, speed_factor, arm.lower, arm.upper,
                                 arm.envelope)  # the FR3's position-based velocity limits, as its driver
    return trajectory.duration


def motion_times(q: np.ndarray, arm: ArmSpec, speed_factor: float,
                 path_between: PathPlanner = straight_path) -> tuple[np.ndarray, dict]:
    """The motion times between every pair of configurations and the paths they time.

    Args:
        q: (V + 1, 7) configurations, radians: home first, then the views.
        arm: the arm's limits (`station.arms.ARMS[robot.model]`).
        speed_factor: (0, 1], of every limit.
        path_between: the collision-free path from one configuration to another, or None where
            there is none; asked once per unordered pair, the reverse path taken backwards
            (a rest-to-rest trajectory takes as long both ways).

    Returns:
        times: (V + 1, V + 1) seconds, 0 on the diagonal, inf where there is no path.
        paths: {(i, j): (K, 7)} for i < j with a path (the path from j to i is its reverse).
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != len(arm.lower):
        raise ValueError(f"expected configurations of shape (V + 1, {len(arm.lower)}), got {q.shape}")
    n = len(q)
    times = np.zeros((n, n))
    paths = {}
    for i in range(n):
        for j in range(i + 1, n):
            path = path_between(q[i], q[j])
            if path is None:
                times[i, j] = times[j, i] = np.inf
                continue
            path = np.asarray(path, dtype=float)
            if not (np.allclose(path[0], q[i]) and np.allclose(path[-1], q[j])):
                raise ValueError(f"path_between({i}, {j}) returned a path that does not join the two configurations")
            paths[(i, j)] = path
            times[i, j] = times[j, i] = path_time(path, arm, speed_factor)
    return times, paths
