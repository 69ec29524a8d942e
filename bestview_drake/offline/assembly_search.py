"""An assembly's candidate views from Bayesian optimization, one search per part, every render
judged for every part it sees (issue 27, point 3).

    search = bo_candidates(evaluator, scenario)          # assembly.search: views per part, forecast
    search.candidates          `offline.assembly.Candidate`s, in the order they were evaluated
    search.figures, search.q   (M, N) `PartFigures` and (M, 7) IK solutions, as `evaluate_candidates`'
    search.stats               the renders, matches and seconds spent (`EvaluationStats`)
    search.per_part            per part: the views its search spent, its best objective, why it ended

Each part k has its own BO (`offline.policies.BoPolicy`, the one-part planner's) on its own view
sphere (`view_sphere(part_scenario(scenario, k))`), with the seen-fraction forecast of that part
among the others (`offline.proxy.candidate_forecast`) as the GP's second input when
`planner.bo.forecast` is on. The searches take turns, one view each, in the parts' order: a part's
view is rendered once and every part it sees is matched and judged (`AssemblyEvaluator.evaluate`),
so a view made for one bolt also judges its neighbours; the part's own objective there is its BO's
cost (`optimization.costs.cost` of it, 0 when the part is not seen or not found). A part's search
ends after `assembly.search.views_per_part` views or at BO's early stop (`bo.nothing_better_left`
after `assembly.search.stop_after` views: no candidate left whose upper bound beats its best).

The candidates a plan then chooses from are all the views rendered, whichever part they were made
for: the set cover sees each view's figures for every part.

Deterministic for the scenario's seed: part k's BO is seeded with seed + k.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from bestview_drake.offline.assembly import AssemblyEvaluator, Candidate, EvaluationStats, part_scenario
from bestview_drake.offline.policies import BoPolicy
from bestview_drake.offline.proxy import candidate_forecast
from bestview_drake.optimization.costs import cost, score_of_cost
from bestview_drake.planning.assembly_plan import PartFigures
from bestview_drake.scenario import Scenario
from bestview_drake.views import view_sphere

_log = logging.getLogger(__name__)

#: The figures kept per evaluated view (`AssemblyEvaluator.evaluate`'s keys).
KEYS = ("objective", "detectable_mm", "detectable_deg", "margin", "match_s", "correct")


@dataclass(frozen=True)
class SearchResult:
    """The views the searches rendered and what they cost (module docstring)."""

    candidates: list[Candidate]
    figures: PartFigures
    q: np.ndarray
    correct: np.ndarray
    stats: EvaluationStats
    per_part: list[dict]
    gp_s: float


def _policy(scenario: Scenario, evaluator: AssemblyEvaluator, index: int) -> BoPolicy:
    """Part `index`'s BO on its own view sphere, its budget `assembly.search`'s."""
    own = part_scenario(scenario, index)
    sphere = view_sphere(own)
    planner, search = scenario.planner, scenario.assembly.search
    iterations = max(0, search.views_per_part - search.initial_views)
    config = dataclasses.replace(planner.bo, initial_views=search.initial_views, iterations=iterations,
                                 stop_after=search.stop_after, batch_size=1,
                                 local_iterations=min(planner.bo.local_iterations, iterations))
    forecast = None
    if planner.bo.forecast:
        model = evaluator.model(index)

        def forecast(candidates):
            X_WS = [sphere.sensor_pose(a, b, r, rho) for a, b, r, rho
                    in zip(candidates.phi, candidates.theta, candidates.roll, candidates.rho)]
            p_WC = np.array([X.translation() for X in X_WS])
            R_WS = np.array([X.rotation().matrix() for X in X_WS])
            return candidate_forecast(own, model, p_WC, sphere.p_WC, planner.min_margin, R_WS=R_WS)

    return BoPolicy(sphere, evaluator.checker.check, config, scenario.seed + index, forecast=forecast,
                    score_of=lambda costs: score_of_cost(costs, planner.cost))


def bo_candidates(evaluator: AssemblyEvaluator, scenario: Scenario, pool=None) -> SearchResult:
    """The candidates of the assembly's plan from one BO per part (module docstring). With a
    `pool` (`offline.assembly_pool.AssemblyPool`) the active parts' proposals of a round are
    evaluated in parallel, `pool.workers` at a time; a part's BO sees only its own views, so the
    candidates and their figures are the same for any worker count."""
    n = evaluator.parts
    names = [p.name for p in scenario.parts]
    stats = EvaluationStats()
    policies, states = [], []
    start = time.perf_counter()
    for k in range(n):
        policies.append(_policy(scenario, evaluator, k))
        states.append(policies[-1].initial())
    setup_s = time.perf_counter() - start
    candidates: list[Candidate] = []
    rows: dict[str, list] = {key: [] for key in KEYS}
    q_rows: list[np.ndarray] = []
    spent = [0] * n
    ended = [""] * n
    budget = scenario.assembly.search.views_per_part
    active = list(range(n))
    batch = pool.workers if pool is not None else 1
    while active:
        turn = 0
        while turn < len(active):
            proposed = []  # (part, view, state) of up to `batch` active parts, in the parts' order
            while turn < len(active) and len(proposed) < batch:
                k = active[turn]
                tic = time.perf_counter()
                views, state, skipped = policies[k].next_batch(states[k], 1)
                stats.time_s["propose"] = stats.time_s.get("propose", 0.0) + time.perf_counter() - tic
                stats.candidates += len(views) + len(skipped)
                around = stats.around.setdefault(k, {"checked": 0, "reasons": {}})
                around["checked"] += len(views) + len(skipped)
                for unreachable in skipped:
                    reason = (unreachable.reach.reason if unreachable.reach is not None else "") or "unreachable"
                    around["reasons"][reason] = around["reasons"].get(reason, 0) + 1
                if not views:
                    ended[k] = "budget spent" if states[k].evaluations >= budget else "early stop"
                    active.pop(turn)
                    continue
                proposed.append((k, views[0], state))
                turn += 1
            if not proposed:
                break
            configurations = [np.asarray(view.reach.q, dtype=float) for _, view, _ in proposed]
            if pool is not None:
                results = pool.evaluate(configurations, stats)
            else:
                results = [evaluator.evaluate(q, stats) for q in configurations]
            for (k, view, state), q, result in zip(proposed, configurations, results):
                stats.reachable += 1
                for key in KEYS:
                    rows[key].append(result[key])
                q_rows.append(q)
                candidates.append(Candidate(view.X_WS, k, float(np.degrees(view.phi)), float(np.degrees(view.theta))))
                objective = result["objective"][k]
                score = float(objective) if np.isfinite(objective) else 0.0
                states[k] = policies[k].observe(state, view, cost(0.0, score, scenario.planner.cost))
                spent[k] += 1
        if active:
            _log.info("assembly search: %d views rendered, %d of %d parts still searching", len(candidates),
                      len(active), n)
    m = len(candidates)
    arrays = {key: np.array(rows[key], dtype=float).reshape(m, n) for key in KEYS}
    figures = PartFigures(arrays["objective"], arrays["detectable_mm"], arrays["detectable_deg"], arrays["margin"],
                          arrays["match_s"])
    objective = np.where(np.isfinite(arrays["objective"]), arrays["objective"], 0.0)
    per_part = [{"part": names[k], "views_made_for": spent[k], "ended": ended[k],
                 "best_objective": float(objective[:, k].max()) if m else 0.0,
                 "views_seeing": int(np.count_nonzero(np.isfinite(arrays["objective"][:, k])))}
                for k in range(n)]
    gp_s = sum(p.gp_time_s for p in policies)
    stats.time_s["setup"] = setup_s  # the searches' forecasts
    stats.time_s["gp"] = gp_s  # of "propose" (the rest: the reachability checks)
    return SearchResult(candidates, figures, np.array(q_rows, dtype=float).reshape(m, 7), arrays["correct"], stats,
                        per_part, gp_s)
