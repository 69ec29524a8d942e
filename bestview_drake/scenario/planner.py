"""Settings of the offline planner (scenario key `planner`), typed for `yaml_load_typed`.

The names a planner setting may take are defined here, once: METHODS, COST_FUNCTIONS and
ACQUISITIONS; the command line's choices import them. This module must not use
`from __future__ import annotations`: `yaml_load_typed` reads the annotations as types.
"""

from dataclasses import dataclass, field

from bestview_drake.scenario.checks import Where, check_positive, fail, finite

#: The search methods of the offline planner.
METHODS = ("bo", "grid", "random")
#: The cost functions of equations 6.1 and 6.2.
COST_FUNCTIONS = ("J1", "J2")
#: The acquisition functions of the Bayesian optimizer.
ACQUISITIONS = ("ucb", "ei")


@dataclass
class CostConfig:
    """Cost function and its multipliers (tables 6.2 and 6.4).

    Fields:
        function: "J1" or "J2".
        K_r: reachability multiplier.
        K_s: score multiplier.
        K_p: penalty multiplier (J2).
        K_b: boost multiplier (J2).
        score_p: penalty threshold S_p (J2).
        score_b: boost threshold S_b (J2).
    """

    function: str = "J2"
    K_r: float = 3000.0
    K_s: float = 5000.0
    K_p: float = 1000.0
    K_b: float = 2500.0
    score_p: float = 0.2
    score_b: float = 0.4


@dataclass
class BoConfig:
    """Bayesian optimization settings (table 6.2).

    Fields:
        initial_views: views of the space-filling initial design ("BO samples").
        iterations: views proposed by the acquisition after them ("BO iterations").
        acquisition: "ucb" or "ei".
        alpha: the thesis's UCB alpha (cost units); kappa = alpha / std(costs). J2's quadratic
            penalty (-45000 for a wrong match) inflates std(costs), so with the thesis's 1e4
            kappa gets small; without the forecast input BO then settled in the first good basin
            (96% of the grid's best over 10 seeds on the demo); with it 1e4 and 1e5 do alike
            (bench/thesis_experiments).
        kappa: if > 0, the UCB weight used as is (no mapping from alpha).
        xi: EI's exploration margin, in standardized cost units.
        candidates: Fibonacci points on the whole sphere; those inside the limits are the
            candidate set.
        thesis_mode: feed unreachable views to the GP with the penalty cost (the thesis)
            instead of treating reachability as a known constraint.
        gp_restarts: restarts of the GP hyperparameter fit.
        skip_neighbours: skip a candidate (without checking it) when at least this many
            checked candidates lie within `skip_radius` spacings and none is feasible; 0 checks
            every candidate the walk reaches (the behaviour before the skip).
        skip_radius: the neighbourhood radius in candidate spacings (sqrt(4 pi / candidates)).
        batch_size: views proposed per round (evaluated in parallel); 0 = one per worker.
        forecast: use the seen-fraction forecast of each candidate (offline/proxy.py, ray casting,
            no render) as the GP's second input and to aim the initial design.
        design_forecast: the initial design is spread over the candidates forecast to see at
            least this fraction of the best forecast (0: over all candidates).
        samples_per_direction: in the 4-D view space, (roll, radius) samples per candidate
            direction.
        local_iterations: the last this many iterations search locally (a trust region): the
            acquisition is maximized only over the candidates within `local_radius` spacings
            of the `local_best` best views observed (everywhere, if none is left there).
        local_radius: the trust region's radius in candidate spacings.
        local_best: how many of the best views observed the trust region surrounds.
        stop_sigmas: the early stop (`bo.nothing_better_left`): after `stop_after` views, BO
            stops once no candidate's mean plus this many latent standard deviations exceeds the
            best found (0: never stops early).
        stop_after: the fewest views before an early stop.
    """

    initial_views: int = 10
    iterations: int = 40
    acquisition: str = "ucb"
    alpha: float = 1e5
    kappa: float = 0.0
    xi: float = 0.01
    candidates: int = 6000
    thesis_mode: bool = False
    gp_restarts: int = 1
    skip_neighbours: int = 2
    skip_radius: float = 4.0
    batch_size: int = 0
    forecast: bool = True
    design_forecast: float = 0.5
    samples_per_direction: int = 4
    local_iterations: int = 10
    local_radius: float = 3.0
    local_best: int = 3
    stop_sigmas: float = 2.0
    stop_after: int = 20

    @property
    def budget(self) -> int:
        """The views a run evaluates: the initial design and the iterations."""
        return self.initial_views + self.iterations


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
        rescore_views: before ranking, the top this many correct views (by their one draw) are
            evaluated again with fresh depth noise (`offline.rescore`), every method alike: the
            ranking compares expected objectives, not the largest of noisy draws; 0: none.
        rescore_draws: the fresh noise draws of each re-scored view (its first draw counts too).
        auto_roll: with the roll fixed (`view_sphere.roll_range_deg` empty), let the roll rule
            (offline/roll_rule.py) open roll as a dimension of BO's and the random baseline's
            search where the forecast says turning the D400's baseline shows more.
        auto_roll_gain: the rule opens roll when the best forecast over its roll sweep beats the
            best at the fixed roll by more than this fraction of it.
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
    rescore_views: int = 3
    rescore_draws: int = 4
    auto_roll: bool = True
    auto_roll_gain: float = 0.15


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
    for name in ("rescore_views", "rescore_draws"):
        value = getattr(planner, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            fail(where, name, "an integer >= 0", value)
    if not (finite(planner.auto_roll_gain) and planner.auto_roll_gain >= 0):
        fail(where, "auto_roll_gain", "a relative gain >= 0", planner.auto_roll_gain)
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
    for name in ("iterations", "gp_restarts", "skip_neighbours", "batch_size", "local_iterations", "stop_after"):
        if getattr(bo, name) < 0:
            fail(where, name, "an integer >= 0", getattr(bo, name))
    for name in ("candidates", "samples_per_direction", "local_best"):
        if getattr(bo, name) < 1:
            fail(where, name, "an integer >= 1", getattr(bo, name))
    for name in ("alpha", "kappa", "xi", "stop_sigmas"):
        value = getattr(bo, name)
        if not (finite(value) and value >= 0):
            fail(where, name, "a number >= 0", value)
    check_positive(bo, ("skip_radius", "local_radius"), where, "a radius > 0 in candidate spacings")
    if not (finite(bo.design_forecast) and 0 <= bo.design_forecast <= 1):
        fail(where, "design_forecast", "a fraction in [0, 1]", bo.design_forecast)
