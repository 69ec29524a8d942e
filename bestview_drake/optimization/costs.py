"""The thesis's cost functions J1 and J2 (equations 6.1 and 6.2), maximized by the optimizer.

Reachability is coded as in section 4.5: 0 when the robot can reach the view, -1 when it
cannot. With that coding both costs are at most 0 for a reachable view with score 1 under J1
("Bayesian Optimization maximizes from -inf to 0", section 6.4). Defaults: table 6.2 (J1) and
table 6.4 (J2).

    J1 = K_r R + K_s (S - 1)
    J2 = J1 - {K_p [S - max(S, S_p)]}^2 + K_b [S - min(S, S_b)]

The penalty term is non-zero only below S_p (it is -(K_p (S - S_p))^2), the boost only above S_b
(K_b (S - S_b)).
"""


import numpy as np

from bestview_drake.scenario.planner import CostConfig


def reach_code(reachable: bool) -> float:
    """The reachability term R of section 4.5: 0 if reachable, -1 if not."""
    return 0.0 if reachable else -1.0


def j1(reach: float, score: float, config: CostConfig) -> float:
    """Equation 6.1. `reach` is 0 (reachable) or -1, `score` in [0, 1]."""
    return config.K_r * reach + config.K_s * (score - 1.0)


def j2(reach: float, score: float, config: CostConfig) -> float:
    """Equation 6.2."""
    penalty = (config.K_p * (score - max(score, config.score_p))) ** 2
    boost = config.K_b * (score - min(score, config.score_b))
    return j1(reach, score, config) - penalty + boost


def cost(reach: float, score: float, config: CostConfig) -> float:
    """The configured cost function of (reach, score)."""
    if config.function == "J1":
        return j1(reach, score, config)
    if config.function == "J2":
        return j2(reach, score, config)
    raise ValueError(f"cost function must be 'J1' or 'J2', got {config.function!r}")


def score_of_cost(costs, config: CostConfig) -> np.ndarray:
    """The scores (n,) of reachable views from their costs (n,): the inverse of `cost` at reach 0
    (J1 and J2 rise strictly with the score), clipped to [0, 1]; an unreachable view's cost, below
    every reachable one's, gives 0."""
    grid = np.linspace(0.0, 1.0, 2001)
    values = np.array([cost(0.0, s, config) for s in grid])
    return np.interp(np.asarray(costs, dtype=float), values, grid, left=0.0, right=1.0)
