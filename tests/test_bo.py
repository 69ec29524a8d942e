"""The Bayesian optimizer on synthetic objectives with a known optimum on the sphere."""

import dataclasses

import numpy as np
import pytest

from bestview_drake.geometry.viewpoints import SphereLimits, angles, direction
from bestview_drake.optimization.bo import (
    FeasibilityMemory,
    budget_spent,
    candidate_views,
    fibonacci_sphere,
    initial_state,
    observe,
    propose_batch,
    ucb_kappa,
)
from bestview_drake.optimization.costs import cost, j1, j2
from bestview_drake.scenario.planner import BoConfig, CostConfig

LIMITS = SphereLimits()


def _run(objective, config, seed, feasible=lambda d: True, skip=False, batch=1):
    candidates = candidate_views(LIMITS, config.candidates)
    state = initial_state(candidates, config, seed)
    memory = FeasibilityMemory(candidates, config) if skip else None
    checks = []
    history = []
    while not budget_spent(state, config):
        def check(i):
            checks.append(i)
            return feasible(candidates.d[i]), None

        proposals = propose_batch(state, candidates, config, check, seed, batch, memory=memory)
        if not proposals:
            break
        state = proposals[-1].state
        for proposal in proposals:
            value = objective(candidates.d[proposal.index])
            history.append((proposal.index, value))
            state = observe(state, proposal.index, value)
    return candidates, state, history, checks


def _bump(d_star, width=0.35):
    return lambda d: float(np.exp(-np.sum((d - d_star) ** 2) / width**2))


def _angle_deg(a, b):
    return np.degrees(np.arccos(np.clip(np.dot(a, b), -1, 1)))


def test_fibonacci_candidates_cover_the_patch_evenly():
    d = fibonacci_sphere(6000)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    c = candidate_views(LIMITS, 6000)
    phi, theta = angles(c.d)
    assert np.rad2deg(phi).min() >= 5 and np.rad2deg(phi).max() <= 90
    assert np.rad2deg(theta).min() >= -150 and np.rad2deg(theta).max() <= 150
    # The patch covers (1 - cos 5 deg ... cos 90) of a hemisphere times 300/360 of the azimuths.
    fraction = (np.cos(np.deg2rad(5)) - np.cos(np.deg2rad(90))) / 2 * 300 / 360
    assert len(c.d) == pytest.approx(6000 * fraction, rel=0.02)
    np.testing.assert_allclose(direction(phi, theta), c.d, atol=1e-12)


def test_bo_finds_a_known_optimum_within_3_deg_in_30_evaluations():
    d_star = direction(np.deg2rad(55.0), np.deg2rad(-116.0))
    config = BoConfig(initial_views=10, iterations=20, kappa=2.0)
    hits = 0
    for seed in range(6):
        candidates, state, history, _ = _run(_bump(d_star), config, seed)
        assert len(history) == 30
        best = max(history, key=lambda h: h[1])[0]
        hits += _angle_deg(candidates.d[best], d_star) <= 3.0
    assert hits >= 5


def test_unreachable_candidates_are_never_evaluated():
    # Views with theta > 0 are "unreachable"; the optimum of the objective lies among them, the
    # best reachable view is at the boundary theta = 0.
    d_star = direction(np.deg2rad(50.0), np.deg2rad(30.0))
    reachable = lambda d: angles(d)[1] <= 0.0
    config = BoConfig(initial_views=10, iterations=15, kappa=2.0)
    candidates, state, history, checks = _run(_bump(d_star, 0.6), config, 0, reachable)
    evaluated = [i for i, _ in history]
    assert all(reachable(candidates.d[i]) for i in evaluated)
    assert len(evaluated) == 25
    assert state.infeasible and not set(state.infeasible) & set(state.observed)
    assert len(checks) == len(evaluated) + len(state.infeasible)


def test_the_walk_skips_known_unreachable_regions_and_still_finds_the_boundary_optimum():
    # Half the patch unreachable, the objective's peak inside it: without the skip, every
    # proposal walks through the unreachable half candidate by candidate.
    d_star = direction(np.deg2rad(50.0), np.deg2rad(30.0))
    reachable = lambda d: angles(d)[1] <= 0.0
    config = BoConfig(initial_views=10, iterations=20, kappa=2.0)
    boundary = direction(np.deg2rad(50.0), 0.0)
    found = {}
    for skip in (False, True):
        candidates, state, history, checks = _run(_bump(d_star, 0.6), config, 0, reachable, skip=skip)
        assert len(history) == 30 and all(reachable(candidates.d[i]) for i, _ in history)
        best = max(history, key=lambda h: h[1])[0]
        found[skip] = (len(checks), _angle_deg(candidates.d[best], boundary))
    assert found[True][0] < 0.5 * found[False][0]  # far fewer exact checks
    assert found[True][1] < 10.0 and found[False][1] < 10.0  # both end at the boundary


def test_a_batch_holds_distinct_views_and_finds_the_optimum():
    d_star = direction(np.deg2rad(55.0), np.deg2rad(-116.0))
    config = BoConfig(initial_views=10, iterations=20, kappa=2.0)
    hits = 0
    for seed in range(6):
        candidates, state, history, _ = _run(_bump(d_star), config, seed, batch=3)
        indices = [i for i, _ in history]
        assert len(indices) == 30 == len(set(indices))
        best = max(history, key=lambda h: h[1])[0]
        hits += _angle_deg(candidates.d[best], d_star) <= 3.0
    assert hits >= 5
    # The kriging believer spreads a batch: the three views of one round are not neighbours.
    candidates = candidate_views(LIMITS, config.candidates)
    state = initial_state(candidates, config, 0)
    for i in state.design:
        state = observe(state, i, _bump(d_star)(candidates.d[i]))
    state = dataclasses.replace(state, design=())
    batch = propose_batch(state, candidates, config, lambda i: (True, None), 0, 3)
    d = candidates.d[[p.index for p in batch]]
    assert min(_angle_deg(d[a], d[b]) for a in range(3) for b in range(a + 1, 3)) > 2 * np.degrees(candidates.spacing)


def test_thesis_mode_feeds_unreachable_views_to_the_gp():
    reachable = lambda d: angles(d)[1] <= 0.0
    config = BoConfig(initial_views=10, iterations=5, kappa=2.0, thesis_mode=True)
    candidates, state, history, _ = _run(_bump(direction(0.8, 0.5)), config, 1, reachable)
    assert len(history) == 15 and not state.infeasible
    assert any(not reachable(candidates.d[i]) for i, _ in history)


def test_runs_are_deterministic_for_a_seed():
    objective = _bump(direction(0.9, -1.0))
    config = BoConfig(initial_views=5, iterations=5)
    a = _run(objective, config, 3)[2]
    b = _run(objective, config, 3)[2]
    c = _run(objective, config, 4)[2]
    assert a == b and a != c


def test_alpha_mapping():
    y = np.array([-5000.0, -4000.0, -3000.0])
    assert ucb_kappa(BoConfig(alpha=1e4), y) == pytest.approx(1e4 / np.std(y))
    assert ucb_kappa(BoConfig(alpha=1e4, kappa=3.0), y) == 3.0


def test_cost_functions_reproduce_hand_computed_values():
    c = CostConfig()  # tables 6.2 and 6.4: K_r 3000, K_s 5000, K_p 1000, K_b 2500, S_p 0.2, S_b 0.4
    # J1 = K_r R + K_s (S - 1)
    assert j1(0.0, 0.552, c) == pytest.approx(-2240.0)
    assert j1(-1.0, 0.552, c) == pytest.approx(-5240.0)
    assert j1(0.0, 1.0, c) == 0.0
    # J2 adds -(K_p (S - S_p))^2 below S_p and K_b (S - S_b) above S_b.
    assert j2(0.0, 0.552, c) == pytest.approx(-2240.0 + 2500 * 0.152)
    assert j2(0.0, 0.1, c) == pytest.approx(-4500.0 - (1000 * -0.1) ** 2)
    assert j2(0.0, 0.3, c) == pytest.approx(-3500.0)
    assert j2(-1.0, 0.0, c) == pytest.approx(-3000.0 - 5000.0 - 200.0**2)
    assert cost(0.0, 0.3, CostConfig(function="J1")) == pytest.approx(-3500.0)
    with pytest.raises(ValueError):
        cost(0.0, 0.3, CostConfig(function="J3"))


def test_the_4d_candidates_fill_the_roll_and_radius_box():
    two = candidate_views(LIMITS, 2000)
    four = candidate_views(LIMITS, 2000, (-np.pi / 2, np.pi / 2), (0.35, 0.6), per_direction=4)
    assert len(four.d) == 4 * len(two.d) and four.Z.shape == (len(four.d), 6)
    assert four.roll.min() >= -np.pi / 2 and four.roll.max() <= np.pi / 2
    assert four.rho.min() >= 0.35 and four.rho.max() <= 0.6
    # Low discrepancy: every quarter of the (roll, radius) box holds about a quarter of the views.
    quarter = (four.roll > 0) & (four.rho > 0.475)
    assert quarter.mean() == pytest.approx(0.25, abs=0.02)
    # The GP's input carries roll and radius; the 2-D set is unchanged (no embedding).
    assert two.Z is None and two.X.shape[1] == 3 and four.X.shape[1] == 6
    # The skip rule's unit: the median distance to the nearest other candidate in the embedding.
    from scipy.spatial import cKDTree

    assert four.spacing == pytest.approx(np.median(cKDTree(four.Z).query(four.Z, k=2)[0][:, 1]))


def test_the_last_iterations_search_near_the_best_views_and_none_before():
    # Two bumps: every view of the local phase lies within local_radius spacings of one of the
    # best three observed before it; with local_iterations 0 some late views lie farther.
    a, b = direction(np.radians(40), np.radians(60)), direction(np.radians(60), np.radians(-90))
    objective = lambda d: _bump(a, 0.3)(d) + 0.8 * _bump(b, 0.3)(d)  # noqa: E731
    base = BoConfig(initial_views=6, iterations=16, candidates=1500, gp_restarts=0, local_iterations=0)

    def far_late_views(config):
        candidates, state, history, _ = _run(objective, config, seed=3)
        radius = config.local_radius * candidates.spacing
        far = 0
        for k in range(len(history) - 6, len(history)):
            before = history[:k]
            best = [i for i, _ in sorted(before, key=lambda h: -h[1])[:config.local_best]]
            far += np.min(np.linalg.norm(candidates.d[best] - candidates.d[history[k][0]], axis=1)) > radius + 1e-9
        return far, max(v for _, v in history)

    far_global, best_global = far_late_views(base)
    far_local, best_local = far_late_views(dataclasses.replace(base, local_iterations=6))
    assert far_local == 0 and far_global > 0
    assert best_local >= best_global - 1e-9  # refining near the best loses nothing here
