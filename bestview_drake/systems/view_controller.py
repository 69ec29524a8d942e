"""The offline run's controller: picks views, commands the arm, scores the matches, stops.

    bo.q (7 joint angles) ──► station panda.position ──► camera.point_cloud ──► matcher
        ▲                                                                         │
        └────────────────────────── view_controller.outcome ◄─────────────────────┘

Every second of simulated time a periodic unrestricted update
1. evaluates the view chosen by the previous update: it pulls the `outcome` input (which renders
   the scan and matches the part, lazily: an unreachable view is never rendered) and turns it
   into the cost (J1/J2) of the score that counts (only a correct match counts);
2. feeds the cost to the policy and asks it for the next view;
3. records every view, the unreachable ones the policy skipped included;
4. ends the simulation (EventStatus.ReachedTermination) when the policy has nothing left.

The run's state (the policy's state, the current view, the records) lives in the Context.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from bestview_drake.offline.policies import View

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunState:
    """The controller's state: the policy's, the view under evaluation, the records so far."""

    policy_state: object
    current: View | None
    records: tuple = ()
    evaluations: int = 0
    best_score: float = 0.0


class ViewController(LeafSystem):
    """Drives an offline run.

    Args:
        policy: a BoPolicy or ListPolicy (offline/policies.py).
        q_home: the arm's joint angles (7,) while no view is commanded.
        record: `record(view, outcome, iteration, elapsed_s) -> (ViewRecord, cost)`: the row and
            cost of a view; outcome is the matcher's output, None for a view that was not rendered
            (unreachable); iteration is the number of views evaluated before it.
        budget: the most views to render (the policy may stop earlier).
        progress: called with (evaluations, budget, best score) after each evaluation.
    """

    def __init__(self, policy, q_home, record: Callable, budget: int, progress: Callable | None = None):
        super().__init__()
        self._policy = policy
        self._q_home = np.asarray(q_home, dtype=float)
        self._record = record
        self._budget = budget
        self._progress = progress
        self._outcome = self.DeclareAbstractInputPort("outcome", AbstractValue.Make(object()))
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(RunState(policy.initial(), None)))
        self.DeclareVectorOutputPort("q", BasicVector(len(self._q_home)), self._calc_q, {self.abstract_state_ticket(self._state_index)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0, 0.0, self._update)

    def run_state(self, context) -> RunState:
        """The run's state in `context` (records, evaluations)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_q(self, context, output) -> None:
        run = self.run_state(context)
        output.SetFromVector(run.current.reach.q if run.current is not None and run.current.reach.reachable else self._q_home)

    def _update(self, context, state) -> EventStatus:
        run = self.run_state(context)
        records = list(run.records)
        policy_state = run.policy_state
        evaluations, best = run.evaluations, run.best_score
        if run.current is not None:
            view = run.current
            start = time.perf_counter()
            outcome = self._outcome.Eval(context) if view.reach.reachable else None
            record, cost = self._record(view, outcome, evaluations, time.perf_counter() - start)
            records.append(record)
            policy_state = self._policy.observe(policy_state, view, cost)
            evaluations += 1
            if record.correct:
                best = max(best, record.score)
            if self._progress is not None:
                self._progress(evaluations, self._budget, best)
        view, policy_state, skipped = (None, policy_state, []) if evaluations >= self._budget else self._policy.next_view(policy_state)
        for unreachable in skipped:
            records.append(self._record(unreachable, None, evaluations, 0.0)[0])
        new = RunState(policy_state, view, tuple(records), evaluations, best)
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        if view is None:
            return EventStatus.ReachedTermination(self, f"run finished after {evaluations} evaluations")
        return EventStatus.Succeeded()
