"""An objective that carries signal (issue 26): fresh noise draws, the re-scored ranking, the
near-symmetric objective's scale, the McNemar noise of a margin and BO's early stop."""

import math
from dataclasses import replace

import numpy as np
import pytest
from pydrake.systems.sensors import CameraInfo, ImageDepth32F

from bestview_drake.geometry.viewpoints import SphereLimits, direction
from bestview_drake.io.views_csv import ViewRecord, expected_objective, ranked
from bestview_drake.offline.evaluation import Outcome
from bestview_drake.offline.rescore import rescore, top_correct
from bestview_drake.optimization.bo import (
    candidate_views,
    fit_gp,
    initial_state,
    latent_sd,
    nothing_better_left,
    observe,
    prior_bound,
)
from bestview_drake.optimization.costs import cost, score_of_cost
from bestview_drake.scenario.planner import BoConfig, CostConfig


def _effects_output(draw: int | None, seed: int = 3) -> np.ndarray:
    from bestview_drake.sensing.d400 import D400Effects
    from bestview_drake.systems.d400_system import D400DepthEffects

    info = CameraInfo(64, 48, np.pi / 3)
    system = D400DepthEffects(info, D400Effects(fx_px=info.focal_x(), baseline_m=0.055, depth_min_m=0.2, depth_max_m=3.0), seed)
    context = system.CreateDefaultContext()
    image = ImageDepth32F(64, 48)
    yy, xx = np.mgrid[0:48, 0:64]
    image.mutable_data[:, :, 0] = 0.5 + 0.002 * xx + 0.001 * yy  # a tilted plane
    system.get_input_port().FixValue(context, image)
    if draw is not None:
        system.set_noise_draw(context, draw)
    return system.get_output_port().Eval(context).data[:, :, 0].copy()


def test_a_noise_draw_is_fresh_and_reproducible_and_draw_0_is_the_seed_s_own():
    default, zero, one, one_again, two = (_effects_output(d) for d in (None, 0, 1, 1, 2))
    np.testing.assert_array_equal(default, zero)
    np.testing.assert_array_equal(one, one_again)
    finite = np.isfinite(zero) & np.isfinite(one) & np.isfinite(two)
    assert finite.mean() > 0.5
    assert np.abs(one - zero)[finite].mean() > 1e-5 and np.abs(two - one)[finite].mean() > 1e-5


def _record(objective: float, iteration: int, correct: int = 1) -> ViewRecord:
    return ViewRecord(x=0, y=0, z=0, qx=0, qy=0, qz=0, qw=1, reach=1, score=objective, phi_deg=0, theta_deg=0,
                      cost=0, iteration=iteration, method="grid", reason="reachable", correct=correct,
                      objective=objective)


def test_rescoring_ranks_by_the_mean_of_the_draws_not_the_luckiest_draw():
    # View 0 drew high once (0.50) but gives 0.30 on average; view 1 gives 0.45 every time.
    truth = {0: [0.30, 0.30, 0.30, 0.30], 1: [0.45] * 4, 2: [0.10] * 4}
    records = [_record(0.50, 0), _record(0.45, 1), _record(0.40, 2, correct=0), _record(0.20, 3)]
    views = list(range(len(records)))
    calls = []

    def evaluate(batch, draws):
        calls.append((list(batch), list(draws)))
        return [truth.get(v, [0.2] * 4)[k - 1] for v, k in zip(batch, draws)]

    assert top_correct(records, 2) == [0, 1]  # the wrong match (record 2) is never a candidate
    out, spent = rescore(records, views, evaluate, lambda value: value, count=2, draws=4)
    assert spent == 8 and calls == [([0] * 4 + [1] * 4, [1, 2, 3, 4] * 2)]
    assert out[0].objective_draws == 5 and out[0].objective_mean == pytest.approx((0.5 + 4 * 0.3) / 5)
    assert out[1].objective_mean == pytest.approx(0.45) and out[1].objective_sd == pytest.approx(0.0)
    assert out[3].objective_draws == 0 and expected_objective(out[3]) == 0.20
    # The re-scored views first (by their means), then the others by their one draw.
    assert [r.iteration for r in ranked(out)] == [1, 0, 3, 2]
    lucky = replace(out[3], objective=0.40, score=0.40)  # one draw above view 0's mean, never re-scored
    assert [r.iteration for r in ranked([*out[:3], lucky])] == [1, 0, 3, 2]
    assert rescore(records, views, evaluate, lambda v: v, count=2, draws=0) == (records, 0)


def test_a_near_symmetric_objective_scales_with_the_telling_samples_seen_and_the_margin_s_sign():
    base = dict(score=0.4, correct=True, translation_error_mm=0, rotation_error_deg=0, add_mm=0, match_time_s=0,
                min_margin=0.02)
    # No near-symmetry: the margin over min_margin, as before.
    assert Outcome(**base, margin=0.01).objective_score == pytest.approx(0.2)
    # Half the telling share shown, the margin ten sigma above 0: half the score.
    assert Outcome(**base, margin=0.01, telling=0.01, margin_sigma=0.001).objective_score == pytest.approx(0.2)
    # The same view with a margin of one sigma: P(|N(0, 1)| < 1) = 0.683 of it.
    assert Outcome(**base, margin=0.001, telling=0.01, margin_sigma=0.001).objective_score == pytest.approx(
        0.2 * 0.6827, rel=1e-3)
    # Flat where a view tells clearly: a margin of 3 or 6 sigma moves the objective by 0.3 %.
    clear = [Outcome(**base, margin=m, telling=0.01, margin_sigma=0.001).objective_score for m in (0.003, 0.006)]
    assert clear[1] / clear[0] == pytest.approx(1.0027, abs=1e-3)
    # A twin that fits better, and a wrong match, give nothing.
    assert Outcome(**base, margin=-0.002, telling=0.03, margin_sigma=0.001).objective_score == 0.0
    assert Outcome(**{**base, "correct": False}, margin=0.1, telling=0.03, margin_sigma=0.001).objective_score == 0.0
    # The telling share is a count: it moves the objective in proportion, where a fit difference jumps.
    shares = [Outcome(**base, margin=0.05, telling=t, margin_sigma=0.001).objective_score for t in (0.002, 0.004)]
    assert shares[1] == pytest.approx(2 * shares[0])


def test_the_margin_noise_is_mcnemar_s_on_a_real_match(tmp_path):
    from bestview_drake.perception.matcher import _telling_and_noise
    from bestview_drake.perception.model import load_model
    from bestview_drake.perception.scene import prepare_scene
    from bestview_drake.scenario.matching import MatcherConfig
    from bestview_drake.suite.parts import keyed_cylinder

    config = MatcherConfig()
    model = load_model(keyed_cylinder(), config, tmp_path)
    assert model.symmetries and len(model.telling_PD) == len(model.symmetries)
    # The part's own dense samples as the scan: every telling sample lies on it.
    p_CQ = model.p_PD
    scene = prepare_scene(p_CQ, model.n_PD, np.array([0.0, 0.0, 1.0]), model.diameter_m, config)
    telling, sigma = _telling_and_noise(np.eye(4), np.eye(4) @ model.symmetries[0], model, scene, config)
    total = len(model.p_PD)
    assert 0 < telling <= min(mask.mean() for mask in model.telling_PD) + 1e-12
    assert sigma >= 1 / total and sigma == pytest.approx(math.sqrt(round((sigma * total) ** 2)) / total)
    same_telling, same_sigma = _telling_and_noise(np.eye(4), np.eye(4), model, scene, config)
    assert same_telling == telling and same_sigma == pytest.approx(1 / total)  # no discordant sample


def test_score_of_cost_inverts_both_cost_functions():
    for function in ("J1", "J2"):
        config = CostConfig(function=function)
        scores = np.array([0.0, 0.05, 0.2, 0.33, 0.4, 0.41, 0.9, 1.0])
        costs = [cost(0.0, s, config) for s in scores]
        np.testing.assert_allclose(score_of_cost(costs, config), scores, atol=1e-3)
        assert score_of_cost([cost(-1.0, 0.0, config) - 1.0], config)[0] == 0.0


def test_bo_stops_early_only_when_nothing_left_can_beat_the_best():
    limits = SphereLimits()
    config = BoConfig(initial_views=10, iterations=40, candidates=300, stop_sigmas=2.0, stop_after=20)
    candidates = candidate_views(limits, config.candidates)
    d_star = direction(np.deg2rad(45.0), np.deg2rad(-60.0))
    objective = lambda d: 0.4 * float(np.exp(-np.sum((d - d_star) ** 2) / 0.8**2))  # noqa: E731
    identity = lambda costs: np.asarray(costs)  # noqa: E731
    state = initial_state(candidates, config, 0)
    # The first 20 views on the peak's slope, away from it: the rest of the patch unknown.
    order = np.argsort(np.linalg.norm(candidates.d - direction(np.deg2rad(60.0), np.deg2rad(20.0)), axis=1))
    for i in order[:19]:
        state = observe(state, int(i), objective(candidates.d[i]))
    assert not nothing_better_left(state, candidates, config, set(state.observed), 0, identity)  # too early
    state = observe(state, int(order[19]), objective(candidates.d[order[19]]))
    assert not nothing_better_left(state, candidates, config, set(state.observed), 0, identity)  # unknown regions
    near_peak = np.argsort(np.linalg.norm(candidates.d - d_star, axis=1))[:10]
    spread = np.linspace(0, len(candidates.d) - 1, 60).astype(int)  # and now the whole patch, its peak too
    for i in [*spread, *near_peak]:
        if int(i) not in state.observed:
            state = observe(state, int(i), objective(candidates.d[i]))
    assert nothing_better_left(state, candidates, config, set(state.observed), 0, identity)
    assert not nothing_better_left(state, candidates, config, set(state.observed), 0, None)  # off without scores
    off = BoConfig(**{**config.__dict__, "stop_sigmas": 0.0})
    assert not nothing_better_left(state, candidates, off, set(state.observed), 0, identity)


def test_bo_does_not_stop_on_one_good_view_among_zeros():
    """Heavy-tailed scores: 20 views spread over the sphere, one of them good. The GP fits a prior
    about the zeros under which the good view is an outlier; its bound nowhere exceeds the best,
    and neither does its prior bound, so the bound cannot tell and BO goes on."""
    limits = SphereLimits()
    config = BoConfig(initial_views=20, iterations=80, candidates=300, stop_sigmas=2.0, stop_after=20)
    candidates = candidate_views(limits, config.candidates)
    identity = lambda costs: np.asarray(costs)  # noqa: E731
    state = initial_state(candidates, config, 0)
    spread = np.linspace(0, len(candidates.d) - 1, 20).astype(int)
    for k, i in enumerate(spread):
        state = observe(state, int(i), 0.12 if k == 7 else 0.0)
    excluded = set(state.observed)
    assert not nothing_better_left(state, candidates, config, excluded, 0, identity)
    gp = fit_gp(candidates.X[list(state.observed)], np.asarray(state.costs), 0, 0)
    mu, sd = gp.predict(candidates.X[[i for i in range(len(candidates.d)) if i not in excluded]], return_std=True)
    best = float(np.max(gp.predict(candidates.X[list(state.observed)])))
    assert np.max(mu + 2.0 * latent_sd(gp, sd)) <= best  # the bound alone would have stopped
    assert prior_bound(gp, 2.0) <= best
