"""The fewest verdict-grade views (optimization/set_cover.py): the rule that a view judges a part,
the exact cover against brute force, and greedy where it is used."""

import itertools

import numpy as np
import pytest

from bestview_drake.optimization.set_cover import solve_set_cover, verdict_grade


def _brute_force(covers: np.ndarray, weights: np.ndarray) -> float:
    """The lightest cover of the coverable parts by trying every subset."""
    m = covers.shape[0]
    need = covers.any(axis=0)
    best = np.inf
    for size in range(m + 1):
        for subset in itertools.combinations(range(m), size):
            if covers[list(subset)].any(axis=0)[need].all() if subset else not need.any():
                best = min(best, weights[list(subset)].sum())
    return best


def test_each_criterion_rules_out_its_view():
    # 5 views x 2 parts; part 0's best objective is 1.0, part 1's 0.5; tolerances 2 mm / 1 deg and 1 mm / 1 deg.
    objective = np.array([[1.0, 0.5], [0.85, 0.45], [0.75, np.nan], [0.9, 0.5], [0.95, 0.0]])
    det_mm = np.array([[0.5, 0.4], [0.99, 0.49], [0.1, 0.1], [1.0, 0.1], [0.1, 0.1]])
    det_deg = np.array([[0.1, 0.1], [0.49, 0.2], [0.1, 0.1], [0.1, 0.6], [0.1, 0.1]])
    margin = np.array([[0.05, 0.05], [0.02, 0.05], [0.05, 0.05], [0.05, 0.05], [0.019, 0.05]])
    grade = verdict_grade(objective, det_mm, det_deg, margin, [2.0, 1.0], [1.0, 1.0],
                          objective_fraction=0.8, error_fraction=0.5, min_margin=0.02)
    expected = np.array([
        [True, True],     # the best of both
        [True, True],     # 0.85 >= 0.8; 0.99 < 1.0 mm; 0.49 < 0.5 deg; margin 0.02 at the limit
        [False, False],   # 0.75 < 0.8 x 1.0; not seen (NaN)
        [False, False],   # 1.0 mm is not under half of 2 mm; 0.6 deg over half of 1 deg
        [False, False],   # cannot tell part 0 from its twin (margin 0.019); objective 0: a wrong match
    ])
    assert np.array_equal(grade, expected), grade


def test_a_part_no_view_sees_is_covered_by_none():
    objective = np.array([[np.nan, 0.3], [-1.0, 0.2]])
    zeros = np.zeros((2, 2))
    grade = verdict_grade(objective, zeros, zeros, np.ones((2, 2)), 1.0, 1.0, objective_fraction=0.5,
                          error_fraction=0.5, min_margin=0.02)
    assert not grade[:, 0].any() and grade[:, 1].tolist() == [True, True]
    cover = solve_set_cover(grade)
    assert cover.uncovered == (0,) and len(cover.chosen) == 1


def test_the_exact_cover_is_the_brute_force_optimum():
    rng = np.random.default_rng(7)
    for trial in range(40):
        covers = rng.random((11, 7)) < 0.25
        weights = np.ones(11) if trial % 2 else rng.uniform(0.5, 2.0, 11)
        cover = solve_set_cover(covers, weights)
        assert cover.method == "milp"
        need = covers.any(axis=0)
        assert covers[list(cover.chosen)].any(axis=0)[need].all() if cover.chosen else not need.any()
        assert set(cover.uncovered) == set(np.flatnonzero(~need))
        assert cover.weight == pytest.approx(_brute_force(covers, weights), abs=1e-9)


def test_greedy_drops_what_its_later_choices_cover():
    # Greedy takes {0, 1, 3, 4} first (4 parts), then {2} and {5}: the first is then redundant.
    covers = np.zeros((3, 6), dtype=bool)
    covers[0, [0, 1, 2]] = covers[1, [3, 4, 5]] = covers[2, [0, 1, 3, 4]] = True
    greedy = solve_set_cover(covers, exact_max=0)
    assert greedy.method == "greedy" and greedy.chosen == (0, 1)
    assert solve_set_cover(covers).chosen == (0, 1)


def test_greedy_beyond_the_exact_limit_stays_within_its_bound():
    rng = np.random.default_rng(3)
    harmonic = sum(1 / k for k in range(1, 9))
    for _ in range(10):
        covers = rng.random((12, 8)) < 0.3
        exact = solve_set_cover(covers)
        greedy = solve_set_cover(covers, exact_max=5)
        assert greedy.method == "greedy"
        assert exact.weight <= greedy.weight <= harmonic * exact.weight
    many = rng.random((2000, 12)) < 0.05
    cover = solve_set_cover(many, exact_max=300)
    assert cover.method == "greedy" and many[list(cover.chosen)].any(axis=0).all()


def test_bad_shapes_and_weights_are_refused():
    with pytest.raises(ValueError, match="shape"):
        solve_set_cover(np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="weights > 0"):
        solve_set_cover(np.ones((2, 2), dtype=bool), np.array([1.0, 0.0]))
