"""Holding a goal after a trajectory until the arm has settled there (the Franka driver's last phase).

A joint servo leaves a steady-state error wherever what holds the joint back (friction, a load the
robot's model lacks) exceeds its stiffness times the error; franka-sim's joint 7 wanders up to
2 mrad (its servo's damping, 200 N m s/rad at a 1 ms step on 0.074 kg m^2, is past the step's
stability bound, kd dt / I = 2.7 > 2: a 500 Hz oscillation at the 12 N m torque limit in which the
stiffness averages away). Commanding the goal alone leaves such an error where it is; `GoalHold`
closes the loop on the reported joints:

    command = goal + c,   dc/dt = r,   r -> gain (goal - q)  (r changes by at most ACCELERATION dt)

an integral of the remaining error, rate- and acceleration-limited so that the command stays as
smooth as a motion generator must be (the FCI stops a command whose acceleration jumps), and
bounded per joint (`bound`: an arm held off by a contact is not pushed harder). `settled` once
the mean of the last WINDOW reported configurations is within `tolerance` of the goal on every
joint and their spread within `tolerance` (the arm still: a position window, as a reported
velocity carries the servo's oscillation).

Units: radians, seconds; configurations (7,).
"""

from __future__ import annotations

from collections import deque

import numpy as np

#: Reported configurations (1 kHz cycles) the settled test averages over.
WINDOW = 30

#: The correction's acceleration bound, rad/s^2 (the FR3 allows 10 per joint).
ACCELERATION = 1.0


class GoalHold:
    """The commands that hold `goal` until the arm has settled there (module docstring).

    Args:
        goal: (7,) the configuration to hold, radians (the trajectory's end: the first command
            equals it, no jump).
        tolerance: the settled test's, radians.
        gain: the integral's, 1/s (0: the goal alone).
        bound: the correction's per joint, radians (approached, then no further: the rate
            brakes in time).
        lower, upper: (7,) the joint limits the commands are kept within.
    """

    def __init__(self, goal: np.ndarray, tolerance: float, gain: float, bound: float, lower: np.ndarray,
                 upper: np.ndarray):
        self.goal = np.asarray(goal, dtype=float).copy()
        self.tolerance, self.gain, self.bound = float(tolerance), float(gain), float(bound)
        self._lower, self._upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self.correction = np.zeros_like(self.goal)
        self._rate = np.zeros_like(self.goal)
        self._window: deque[np.ndarray] = deque(maxlen=WINDOW)

    def command(self, q: np.ndarray, dt: float) -> np.ndarray:
        """The next command (7,) radians, from the configuration q (7,) the robot reported at the
        start of this cycle of dt seconds."""
        q = np.asarray(q, dtype=float)
        self._window.append(q.copy())
        error = self.goal - q
        # Towards the bound no further than it (braking in time: where the correction would stop
        # at the acceleration bound), away from it freely.
        stop = self.correction + self._rate * np.abs(self._rate) / (2.0 * ACCELERATION)
        free = (np.abs(stop) < self.bound) | (np.sign(error) != np.sign(self.correction))
        wanted = np.where(free, self.gain * error, 0.0)
        step = ACCELERATION * dt
        self._rate += np.clip(wanted - self._rate, -step, step)
        self.correction += self._rate * dt
        return np.clip(self.goal + self.correction, self._lower, self._upper)

    @property
    def settled(self) -> bool:
        """The last WINDOW configurations' mean within tolerance of the goal, their spread within it."""
        if len(self._window) < WINDOW:
            return False
        window = np.array(self._window)
        return bool(np.max(np.abs(window.mean(axis=0) - self.goal)) <= self.tolerance
                    and np.max(np.ptp(window, axis=0)) <= self.tolerance)
