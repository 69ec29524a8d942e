"""An assembly's plan from its evaluated candidates: the fewest verdict-grade views (a set cover),
their order (the shortest route from home and back), and its cycle time (issue 27).

    figures = PartFigures(objective, detectable_mm, detectable_deg, margin, match_s)   # each (M, N)
    plan = plan_assembly(figures, q_views (M, 7), q_home (7,), arm, tolerances, cover, cycle, min_margin,
                         path_between)
    plan.views            candidate indices in visiting order
    plan.judged_by[n]     the route's views that judge part n, in route order (the first judges it,
                          the next are its rescans)
    plan.unjudged         the parts no reachable candidate judges (named by the plan, the others planned)
    plan.cycle            the cycle time per stop and in total (`planning.cycle_time`)

The steps:

1. `optimization.set_cover.verdict_grade` marks which candidates judge which part; an
   unreachable candidate (q NaN) judges none.
2. The set cover's weights are 1 + `TIE_BREAK` x (the candidate's round trip from home, over the
   longest): the fewest views first, and among as few, the ones nearer home. The tie-breaks of
   all the chosen views add up to less than 1 while fewer than 1 / TIE_BREAK views are chosen, so
   they never buy an extra view.
3. The motion times between home and the chosen views (`planning.motion_time`, along the paths
   `path_between` gives: collision-free, timed by ruckig under the arm's limits), and the tour
   through them (`optimization.route`).
4. Each part is matched at the first stop that judges it; a stop's match time is the sum of its
   parts' measured match times (`cycle.match_s` for a part without one).

`naive_plan` is the baseline the issue measures against: each part's own best view, in the
parts' listed order (a view shared by consecutive parts visited once), by the same paths and limits.

Shapes: M candidates, N parts, V chosen views. Radians, seconds, mm, degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bestview_drake.optimization.route import Route, order_route
from bestview_drake.optimization.set_cover import SetCover, solve_set_cover, verdict_grade
from bestview_drake.planning.cycle_time import CycleTime, cycle_time
from bestview_drake.planning.motion_time import PathPlanner, motion_times, path_time, straight_path
from bestview_drake.station.arms import ArmSpec

#: The weight a candidate's round trip from home adds to its 1 in the set cover (step 2).
TIE_BREAK = 0.01


@dataclass(frozen=True)
class PartFigures:
    """What the evaluated candidates say of each part, each (M, N).

    Fields:
        objective: the part's objective from the candidate (NaN: not seen, not evaluated).
        detectable_mm, detectable_deg: the largest detectable translation and rotation errors.
        margin: the match's margin over its best rival.
        match_s: the part's match time there, seconds (NaN: not measured).
    """

    objective: np.ndarray
    detectable_mm: np.ndarray
    detectable_deg: np.ndarray
    margin: np.ndarray
    match_s: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return np.asarray(self.objective).shape


@dataclass(frozen=True)
class AssemblyPlan:
    """The chosen views and their route (module docstring).

    Fields:
        covers: (M, N) which candidates judge which part.
        cover: the set cover over the candidates (`chosen` in candidate indices).
        views: the chosen candidates in visiting order.
        route: the tour over nodes 1..V (node k is views' candidate `cover.chosen[k - 1]`).
        times: (V + 1, V + 1) motion times between home (0) and the chosen views, seconds.
        paths: {(i, j): (K, 7)} the joint paths timed, i < j in the nodes of `times`.
        cycle: the cycle time of the route.
        judged_by: for each part, the views (candidate indices) of the route that judge it, in route order.
        matched_at: for each stop of the route, the parts matched there.
        unjudged: the parts no reachable candidate judges.
    """

    covers: np.ndarray
    cover: SetCover
    views: tuple[int, ...]
    route: Route
    times: np.ndarray
    paths: dict
    cycle: CycleTime
    judged_by: tuple[tuple[int, ...], ...]
    matched_at: tuple[tuple[int, ...], ...]
    unjudged: tuple[int, ...] = field(default=())


def grade_matrix(figures: PartFigures, reachable: np.ndarray, tolerance_mm: np.ndarray, tolerance_deg: np.ndarray,
                 objective_fraction: float, error_fraction: float, min_margin: float) -> np.ndarray:
    """(M, N) the verdict-grade candidates (step 1): `verdict_grade` on the reachable ones only."""
    covers = verdict_grade(figures.objective, figures.detectable_mm, figures.detectable_deg, figures.margin,
                           tolerance_mm, tolerance_deg, objective_fraction=objective_fraction,
                           error_fraction=error_fraction, min_margin=min_margin)
    return covers & np.asarray(reachable, dtype=bool)[:, None]


def plan_assembly(figures: PartFigures, q_views: np.ndarray, q_home: np.ndarray, arm: ArmSpec,
                  tolerance_mm: np.ndarray, tolerance_deg: np.ndarray, *, objective_fraction: float,
                  error_fraction: float, min_margin: float, exact_max_candidates: int, exact_max_views: int,
                  speed_factor: float, settle_s: float, capture_s: float, match_s: float,
                  path_between: PathPlanner = straight_path) -> AssemblyPlan:
    """The assembly's plan (module docstring).

    Args:
        figures: the candidates' figures per part, each (M, N).
        q_views: (M, 7) each candidate's IK configuration, NaN rows for the unreachable ones.
        q_home: (7,) the home configuration: the route starts and ends there.
        arm: the arm's limits.
        tolerance_mm, tolerance_deg: (N,) each part's tolerances.
        objective_fraction, error_fraction, min_margin: the verdict-grade rule (`verdict_grade`).
        exact_max_candidates: the set cover's exact limit; exact_max_views: the route's.
        speed_factor, settle_s, capture_s, match_s: the cycle's settings (`scenario.assembly.CycleConfig`).
        path_between: collision-free joint paths between configurations (None: no path).
    """
    q_views = np.asarray(q_views, dtype=float)
    q_home = np.asarray(q_home, dtype=float)
    m, n = figures.shape
    if q_views.shape != (m, len(q_home)):
        raise ValueError(f"expected q_views of shape ({m}, {len(q_home)}), got {q_views.shape}")
    reachable = np.all(np.isfinite(q_views), axis=1)
    covers = grade_matrix(figures, reachable, tolerance_mm, tolerance_deg, objective_fraction, error_fraction,
                          min_margin)
    useful = np.flatnonzero(covers.any(axis=1))
    weights = np.ones(m)
    if useful.size:
        round_trip = np.array([2 * path_time(straight_path(q_home, q_views[i]), arm, speed_factor) for i in useful])
        weights[useful] += TIE_BREAK * round_trip / max(float(round_trip.max()), 1e-9)
    cover = solve_set_cover(covers, weights, exact_max=exact_max_candidates)
    chosen = list(cover.chosen)
    times, paths = motion_times(np.vstack([q_home, q_views[chosen]]) if chosen else q_home[None], arm, speed_factor,
                                path_between)
    route = order_route(times, exact_max=exact_max_views)
    views = tuple(chosen[node - 1] for node in route.order)
    judged_by, matched_at = _assignments(covers, views)
    stop_match = [_match_time(figures.match_s, view, parts, match_s) for view, parts in zip(views, matched_at)]
    cycle = cycle_time(route.order, times, stop_match, settle_s, capture_s)
    return AssemblyPlan(covers, cover, views, route, times, paths, cycle, judged_by, matched_at, cover.uncovered)


def naive_stops(figures: PartFigures, q_views: np.ndarray) -> tuple[list[int], list[list[int]]]:
    """The naive plan's stops: each part's own best reachable view (highest objective) in the
    parts' order, a view shared by consecutive parts visited once; parts with no positive
    objective left out. Returns the views and, for each, the parts matched there."""
    q_views = np.asarray(q_views, dtype=float)
    reachable = np.all(np.isfinite(q_views), axis=1)
    objective = np.where(reachable[:, None], np.nan_to_num(np.asarray(figures.objective, float), nan=-np.inf), -np.inf)
    views: list[int] = []
    parts_at: list[list[int]] = []
    for part in range(objective.shape[1]):
        best = int(np.argmax(objective[:, part]))
        if not objective[best, part] > 0:
            continue
        if views and views[-1] == best:
            parts_at[-1].append(part)
        else:
            views.append(best)
            parts_at.append([part])
    return views, parts_at


def naive_plan(figures: PartFigures, q_views: np.ndarray, q_home: np.ndarray, arm: ArmSpec, *, speed_factor: float,
               settle_s: float, capture_s: float, match_s: float,
               path_between: PathPlanner = straight_path) -> tuple[tuple[int, ...], CycleTime]:
    """The baseline (`naive_stops`) visited from home and back by the same paths and limits.

    Returns:
        views: the candidates in visiting order; the cycle time of visiting them from home and back.
    """
    q_views = np.asarray(q_views, dtype=float)
    views, parts_at = naive_stops(figures, q_views)
    configs = np.vstack([q_home, q_views[views]]) if views else np.asarray(q_home, float)[None]
    nodes = list(range(1, len(views) + 1))
    times = np.zeros((len(configs), len(configs)))
    for a, b in zip([0, *nodes], [*nodes, 0]):  # only the legs the baseline drives
        path = path_between(configs[a], configs[b])
        times[a, b] = np.inf if path is None else path_time(np.asarray(path, float), arm, speed_factor)
    stop_match = [_match_time(figures.match_s, view, parts, match_s) for view, parts in zip(views, parts_at)]
    return tuple(views), cycle_time(nodes, times, stop_match, settle_s, capture_s)


def _assignments(covers: np.ndarray, views: tuple[int, ...]):
    """For each part the route's views that judge it; for each stop the parts it judges first."""
    n = covers.shape[1]
    judged_by = tuple(tuple(v for v in views if covers[v, part]) for part in range(n))
    matched_at = tuple(tuple(part for part in range(n) if judged_by[part] and judged_by[part][0] == view)
                       for view in views)
    return judged_by, matched_at


def _match_time(match_s: np.ndarray, view: int, parts, default_s: float) -> float:
    values = [float(match_s[view, part]) for part in parts]
    return float(sum(v if np.isfinite(v) else default_s for v in values))
