"""Worker pools that evaluate views in parallel, each worker with its own station.

Drake diagrams do not pickle, nor do the scenario's Drake schema types: a worker gets the
scenario as YAML text (`dump_scenario`, sent once when the worker starts) and the station's files
the calling process prepared (`station.assets.StationAssets`: paths), and builds its own
`ViewWorker` (offline/view_pipeline.py) from them. Tasks and results are small picklable values
(a pose, a Reachability, a Match).

- `LocalPool`: N workers on this machine: this process and N - 1 worker processes
  (`concurrent.futures`, started with "spawn": forking a process that holds Drake, VTK and
  OpenMP threads is unsafe). The calling process evaluates its share of each batch itself,
  between batches it runs the optimizer, so no core idles and one process fewer pays for the
  imports and the station. BLAS and OpenMP are limited to one thread per worker process.
- `RayPool`: Ray actors on a cluster (`pip install bestview_drake[ray]`); the scenario text is
  put in the object store once and passed to the actors by reference. The mesh files must be at
  the same paths on every node (a shared file system), as on a local cluster; each actor
  prepares the station's files in its own node's cache.

`evaluate(views)` (the policies' Views) returns the results in the views' order. A worker that dies mid-run raises
`WorkerLost`, naming the views whose results were lost: a run never goes on with a silently
shorter table.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import socket
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace

from bestview_drake.errors import BestviewError
from bestview_drake.offline.view_pipeline import ViewResult, ViewTask, ViewWorker
from bestview_drake.scenario import Scenario, dump_scenario, scenario_from_text
from bestview_drake.station.assets import StationAssets, prepare_assets

_log = logging.getLogger(__name__)

#: Thread limits for worker processes: one core each.
SINGLE_THREAD_ENV = {name: "1" for name in (
    "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS", "NUMBA_NUM_THREADS")}

# The worker process's own ViewWorker, built by the pool's initializer (one per process).
_worker: ViewWorker | None = None


class WorkerLost(BestviewError):
    """A worker process died; the views whose results were lost are named."""


def check_workers(workers: int) -> int:
    """The worker count, checked: a positive integer."""
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise BestviewError(f"--workers: expected a positive number of worker processes, got {workers!r}")
    return workers


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def limit_threads() -> None:
    """One BLAS/OpenMP thread in this process (a worker).

    The environment variables are set where unset (numba refuses a change of NUMBA_NUM_THREADS
    once its threads run); libraries already loaded are limited through threadpoolctl. (Our
    numba kernels run single-threaded; the matcher's voting uses two Python threads of its own.)
    """
    for key, value in SINGLE_THREAD_ENV.items():
        os.environ.setdefault(key, value)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


@contextlib.contextmanager
def single_thread_env():
    """The environment of processes spawned inside: one thread per library (restored after)."""
    saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
    os.environ.update(SINGLE_THREAD_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def _one_thread_here(limit: bool):
    """One BLAS/OpenMP thread in this process meanwhile (its share of a batch runs beside the
    worker processes), if `limit`."""
    if not limit:
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        yield


def _start_worker(text: str, source: str, assets: StationAssets) -> None:
    global _worker
    limit_threads()
    _worker = ViewWorker(scenario_from_text(text, source), assets)


def _run_task(task: ViewTask) -> ViewResult:
    return _worker.run(task)


class LocalPool:
    """`workers` workers on this machine, each with its own station: this process and
    `workers - 1` worker processes.

    Args:
        scenario: the loaded scenario.
        workers: the number of workers (>= 1).
        assets: the station's files (`station.assets.prepare_assets`), given to every worker;
            None: prepared here.
    """

    def __init__(self, scenario: Scenario, workers: int, assets: StationAssets | None = None):
        self.workers = check_workers(workers)
        assets = prepare_assets(scenario) if assets is None else assets
        self._scenario, self._assets = scenario, assets
        self._local: ViewWorker | None = None  # built at the first batch, while the processes start
        self._executor = None
        self._started = []
        if self.workers > 1:
            with single_thread_env():  # inherited by the workers, spawned by the submits below
                self._executor = ProcessPoolExecutor(
                    max_workers=self.workers - 1, mp_context=multiprocessing.get_context("spawn"),
                    initializer=_start_worker, initargs=(dump_scenario(scenario), scenario.source, assets))
                # Start every worker now, so that they build their stations while the caller works.
                self._started = [self._executor.submit(os.getpid) for _ in range(self.workers - 1)]

    def _check_started(self) -> None:
        """Waits for the workers' start; raises WorkerLost if one could not build its station."""
        try:
            for future in self._started:
                future.result()
        except BrokenProcessPool:
            raise WorkerLost("the worker processes could not start (their error is printed above)") from None
        self._started = []

    def evaluate(self, views, draws=None) -> list[ViewResult]:
        """The results of the views, in order, each with its noise draw (`draws`, one per view;
        None: all 0, `ViewTask.draw`). Raises WorkerLost if a worker died.

        Every `workers`-th view (the first, then each N-th) is evaluated here, the others by the
        worker processes meanwhile.
        """
        tasks = _tasks(views, draws)
        remote = [task for i, task in enumerate(tasks) if i % self.workers != 0]
        futures = [self._executor.submit(_run_task, task) for task in remote] if remote else []
        if self._local is None:
            self._local = ViewWorker(self._scenario, self._assets)
        with _one_thread_here(self.workers > 1):
            # This process's memory is summary.json's peak_rss_mb; worker_peak_rss_mb is the processes'.
            local = [replace(self._local.run(task), peak_rss_mb=0.0) for i, task in enumerate(tasks)
                     if i % self.workers == 0]
        if remote:
            self._check_started()
        by_index, lost = {}, []
        for task, future in zip(remote, futures):
            try:
                by_index[id(task)] = future.result()
            except BrokenProcessPool:
                lost.append(task.index)
        results, mine = [], iter(local)
        for i, task in enumerate(tasks):
            results.append(next(mine) if i % self.workers == 0 else by_index.get(id(task)))
        if lost:
            raise WorkerLost(f"a worker process died: the results of {len(lost)} view(s) were lost "
                             f"(candidate indices {', '.join(map(str, lost))}); the run is stopped")
        return results

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)


def connect_ray(address: str, timeout_s: float = 10.0):
    """Connects to a Ray cluster: "auto", "local" (a new local one), or HOST:PORT.

    Raises BestviewError within `timeout_s` when the address does not answer (Ray itself would
    keep retrying for a minute), or when Ray is not installed.
    """
    try:
        import ray
    except ImportError:
        raise BestviewError("--ray: Ray is not installed (pip install 'bestview_drake[ray]')") from None
    if ray.is_initialized():
        return ray
    if address not in ("auto", "local"):
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit():
            raise BestviewError(f"--ray: expected 'auto', 'local' or HOST:PORT, got {address!r}")
        try:
            with socket.create_connection((host, int(port)), timeout=timeout_s):
                pass
        except OSError as e:
            raise BestviewError(f"--ray: the Ray cluster at {address} does not answer ({e})") from None
    env = {"env_vars": dict(SINGLE_THREAD_ENV)}
    try:
        if address == "local":
            ray.init(num_cpus=default_workers(), include_dashboard=False, runtime_env=env, log_to_driver=False)
        else:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as e:
        raise BestviewError(f"--ray: cannot connect to the Ray cluster at {address!r}: {e}") from None
    return ray


class RayPool:
    """Ray actors, each with its own station.

    Args:
        scenario: the loaded scenario (mesh paths must exist on every node).
        workers: the number of actors (one CPU each); default: the cluster's CPUs.
        ray: the connected `ray` module (`connect_ray`).
    """

    def __init__(self, scenario: Scenario, workers: int | None, ray):
        self._ray = ray
        self.workers = (check_workers(workers) if workers is not None
                        else max(1, int(ray.cluster_resources().get("CPU", 1))))
        text = ray.put(dump_scenario(scenario))  # once, by reference
        actor = ray.remote(num_cpus=1)(_RayViewWorker)
        self._actors = [actor.remote(text, scenario.source) for _ in range(self.workers)]

    def evaluate(self, views, draws=None) -> list[ViewResult]:
        """The results of the views, in order (round-robin over the actors); `draws` as `LocalPool`'s."""
        tasks = _tasks(views, draws)
        ray = self._ray
        refs = [self._actors[i % self.workers].run.remote(task) for i, task in enumerate(tasks)]
        results, lost = [], []
        for task, ref in zip(tasks, refs):
            try:
                results.append(ray.get(ref))
            except ray.exceptions.RayActorError:
                lost.append(task.index)
        if lost:
            raise WorkerLost(f"a Ray worker died: the results of {len(lost)} view(s) were lost "
                             f"(candidate indices {', '.join(map(str, lost))}); the run is stopped")
        return results

    def close(self) -> None:
        for actor in self._actors:
            self._ray.kill(actor)


def _tasks(views, draws=None) -> list[ViewTask]:
    draws = [0] * len(views) if draws is None else list(draws)
    return [ViewTask(v.index, v.X_WS.GetAsMatrix4(), v.reach, int(k)) for v, k in zip(views, draws, strict=True)]


class _RayViewWorker:
    """The Ray actor: a ViewWorker built from the scenario text."""

    def __init__(self, text: str, source: str):
        limit_threads()
        self._worker = ViewWorker(scenario_from_text(text, source))

    def run(self, task: ViewTask) -> ViewResult:
        return self._worker.run(task)
