"""An offline run: the diagram of the planner loop (thesis figure 4.1), simulated until done.

    ViewController ──q──► station (panda.position) ──camera.point_cloud──► SurfaceMatcher
          ▲                                                                    │
          └──────────────────────────── match ◄────────────────────────────────┘

The controller's policy (BO, grid or random) picks each view; reachability is checked on a
separate render-free station before anything is rendered; a reachable view is rendered with the
D400 effects, matched and judged against the part's true pose; the cost goes back to the policy.
Outputs (written into a temporary folder beside the output folder, renamed into place at the end:
an interrupted run leaves no complete-looking folder): views.csv (one row per evaluated view,
ranked), summary.json, report.html with its figures, scene.html (the Meshcat scene: views coloured
by score, the best camera's frustum; opens offline).
"""

from __future__ import annotations

import json
import logging
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import atomic_dir, check_output_dir, output_lock, write_text_atomic
from bestview_drake.io.views_csv import ViewRecord, load_views_csv, objective, ranked, save_views_csv
from bestview_drake.lifetimes import owned
from bestview_drake.offline.compare import cell_key
from bestview_drake.offline.evaluation import RunLog, judge_match, view_record
from bestview_drake.offline.view_pipeline import (
    STAGES,
    Detectability,
    add_view_pipeline,
    peak_rss_mb,
    stage_models,
    view_detectable,
)
from bestview_drake.offline.policies import BoPolicy, grid_policy, random_policy
from bestview_drake.offline.proxy import candidate_forecast
from bestview_drake.offline.report import write_report
from bestview_drake.offline.rescore import rescore
from bestview_drake.offline.roll_rule import with_roll_rule
from bestview_drake.offline.twins import twin_report
from bestview_drake.offline.workers import LocalPool, check_workers
from bestview_drake.optimization.costs import score_of_cost
from bestview_drake.perception.model import part_model
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.planning.reachability_cache import cache_for
from bestview_drake.scenario import Scenario, pose
from bestview_drake.scenario.planner import METHODS
from bestview_drake.station.assets import StationAssets, prepare_assets
from bestview_drake.systems.view_controller import ViewController
from bestview_drake.views import view_sphere

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanResult:
    """What a run produced: its records (ranked) and the paths of its files."""

    records: list[ViewRecord]
    summary: dict
    csv: Path
    summary_json: Path
    report: Path


def make_policy(scenario: Scenario, method: str, check, seed: int, cache=None, model=None, assets=None):
    """The policy of a method ("bo", "grid", "random") for the scenario's sphere.

    BO with `planner.bo.forecast` gets each candidate's seen-fraction forecast (needs `model`; the
    cell's surfaces from the station's files `assets`, None: prepared there). BO and random search
    roll too where the roll rule (offline/roll_rule.py, `planner.auto_roll`) opens it.
    """
    sphere = view_sphere(scenario)
    planner = scenario.planner
    if method in ("bo", "random"):  # the grid stays 2-D
        sphere = with_roll_rule(sphere, scenario, model, assets)
    if method == "bo":
        def forecast(candidates):
            X_WS = [sphere.sensor_pose(a, b, r, rho) for a, b, r, rho
                    in zip(candidates.phi, candidates.theta, candidates.roll, candidates.rho)]
            p_WC = np.array([X.translation() for X in X_WS])
            R_WS = np.array([X.rotation().matrix() for X in X_WS])  # the roll places the second imager
            return candidate_forecast(scenario, model, p_WC, sphere.p_WC, planner.min_margin, assets, R_WS=R_WS)

        use_forecast = planner.bo.forecast and model is not None
        return BoPolicy(sphere, check, planner.bo, seed, cache, forecast if use_forecast else None,
                        score_of=lambda costs: score_of_cost(costs, planner.cost))
    if method == "grid":
        return grid_policy(sphere, check, planner.grid_n_phi, planner.grid_n_theta, cache)
    if method == "random":
        return random_policy(sphere, check, planner.random_views, seed, cache)
    raise BestviewError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")


def budget_of(scenario: Scenario, method: str) -> int:
    """The most views a method renders."""
    planner = scenario.planner
    if method == "bo":
        return planner.bo.budget
    if method == "grid":
        return planner.grid_n_phi * planner.grid_n_theta
    return planner.random_views


def batch_size(scenario: Scenario, method: str, workers: int) -> int:
    """Views per round: BO's `batch_size` (0: one per worker); lists: 4 per worker."""
    if method == "bo":
        return scenario.planner.bo.batch_size or workers
    return 4 * workers


def plan(scenario: Scenario, method: str, out_dir: Path, *, surface_from: Path | None = None,
         progress: bool = True, meshcat=None, workers: int = 1, pool=None,
         reachability_cache: bool | Path = False, assets: StationAssets | None = None) -> PlanResult:
    """Runs the offline planner and writes views.csv, summary.json and report.html into out_dir.

    Args:
        scenario: the loaded scenario (its `planner` section; `seed` seeds everything).
        method: "bo", "grid" or "random".
        out_dir: output folder (created; checked writable before any work, written at the end by
            `io.atomic.atomic_dir`).
        surface_from: a grid run's folder whose views.csv draws the report's score surface (read
            before any work).
        progress: draw a progress bar on stderr.
        meshcat: a live Drake Meshcat to draw the plan in too (`bestview plan --meshcat`); scene.html
            is drawn without a server either way (offline/static_meshcat.py).
        workers: 1 evaluates the views through this process's diagram, one at a time; N > 1
            starts N worker processes (offline/workers.py) and evaluates batches in parallel
            (BO: a kriging-believer batch of N views per round). The same seed and worker count
            give the same output; grid and random give the same output for any count.
        pool: a started worker pool to use instead (e.g. a `RayPool`); `workers` is then ignored.
        reachability_cache: True keeps the reachability answers in the station's cache folder
            across runs (planning/reachability_cache.py), a Path in that folder; False: none.
        assets: the station's files (`station.assets.prepare_assets`); None: prepared here, once,
            for every station of the run (the workers' too).
    """
    start = time.perf_counter()
    check_workers(workers)
    out_dir = check_output_dir(out_dir, "output folder")
    with output_lock(out_dir, "output folder"):  # held from the start: a second run into out_dir is refused
        return _plan(scenario, method, out_dir, surface_from, progress, meshcat, workers, pool, reachability_cache,
                     start, assets)


def _plan(scenario: Scenario, method: str, out_dir: Path, surface_from, progress: bool, meshcat, workers: int, pool,
          reachability_cache, start: float, assets: StationAssets | None) -> PlanResult:
    """The steps of `plan`: prepare, loop (the diagram simulated until the budget is spent), write."""
    surface = load_views_csv(Path(surface_from) / "views.csv") if surface_from else None
    # Once for every station of the run: a broken mesh is one line from here, not a traceback from each worker.
    assets = prepare_assets(scenario) if assets is None else assets
    owned_pool = None
    if pool is None and workers > 1:
        owned_pool = pool = LocalPool(scenario, workers, assets)  # the workers build their stations meanwhile
    bar = None
    try:
        search = _prepare(scenario, method, reachability_cache, assets)
        bar = _ProgressBar(search.budget, method) if progress else None
        run, recorder = _loop(search, pool, bar)
        run = _rescore(search, pool, run, recorder)
    finally:
        if owned_pool is not None:
            owned_pool.close()
    if bar is not None:
        bar.close()
    search.policy.space.save_cache()
    stage_times = _stage_times(search, run, recorder)
    return _write_outputs(out_dir, search, run, stage_times, surface, meshcat, start)


@dataclass
class _Search:
    """What a plan's loop searches with, made once before it (`_prepare`).

    Fields:
        scenario, method: as given to `plan`.
        checker: the render-free reachability checker (planning/reachability.py).
        model: the part's surface model (`part_model`).
        policy: the view policy of the method (`make_policy`).
        budget: the most views it renders (`budget_of`).
        timings: wall time of the steps, seconds ("setup", "forecast", then "loop").
        assets: the station's files (`station.assets.prepare_assets`), prepared once for the run.
        workers: the processes that evaluate the views (set by `_loop`; 1: this one).
        pooled: whether a worker pool evaluates them (set by `_loop`).
    """

    scenario: Scenario
    method: str
    checker: object
    model: object
    policy: object
    budget: int
    timings: dict
    assets: StationAssets | None = None
    workers: int = 1
    pooled: bool = False


def _prepare(scenario: Scenario, method: str, reachability_cache, assets: StationAssets) -> _Search:
    """The reachability checker, the part model and the policy (with BO's forecast)."""
    tic = time.perf_counter()
    checker = reachability_checker(scenario, assets=assets)
    cache = None
    if reachability_cache:
        cache = cache_for(scenario, None if reachability_cache is True else Path(reachability_cache))
    model = part_model(scenario)
    tic_forecast = time.perf_counter()
    policy = make_policy(scenario, method, checker.check, scenario.seed, cache, model, assets)
    forecast_s = time.perf_counter() - tic_forecast
    return _Search(scenario, method, checker, model, policy, budget_of(scenario, method),
                   {"setup": time.perf_counter() - tic, "forecast": forecast_s}, assets)


class _Recorder:
    """The controller's `record(view, match, iteration)`: the view's ViewRecord, the match judged
    against the part's true pose, with its detectable errors (from the station that still holds
    the view's scan when the views are evaluated here; from the pool's results otherwise)."""

    def __init__(self, search: _Search, pool):
        self._search, self._pool = search, pool
        self._X_WP_true = pose(search.scenario.part.X_WP).GetAsMatrix4()
        self.station = self.context = self.detectability = None  # set when the views are evaluated here
        self.detectable_time_s = 0.0
        self.views = []

    def outcome(self, match):
        """The match judged against the part's true pose (`evaluation.judge_match`)."""
        planner, model = self._search.scenario.planner, self._search.model
        return judge_match(match, self._X_WP_true, model, planner)

    def __call__(self, view, match, iteration):
        planner = self._search.scenario.planner
        self.views.append(view)  # in the order of the run's records
        outcome = detectable = None
        if match is not None:
            outcome = self.outcome(match)
            if self._pool is None:
                tic = time.perf_counter()
                station_context = self.station.GetMyContextFromRoot(self.context)
                detectable = view_detectable(self.detectability, self.station, station_context, match)
                self.detectable_time_s += time.perf_counter() - tic
            else:
                detectable = self._pool.detectable.pop(view.index, None)
        return view_record(view, outcome, iteration, self._search.method, planner.cost, detectable)


def _loop(search: _Search, pool, bar):
    """The diagram of figure 4.1 (the views evaluated here, or by `pool`), simulated until the
    controller's budget is spent; returns (the controller's run state, the recorder)."""
    scenario = search.scenario
    tic = time.perf_counter()
    pool = _KeepsDetectable(pool) if pool is not None else None
    recorder = _Recorder(search, pool)
    builder = DiagramBuilder()
    if pool is None:
        station, matcher = add_view_pipeline(builder, scenario, search.model, assets=search.assets)
        recorder.station, recorder.detectability = station, Detectability(scenario, search.model)
        controller = builder.AddNamedSystem("view_controller", ViewController(
            search.policy, scenario.robot.q_home, RunLog(recorder), search.budget, bar, stages=stage_models()))
        builder.Connect(controller.GetOutputPort("q"), station.GetInputPort("panda.position"))
        builder.Connect(matcher.GetOutputPort("match"), controller.GetInputPort("outcome"))
        for name, port in STAGES:
            builder.Connect(station.GetOutputPort(port), controller.GetInputPort(name))
    else:
        controller = builder.AddNamedSystem("view_controller", ViewController(
            search.policy, scenario.robot.q_home, RunLog(recorder), search.budget, bar, pool=pool,
            batch=batch_size(scenario, search.method, pool.workers)))
    diagram = owned(builder.Build())
    search.timings["setup"] += time.perf_counter() - tic
    simulator = owned(Simulator(diagram))
    recorder.context = simulator.get_context()
    simulator.Initialize()
    tic = time.perf_counter()
    simulator.AdvanceTo(float(search.budget + len(search.policy.space) + 2))
    search.timings["loop"] = time.perf_counter() - tic
    search.workers, search.pooled = (1, False) if pool is None else (pool.workers, True)
    return controller.run_state(controller.GetMyContextFromRoot(simulator.get_context())).log, recorder


def _rescore(search: _Search, pool, run, recorder: _Recorder):
    """The run's log with its top views re-scored under fresh noise (`offline.rescore`), by the
    pool's workers (or one here); the evaluations spent are `search.timings["rescored"]`."""
    planner = search.scenario.planner
    tic = time.perf_counter()
    local = LocalPool(search.scenario, 1, search.assets) if pool is None else None
    try:
        def evaluate(views, draws):
            return [r.match if r is not None else None for r in (pool or local).evaluate(views, draws)]

        records, spent = rescore(run.records, recorder.views, evaluate,
                                 lambda match: recorder.outcome(match).objective_score,
                                 planner.rescore_views, planner.rescore_draws)
    finally:
        if local is not None:
            local.close()
    search.timings["rescore"], search.timings["rescored"] = time.perf_counter() - tic, spent
    return replace(run, records=tuple(records))


def _stage_times(search: _Search, run, recorder: _Recorder) -> dict:
    """Wall time per stage, seconds, summed over the workers."""
    policy = search.policy
    stage_times = dict(run.stage_time_s)
    # Every exact check, here or by a worker, is in the view space's check time; the workers'
    # own "check" stage counts the same checks again.
    stage_times["reachability"] = policy.space.check_time_s
    stage_times.pop("check", None)
    if not search.pooled:
        stage_times["detectable"] = recorder.detectable_time_s
    if search.timings.get("rescored"):
        stage_times["rescore"] = search.timings["rescore"]
    if isinstance(policy, BoPolicy):
        stage_times["gp"] = policy.gp_time_s
        if policy.candidates.forecast is not None:
            stage_times["forecast"] = search.timings["forecast"]
    return stage_times


def _write_outputs(out_dir: Path, search: _Search, run, stage_times: dict, surface, meshcat, start: float
                   ) -> PlanResult:
    """views.csv, summary.json, report.html and scene.html, written into place at once."""
    scenario, method = search.scenario, search.method
    records = ranked(list(run.records))
    with atomic_dir(out_dir) as tmp:  # an interrupted run leaves no complete-looking folder
        save_views_csv(tmp / "views.csv", records)
        tic = time.perf_counter()
        summary = _summary(scenario, method, records, run.evaluations, search.policy.space,
                           time.perf_counter() - start)
        summary["rescore_evaluations"] = search.timings.get("rescored", 0)
        summary["twin"] = twin_report(scenario, records, search.model)
        write_report(tmp, records, summary, view_sphere(scenario).p_WC, surface)
        _write_scene_html(tmp / "scene.html", scenario, records, search.checker, meshcat, search.assets)
        stage_times["report"] = time.perf_counter() - tic
        summary.update(_timing_summary(stage_times, search, run, time.perf_counter() - start))
        write_text_atomic(tmp / "summary.json", json.dumps(summary, indent=2) + "\n")
    return PlanResult(records, summary, out_dir / "views.csv", out_dir / "summary.json", out_dir / "report.html")


class _KeepsDetectable:
    """A worker pool that keeps the detectable errors of the views it evaluated (by candidate
    index) for the run's `record`: the controller passes it only the matches."""

    def __init__(self, pool):
        self._pool, self.workers, self.detectable = pool, pool.workers, {}

    def evaluate(self, views, draws=None) -> list:
        results = self._pool.evaluate(views, draws)
        if draws is None:  # a re-scored view's rows keep the detectable errors of its first draw
            self.detectable.update({r.index: r.detectable for r in results if r is not None})
        return results

    def close(self) -> None:
        self._pool.close()


def _timing_summary(stage_times: dict, search: _Search, run, wall_s: float) -> dict:
    """Where the time went: wall time per stage (summed over workers), counts, memory."""
    timings = search.timings
    return {
        "wall_time_s": round(wall_s, 2),
        "workers": search.workers,
        "stage_time_s": {k: round(v, 3) for k, v in sorted(stage_times.items())},
        "setup_time_s": round(timings.get("setup", 0.0), 3),
        "loop_time_s": round(timings.get("loop", 0.0), 3),
        "views_per_s": round(run.evaluations / timings["loop"], 2) if timings.get("loop") else None,
        "worker_peak_rss_mb": round(run.worker_peak_rss_mb, 1) if search.pooled else None,
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


def _write_scene_html(path: Path, scenario: Scenario, records: list[ViewRecord], checker, meshcat=None,
                      assets: StationAssets | None = None) -> None:
    """The Meshcat scene of the plan (views by score, best frustum, a legend) as a page that opens
    offline, drawn with no server (`StaticMeshcat`); also into `meshcat`, a live Drake Meshcat, if given."""
    from bestview_drake.geometry.transforms import xyz_quat_transform
    from bestview_drake.offline.meshcat_view import plan_legend, show_plan
    from bestview_drake.offline.static_meshcat import StaticMeshcat

    best = next((r for r in records if r.reach == 1 and r.correct), None)
    q_best = None
    if best is not None:
        X_WS = xyz_quat_transform([best.x, best.y, best.z], [best.qx, best.qy, best.qz, best.qw])
        q_best = checker.check(X_WS).q
    static = StaticMeshcat()
    show_plan(static, scenario, records, q_best, assets)
    write_text_atomic(path, static.StaticHtml(plan_legend(records)))
    if meshcat is not None:
        show_plan(meshcat, scenario, records, q_best, assets)


def _summary(scenario: Scenario, method: str, records: list[ViewRecord], evaluations: int, space,
             wall_s: float) -> dict:
    best = next((r for r in records if r.reach == 1 and r.correct), None)  # ranked: the best objective
    from pydrake.common.yaml import yaml_dump_typed

    return {
        "scenario": scenario.source,
        "cell": cell_key(scenario),
        "method": method,
        "thesis_mode": bool(scenario.planner.bo.thesis_mode) if method == "bo" else False,
        "seed": scenario.seed,
        "evaluations": evaluations,
        "reachability_checks": space.checks,
        "reachability_computed": space.computed,
        "reachability_cached": space.cached,
        "views_recorded": len(records),
        "reachable_views": sum(r.reach == 1 for r in records),
        "correct_matches": sum(r.correct for r in records),
        "best_view": None if best is None else {
            "phi_deg": best.phi_deg, "theta_deg": best.theta_deg, "score": best.score,
            "objective": objective(best), "margin": best.margin,
            "objective_mean": best.objective_mean if best.objective_draws else None,
            "objective_sd": best.objective_sd if best.objective_draws > 1 else None,
            "objective_draws": best.objective_draws,
            "roll_deg": best.roll_deg, "radius_m": best.radius_m,
            "pose": {k: getattr(best, k) for k in ("x", "y", "z", "qx", "qy", "qz", "qw")},
            "translation_error_mm": best.translation_error_mm, "rotation_error_deg": best.rotation_error_deg,
            "iteration": best.iteration,
        },
        "wall_time_s": round(wall_s, 2),
        "config": yaml_dump_typed(scenario.planner),
    }


class _ProgressBar:
    """A one-line progress bar on stderr: views evaluated, budget, views per second, best correct score."""

    def __init__(self, total: int, label: str):
        self.total, self.label, self.start = total, label, time.perf_counter()
        self.interactive = sys.stderr.isatty()

    def __call__(self, done: int, total: int, best: float) -> None:
        width = 30
        filled = int(width * done / max(total, 1))
        elapsed = time.perf_counter() - self.start
        rate = done / elapsed if elapsed > 0 else 0.0
        line = (f"{self.label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} views, "
                f"{rate:.1f} views/s, best score {best:.3f}, {elapsed:.0f} s")
        if self.interactive:
            sys.stderr.write("\r" + line)
            sys.stderr.flush()
        elif done == total or done % 10 == 0:
            _log.info(line)

    def close(self) -> None:
        if self.interactive:
            sys.stderr.write("\n")
