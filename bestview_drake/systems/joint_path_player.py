"""A LeafSystem that plays a joint path: one configuration per time step, held after the last.

    JointPathPlayer ──q──► station panda.position

The path (K configurations, already interpolated at the execution resolution) and its start time
live in the Context's abstract state; `load` replaces them between two simulation runs. The
output at time t is configuration floor((t - t0) / step_s), clipped to [0, K - 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem


@dataclass(frozen=True)
class Playback:
    """The path being played: configurations (K, n) in radians, from time t0_s, step_s apart."""

    configurations: np.ndarray
    t0_s: float


class JointPathPlayer(LeafSystem):
    """Outputs the configuration of the path due at the current time.

    Args:
        q_initial: the configuration held before any path is loaded, (n,) radians.
        step_s: the time between two configurations of a path, seconds.

    Ports: output `q` (vector, n).
    """

    def __init__(self, q_initial: np.ndarray, step_s: float):
        super().__init__()
        q_initial = np.asarray(q_initial, dtype=float)
        self._step_s = float(step_s)
        self._state = self.DeclareAbstractState(AbstractValue.Make(Playback(q_initial[None], 0.0)))
        self._q = self.DeclareVectorOutputPort(
            "q", BasicVector(len(q_initial)), self._calc_q,
            {self.time_ticket(), self.abstract_state_ticket(self._state)},
        )

    @property
    def step_s(self) -> float:
        """Seconds between two configurations."""
        return self._step_s

    def load(self, context: Context, configurations: np.ndarray, t0_s: float) -> None:
        """Plays configurations (K, n) from time t0_s in this system's context."""
        playback = Playback(np.array(configurations, dtype=float), float(t0_s))
        context.get_mutable_abstract_state(self._state).set_value(playback)

    def playback(self, context: Context) -> Playback:
        """The path in the context."""
        return context.get_abstract_state(self._state).get_value()

    def index_at(self, context: Context) -> int:
        """The index of the configuration due at the context's time."""
        playback = self.playback(context)
        k = int(np.floor((context.get_time() - playback.t0_s) / self._step_s + 1e-9))
        return int(np.clip(k, 0, len(playback.configurations) - 1))

    def _calc_q(self, context: Context, output) -> None:
        output.SetFromVector(self.playback(context).configurations[self.index_at(context)])
