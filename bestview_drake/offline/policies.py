"""How an offline run picks its views: Bayesian optimization, the sphere grid, random sampling.

A policy is a pure object with an immutable state: `next_batch(state, size)` returns up to
`size` views to evaluate together (with their reachability known, or None where the caller's
workers are to check it) and the views it checked and found unreachable on the way;
`observe(state, view, cost)` feeds back an evaluated cost: the `systems.view_controller.ViewPolicy`
protocol, whose LeafSystem keeps the state in its Context.

All three policies share a `ViewSpace`: the view sphere, a candidate set of (phi, theta) and the
reachability check, memoized per candidate (a check is deterministic for a seed) and, with a
`ReachabilityCache`, across runs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.optimization import bo
from bestview_drake.planning.reachability import Reachability
from bestview_drake.planning.reachability_cache import ReachabilityCache
from bestview_drake.views import ViewSphere


@dataclass(frozen=True)
class View:
    """A candidate view: its index in the view space, angles (radians), pose X_WS, reachability
    (None: not checked yet; a worker checks it before rendering)."""

    index: int
    phi: float
    theta: float
    X_WS: RigidTransform
    reach: Reachability | None
    roll: float = 0.0
    rho: float = 0.0


class ViewSpace:
    """Candidate views on the sphere with memoized reachability.

    Args:
        sphere: the scenario's view sphere.
        phi, theta: candidate angles (n,), radians.
        check: the reachability check of a sensor pose (ReachabilityChecker.check).
        cache: answers kept across runs (None: this run's memo only).

    Counters: `checks` (answers asked for), `computed` (exact checks run, here or by a worker),
    `cached` (answers found in the cache), `check_time_s` (the time of the exact checks).
    """

    def __init__(self, sphere: ViewSphere, phi: np.ndarray, theta: np.ndarray,
                 check: Callable[[RigidTransform], Reachability], cache: ReachabilityCache | None = None,
                 roll: np.ndarray | None = None, rho: np.ndarray | None = None):
        self.sphere = sphere
        self.phi = np.asarray(phi, dtype=float)
        self.theta = np.asarray(theta, dtype=float)
        self.roll = np.full(len(self.phi), sphere.roll) if roll is None else np.asarray(roll, dtype=float)
        self.rho = np.full(len(self.phi), sphere.rho) if rho is None else np.asarray(rho, dtype=float)
        self._check = check
        self._cache = cache
        self._answers: dict[int, Reachability] = {}
        self.checks = self.computed = self.cached = 0
        self.check_time_s = 0.0

    def __len__(self) -> int:
        return len(self.phi)

    def pose(self, index: int) -> RigidTransform:
        """X_WS of the candidate `index`."""
        return self.sphere.sensor_pose(self.phi[index], self.theta[index], self.roll[index], self.rho[index])

    def known(self, index: int) -> View:
        """The view `index` with its reachability if it is known (memo or cache), else None."""
        X_WS = self.pose(index)
        answer = self._answers.get(index)
        if answer is None and self._cache is not None:
            answer = self._cache.get(X_WS)
            if answer is not None:
                self._answers[index] = answer
                self.checks += 1
                self.cached += 1
        return View(index, float(self.phi[index]), float(self.theta[index]), X_WS, answer,
                    float(self.roll[index]), float(self.rho[index]))

    def view(self, index: int) -> View:
        """The view `index`, its reachability checked (once)."""
        view = self.known(index)
        if view.reach is None:
            view = replace(view, reach=self._check(view.X_WS))
            self.learn(view)
        return view

    def learn(self, view: View) -> None:
        """Stores the reachability answer of a view checked here or by a worker."""
        self._answers[view.index] = view.reach
        self.checks += 1
        self.computed += 1
        self.check_time_s += view.reach.time_s
        if self._cache is not None:
            self._cache.put(view.X_WS, view.reach)

    def save_cache(self) -> None:
        """Writes the new answers to the cache file (if there is one)."""
        if self._cache is not None:
            self._cache.save()


@dataclass(frozen=True)
class ListState:
    position: int = 0
    evaluations: int = 0


class ListPolicy:
    """Evaluates a fixed list of views in order (the grid and random baselines).

    Unreachable views are reported as skipped and not rendered; every reachable view is evaluated.
    """

    def __init__(self, space: ViewSpace, name: str):
        self.space = space
        self.name = name

    def initial(self) -> ListState:
        return ListState()

    def next_batch(self, state: ListState, size: int,
                   unchecked: bool = False) -> tuple[list[View], ListState, list[View]]:
        """The next `size` views to render; with `unchecked`, views whose reachability is not
        known come back with reach None (the caller's workers check them) and count in `size`."""
        views, skipped = [], []
        position = state.position
        while position < len(self.space) and len(views) < size:
            view = self.space.known(position) if unchecked else self.space.view(position)
            position += 1
            if view.reach is None or view.reach.reachable:
                views.append(view)
            else:
                skipped.append(view)
        return views, replace(state, position=position), skipped

    def observe(self, state: ListState, view: View, cost: float) -> ListState:
        return replace(state, evaluations=state.evaluations + 1)

    def takes_unreachable(self, view: View) -> bool:
        """Never: an unreachable view of the list is recorded, not evaluated."""
        return False


def grid_policy(sphere: ViewSphere, check, n_phi: int = 20, n_theta: int = 20, cache=None) -> ListPolicy:
    """The sphere grid of table 6.1 (20 x 20 over the phi/theta limits, limits included)."""
    grid = sphere_grid(sphere.limits, n_phi, n_theta)
    return ListPolicy(ViewSpace(sphere, grid[:, 0], grid[:, 1], check, cache), "grid")


def random_policy(sphere: ViewSphere, check, count: int, seed: int, cache=None) -> ListPolicy:
    """`count` views drawn uniformly by area inside the limits (uniform in cos phi and theta), and
    uniformly in roll and radius where they are dimensions of the search (the 4-D reference)."""
    rng = np.random.default_rng(seed)
    limits = sphere.limits
    cos_phi = rng.uniform(np.cos(limits.phi_max), np.cos(limits.phi_min), count)
    theta = rng.uniform(limits.theta_min, limits.theta_max, count)
    roll = rng.uniform(*sphere.roll_range, count) if sphere.roll_range else None
    rho = rng.uniform(*sphere.rho_range, count) if sphere.rho_range else None
    return ListPolicy(ViewSpace(sphere, np.arccos(cos_phi), theta, check, cache, roll, rho), "random")


class BoPolicy:
    """Bayesian optimization (optimization/bo.py) over a Fibonacci candidate set.

    With reachability as a known constraint (default) unreachable candidates are checked, skipped
    and never enter the GP; in thesis mode they are evaluated without rendering and enter the GP
    with the cost of reach = -1, score = 0. `forecast(candidates) -> (n,)` gives each candidate's
    forecast score (offline/proxy.py), or None for none. `score_of(costs) -> scores` enables the
    early stop (`bo.nothing_better_left`; None: BO spends its whole budget).
    """

    name = "bo"

    def __init__(self, sphere: ViewSphere, check, config: bo.BoConfig, seed: int, cache=None, forecast=None,
                 score_of=None):
        self.config = config
        self.score_of = score_of
        self.seed = seed
        self.candidates = bo.candidate_views(sphere.limits, config.candidates, sphere.roll_range, sphere.rho_range,
                                             roll=sphere.roll, rho=sphere.rho,
                                             per_direction=config.samples_per_direction)
        if forecast is not None:
            values = np.asarray(forecast(self.candidates), dtype=float)
            top = float(values.max())
            self.candidates = replace(self.candidates, forecast=values / top if top > 0 else values)
        self.space = ViewSpace(sphere, self.candidates.phi, self.candidates.theta, check, cache,
                               self.candidates.roll, self.candidates.rho)
        self.memory = bo.FeasibilityMemory(self.candidates, config)
        self.gp_time_s = 0.0

    def initial(self) -> bo.BoState:
        return bo.initial_state(self.candidates, self.config, self.seed)

    def next_batch(self, state: bo.BoState, size: int,
                   unchecked: bool = False) -> tuple[list[View], bo.BoState, list[View]]:
        """Up to `size` views (kriging believer), never more than the budget leaves; their
        reachability is always checked here (the walk needs it)."""
        size = min(size, self.config.budget - state.evaluations)
        if size <= 0:
            return [], state, []
        skipped: list[View] = []

        def feasible(index: int) -> tuple[bool, View]:
            view = self.space.view(index)
            return view.reach.reachable, view

        start, checking = time.perf_counter(), self.space.check_time_s
        proposals = bo.propose_batch(
            state, self.candidates, self.config, feasible, self.seed, size,
            on_infeasible=lambda index, view: skipped.append(view), memory=self.memory, score_of=self.score_of,
        )
        self.gp_time_s += time.perf_counter() - start - (self.space.check_time_s - checking)
        if not proposals:
            return [], state, skipped
        return [p.feasibility for p in proposals], proposals[-1].state, skipped

    def observe(self, state: bo.BoState, view: View, cost: float) -> bo.BoState:
        return bo.observe(state, view.index, cost)

    def takes_unreachable(self, view: View) -> bool:
        """In thesis mode: an unreachable view enters the GP with the cost of reach = -1, score = 0."""
        return bool(self.config.thesis_mode)
