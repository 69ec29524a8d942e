"""Settings of the offline planner (scenario key `planner`), typed for `yaml_load_typed`."""

from dataclasses import dataclass, field

from bestview_drake.optimization.bo import BoConfig
from bestview_drake.optimization.costs import CostConfig

METHODS = ("bo", "grid", "random")


@dataclass
class PlannerConfig:
    """How the offline planner searches and judges the views.

    Fields:
        method: "bo", "grid" or "random" (the command line's --method overrides it).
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
