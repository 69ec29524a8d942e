"""A joint path as a time-optimal, jerk-limited trajectory that stays on the path (ruckig).

The workflows plan and check a path (K, 7) as straight lines in joint space between its
waypoints (`interfaces.Robot.execute`). `JointTrajectory` follows exactly those lines: the
waypoints that lie on one line are merged, and each remaining segment a -> b is q = a + s (b - a)
with s(t) one Ruckig profile from rest (s = 0) to rest (s = 1) under the limits of s that the
joints' impose (v_s = min_i v_i / |b_i - a_i|, the same for acceleration and jerk): jerk-limited
and time-optimal on that line under the arm's limits times the speed factor (Berscheid and
Kroeger, "Jerk-limited Real-time Trajectory Generation with Arbitrary Target States", RSS 2021).
Blending through the corners would leave the checked lines; stopping at them costs a fraction of
a second per corner of a shortcut path.

With an arm's `station.arms.VelocityEnvelope` (the FR3's position-based velocity limits) every
segment is also sampled at 1 kHz: where its velocity leaves ENVELOPE_SHARE of the envelope less
VELOCITY_MARGIN_RAD_S (what the arm's tracking adds), the segment is timed again under
acceleration and jerk limits RETIME_FACTOR lower (the velocity's by its square root: the envelope
binds in the deceleration towards a limit), up to RETIME_TRIES times; a segment that still
leaves it (a waypoint where the joint may not move towards its limit) is refused.

Units: radians, seconds. `at(t)` gives q (7,), `duration` the whole time; a path beyond the joint
limits is refused before any profile is made (`JointLimitError`).
"""

from __future__ import annotations

import numpy as np

#: Waypoints within this of the line through their neighbours are merged, radians.
COLLINEAR_RAD = 1e-6

#: The share of the position-based velocity envelope a trajectory may use, and the velocity kept
#: free of it below that: what the arm's measured velocity may exceed the command by (franka-sim's
#: joint 7 oscillates at 0.08 rad/s; a client late by a few cycles on a loaded machine makes the
#: arm catch up: 0.49 rad/s measured where 0.9 of the envelope less 0.1 allowed 0.33 tripped a
#: joint_velocity_violation).
ENVELOPE_SHARE = 0.7
VELOCITY_MARGIN_RAD_S = 0.1

#: A segment outside the envelope is timed again under acceleration and jerk limits this much lower
#: (the velocity limit by its square root), so many times at most.
RETIME_FACTOR = 0.85
RETIME_TRIES = 25

#: The envelope's check samples the trajectory this often, seconds.
SAMPLE_S = 1e-3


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


def _profile(a: np.ndarray, b: np.ndarray, limits: list[np.ndarray]):
    """One ruckig profile of s in [0, 1] from rest to rest for the segment a -> b: joint i moves
    |b_i - a_i| per unit of s, so s's limits are the joints' divided by that."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    step = np.maximum(np.abs(b - a), 1e-12)
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [1.0]
    inp.current_velocity, inp.current_acceleration = [0.0], [0.0]
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = ([float(np.min(x / step))] for x in limits)
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise JointLimitError(f"ruckig could not time the segment to {np.round(b, 4).tolist()}: {result}")
    return trajectory


def _outside(envelope, velocity: np.ndarray, a: np.ndarray, direction: np.ndarray, trajectory):
    """The worst sample of the segment outside the envelope's allowance (ENVELOPE_SHARE less
    VELOCITY_MARGIN_RAD_S): (joint index, q, dq), or None if every sample is inside."""
    t = np.append(np.arange(0.0, trajectory.duration, SAMPLE_S), trajectory.duration)
    s, ds = np.array([[v[0] for v in trajectory.at_time(x)[:2]] for x in t]).T
    q, dq = a + s[:, None] * direction, ds[:, None] * direction
    low, high = envelope.bounds(q, velocity)
    allowed_low = np.minimum(0.0, ENVELOPE_SHARE * low + VELOCITY_MARGIN_RAD_S)
    allowed_high = np.maximum(0.0, ENVELOPE_SHARE * high - VELOCITY_MARGIN_RAD_S)
    excess = np.maximum(dq - allowed_high, allowed_low - dq)
    excess[np.abs(dq) < 1e-9] = 0.0  # at rest: always allowed
    if np.max(excess) <= 0.0:
        return None
    i, j = np.unravel_index(np.argmax(excess), excess.shape)
    return int(j), float(q[i, j]), float(dq[i, j])


class JointTrajectory:
    """Rest-to-rest Ruckig segments through a path's corners (module docstring).

    Args:
        path: (K, 7) joint configurations, radians; K >= 1.
        velocity, acceleration, jerk: (7,) the arm's limits (`station.arms.ArmSpec`).
        speed_factor: (0, 1], scales the three limits.
        lower, upper: (7,) position limits; the path is checked against them first.
        envelope: the arm's position-based velocity limits (`station.arms.VelocityEnvelope`), or None.

    Raises:
        JointLimitError: a waypoint beyond the limits, or a segment that cannot stay inside the envelope.
    """

    def __init__(self, path: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, jerk: np.ndarray,
                 speed_factor: float, lower: np.ndarray, upper: np.ndarray, envelope=None):
        check_limits(path, lower, upper)
        self.corners = merge_collinear(path)
        self._segments, self._starts = [], [0.0]
        #: Per segment, the factor its limits were lowered by to stay inside the envelope (1: none).
        self.retimed: list[float] = []
        limits = [np.asarray(x, dtype=float) * speed_factor for x in (velocity, acceleration, jerk)]
        for k, (a, b) in enumerate(zip(self.corners[:-1], self.corners[1:]), start=1):
            def refuse(j: int, q: float, towards: float, how: str):
                limit = envelope.upper[j] if towards > 0 else envelope.lower[j]
                raise JointLimitError(
                    f"segment {k} of {len(self.corners) - 1} (to {np.round(b, 4).tolist()}): joint {j + 1} cannot move "
                    f"within its position-based velocity limit (at {q:.4f} rad, {abs(limit - q) * 1e3:.1f} mrad from "
                    f"its FCI limit {limit:.4f}, {how}): plan further inside")

            if envelope is not None:  # an end where the joint may not move towards its limit: unreachable
                low, high = envelope.bounds(b, velocity)
                direction = b - a
                blocked = (((direction > 1e-9) & (ENVELOPE_SHARE * high - VELOCITY_MARGIN_RAD_S <= 0))
                           | ((direction < -1e-9) & (ENVELOPE_SHARE * low + VELOCITY_MARGIN_RAD_S >= 0)))
                if blocked.any():
                    j = int(np.argmax(blocked))
                    refuse(j, float(b[j]), float(direction[j]), "where it ends: no speed gets it there")
            scale = 1.0
            for _ in range(RETIME_TRIES):
                # The envelope binds where the joint nears its limit, at the segment's end: the
                # deceleration, so acceleration and jerk come down faster than the velocity.
                trajectory = _profile(a, b, [limits[0] * np.sqrt(scale), limits[1] * scale, limits[2] * scale])
                worst = None if envelope is None else _outside(envelope, velocity, a, b - a, trajectory)
                if worst is None:
                    break
                scale *= RETIME_FACTOR
            else:
                j, q, dq = worst
                refuse(j, q, dq, f"even at {scale / RETIME_FACTOR:.3g} of the speed")
            self.retimed.append(scale)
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

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The configuration, joint velocity and acceleration at time t (clamped), (7,) each."""
        if not self._segments:
            zero = np.zeros(self.corners.shape[1])
            return self.corners[0].copy(), zero, zero.copy()
        t = min(max(float(t), 0.0), self.duration)
        index = min(int(np.searchsorted(self._starts, t, side="right")) - 1, len(self._segments) - 1)
        a, direction, trajectory = self._segments[index]
        (s,), (ds,), (dds,) = trajectory.at_time(t - self._starts[index])
        return a + s * direction, ds * direction, dds * direction

    def velocity_at(self, t: float) -> np.ndarray:
        """The joint velocity at time t, (7,) rad/s."""
        return self._state(t)[1]
