"""Many offline plans at once: a local process pool, or tasks on a Ray cluster.

Users plan for whole lines: hundreds of parts and cells. `plan_batch` runs one `plan` per
scenario file, each in its own process with one worker (a plan's station is built in that
process; Drake diagrams do not pickle), N at a time on this machine or as Ray tasks of one CPU
each. Every scenario and every mesh it names is loaded and checked before anything starts, so a
bad file stops the batch with its one-line message before an hour of work. Each plan writes into
OUT/<scenario name>/; OUT/batch.csv lists them all (a row per scenario: the best view, its score,
the counts, the wall time), written last and atomically. A plan that fails all the same (an
error of ours, not a lost worker) is a row with its `error`; the other plans are kept.
"""

from __future__ import annotations

import csv
import io
import logging
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.offline.workers import WorkerLost, check_workers, limit_threads, single_thread_env
from bestview_drake.scenario import load_scenario, overlay_of

_log = logging.getLogger(__name__)

# A plan leaves about 190 MB behind in its process (measured: 5 suite plans in one worker grew it
# from 0.75 to 1.5 GB); 70 plans in one long-lived worker were killed for memory on 24 GB. So each
# plan gets a fresh process (a spawn costs a few seconds of imports against a plan's 10-60 s). Not
# more plans per process: with max_tasks_per_child > 1, CPython up to 3.12.x stops replacing the
# workers and the pool hangs (python/cpython#115634; seen here after 8 plans on 2 workers).
PLANS_PER_PROCESS = 1

BATCH_COLUMNS = ("name", "scenario", "method", "seed", "evaluations", "reachable_views", "correct_matches",
                 "best_phi_deg", "best_theta_deg", "best_score", "wall_time_s", "error")


@dataclass(frozen=True)
class PlanJob:
    """One plan of a batch: the scenario file, its output folder, the method and seed (None: the
    scenario's)."""

    scenario: Path
    out_dir: Path
    method: str | None = None
    seed: int | None = None


def jobs_for(scenarios: list[Path], out_dir: Path, method: str | None, seed: int | None) -> list[PlanJob]:
    """A job per scenario file, each loaded and checked first; output folders by file name
    (a repeated name gets a suffix: demo, demo_2)."""
    if not scenarios:
        raise BestviewError("plan-batch: expected at least one scenario file")
    from bestview_drake.station.assets import prepare_assets

    jobs, names = [], set()
    for path in scenarios:
        scenario = load_scenario(path, [_overlay(method, seed)], "the command line")  # ScenarioError naming the field
        prepare_assets(scenario)  # MeshError naming the file, the field and what it is
        name, k = path.stem, 2
        while name in names:
            name, k = f"{path.stem}_{k}", k + 1
        names.add(name)
        jobs.append(PlanJob(Path(path).resolve(), Path(out_dir) / name, method, seed))
    return jobs


def _overlay(method: str | None, seed: int | None) -> dict:
    """The batch's options as a scenario overlay (None: each scenario's own)."""
    return overlay_of({"planner.method": method, "seed": seed})


def run_job(job: PlanJob) -> dict:
    """Runs one plan (one worker, no progress bar) and returns its batch.csv row."""
    from bestview_drake.offline.run import plan

    limit_threads()
    scenario = load_scenario(job.scenario, [_overlay(job.method, job.seed)], "the command line")
    method = scenario.planner.method
    result = plan(scenario, method, job.out_dir, progress=False, workers=1, reachability_cache=True)
    summary = result.summary
    best = summary["best_view"] or {}
    return {
        "name": job.out_dir.name, "scenario": str(job.scenario), "method": method, "seed": scenario.seed,
        "evaluations": summary["evaluations"], "reachable_views": summary["reachable_views"],
        "correct_matches": summary["correct_matches"], "best_phi_deg": best.get("phi_deg", ""),
        "best_theta_deg": best.get("theta_deg", ""), "best_score": best.get("score", ""),
        "wall_time_s": summary["wall_time_s"], "error": "",
    }


def failed_row(job: PlanJob, error: BaseException) -> dict:
    """The batch.csv row of a plan that raised `error` (a BestviewError): its name and the message."""
    return {"name": job.out_dir.name, "scenario": str(job.scenario), "method": job.method or "",
            "seed": "" if job.seed is None else job.seed, "evaluations": "", "reachable_views": "",
            "correct_matches": "", "best_phi_deg": "", "best_theta_deg": "", "best_score": "", "wall_time_s": "",
            "error": str(error)}


def _run_or_fail(job: PlanJob) -> dict:
    try:
        return run_job(job)
    except BestviewError as e:
        _log.error("plan-batch: %s failed: %s", job.out_dir.name, e)
        return failed_row(job, e)


def plan_batch(jobs: list[PlanJob], out_dir: Path, workers: int = 1, ray=None) -> list[dict]:
    """Runs the jobs (`workers` at a time locally, or on the connected `ray` module) and writes
    out_dir/batch.csv; returns its rows in the jobs' order.

    Raises WorkerLost naming the scenarios whose plans were lost when a process or task died.
    """
    start = time.perf_counter()
    if ray is not None:
        rows = _on_ray(jobs, ray)
    else:
        rows = _locally(jobs, check_workers(workers))
    out_dir.mkdir(parents=True, exist_ok=True)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=BATCH_COLUMNS)
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out_dir / "batch.csv", buffer.getvalue())
    _log.info("plan-batch: %d plans in %.1f s", len(rows), time.perf_counter() - start)
    return rows


def _locally(jobs: list[PlanJob], workers: int) -> list[dict]:
    if workers == 1:
        return [_logged(i, len(jobs), _run_or_fail(job)) for i, job in enumerate(jobs)]
    with plan_pool(workers) as executor:
        with single_thread_env():  # the processes spawn at the submits
            futures = [executor.submit(_run_or_fail, job) for job in jobs]
        rows, lost = [], []
        for i, (job, future) in enumerate(zip(jobs, futures)):
            try:
                rows.append(_logged(i, len(jobs), future.result()))
            except BrokenProcessPool:
                lost.append(job.out_dir.name)
    if lost:
        raise WorkerLost(f"plan-batch: a worker process died; the plans of {', '.join(lost)} were lost")
    return rows


def plan_pool(workers: int) -> ProcessPoolExecutor:
    """`workers` spawned processes, each replaced after PLANS_PER_PROCESS plans (one)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               max_tasks_per_child=PLANS_PER_PROCESS)


def _on_ray(jobs: list[PlanJob], ray) -> list[dict]:
    task = ray.remote(num_cpus=1, max_retries=0, max_calls=PLANS_PER_PROCESS)(run_job)
    refs = [task.remote(job) for job in jobs]
    rows, lost = [], []
    for i, (job, ref) in enumerate(zip(jobs, refs)):
        try:
            rows.append(_logged(i, len(jobs), ray.get(ref)))
        except ray.exceptions.RayTaskError as e:
            cause = e.as_instanceof_cause()
            if not isinstance(cause, BestviewError):
                raise
            rows.append(_logged(i, len(jobs), failed_row(job, cause)))
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.RayActorError):
            lost.append(job.out_dir.name)
    if lost:
        raise WorkerLost(f"plan-batch: a Ray worker died; the plans of {', '.join(lost)} were lost")
    return rows


def _logged(i: int, total: int, row: dict) -> dict:
    if row["error"]:
        _log.info("plan-batch [%d/%d] %s: failed (batch.csv names the error)", i + 1, total, row["name"])
        return row
    score = row["best_score"]
    _log.info("plan-batch [%d/%d] %s: best score %s, %.1f s", i + 1, total, row["name"],
              f"{score:.3f}" if score != "" else "none", row["wall_time_s"])
    return row
