"""The order of the views (optimization/route.py): Held-Karp against brute force, OR-Tools against
Held-Karp, and a view with no way in."""

import itertools

import numpy as np
import pytest

from bestview_drake.optimization.route import RouteError, order_route, tour_time


def _points_times(rng, views: int) -> np.ndarray:
    p = rng.uniform(-1, 1, (views + 1, 3))
    return np.linalg.norm(p[:, None] - p[None], axis=2)


def test_held_karp_is_the_brute_force_optimum_on_asymmetric_times():
    rng = np.random.default_rng(11)
    for _ in range(15):
        times = rng.uniform(0.2, 3.0, (8, 8))
        np.fill_diagonal(times, 0.0)
        route = order_route(times)
        best = min(tour_time(times, order) for order in itertools.permutations(range(1, 8)))
        assert route.method == "held-karp"
        assert sorted(route.order) == list(range(1, 8))
        assert route.time_s == pytest.approx(best, abs=1e-12)
        assert route.time_s == pytest.approx(tour_time(times, route.order))


def test_or_tools_beyond_the_exact_limit_finds_the_optimum_of_a_small_tour():
    rng = np.random.default_rng(5)
    for _ in range(3):
        times = _points_times(rng, 11)
        exact = order_route(times, exact_max=11)
        routed = order_route(times, exact_max=4)
        assert exact.method == "held-karp" and routed.method == "or-tools"
        assert sorted(routed.order) == list(range(1, 12))
        assert routed.time_s <= 1.001 * exact.time_s
        assert routed == order_route(times, exact_max=4)  # deterministic


def test_a_view_with_no_way_in_or_out():
    times = _points_times(np.random.default_rng(0), 4)
    times[3, :] = times[:, 3] = np.inf
    times[3, 3] = 0
    with pytest.raises(RouteError, match="no closed route through the 4 views"):
        order_route(times)
    one_way = _points_times(np.random.default_rng(0), 3)
    one_way[0, 2] = np.inf  # home cannot go to 2 directly: the tour goes around
    route = order_route(one_way)
    assert route.order[0] != 2 and np.isfinite(route.time_s)


def test_no_views_and_bad_times():
    assert order_route(np.zeros((1, 1))).order == ()
    with pytest.raises(ValueError, match="square"):
        order_route(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=">= 0"):
        order_route(np.array([[0.0, -1.0], [1.0, 0.0]]))
