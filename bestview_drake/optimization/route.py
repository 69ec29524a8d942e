"""The order of the chosen views: the shortest closed tour from home through every view and back
(a travelling-salesman tour over the motion times between them, issue 27).

`order_route(times)` takes the (V + 1, V + 1) matrix of motion times, seconds, node 0 being home
and nodes 1..V the views (`planning.motion_time.motion_times`; it may be asymmetric, and inf
marks a transition with no collision-free path), and gives the visiting order of the views:

- up to `exact_max` views, exactly: Held-Karp's dynamic programme over (set visited, last view),
  O(2^V V^2) (Held and Karp 1962; 12 views: 0.4 s on this 2-core machine under load);
- beyond, OR-Tools' routing solver: the cheapest-arc first tour improved by guided local search
  for a fixed number of solutions (`solution_limit`, so the answer does not depend on the
  machine's speed) within a time cap. Greedy set cover followed by a metric TSP is
  O(log m)-approximate as a whole (Wang et al.); guided local search gives no bound of its own.

A route that cannot close (some view has no finite way in and out) raises RouteError.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The solvers `order_route` reports.
METHODS = ("held-karp", "or-tools")
#: OR-Tools' arc costs are integers: seconds times this.
_TIME_SCALE = 10_000


class RouteError(ValueError):
    """No closed route visits every view (a view unreachable from the others)."""


@dataclass(frozen=True)
class Route:
    """A closed tour from home.

    Fields:
        order: the views' node indices (1..V) in visiting order (home, node 0, before and after).
        time_s: the tour's total motion time, seconds.
        method: "held-karp" (exact) or "or-tools".
    """

    order: tuple[int, ...]
    time_s: float
    method: str


def tour_time(times: np.ndarray, order) -> float:
    """The motion time of home -> order[0] -> ... -> order[-1] -> home, seconds."""
    nodes = [0, *order, 0]
    return float(sum(times[a, b] for a, b in zip(nodes[:-1], nodes[1:])))


def order_route(times: np.ndarray, exact_max: int = 12, solution_limit: int = 100,
                time_cap_s: float = 30.0) -> Route:
    """The shortest closed tour from node 0 through every other node (module docstring).

    Args:
        times: (V + 1, V + 1) motion times, seconds, >= 0 or inf; the diagonal is ignored.
        exact_max: Held-Karp up to this many views.
        solution_limit, time_cap_s: OR-Tools' search limits beyond.
    """
    times = np.asarray(times, dtype=float)
    if times.ndim != 2 or times.shape[0] != times.shape[1] or times.shape[0] < 1:
        raise ValueError(f"expected a square (V + 1, V + 1) matrix of times, got {times.shape}")
    off = ~np.eye(len(times), dtype=bool)
    if np.any(np.isnan(times[off])) or np.any(times[off] < 0):
        raise ValueError("expected motion times >= 0 (inf: no path), got NaN or a negative one")
    views = len(times) - 1
    if views == 0:
        return Route((), 0.0, "held-karp")
    if views <= exact_max:
        order = _held_karp(times)
        method = "held-karp"
    else:
        order = _or_tools(times, solution_limit, time_cap_s)
        method = "or-tools"
    total = tour_time(times, order)
    if not np.isfinite(total):
        raise RouteError(f"no closed route through the {views} views: some view has no path in or out")
    return Route(tuple(order), total, method)


def _held_karp(times: np.ndarray) -> list[int]:
    """Exact tour by dynamic programming: cost[S, j] = the shortest path from home through the set
    S of views (a bitmask over views 1..V) ending at view j."""
    v = len(times) - 1
    full = 1 << v
    cost = np.full((full, v), np.inf)
    parent = np.full((full, v), -1, dtype=np.int64)
    for j in range(v):
        cost[1 << j, j] = times[0, j + 1]
    leg = times[1:, 1:]  # (V, V) view to view
    bits = (np.arange(full)[:, None] >> np.arange(v)[None, :]) & 1  # (2^V, V)
    for mask in range(1, full):
        here = cost[mask]
        if not np.isfinite(here).any():
            continue
        # Extend every end j of this mask by every view k not in it.
        step = here[:, None] + leg  # (j, k)
        outside = np.flatnonzero(bits[mask] == 0)
        if outside.size == 0:
            continue
        best_j = np.argmin(step[:, outside], axis=0)
        best = step[best_j, outside]
        for k, j, c in zip(outside, best_j, best):
            target = mask | (1 << k)
            if c < cost[target, k]:
                cost[target, k] = c
                parent[target, k] = j
    closing = cost[full - 1] + times[1:, 0]
    if not np.isfinite(closing).any():
        raise RouteError(f"no closed route through the {v} views: some view has no path in or out")
    end = int(np.argmin(closing))
    order, mask = [], full - 1
    while end >= 0:
        order.append(end + 1)
        previous = int(parent[mask, end])
        mask &= ~(1 << end)
        end = previous
    return order[::-1]


def _or_tools(times: np.ndarray, solution_limit: int, time_cap_s: float) -> list[int]:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(times)
    finite = np.isfinite(times)
    big = int(_TIME_SCALE * (np.max(times[finite]) if finite.any() else 1.0) * n * 10) + 1
    arcs = np.where(finite, np.rint(times * _TIME_SCALE), big).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)

    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(arcs.tolist()))  # no Python callback
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    search.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    search.solution_limit = int(solution_limit)
    search.time_limit.FromMilliseconds(int(1000 * time_cap_s))
    solution = routing.SolveWithParameters(search)
    if solution is None:
        raise RouteError(f"OR-Tools found no route through the {n - 1} views")
    order, index = [], solution.Value(routing.NextVar(routing.Start(0)))
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return order
