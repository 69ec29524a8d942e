"""A joint path as a time-optimal, jerk-limited trajectory that stays on the path (ruckig).

The workflows plan and check a path (K, 7) as straight lines in joint space between its
waypoints (`interfaces.Robot.execute`). `JointTrajectory` follows exactly those lines: the
waypoints that lie on one line are merged, and each remaining segment a -> b is q = a + s (b - a)
with s(t) one Ruckig profile from rest (s = 0) to rest (s = 1) under the limits of s that the
joints' impose (v_s = min_i v_i / |b_i - a_i|, the same for acceleration and jerk): jerk-limited
and time-optimal on that line under the arm's limits times the speed factor (Berscheid and Kroeger, "Jerk-limited Real-time Trajectory
Generation with Arbitrary Target States", RSS 2021). Blending through the corners would leave the
checked lines; stopping at them costs a fraction of a second per corner of a shortcut path.

Units: radians, seconds. `at(t)` gives q (7,), `duration` the whole time; a path beyond the joint
limits is refused before any profile is made (`JointLimitError`).
"""

from __future__ import annotations

import numpy as np

#: Waypoints within this of the line through their neighbours are merged, radians.
COLLINEAR_RAD = 1e-6


class JointLimitError(ValueError):
    """A waypoint beyond the arm's position limits: the path is refused as a whole."""


def check_limits(path: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    """Raises JointLimitError naming the first waypoint and joint of path (K, 7) outside
    [lower, upper] (the lines between waypoints inside the box stay inside it)."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != len(lower) or not np.all(np.isfinite(path)):
        raise JointLimitError(f"expected a path of finite configurations (K, {len(lower)}), got shape {path.shape}")
    outside = (path < lower) | (path > upper)
    if outside.any():
        k, j = np.argwhere(outside)[0]
        raise JointLimitError(f"waypoint {k} of {len(path)}: joint {j + 1} at {path[k, j]:.4f} rad is beyond its "
                              f"limits [{lower[j]:.4f}, {upper[j]:.4f}]")


def merge_collinear(path: np.ndarray, tolerance: float = COLLINEAR_RAD) -> np.ndarray:
    """The path's corners: repeated waypoints and those on the line between their neighbours dropped."""
    path = np.asarray(path, dtype=float)
    kept = [path[0]]
    for k in range(1, len(path)):
        if np.max(np.abs(path[k] - kept[-1])) <= tolerance:
            continue
        if len(kept) >= 2 and k < len(path):
            a, b = kept[-2], kept[-1]
            direction = b - a
            t = np.dot(path[k] - a, direction) / np.dot(direction, direction)
            if t > 1.0 and np.max(np.abs(a + t * direction - path[k])) <= tolerance:
                kept[-1] = path[k]  # b lies on the line from a to path[k]
                continue
        kept.append(path[k])
    return np.array(kept)


class JointTrajectory:
    """Rest-to-rest Ruckig segments through a path's corners (module docstring).

    Args:
        path: (K, 7) joint configurations, radians; K >= 1.
        velocity, acceleration, jerk: (7,) the arm's limits (`station.arms.ArmSpec`).
        speed_factor: (0, 1], scales the three limits.
        lower, upper: (7,) position limits; the path is checked against them first.

    Raises:
        JointLimitError: a waypoint beyond the limits.
    """

    def __init__(self, path: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, jerk: np.ndarray,
                 speed_factor: float, lower: np.ndarray, upper: np.ndarray):
        from ruckig import InputParameter, Result, Ruckig, Trajectory

        check_limits(path, lower, upper)
        self.corners = merge_collinear(path)
        otg, self._segments, self._starts = Ruckig(1), [], [0.0]
        limits = [np.asarray(x, dtype=float) * speed_factor for x in (velocity, acceleration, jerk)]
        for a, b in zip(self.corners[:-1], self.corners[1:]):
            # The segment's parameter s in [0, 1]: joint i moves |b_i - a_i| per unit of s.
            step = np.maximum(np.abs(b - a), 1e-12)
            inp = InputParameter(1)
            inp.current_position, inp.target_position = [0.0], [1.0]
            inp.current_velocity, inp.current_acceleration = [0.0], [0.0]
            inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = ([float(np.min(x / step))] for x in limits)
            trajectory = Trajectory(1)
            result = otg.calculate(inp, trajectory)
            if result not in (Result.Working, Result.Finished):
                raise JointLimitError(f"ruckig could not time the segment to {np.round(b, 4).tolist()}: {result}")
            self._segments.append((a, b - a, trajectory))
            self._starts.append(self._starts[-1] + trajectory.duration)

    @property
    def duration(self) -> float:
        """The whole trajectory's time, seconds."""
        return self._starts[-1]

    def _state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if not self._segments:
            return self.corners[0].copy(), np.zeros(self.corners.shape[1])
        t = min(max(float(t), 0.0), self.duration)
        index = min(int(np.searchsorted(self._starts, t, side="right")) - 1, len(self._segments) - 1)
        a, direction, trajectory = self._segments[index]
        (s,), (ds,), _ = trajectory.at_time(t - self._starts[index])
        return a + s * direction, ds * direction

    def at(self, t: float) -> np.ndarray:
        """The configuration at time t (clamped to [0, duration]), (7,) radians."""
        return self._state(t)[0]

    def velocity_at(self, t: float) -> np.ndarray:
        """The joint velocity at time t, (7,) rad/s."""
        return self._state(t)[1]
