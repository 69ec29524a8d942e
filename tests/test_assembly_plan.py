"""An assembly's plan from evaluated candidates (planning/assembly_plan.py): the fewest reachable
verdict-grade views, their shortest route from home, and the cycle time; the naive baseline."""

import itertools

import numpy as np
import pytest

from bestview_drake.optimization.route import tour_time
from bestview_drake.planning.assembly_plan import PartFigures, naive_plan, plan_assembly
from bestview_drake.planning.motion_time import straight_path
from bestview_drake.station.arms import ARMS

PANDA = ARMS["panda"]
HOME = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
SETTINGS = dict(objective_fraction=0.8, error_fraction=0.5, min_margin=0.02, exact_max_candidates=300,
                exact_max_views=12, speed_factor=0.5, settle_s=0.3, capture_s=0.1, match_s=0.1)


def _instance(seed: int, m: int = 24, n: int = 6):
    rng = np.random.default_rng(seed)
    objective = np.where(rng.random((m, n)) < 0.3, rng.uniform(0.1, 1.0, (m, n)), np.nan)
    figures = PartFigures(objective, rng.uniform(0.1, 0.6, (m, n)), rng.uniform(0.05, 0.3, (m, n)),
                          rng.uniform(0.0, 0.1, (m, n)), rng.uniform(0.05, 0.2, (m, n)))
    q = HOME + rng.uniform(-0.6, 0.6, (m, 7))
    q = np.clip(q, PANDA.lower + 0.01, PANDA.upper - 0.01)
    q[rng.random(m) < 0.2] = np.nan
    return figures, q


def test_the_plan_is_the_fewest_reachable_views_and_their_shortest_route():
    for seed in range(4):
        figures, q = _instance(seed)
        plan = plan_assembly(figures, q, HOME, PANDA, np.full(6, 2.0), np.full(6, 1.0), **SETTINGS)
        covers = plan.covers
        reachable = np.all(np.isfinite(q), axis=1)
        assert not covers[~reachable].any()
        coverable = covers.any(axis=0)
        assert set(plan.unjudged) == set(np.flatnonzero(~coverable))
        # the fewest: no smaller set of candidates covers the coverable parts
        fewest = next(k for k in range(7) if any(covers[list(c)].any(axis=0)[coverable].all()
                                                 for c in itertools.combinations(range(len(q)), k)))
        assert len(plan.views) == fewest
        assert covers[list(plan.views)].any(axis=0)[coverable].all()
        # the route is the shortest tour through the chosen views (Held-Karp), from home and back
        best = min(tour_time(plan.times, order) for order in itertools.permutations(range(1, fewest + 1)))
        assert plan.route.time_s == pytest.approx(best)
        assert plan.cycle.motion_s == pytest.approx(plan.route.time_s)
        # each judged part is matched once, at the first stop that judges it
        matched = [p for parts in plan.matched_at for p in parts]
        assert sorted(matched) == sorted(np.flatnonzero(coverable).tolist())
        for part in np.flatnonzero(coverable):
            assert plan.judged_by[part][0] in plan.views and covers[plan.judged_by[part][0], part]
        match = sum(figures.match_s[v, p] for v, parts in zip(plan.views, plan.matched_at) for p in parts)
        assert plan.cycle.total_s == pytest.approx(plan.route.time_s + fewest * 0.4 + match)


def test_a_pair_with_no_path_is_routed_around():
    figures, q = _instance(1)
    free = plan_assembly(figures, q, HOME, PANDA, np.full(6, 2.0), np.full(6, 1.0), **SETTINGS)
    assert len(free.views) >= 3
    a, b = q[free.views[0]], q[free.views[1]]  # forbid the first leg between views

    def planner(x, y):
        if {tuple(x), tuple(y)} == {tuple(a), tuple(b)}:
            return None
        return straight_path(x, y)

    blocked = plan_assembly(figures, q, HOME, PANDA, np.full(6, 2.0), np.full(6, 1.0), **SETTINGS,
                            path_between=planner)
    assert set(blocked.views) == set(free.views)
    order = list(blocked.views)
    legs = set(zip(order[:-1], order[1:])) | set(zip(order[1:], order[:-1]))
    assert (free.views[0], free.views[1]) not in legs
    assert np.isfinite(blocked.cycle.total_s) and blocked.route.time_s >= free.route.time_s - 1e-9


def test_the_naive_baseline_visits_each_parts_best_view_in_order():
    figures, q = _instance(2)
    objective = np.array(figures.objective, dtype=float)
    objective[:, 1] = objective[:, 0] = np.nan
    objective[5, [0, 1]] = [0.9, 0.8]  # parts 0 and 1 share their best view: one stop
    q[5] = HOME + 0.1
    figures = PartFigures(objective, figures.detectable_mm, figures.detectable_deg, figures.margin, figures.match_s)
    views, cycle = naive_plan(figures, q, HOME, PANDA, speed_factor=0.5, settle_s=0.3, capture_s=0.1, match_s=0.1)
    reachable = np.all(np.isfinite(q), axis=1)
    masked = np.where(reachable[:, None], np.nan_to_num(objective, nan=-np.inf), -np.inf)
    expected = []
    for part in range(6):
        best = int(np.argmax(masked[:, part]))
        if masked[best, part] > 0 and (not expected or expected[-1] != best):
            expected.append(best)
    assert views == tuple(expected) and views[0] == 5
    assert len(cycle.views) == len(views)
    assert cycle.views[0].match_s == pytest.approx(figures.match_s[5, 0] + figures.match_s[5, 1])
