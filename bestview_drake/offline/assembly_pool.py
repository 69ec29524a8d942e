"""Views of an assembly evaluated in parallel: this process and worker processes, each with its
own `offline.assembly.AssemblyEvaluator` (issue 27).

As `offline.workers.LocalPool` for one part: the scenario travels to each worker as YAML text
(`dump_scenario`; Drake's diagrams and schema types do not pickle), the workers start with
"spawn" and one BLAS/OpenMP thread each and build their evaluators while the caller prepares its
searches; a task is a configuration q (7,), a result the evaluation's figures (N,) per key and
what it cost (`EvaluationStats`, added into the caller's).

    pool = AssemblyPool(scenario, evaluator, workers=2)
    results = pool.evaluate([q_a, q_b], stats)      # q_a here, q_b in the worker, meanwhile
    pool.close()

A worker that dies raises `offline.workers.WorkerLost`.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

from bestview_drake.offline.assembly import AssemblyEvaluator, EvaluationStats
from bestview_drake.offline.workers import WorkerLost, check_workers, limit_threads, single_thread_env
from bestview_drake.scenario import Scenario, dump_scenario, scenario_from_text

# The worker process's own evaluator, built by the pool's initializer, its scenario and the
# parts' measurements (`offline.assembly_timing`), built when first asked for.
_evaluator: AssemblyEvaluator | None = None
_scenario: Scenario | None = None
_measurers: dict = {}


def _start(text: str, source: str) -> None:
    global _evaluator, _scenario
    limit_threads()
    _scenario = scenario_from_text(text, source)
    _evaluator = AssemblyEvaluator(_scenario, check=False)  # the caller checked the parts (check_overlaps)


def _measure(view: int, part: int, q: np.ndarray) -> float:
    from bestview_drake.offline.assembly_timing import measure_once

    return measure_once(_evaluator, _scenario, _measurers, view, part, q)


def _evaluate(q: np.ndarray) -> tuple[dict, EvaluationStats]:
    stats = EvaluationStats()
    return _evaluator.evaluate(q, stats), stats


def add_stats(total: EvaluationStats, part: EvaluationStats) -> None:
    """Adds a task's renders, matches and stage seconds into `total`."""
    total.renders += part.renders
    total.matches += part.matches
    for key, seconds in part.time_s.items():
        total.time_s[key] = total.time_s.get(key, 0.0) + seconds


class AssemblyPool:
    """`workers` evaluators: `evaluator` here and `workers - 1` worker processes.

    Args:
        scenario: the loaded assembly scenario (the workers build their evaluators from it).
        evaluator: this process's evaluator (`local`; it may be set after the workers started).
        workers: >= 1; 1 evaluates everything here.
    """

    def __init__(self, scenario: Scenario, evaluator: AssemblyEvaluator | None, workers: int):
        self.workers = check_workers(workers)
        self.local = evaluator
        self._executor = None
        self._started = []
        if self.workers > 1:
            with single_thread_env():
                self._executor = ProcessPoolExecutor(
                    max_workers=self.workers - 1, mp_context=multiprocessing.get_context("spawn"),
                    initializer=_start, initargs=(dump_scenario(scenario), scenario.source))
                self._started = [self._executor.submit(os.getpid) for _ in range(self.workers - 1)]

    def evaluate(self, configurations: list[np.ndarray], stats: EvaluationStats) -> list[dict]:
        """The evaluations (`AssemblyEvaluator.evaluate`) of the configurations, in order: every
        `workers`-th here, the others in the worker processes meanwhile; their costs into `stats`."""
        remote = [(i, q) for i, q in enumerate(configurations) if i % self.workers != 0]
        futures = [(i, self._executor.submit(_evaluate, q)) for i, q in remote]
        results: dict[int, dict] = {}
        with self._one_thread():  # this process's share runs beside the workers: one core each
            for i, q in enumerate(configurations):
                if i % self.workers == 0:
                    results[i] = self.local.evaluate(q, stats)
        try:
            for i, future in futures:
                result, cost = future.result()
                add_stats(stats, cost)
                results[i] = result
        except BrokenProcessPool:
            raise WorkerLost(f"an assembly worker process died: the evaluations of {len(futures)} view(s) were "
                             "lost; the plan is stopped") from None
        return [results[i] for i in range(len(configurations))]

    def measure(self, tasks: list[tuple[int, int, np.ndarray]]) -> list[float]:
        """Seconds of each (view, part, q) measurement (`offline.assembly_timing.measure_once`),
        in order: the tasks of every `workers`-th part here, the others' in the worker processes
        (a part's measurements stay in one process: its Measurer is built and warmed up once)."""
        from bestview_drake.offline.assembly_timing import measure_once

        here = [i for i, (_, part, _) in enumerate(tasks) if part % self.workers == 0]
        futures = {i: self._executor.submit(_measure, *tasks[i]) for i in range(len(tasks)) if i not in here}
        seconds: dict[int, float] = {}
        measurers: dict = {}
        with self._one_thread():
            for i in here:
                view, part, q = tasks[i]
                seconds[i] = measure_once(self.local, self.local.scenario, measurers, view, part, q)
        try:
            for i, future in futures.items():
                seconds[i] = future.result()
        except BrokenProcessPool:
            raise WorkerLost("an assembly worker process died while timing the stops' measurements") from None
        return [seconds[i] for i in range(len(tasks))]

    @contextlib.contextmanager
    def _one_thread(self):
        """One thread for this process's kernels and BLAS meanwhile (`perception.grid.kernel_threads`
        reads OMP_NUM_THREADS), if there are workers beside it."""
        if self.workers == 1:
            yield
            return
        from threadpoolctl import threadpool_limits

        saved = os.environ.get("OMP_NUM_THREADS")
        os.environ["OMP_NUM_THREADS"] = "1"
        try:
            with threadpool_limits(1):
                yield
        finally:
            if saved is None:
                os.environ.pop("OMP_NUM_THREADS", None)
            else:
                os.environ["OMP_NUM_THREADS"] = saved

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
