"""Keeping the Franka's joint position commands within the FCI's rates when cycles are lost.

A 1 kHz command stream that loses cycles (a loaded host, a late packet) meets a robot that went
on without it: the FCI extrapolated its reference with the acceleration frozen, and differences
the resumed command against where that reference got to, over one cycle. A command taken from the
trajectory at the robot's time is then off the reference by up to j gap^3 / 6, which differenced
three times over 1 ms is a jerk of thousands of rad/s^3: the FCI answers with
`joint_motion_generator_acceleration_discontinuity`, a reflex (libfranka warns of it: intermittent
drops "could trigger discontinuity errors even when your source signals conform"). libfranka's
callback API passes each command through its rate limiter by default; pylibfranka's active
control does not, and that limiter alone, chasing a step, rings about its target.

So each command is checked (`within_rate`: its backward differences at the cycle, against the
last command the robot reports, `q_d`, `dq_d`, `ddq_d`, within the FCI's velocity bounds,
acceleration and jerk); one that is not is replaced by the first cycle of a time-optimal,
jerk-limited motion from the robot's reference to the trajectory's state at that time
(`CatchUp`: ruckig online, re-planned each cycle, under `CATCH_UP_SHARE` of the limits), which
rejoins the trajectory within a few tens of milliseconds and never rings.

Shapes (7,) each; rad, rad/s, rad/s^2, rad/s^3; the cycle `DELTA_T` seconds.
"""

from __future__ import annotations

import numpy as np

#: The FCI's control cycle, seconds (libfranka's kDeltaT).
DELTA_T = 1e-3
#: libfranka's kLimitEps: a command is held this much inside the FCI's limits.
LIMIT_EPS = 1e-3
#: The share of the FCI's velocity, acceleration and jerk limits a catch-up motion uses.
CATCH_UP_SHARE = 0.8


def rates(q_command: np.ndarray, q_last: np.ndarray, dq_last: np.ndarray, ddq_last: np.ndarray,
          dt: float = DELTA_T) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The command's velocity, acceleration and jerk, backward differences over one cycle from the
    last command (q_last, dq_last, ddq_last), as the FCI takes them."""
    velocity = (np.asarray(q_command, dtype=float) - np.asarray(q_last, dtype=float)) / dt
    acceleration = (velocity - np.asarray(dq_last, dtype=float)) / dt
    return velocity, acceleration, (acceleration - np.asarray(ddq_last, dtype=float)) / dt


def within_rate(q_command: np.ndarray, q_last: np.ndarray, dq_last: np.ndarray, ddq_last: np.ndarray,
                lower_velocity: np.ndarray, upper_velocity: np.ndarray, max_acceleration: np.ndarray,
                max_jerk: np.ndarray, dt: float = DELTA_T) -> bool:
    """Whether the command's rates (`rates`) keep within the bounds, `LIMIT_EPS` inside them."""
    velocity, acceleration, jerk = rates(q_command, q_last, dq_last, ddq_last, dt)
    return bool(np.all(velocity >= np.asarray(lower_velocity) + LIMIT_EPS)
                and np.all(velocity <= np.asarray(upper_velocity) - LIMIT_EPS)
                and np.all(np.abs(acceleration) <= np.asarray(max_acceleration) - LIMIT_EPS)
                and np.all(np.abs(jerk) <= np.asarray(max_jerk) - LIMIT_EPS))


class CatchUp:
    """The command stream's guard (module docstring): each command passes as it is while it keeps
    within the rates; after one that does not, the commands come from a time-optimal,
    jerk-limited motion (ruckig, each joint on its own, `CATCH_UP_SHARE` of the limits) from the
    robot's reference to the trajectory's state, re-planned each cycle towards where the trajectory
    has got to, until it is back on it (position, velocity and acceleration).

    Args:
        max_acceleration, max_jerk: (7,) the FCI's limits.
    """

    def __init__(self, max_acceleration: np.ndarray, max_jerk: np.ndarray, dt: float = DELTA_T):
        from ruckig import InputParameter, OutputParameter, Ruckig, Synchronization

        n = len(max_acceleration)
        self._otg, self._in, self._out = Ruckig(n, dt), InputParameter(n), OutputParameter(n)
        self._in.synchronization = Synchronization.No
        self._max_acceleration = np.asarray(max_acceleration, dtype=float)
        self._max_jerk = np.asarray(max_jerk, dtype=float)
        self._a = CATCH_UP_SHARE * self._max_acceleration
        self._in.max_acceleration = self._a.tolist()
        self._in.max_jerk = (CATCH_UP_SHARE * self._max_jerk).tolist()
        self.active = False
        self.caught = 0

    def command(self, q_target, target_rates, q_last, dq_last, ddq_last, lower_velocity,
                upper_velocity, lost: bool = False) -> np.ndarray:
        """The command (7,) to send for the trajectory's state (q_target and `target_rates()`, its
        velocity and acceleration, asked for only when a catch-up needs them), given the robot's
        reference (q_last, dq_last, ddq_last: its last command and their differences) and whether
        cycles were `lost` since the last command.

        A catch-up starts from the robot's reference and goes on from its own state (ruckig's
        state is continuous, not differenced, so it stays one smooth motion); cycles lost during
        one restart it from the reference, which went on without it."""
        if not self.active:
            if within_rate(q_target, q_last, dq_last, ddq_last, lower_velocity, upper_velocity,
                           self._max_acceleration, self._max_jerk):
                return np.asarray(q_target, dtype=float)
            lost = True
        self.caught += 1
        dq_target, ddq_target = target_rates()
        low = np.minimum(CATCH_UP_SHARE * np.asarray(lower_velocity, dtype=float), -1e-6)
        high = np.maximum(CATCH_UP_SHARE * np.asarray(upper_velocity, dtype=float), 1e-6)
        inp, out = self._in, self._out
        if lost:
            inp.current_position = np.asarray(q_last, dtype=float).tolist()
            inp.current_velocity = np.asarray(dq_last, dtype=float).tolist()
            inp.current_acceleration = np.asarray(ddq_last, dtype=float).tolist()
        else:
            out.pass_to_input(inp)
        dq_target = np.clip(dq_target, low, high)
        ddq_target = np.clip(ddq_target, -self._a, self._a)
        inp.target_position = np.asarray(q_target, dtype=float).tolist()
        inp.target_velocity = dq_target.tolist()
        inp.target_acceleration = ddq_target.tolist()
        inp.min_velocity, inp.max_velocity = low.tolist(), high.tolist()
        result = self._otg.update(inp, out)
        self.active = True
        if int(result) < 0:  # no motion found (a target state it cannot meet): hold the reference's course
            self.active = False
            return np.asarray(q_last, dtype=float) + np.asarray(dq_last, dtype=float) * DELTA_T
        q = np.asarray(out.new_position, dtype=float)
        if (np.max(np.abs(q - q_target)) < 1e-9 and np.max(np.abs(np.asarray(out.new_velocity) - dq_target)) < 1e-6
                and np.max(np.abs(np.asarray(out.new_acceleration) - ddq_target)) < 1e-3):
            self.active = False  # back on the trajectory
        return q
