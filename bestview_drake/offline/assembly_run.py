"""`bestview plan` on an assembly: candidates around every part, each rendered once and judged for
every part it sees, the fewest verdict-grade views by set cover, their route from home and back,
and the plan's files (issue 27).

    result = plan_assembly_run(scenario, out_dir)        # the budget: assembly.cycle.budget_s
    result.summary, result.parts (one row per part), result.plan (`planning.assembly_plan.AssemblyPlan`)

Steps:

1. the candidates (`assembly.search.method`): by default one BO per part on its view sphere
   (`offline.assembly_search`: at most `assembly.search.views_per_part` views each, the forecast
   as the GP's second input, the early stop); or a `assembly.grid_n_phi` x `assembly.grid_n_theta`
   grid on each part's view sphere (`offline.assembly.candidate_grid`). Deterministic: the
   scenario's seed seeds the searches and drives the sensor noise;
2. each candidate rendered once, every part it sees matched and judged
   (`offline.assembly.AssemblyEvaluator`): a view made for one part judges the others it sees;
3. the plan (`planning.assembly_plan.plan_assembly`): the verdict-grade views, their exact set
   cover (greedy beyond `assembly.cover.exact_max_candidates`), the route through them from home
   over collision-free transitions (`AssemblyEvaluator.clear_path`) timed by ruckig, its cycle
   with each part's match time the inspection's own measurement of it, timed on the render of the
   stop that judges it (`offline.assembly_timing`); the naive plan (each part's best view in the
   listed order, timed alike) for comparison;
4. the files, written into `out_dir` at once (`io.atomic.atomic_dir`):
   - `assembly_plan.csv`: one row per stop in route order, then the way home: the candidate, its
     sensor pose X_WS (x y z metres, qx qy qz qw, the candidate's pose; q its IK solution), the
     parts matched there first and those it could rescan, its motion, settle, capture and match
     seconds and the cumulative time at the stop's end;
   - `parts.csv`: one row per part: the stop that judges it, its objective there against its best,
     its detectable errors against its tolerance, or "no verdict-grade view" and why
     (`no_view_reason`);
   - `summary.json`: the views chosen, the set cover's method and its lower bound (the LP
     relaxation's optimum rounded up: the chosen count is optimal when they meet), the cycle and
     its breakdown, the naive plan's cycle, the evaluations spent and the time;
   - `scene.html`: the cell, the parts, the robot at the first stop, the stops' frusta numbered in
     route order and the route from home and back; `report.html` with `cycle_timeline.png`, the
     cycle's timeline, one bar per stop (`offline.assembly_view`).

A part no view judges is named (`parts.csv`, `summary.json`'s `unjudged`); the others are still
planned. A cycle budget (`assembly.cycle.budget_s`) shorter than one view is an input error
(`CycleBudgetError`): before any work when it is under the settle and capture of one stop, after
the plan when it is under the plan's cheapest stop (its way from home and back, settle, capture
and match).

Units: metres, seconds, mm and degrees as the column names say; joint angles radians.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import atomic_dir, write_text_atomic
from bestview_drake.offline.assembly import (
    AssemblyEvaluator,
    EvaluationStats,
    candidate_grid,
    check_overlaps,
    evaluate_candidates,
)
from bestview_drake.offline.assembly_pool import AssemblyPool
from bestview_drake.planning.assembly_plan import AssemblyPlan, PartFigures, naive_plan, plan_assembly
from bestview_drake.scenario import Scenario
from bestview_drake.scenario.assembly import CycleConfig, least_budget_s
from bestview_drake.station.arms import ARMS

_log = logging.getLogger(__name__)

#: The files the plan writes.
PLAN_CSV, PARTS_CSV, SUMMARY_JSON = "assembly_plan.csv", "parts.csv", "summary.json"
SCENE_HTML, REPORT_HTML = "scene.html", "report.html"
#: parts.csv's status of a part no candidate judges.
NO_VIEW = "no verdict-grade view"


class CycleBudgetError(BestviewError):
    """A cycle budget shorter than one view of the plan."""


@dataclass(frozen=True)
class AssemblyRunResult:
    """What `plan_assembly_run` made and where it wrote it."""

    plan: AssemblyPlan
    summary: dict
    parts: list[dict]
    stops: list[dict]
    plan_csv: Path
    parts_csv: Path
    summary_json: Path


def check_cycle_budget(budget_s: float | None, cycle: CycleConfig, flag: str = "--cycle-budget-s") -> None:
    """Refuses, before any work, a budget under one stop's settle and capture
    (`scenario.assembly.least_budget_s`), naming `flag`."""
    if budget_s is None:
        return
    least = least_budget_s(cycle)
    if not (math.isfinite(budget_s) and budget_s >= least):
        raise CycleBudgetError(f"{flag} {budget_s:g}: shorter than one view; expected at least the settle "
                               f"and capture of one stop, {least:.2f} s (assembly.cycle.settle_s + capture_s), "
                               "plus its motion and match")


def plan_assembly_run(scenario: Scenario, out_dir: Path, workers: int = 1) -> AssemblyRunResult:
    """Plans the assembly of `scenario` and writes its files into `out_dir` (module docstring);
    its cycle budget is `assembly.cycle.budget_s` (checked at loading against one stop's settle
    and capture). `workers`: evaluators rendering the BO searches' views in parallel (this
    process and workers - 1 processes, `offline.assembly_pool`; the grid is evaluated here).

    Raises:
        CycleBudgetError: the budget shorter than the plan's cheapest view (nothing written).
        ScenarioError: parts that overlap in the CAD (`offline.assembly.check_overlaps`).
    """
    config = scenario.assembly
    cycle_budget_s = config.cycle.budget_s
    check_cycle_budget(cycle_budget_s, config.cycle, "assembly.cycle.budget_s")
    start = time.perf_counter()
    check_overlaps(scenario)
    # the workers build their stations while this process builds its own
    pool = AssemblyPool(scenario, None, workers) if workers > 1 else None
    try:
        evaluator = AssemblyEvaluator(scenario, check=False)  # checked above
        if pool is not None:
            pool.local = evaluator
        setup_s = time.perf_counter() - start
        return _plan_with(scenario, out_dir, evaluator, pool, workers, start, setup_s, cycle_budget_s)
    finally:
        if pool is not None:
            pool.close()


def _plan_with(scenario: Scenario, out_dir: Path, evaluator: AssemblyEvaluator, pool, workers: int, start: float,
               setup_s: float, cycle_budget_s) -> AssemblyRunResult:
    config = scenario.assembly
    grid, figures, q, stats, searches = search_candidates(evaluator, scenario, pool)
    evaluation_s = time.perf_counter() - start - setup_s
    arm = ARMS[scenario.robot.model]
    q_home = np.asarray(scenario.robot.q_home, dtype=float)
    tolerance_mm, tolerance_deg = evaluator.tolerances()
    cycle, cover = config.cycle, config.cover
    timing = dict(speed_factor=cycle.speed_factor, settle_s=cycle.settle_s, capture_s=cycle.capture_s,
                  match_s=cycle.match_s, path_between=evaluator.clear_path())
    plan_start = time.perf_counter()
    figures, q = _without_way_from_home(figures, q, q_home, stats, timing["path_between"], tolerance_mm,
                                        tolerance_deg, cover, scenario.planner.min_margin)
    rule = dict(objective_fraction=cover.objective_fraction, error_fraction=cover.error_fraction,
                min_margin=scenario.planner.min_margin, exact_max_candidates=cover.exact_max_candidates,
                exact_max_views=cycle.exact_max_views)
    plan = plan_assembly(figures, q, q_home, arm, tolerance_mm, tolerance_deg, **rule, **timing)
    plan_s = time.perf_counter() - plan_start
    # the stops' match times as the inspection spends them, the naive plan's alike (step 3)
    measure_start = time.perf_counter()
    figures = with_measured_matches(evaluator, scenario, figures, q, plan, pool)
    plan = plan_assembly(figures, q, q_home, arm, tolerance_mm, tolerance_deg, **rule, **timing)
    measure_s = time.perf_counter() - measure_start
    _check_budget_against_plan(cycle_budget_s, plan)
    naive_views, naive_cycle = naive_plan(figures, q, q_home, arm, **timing)
    names = [p.name for p in scenario.parts]
    stops = _stop_rows(plan, grid, q, q_home, names, evaluator.checker.sensor_pose_at(q_home))
    parts = _part_rows(plan, figures, q, grid, stats, names, tolerance_mm, tolerance_deg, cover.objective_fraction,
                       cover.error_fraction, scenario.planner.min_margin)
    summary = _summary(scenario, plan, grid, stats, searches, names, naive_views, naive_cycle, cycle_budget_s,
                       {"setup_s": setup_s, "evaluation_s": evaluation_s, "plan_s": plan_s,
                        "measurement_timing_s": measure_s, "wall_s": time.perf_counter() - start}, workers)
    out_dir = Path(out_dir)
    with atomic_dir(out_dir) as tmp:
        write_text_atomic(tmp / PLAN_CSV, _csv(stops))
        write_text_atomic(tmp / PARTS_CSV, _csv(parts))
        write_text_atomic(tmp / SUMMARY_JSON, json.dumps(_finite(summary), indent=2, allow_nan=False) + "\n")
        _draw(tmp, scenario, plan, grid, q, evaluator.checker.sensor_pose_at(q_home), names, stops, parts, summary)
    return AssemblyRunResult(plan, summary, parts, stops, out_dir / PLAN_CSV, out_dir / PARTS_CSV,
                             out_dir / SUMMARY_JSON)


def with_measured_matches(evaluator: AssemblyEvaluator, scenario: Scenario, figures: PartFigures, q: np.ndarray,
                          plan: AssemblyPlan, pool=None) -> PartFigures:
    """The figures with each part's match time replaced by the inspection's measurement of it,
    timed once on the render of the stop that judges it (of its naive view when the plan judges it
    nowhere; `offline.assembly_timing`) and counted wherever it is matched, in the plan and in the
    naive plan alike; the views and the route do not depend on it, the cycle does."""
    from bestview_drake.offline.assembly_timing import measurement_times
    from bestview_drake.planning.assembly_plan import naive_stops

    at: dict[int, int] = {}
    for view, parts in zip(plan.views, plan.matched_at):
        for part in parts:
            at.setdefault(part, view)
    for view, parts in zip(*naive_stops(figures, q)):
        for part in parts:
            at.setdefault(part, view)
    stops: dict[int, list[int]] = {}
    for part, view in sorted(at.items()):
        stops.setdefault(view, []).append(part)
    times = measurement_times(evaluator, scenario, stops, q, pool)
    match_s = np.array(figures.match_s, dtype=float)
    for (_, part), seconds in times.items():
        match_s[:, part] = np.where(np.isfinite(match_s[:, part]), seconds, np.nan)
    return dataclasses.replace(figures, match_s=match_s)


def search_candidates(evaluator: AssemblyEvaluator, scenario: Scenario, pool=None):
    """The evaluated candidates of the plan (step 1 and 2), by `assembly.search.method`: one BO per
    part (`offline.assembly_search.bo_candidates`) or the grid on each part's view sphere.

    Returns:
        candidates (list of `offline.assembly.Candidate`, M), figures (`PartFigures`, (M, N)), q
        ((M, 7), NaN rows unreachable), stats (`EvaluationStats`), searches (per part: the views its
        BO spent and why it ended; empty for the grid).
    """
    config = scenario.assembly
    if config.search.method == "bo":
        from bestview_drake.offline.assembly_search import bo_candidates

        _log.info("%d parts: one BO each, at most %d views per part", len(scenario.parts),
                  config.search.views_per_part)
        search = bo_candidates(evaluator, scenario, pool)
        return search.candidates, search.figures, search.q, search.stats, search.per_part
    grid = candidate_grid(scenario, config.grid_n_phi, config.grid_n_theta)
    _log.info("%d parts, %d candidates (%d x %d per part): evaluating", len(scenario.parts), len(grid),
              config.grid_n_phi, config.grid_n_theta)
    figures, q, _, stats = evaluate_candidates(evaluator, [c.X_WS for c in grid])
    return grid, figures, q, stats, []


def _draw(out_dir: Path, scenario: Scenario, plan: AssemblyPlan, grid, q, X_WS_home, names, stops, parts,
          summary) -> None:
    """scene.html (the route) and report.html with its timeline (`offline.assembly_view`)."""
    from bestview_drake.offline import assembly_view

    start = time.perf_counter()
    assembly_view.write_route_scene(out_dir / SCENE_HTML, scenario, plan, grid, q, X_WS_home, names, stops)
    assembly_view.write_timeline(out_dir / assembly_view.TIMELINE_PNG, stops)
    assembly_view.write_report(out_dir / REPORT_HTML, summary, stops, parts)
    _log.info("drawn: %s, %s (%.1f s)", SCENE_HTML, REPORT_HTML, time.perf_counter() - start)


#: The reason a reachable candidate is dropped when the arm has no clear way to it from home.
NO_WAY_FROM_HOME = "no clear path from home"


def _without_way_from_home(figures, q, q_home, stats, path_between, tolerance_mm, tolerance_deg, cover,
                           min_margin) -> tuple[PartFigures, np.ndarray]:
    """The figures and q with the rows made NaN (unreachable, as the IK's) of the verdict-grade
    candidates the arm cannot reach from home by a clear path (`path_between`): a route through
    them could not close. Dropping a part's best view lowers the bar of its others
    (`objective_fraction` of its best), so the grading is repeated until every verdict-grade
    candidate has its way from home."""
    from bestview_drake.planning.assembly_plan import grade_matrix

    q = np.array(q, dtype=float)
    arrays = {f.name: np.array(getattr(figures, f.name), dtype=float) for f in dataclasses.fields(figures)}
    cleared: set[int] = set()
    while True:
        reachable = np.all(np.isfinite(q), axis=1)
        covers = grade_matrix(PartFigures(**arrays), reachable, tolerance_mm, tolerance_deg, cover.objective_fraction,
                              cover.error_fraction, min_margin)
        dropped = False
        for i in (int(i) for i in np.flatnonzero(covers.any(axis=1)) if int(i) not in cleared):
            if path_between(q_home, q[i]) is None:
                q[i] = np.nan
                for values in arrays.values():
                    values[i] = np.nan
                stats.unreachable[i] = NO_WAY_FROM_HOME
                dropped = True
            else:
                cleared.add(i)
        if not dropped:
            return PartFigures(**arrays), q


def cheapest_stop_s(plan: AssemblyPlan) -> float:
    """The shortest cycle of one stop of the plan alone: from home to it and back, its settle,
    capture and match, seconds (inf for a plan without views)."""
    best = math.inf
    for view in plan.cycle.views:
        alone = plan.times[0, view.node] + plan.times[view.node, 0] + view.settle_s + view.capture_s + view.match_s
        best = min(best, float(alone))
    return best


def _check_budget_against_plan(budget_s: float | None, plan: AssemblyPlan) -> None:
    if budget_s is None or not plan.cycle.views:
        return
    least = cheapest_stop_s(plan)
    if budget_s < least:
        raise CycleBudgetError(f"the cycle budget {budget_s:g} s (--cycle-budget-s, assembly.cycle.budget_s): shorter "
                               f"than one view; expected at least {least:.2f} s, the plan's cheapest view alone (from "
                               "home and back, settle, capture, match)")


def _stop_rows(plan: AssemblyPlan, grid, q: np.ndarray, q_home: np.ndarray, names: list[str], X_WS_home) -> list[dict]:
    """assembly_plan.csv's rows: each stop in route order, then home."""
    rows, end = [], 0.0
    timed = plan.cycle.as_rows()
    for k, (view, row) in enumerate(zip(plan.views, timed)):
        matched = plan.matched_at[k]
        rescans = [n for n in range(len(names)) if plan.covers[view, n] and n not in matched]
        end += row["total_s"]
        rows.append({"stop": row["stop"], "view": view, "made_for": names[grid[view].owner],
                     "phi_deg": grid[view].phi_deg, "theta_deg": grid[view].theta_deg,
                     **_pose_columns(grid[view].X_WS), **_q_columns(q[view]),
                     "judges": ";".join(names[n] for n in matched), "rescans": ";".join(names[n] for n in rescans),
                     **{key: row[key] for key in ("motion_s", "settle_s", "capture_s", "match_s", "total_s")},
                     "cumulative_s": end})
    home = timed[-1]
    end += home["total_s"]
    rows.append({"stop": home["stop"], "view": "home", "made_for": "", "phi_deg": "", "theta_deg": "",
                 **_pose_columns(X_WS_home), **_q_columns(q_home), "judges": "", "rescans": "",
                 **{key: home[key] for key in ("motion_s", "settle_s", "capture_s", "match_s", "total_s")},
                 "cumulative_s": end})
    return rows


def _pose_columns(X_WS) -> dict:
    p = X_WS.translation()
    quaternion = X_WS.rotation().ToQuaternion()
    return {"x": p[0], "y": p[1], "z": p[2], "qx": quaternion.x(), "qy": quaternion.y(), "qz": quaternion.z(),
            "qw": quaternion.w()}


def _q_columns(q: np.ndarray) -> dict:
    return {f"q{i}": float(value) for i, value in enumerate(q)}


def no_view_reason(part: int, figures: PartFigures, reachable: np.ndarray, grid, stats: EvaluationStats,
                   tolerance_mm: float, tolerance_deg: float, objective_fraction: float, error_fraction: float,
                   min_margin: float) -> str:
    """Why no candidate is verdict-grade for `part`, in words: the first condition of
    `optimization.set_cover.verdict_grade` that no reachable candidate meets."""
    own = [i for i, c in enumerate(grid) if c.owner == part]
    own_reachable = [i for i in own if reachable[i]]
    reasons: dict[str, int] = {}
    for i in own:
        if not reachable[i]:
            reason = stats.unreachable.get(i, "unreachable")
            reasons[reason] = reasons.get(reason, 0) + 1
    checked = len(own)
    if part in stats.around:  # a search that kept only the reachable views (BO)
        checked = stats.around[part]["checked"]
        for reason, count in stats.around[part]["reasons"].items():
            reasons[reason] = reasons.get(reason, 0) + count
    objective = np.asarray(figures.objective, float)[:, part]
    seen = reachable & np.isfinite(objective)
    if not seen.any():
        if not own_reachable:
            counted = ", ".join(f"{n} {r}" for r, n in sorted(reasons.items(), key=lambda item: -item[1]))
            return (f"unreachable: none of the {checked} views checked around it is reachable"
                    + (f" ({counted})" if counted else "") + " and no other view sees it")
        return (f"not seen: {len(own_reachable)} of the {checked} views checked around it are reachable, but none "
                "sees enough of it to match")
    correct = seen & (np.nan_to_num(objective, nan=0.0) > 0)
    if not correct.any():
        return f"no correct match: seen by {_views(int(seen.sum()))}, none matched it at its nominal pose"
    margin = np.asarray(figures.margin, float)[:, part]
    told = correct & (np.nan_to_num(margin, nan=-np.inf) >= min_margin)
    if not told.any():
        return (f"twin not told apart: {_views(int(correct.sum()))} match it, the best margin "
                f"{float(np.nanmax(margin[correct])):.3f} under planner.min_margin {min_margin:g}")
    near = told & (objective >= objective_fraction * np.nanmax(objective[told]))
    mm = np.asarray(figures.detectable_mm, float)[near, part]
    deg = np.asarray(figures.detectable_deg, float)[near, part]
    views = f"of the {_views(int(near.sum()))} that match it within {objective_fraction:g} of its best objective"
    if not np.isfinite(mm).any() and not np.isfinite(deg).any():
        return f"errors not detectable: {views}, none pins its pose down (the points seen leave a direction free)"
    return (f"errors not detectable: {views}, the smallest detectable errors are "
            f"{_bound(np.nanmin(mm), 'mm')} and {_bound(np.nanmin(deg), 'deg')}; expected under "
            f"{error_fraction:g} x its tolerance ({error_fraction * tolerance_mm:.2f} mm, "
            f"{error_fraction * tolerance_deg:.2f} deg) in one view")


def _views(count: int) -> str:
    return f"{count} view{'' if count == 1 else 's'}"


def _bound(value: float, unit: str) -> str:
    """A detectable error in words: its value, or "unbounded" (a direction the points seen leave free)."""
    if math.isfinite(value):
        return f"{float(value):.2f} {unit}"
    return f"unbounded in {'translation' if unit == 'mm' else 'rotation'} (a direction the points seen leave free)"


def _part_rows(plan: AssemblyPlan, figures: PartFigures, q: np.ndarray, grid, stats: EvaluationStats,
               names: list[str], tolerance_mm: np.ndarray, tolerance_deg: np.ndarray, objective_fraction: float,
               error_fraction: float, min_margin: float) -> list[dict]:
    """parts.csv's rows, one per part in the scenario's order."""
    reachable = np.all(np.isfinite(q), axis=1)
    objective = np.where(reachable[:, None], np.asarray(figures.objective, float), np.nan)
    stop_of = {view: k + 1 for k, view in enumerate(plan.views)}
    rows = []
    for n, name in enumerate(names):
        judged = plan.judged_by[n]
        best = np.nanmax(objective[:, n]) if np.isfinite(objective[:, n]).any() else math.nan
        row = {"part": name, "status": "judged" if judged else NO_VIEW, "stop": "", "view": "",
               "rescan_views": "", "objective": "", "best_objective": best,
               "verdict_grade_views": int(plan.covers[:, n].sum()), "detectable_mm": "", "detectable_deg": "",
               "tolerance_mm": tolerance_mm[n], "tolerance_deg": tolerance_deg[n], "margin": "", "reason": ""}
        if judged:
            view = judged[0]
            row.update(stop=stop_of[view], view=view, rescan_views=";".join(str(v) for v in judged[1:]),
                       objective=figures.objective[view, n], detectable_mm=figures.detectable_mm[view, n],
                       detectable_deg=figures.detectable_deg[view, n], margin=figures.margin[view, n])
        else:
            row["reason"] = no_view_reason(n, figures, reachable, grid, stats, float(tolerance_mm[n]),
                                           float(tolerance_deg[n]), objective_fraction, error_fraction, min_margin)
        rows.append(row)
    return rows


def cover_lower_bound(covers: np.ndarray) -> int:
    """A lower bound on the fewest candidates that cover every coverable part: the LP relaxation's
    optimum of the set cover, rounded up (HiGHS through `scipy.optimize.linprog`)."""
    from scipy.optimize import linprog

    covers = np.asarray(covers, dtype=bool)
    covers = covers[:, covers.any(axis=0)]
    covers = covers[covers.any(axis=1)]
    if covers.size == 0:
        return 0
    result = linprog(np.ones(len(covers)), A_ub=-covers.T.astype(float), b_ub=-np.ones(covers.shape[1]),
                     bounds=(0, 1), method="highs")
    if result.status != 0:
        raise RuntimeError(f"HiGHS could not solve the set cover's LP relaxation: {result.message}")
    return int(math.ceil(result.fun - 1e-6))


def _summary(scenario: Scenario, plan: AssemblyPlan, grid, stats: EvaluationStats, searches: list[dict],
             names: list[str], naive_views, naive_cycle, budget_s: float | None, times: dict,
             workers: int = 1) -> dict:
    cycle = plan.cycle
    breakdown = {"motion_s": cycle.motion_s, "settle_s": sum(v.settle_s for v in cycle.views),
                 "capture_s": sum(v.capture_s for v in cycle.views), "match_s": sum(v.match_s for v in cycle.views)}
    config = scenario.assembly
    return {
        "scenario": scenario.source,
        "seed": scenario.seed,
        "parts": names,
        "views_chosen": len(plan.views),
        "views": list(plan.views),
        "route": ["home", *plan.views, "home"],
        "route_method": plan.route.method,
        "unjudged": [names[n] for n in plan.unjudged],
        "judged_by": {names[n]: list(plan.judged_by[n]) for n in range(len(names))},
        "set_cover": {"method": plan.cover.method, "optimal": plan.cover.method == "milp",
                      "lower_bound": cover_lower_bound(plan.covers), "views": len(plan.cover.chosen)},
        "cycle_s": cycle.total_s,
        "cycle_breakdown_s": breakdown,
        "return_s": cycle.return_s,
        "cycle_budget_s": budget_s,
        "within_budget": None if budget_s is None else bool(cycle.total_s <= budget_s),
        "naive": {"views": list(naive_views), "cycle_s": naive_cycle.total_s},
        "evaluations": {"method": config.search.method, "workers": workers, "candidates": len(grid),
                        "grid": [config.grid_n_phi, config.grid_n_theta] if config.search.method == "grid" else None,
                        "views_per_part": config.search.views_per_part if config.search.method == "bo" else None,
                        "checked": stats.candidates, "reachable": stats.reachable, "renders": stats.renders,
                        "matches": stats.matches, "searches": searches, "stage_time_s": stats.time_s},
        "time_s": times,
    }


def _csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({key: _cell(value) for key, value in row.items()})
    return buffer.getvalue()


def _cell(value) -> str:
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(value) else f"{float(value):.6g}"
    return str(value)


def _finite(value):
    """A JSON-ready copy: numpy scalars as Python's, a NaN or an infinity as null."""
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
