"""How an offline run picks its views: Bayesian optimization, the sphere grid, random sampling.

A policy is a pure object with an immutable state: `next_view(state)` returns the next view to
evaluate (with its reachability already known) and the views it checked and found unreachable on
the way; `observe(state, view, cost)` feeds back the evaluated cost. The ViewController
LeafSystem keeps the state in its Context.

All three policies share a `ViewSpace`: the view sphere, a candidate set of (phi, theta) and the
reachability check, memoized per candidate (a check is deterministic for a seed).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.optimization import bo
from bestview_drake.planning.reachability import Reachability
from bestview_drake.views import ViewSphere


@dataclass(frozen=True)
class View:
    """A candidate view: its index in the view space, angles (radians), pose X_WS, reachability."""

    index: int
    phi: float
    theta: float
    X_WS: RigidTransform
    reach: Reachability


class ViewSpace:
    """Candidate views on the sphere with memoized reachability.

    Args:
        sphere: the scenario's view sphere.
        phi, theta: candidate angles (n,), radians.
        check: the reachability check of a sensor pose (ReachabilityChecker.check).
    """

    def __init__(self, sphere: ViewSphere, phi: np.ndarray, theta: np.ndarray, check: Callable[[RigidTransform], Reachability]):
        self.sphere = sphere
        self.phi = np.asarray(phi, dtype=float)
        self.theta = np.asarray(theta, dtype=float)
        self._check = check
        self._answers: dict[int, Reachability] = {}
        self.checks = 0

    def __len__(self) -> int:
        return len(self.phi)

    def view(self, index: int) -> View:
        """The view `index`, its reachability checked (once)."""
        X_WS = self.sphere.sensor_pose(self.phi[index], self.theta[index])
        if index not in self._answers:
            self._answers[index] = self._check(X_WS)
            self.checks += 1
        return View(index, float(self.phi[index]), float(self.theta[index]), X_WS, self._answers[index])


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

    def next_view(self, state: ListState) -> tuple[View | None, ListState, list[View]]:
        skipped = []
        position = state.position
        while position < len(self.space):
            view = self.space.view(position)
            position += 1
            if view.reach.reachable:
                return view, replace(state, position=position), skipped
            skipped.append(view)
        return None, replace(state, position=position), skipped

    def observe(self, state: ListState, view: View, cost: float) -> ListState:
        return replace(state, evaluations=state.evaluations + 1)


def grid_policy(sphere: ViewSphere, check, n_phi: int = 20, n_theta: int = 20) -> ListPolicy:
    """The sphere grid of table 6.1 (20 x 20 over the phi/theta limits, limits included)."""
    grid = sphere_grid(sphere.limits, n_phi, n_theta)
    return ListPolicy(ViewSpace(sphere, grid[:, 0], grid[:, 1], check), "grid")


def random_policy(sphere: ViewSphere, check, count: int, seed: int) -> ListPolicy:
    """`count` views drawn uniformly by area inside the limits (uniform in cos phi and theta)."""
    rng = np.random.default_rng(seed)
    limits = sphere.limits
    cos_phi = rng.uniform(np.cos(limits.phi_max), np.cos(limits.phi_min), count)
    theta = rng.uniform(limits.theta_min, limits.theta_max, count)
    return ListPolicy(ViewSpace(sphere, np.arccos(cos_phi), theta, check), "random")


class BoPolicy:
    """Bayesian optimization (optimization/bo.py) over a Fibonacci candidate set.

    With reachability as a known constraint (default) unreachable candidates are checked, skipped
    and never enter the GP; in thesis mode they are evaluated without rendering and enter the GP
    with the cost of reach = -1, score = 0.
    """

    name = "bo"

    def __init__(self, sphere: ViewSphere, check, config: bo.BoConfig, seed: int):
        self.config = config
        self.seed = seed
        self.candidates = bo.candidate_views(sphere.limits, config.candidates)
        self.space = ViewSpace(sphere, self.candidates.phi, self.candidates.theta, check)

    def initial(self) -> bo.BoState:
        return bo.initial_state(self.candidates, self.config, self.seed)

    def next_view(self, state: bo.BoState) -> tuple[View | None, bo.BoState, list[View]]:
        if bo.budget_spent(state, self.config):
            return None, state, []
        skipped: list[View] = []

        def feasible(index: int) -> tuple[bool, View]:
            view = self.space.view(index)
            return view.reach.reachable, view

        proposal = bo.propose(
            state, self.candidates, self.config, feasible, self.seed,
            on_infeasible=lambda index, view: skipped.append(view),
        )
        if proposal is None:
            return None, state, skipped
        return proposal.feasibility, proposal.state, skipped

    def observe(self, state: bo.BoState, view: View, cost: float) -> bo.BoState:
        return bo.observe(state, view.index, cost)
