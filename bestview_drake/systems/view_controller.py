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

With a worker pool behind it, an update instead asks the policy for a batch of views and has
the pool's workers (each with its own station and matcher) check, render and match them in
parallel; the `q` output then shows the batch's last view.

The run's state (the policy's state, the current view, the records, the time spent per stage)
lives in the Context. It is an immutable value shared, not copied, between updates.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Protocol

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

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


@dataclass(frozen=True)
class RunState:
    """The controller's state: the policy's, the view under evaluation, the records so far."""

    policy_state: object
    current: object  # the policy's View under evaluation, or None
    records: tuple = ()
    evaluations: int = 0
    best_score: float = 0.0
    stage_time_s: dict = field(default_factory=dict)
    worker_peak_rss_mb: float = 0.0

    def __deepcopy__(self, memo) -> "RunState":
        # Drake copies an abstract state value on every update; this value is immutable (frozen,
        # tuples of frozen records), so sharing it is safe and keeps the copy O(1) instead of
        # O(records).
        return self


class ViewController(LeafSystem):
    """Drives an offline run.

    Args:
        policy: the `ViewPolicy` that picks the views (a policy with a `config` whose
            `thesis_mode` is set also observes the unreachable views it proposes).
        q_home: the arm's joint angles (7,) while no view is commanded.
        record: `record(view, outcome, iteration) -> (ViewRecord, cost)`: the row and
            cost of a view; outcome is the matcher's Match, None for a view that was not
            rendered (unreachable); iteration is the number of views evaluated before it.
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

    def __init__(self, policy: ViewPolicy, q_home, record: Callable, budget: int, progress: Callable | None = None,
                 pool=None, batch: int = 1, stages: tuple = ()):
        super().__init__()
        self._policy = policy
        self._q_home = np.asarray(q_home, dtype=float)
        self._record = record
        self._budget = budget
        self._progress = progress
        self._pool = pool
        self._batch = max(1, batch) if pool is not None else 1
        self._outcome = self.DeclareAbstractInputPort("outcome", AbstractValue.Make(object()))
        self._stages = [(name, self.DeclareAbstractInputPort(name, model)) for name, model in stages]
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(RunState(policy.initial(), None)))
        self.DeclareVectorOutputPort("q", BasicVector(len(self._q_home)), self._calc_q, {self.abstract_state_ticket(self._state_index)})
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0, 0.0, self._update)

    def run_state(self, context) -> RunState:
        """The run's state in `context` (records, evaluations, stage times)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_q(self, context, output) -> None:
        run = self.run_state(context)
        reach = run.current.reach if run.current is not None else None
        output.SetFromVector(reach.q if reach is not None and reach.reachable else self._q_home)

    def _update(self, context, state) -> EventStatus:
        run = self.run_state(context)
        step = _Step(run, self)
        if self._pool is None:
            if run.current is not None:
                view = run.current
                outcome, stages = self._evaluate_here(context) if view.reach.reachable else (None, {})
                step.evaluated(view, outcome, stages)
            views = step.next_views(1, unchecked=False)
            current = views[0] if views else None
        else:
            views = step.next_views(self._batch, unchecked=True)
            results = self._pool.evaluate(views)
            for view, result in zip(views, results):
                if view.reach is None:  # checked by the worker
                    view = replace(view, reach=result.reach)
                    self._policy.space.learn(view)
                step.evaluated(view, result.match, result.stages, result.peak_rss_mb)
            current = views[-1] if views else None
        new = step.state(current)
        state.get_mutable_abstract_state(self._state_index).set_value(new)
        if not views:
            return EventStatus.ReachedTermination(self, f"run finished after {new.evaluations} evaluations")
        return EventStatus.Succeeded()

    def _evaluate_here(self, context):
        """The outcome of the commanded view through the diagram, each stage timed."""
        stages = {}
        for name, port in self._stages:
            start = time.perf_counter()
            port.Eval(context)
            stages[name] = time.perf_counter() - start
        start = time.perf_counter()
        outcome = self._outcome.Eval(context)
        stages["match"] = time.perf_counter() - start
        return outcome, stages


class _Step:
    """One update's bookkeeping: records, policy state, counts and stage times (new values only:
    the RunState it started from is never changed)."""

    def __init__(self, run: RunState, controller: ViewController):
        self._c = controller
        self.records = list(run.records)
        self.policy_state = run.policy_state
        self.evaluations, self.best = run.evaluations, run.best_score
        self.stage_time_s = dict(run.stage_time_s)
        self.peak_rss_mb = run.worker_peak_rss_mb

    def evaluated(self, view, outcome, stages: dict, rss_mb: float = 0.0) -> None:
        c = self._c
        for name, seconds in stages.items():
            self.stage_time_s[name] = self.stage_time_s.get(name, 0.0) + seconds
        self.peak_rss_mb = max(self.peak_rss_mb, rss_mb)
        if not view.reach.reachable and not _enters_policy(c._policy, view):
            self.records.append(c._record(view, None, self.evaluations)[0])
            return
        record, cost = c._record(view, outcome if view.reach.reachable else None, self.evaluations)
        self.records.append(record)
        self.policy_state = c._policy.observe(self.policy_state, view, cost)
        self.evaluations += 1
        if record.correct:
            self.best = max(self.best, record.score)
        if c._progress is not None:
            c._progress(self.evaluations, c._budget, self.best)

    def next_views(self, size: int, unchecked: bool) -> list:
        c = self._c
        if self.evaluations >= c._budget:
            return []
        views, self.policy_state, skipped = c._policy.next_batch(self.policy_state, size, unchecked=unchecked)
        for unreachable in skipped:
            self.records.append(c._record(unreachable, None, self.evaluations)[0])
        return views

    def state(self, current) -> RunState:
        return RunState(self.policy_state, current, tuple(self.records), self.evaluations, self.best,
                        dict(self.stage_time_s), self.peak_rss_mb)


def _enters_policy(policy, view) -> bool:
    """Whether an unreachable view proposed by the policy is evaluated (the thesis's penalty mode)."""
    config = getattr(policy, "config", None)
    return bool(config is not None and config.thesis_mode)
