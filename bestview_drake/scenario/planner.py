"""Settings of the offline planner (scenario key `planner`), typed for `yaml_load_typed`.

The names a planner setting may take are defined here, once: METHODS, COST_FUNCTIONS and
ACQUISITIONS; the command line's choices import them. This module must not use
`from __future__ import annotations`: `yaml_load_typed` reads the annotations as types.
"""

from dataclasses import dataclass, field

from bestview_drake.optimization.bo import BoConfig
from bestview_drake.optimization.costs import CostConfig
from bestview_drake.scenario.checks import Where, check_positive, fail, finite

#: The search methods of the offline planner.
METHODS = ("bo", "grid", "random")
#: The cost functions of equations 6.1 and 6.2.
COST_FUNCTIONS = ("J1", "J2")
#: The acquisition functions of the Bayesian optimizer.
ACQUISITIONS = ("ucb", "ei")


@dataclass
class PlannerConfig:
    """How the offline planner searches and judges the views.

    Fields:
        method: one of METHODS, "bo", "grid" or "random" (the command line's --method
            overrides it).
        cost: the cost function (J1/J2) and its multipliers (tables 6.2, 6.4).
        bo: the Bayesian optimizer (table 6.2: 10 initial views, 40 iterations).
        grid_n_phi, grid_n_theta: the sphere grid of table 6.1.
        random_views: views of the random baseline.
        correct_add_rel: a match is correct when its ADD is below this x the part's diameter.
        use_roi: crop each scan around the part's nominal pose before matching (the nominal
            pose is known offline); false matches the whole scan.
        min_margin: a correct match counts fully only when its score beats the best pose far
            from it (a flipped part) by this much; below, the objective is scaled by margin /
            min_margin (a view that cannot tell the part from its twin is no inspection view).
            0 turns it off.
    """

    method: str = "bo"
    cost: CostConfig = field(default_factory=CostConfig)
    bo: BoConfig = field(default_factory=BoConfig)
    grid_n_phi: int = 20
    grid_n_theta: int = 20
    random_views: int = 50
    correct_add_rel: float = 0.1
    use_roi: bool = True
    min_margin: float = 0.02


def check_planner(planner: PlannerConfig, where: Where) -> None:
    if planner.method not in METHODS:
        fail(where, "method", f"one of {', '.join(METHODS)}", planner.method)
    for name in ("grid_n_phi", "grid_n_theta"):
        if getattr(planner, name) < 2:
            fail(where, name, "an integer >= 2", getattr(planner, name))
    if planner.random_views < 1:
        fail(where, "random_views", "an integer >= 1", planner.random_views)
    if not (finite(planner.correct_add_rel) and 0 < planner.correct_add_rel <= 1):
        fail(where, "correct_add_rel", "a fraction of the diameter in (0, 1]", planner.correct_add_rel)
    if not (finite(planner.min_margin) and 0 <= planner.min_margin < 1):
        fail(where, "min_margin", "a score margin in [0, 1) (0 = off)", planner.min_margin)
    check_cost(planner.cost, where.at("cost"))
    check_bo(planner.bo, where.at("bo"))


def check_cost(cost: CostConfig, where: Where) -> None:
    if cost.function not in COST_FUNCTIONS:
        fail(where, "function", f"one of {', '.join(COST_FUNCTIONS)}", cost.function)
    for name in ("K_r", "K_s", "K_p", "K_b"):
        value = getattr(cost, name)
        if not (finite(value) and value >= 0):
            fail(where, name, "a multiplier >= 0", value)
    if not 0 <= cost.score_p <= cost.score_b <= 1:
        fail(where, "score_p", "thresholds 0 <= score_p <= score_b <= 1",
             got=f"score_p {cost.score_p}, score_b {cost.score_b}")


def check_bo(bo: BoConfig, where: Where) -> None:
    if bo.acquisition not in ACQUISITIONS:
        fail(where, "acquisition", f"one of {', '.join(ACQUISITIONS)}", bo.acquisition)
    if bo.initial_views < 1:
        fail(where, "initial_views", "an integer >= 1", bo.initial_views)
    for name in ("iterations", "gp_restarts", "skip_neighbours", "batch_size", "local_iterations"):
        if getattr(bo, name) < 0:
            fail(where, name, "an integer >= 0", getattr(bo, name))
    for name in ("candidates", "samples_per_direction", "local_best"):
        if getattr(bo, name) < 1:
            fail(where, name, "an integer >= 1", getattr(bo, name))
    for name in ("alpha", "kappa", "xi"):
        value = getattr(bo, name)
        if not (finite(value) and value >= 0):
            fail(where, name, "a number >= 0", value)
    check_positive(bo, ("skip_radius", "local_radius"), where, "a radius > 0 in candidate spacings")
    if not (finite(bo.design_forecast) and 0 <= bo.design_forecast <= 1):
        fail(where, "design_forecast", "a fraction in [0, 1]", bo.design_forecast)
