"""The offline run's controller: picks views, commands the arm, has the matches recorded, stops.

    bo.q (7 joint angles) ──► station panda.position ──► camera.point_cloud ──► matcher
        ▲                                                                         │
        └────────────────────────── view_controller.outcome ◄─────────────────────┘

Every second of simulated time a periodic unrestricted update
1. evaluates the view chosen by the previous update: it pulls the `outcome` input (which renders
   the scan and matches the part, lazily: an unreachable view is never rendered), each stage
   timed (`timing.timed_stages`), and has the run's log record it and give its cost (J1/J2);
2. feeds the cost to the policy and asks it for the next view;
3. has every view recorded, the unreachable ones the policy skipped included;
4. ends the simulation (EventStatus.ReachedTermination) when the policy has nothing left.

With a worker pool behind it, an update instead asks the policy for a batch of views and has
the pool's workers (each with its own station and matcher) check, render and match them in
parallel; the `q` output then shows the batch's last view.

The run's state (the policy's state, the current view, the log: `RunLog`, the offline run's
`offline.evaluation.RunLog`) lives in the Context. It is an immutable value shared, not copied,
between updates.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Callable, Protocol

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from bestview_drake.timing import timed_stages

_log = logging.getLogger(__name__)


class ViewSpace(Protocol):
    """Where a policy's views come from; the controller tells it what a worker found."""

    def learn(self, view) -> None:
        """Keeps the reachability a worker checked for a view proposed unchecked."""


class ViewPolicy(Protocol):
    """What the controller asks of a policy: an immutable state, a batch of views to evaluate from
    it, the state after a view's cost. The offline planner's grid, random and BO policies are ones.

    A view is any value with a `reach` field: None (not checked yet) or a
    `planning.reachability.Reachability`, whose `q` the controller commands.
    """

    space: ViewSpace

    def initial(self) -> object:
        """The state before any view."""

    def next_batch(self, state, size: int, unchecked: bool = False) -> tuple[list, object, list]:
        """(up to `size` views to evaluate, the new state, the unreachable views skipped on the
        way); no views: the policy is done. With `unchecked` the views' reachability may be None."""

    def observe(self, state, view, cost: float) -> object:
        """The state after the view's cost (J1/J2)."""

    def takes_unreachable(self, view) -> bool:
        """Whether an unreachable view it proposed is observed too (with its cost, unrendered:
        the thesis's penalty mode) rather than only recorded."""


class RunLog(Protocol):
    """The run's record keeping (`offline.evaluation.RunLog`): an immutable value, each method
    giving a new one."""

    evaluations: int
    best_score: float

    def evaluated(self, view, outcome, stages: dict, rss_mb: float, observed: bool) -> tuple["RunLog", float]:
        """(the log with the view's row, its stage times and memory, the view's cost); `outcome`
        is the Match, None for a view not rendered; `observed`: the view counts as an evaluation."""

    def skipped(self, views) -> "RunLog":
        """The log with the rows of unreachable views the policy skipped (not rendered, not observed)."""


@dataclass(frozen=True)
class RunState:
    """The controller's state: the policy's, the view under evaluation, the run's log."""

    policy_state: object
    current: object  # the policy's View under evaluation, or None
    log: RunLog

    def __deepcopy__(self, memo) -> "RunState":
        # Drake copies an abstract state value on every update; this value is immutable (frozen,
        # its log too), so sharing it is safe and keeps the copy O(1) instead of O(records).
        return self


class ViewController(LeafSystem):
    """Drives an offline run.

    Args:
        policy: the `ViewPolicy` that picks the views.
        q_home: the arm's joint angles (7,) while no view is commanded.
        log: the run's `RunLog` before any view (it records the views and gives their costs).
        budget: the most views to render (the policy may stop earlier).
        progress: called with (evaluations, budget, best score) after each evaluation.
        pool: None: each view is evaluated through the diagram (q -> station -> matcher ->
            `outcome`), one per update. A worker pool (offline/workers.py): each update asks the
            policy for a batch of `batch` views and has the pool evaluate them in parallel.
        batch: views per update with a pool.
        stages: (name, model value) of abstract input ports to pull, in order, before `outcome`
            (the station's intermediate images, connected by the run), so that each stage is
            timed.
    """

    def __init__(self, policy: ViewPolicy, q_home, log: RunLog, budget: int, progress: Callable | None = None,
                 pool=None, batch: int = 1, stages: tuple = ()):
        super().__init__()
        self._policy = policy
        self._q_home = np.asarray(q_home, dtype=float)
        self._budget = budget
        self._progress = progress
        self._pool = pool
        self._batch = max(1, batch) if pool is not None else 1
        self._outcome = self.DeclareAbstractInputPort("outcome", AbstractValue.Make(object()))
        self._stages = [(name, self.DeclareAbstractInputPort(name, model)) for name, model in stages]
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(RunState(policy.initial(), None, log)))
        self.DeclareVectorOutputPort("q", BasicVector(len(self._q_home)), self._calc_q,
                                     {self.abstract_state_ticket(self._state_index)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0, 0.0, self._update)

    def run_state(self, context) -> RunState:
        """The run's state in `context` (the policy's, the current view, the log)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_q(self, context, output) -> None:
        run = self.run_state(context)
        reach = run.current.reach if run.current is not None else None
        output.SetFromVector(reach.q if reach is not None and reach.reachable else self._q_home)

    def _update(self, context, state) -> EventStatus:
        run = self.run_state(context)
        policy_state, log = run.policy_state, run.log
        if self._pool is None:
            if run.current is not None:
                view = run.current
                outcome, stages = self._evaluate_here(context) if view.reach.reachable else (None, {})
                policy_state, log = self._evaluated(policy_state, log, view, outcome, stages)
            views, policy_state, log = self._next_views(policy_state, log, 1, unchecked=False)
            current = views[0] if views else None
        else:
            views, policy_state, log = self._next_views(policy_state, log, self._batch, unchecked=True)
            results = self._pool.evaluate(views)
            for view, result in zip(views, results):
                if view.reach is None:  # checked by the worker
                    view = replace(view, reach=result.reach)
                    self._policy.space.learn(view)
                policy_state, log = self._evaluated(policy_state, log, view, result.match, result.stages,
                                                    result.peak_rss_mb)
            current = views[-1] if views else None
        state.get_mutable_abstract_state(self._state_index).set_value(RunState(policy_state, current, log))
        if not views:
            return EventStatus.ReachedTermination(self, f"run finished after {log.evaluations} evaluations")
        return EventStatus.Succeeded()

    def _evaluate_here(self, context):
        """The outcome of the commanded view through the diagram, each stage timed."""
        stages = [(name, lambda port=port: port.Eval(context)) for name, port in self._stages]
        return timed_stages([*stages, ("match", lambda: self._outcome.Eval(context))])

    def _evaluated(self, policy_state, log: RunLog, view, outcome, stages: dict, rss_mb: float = 0.0):
        """(policy state, log) after an evaluated view: recorded, and observed when it is reachable
        or the policy takes it in unreachable."""
        observed = view.reach.reachable or self._policy.takes_unreachable(view)
        log, cost = log.evaluated(view, outcome if view.reach.reachable else None, stages, rss_mb, observed)
        if observed:
            policy_state = self._policy.observe(policy_state, view, cost)
            if self._progress is not None:
                self._progress(log.evaluations, self._budget, log.best_score)
        return policy_state, log

    def _next_views(self, policy_state, log: RunLog, size: int, unchecked: bool):
        """(the policy's next views, policy state, log with the unreachable views it skipped)."""
        if log.evaluations >= self._budget:
            return [], policy_state, log
        views, policy_state, skipped = self._policy.next_batch(policy_state, size, unchecked=unchecked)
        return views, policy_state, log.skipped(skipped)
