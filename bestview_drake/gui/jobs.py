"""The page's long runs in a process of their own, so that the control loop stays live: a plan
through `offline.run.plan` (what `bestview plan` calls) and an inspection through
`online.run.run_inspection` (what `bestview inspect` calls).

A process, not a thread: the run builds its own stations (renderers), which must live and die in
the thread that made them, and it keeps the GIL to itself. The scenario travels as its YAML text
(`scenario.dump_scenario`; Drake's schema types do not pickle), the progress as a shared counter,
the result (plain values and arrays) or the error's one line through a queue.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import queue
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bestview_drake.errors import BestviewError
from bestview_drake.scenario import Scenario, dump_scenario, pose, scenario_from_text

_log = logging.getLogger(__name__)


class Job:
    """A module-level function run once in a spawned process: function(progress, *args), its
    return value (picklable) the job's `result`, a BestviewError's message its `error`.

    Args:
        name: what the page calls it ("plan: bo").
        function: the function; `progress` is a shared integer it may count views in.
        args: its other arguments (picklable).
    """

    def __init__(self, name: str, function, *args):
        context = multiprocessing.get_context("spawn")
        self.name = name
        self.result = None
        self.error: str | None = None
        self.started = time.monotonic()
        self.elapsed_s = 0.0
        self.progress = context.Value("i", 0)
        self._queue = context.Queue()
        self._process = context.Process(target=_main, args=(self._queue, function, self.progress, *args),
                                        name=f"bestview-gui {name}")
        self._process.start()
        self._finished = False

    @property
    def done(self) -> bool:
        """Whether the run ended (its answer received, or its process gone without one)."""
        if self._finished:
            return True
        try:
            kind, value = self._queue.get_nowait()
        except queue.Empty:
            if self._process.is_alive():
                return False
            try:  # the answer may arrive just after the process ended
                kind, value = self._queue.get(timeout=1.0)
            except queue.Empty:
                kind, value = "error", f"its process ended without an answer (exit status {self._process.exitcode})"
        self.result, self.error = (value, None) if kind == "ok" else (None, value)
        self.elapsed_s = time.monotonic() - self.started
        self._process.join(10)
        self._finished = True
        return True

    def wait(self, timeout_s: float) -> bool:
        """Polls until done or timeout_s; returns `done`."""
        deadline = time.monotonic() + timeout_s
        while not self.done and time.monotonic() < deadline:
            time.sleep(0.1)
        return self.done

    def stop(self) -> None:
        """Ends the process if it still runs."""
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(10)


def _main(answers, function, progress, *args) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        datefmt="%H:%M:%S")
    try:
        answers.put(("ok", function(progress, *args)))
    except BestviewError as e:
        answers.put(("error", str(e)))
    except Exception as e:  # shown on the page as one line; the traceback in the log
        logging.getLogger(__name__).exception("the run failed")
        answers.put(("error", f"{type(e).__name__}: {e}"))


class CountingPool:
    """A worker pool (`offline.workers.LocalPool`) that counts the views it evaluated into a
    shared counter: the plan's progress. `plan(pool=...)` uses it as any pool.

    Args:
        scenario: the scenario the workers evaluate.
        workers: worker count (1: this process evaluates every view).
        counter: the shared integer (`multiprocessing.Value`).
    """

    def __init__(self, scenario: Scenario, workers: int, counter):
        from bestview_drake.offline.workers import LocalPool

        self._pool = LocalPool(scenario, workers)
        self.workers = self._pool.workers
        self._counter = counter

    def evaluate(self, views, draws=None) -> list:
        results = self._pool.evaluate(views, draws)
        with self._counter.get_lock():
            self._counter.value += len(views)
        return results

    def close(self) -> None:
        self._pool.close()


@dataclass(frozen=True)
class PlanAnswer:
    """What a plan's process sends back: its folder (views.csv etc.) and summary.json's content."""

    out_dir: Path
    summary: dict


def start_plan(scenario: Scenario, method: str, out_dir: Path, workers: int = 1,
               reach_cache: bool = True) -> tuple[Job, int]:
    """`offline.run.plan` into out_dir in a process (`reach_cache`: its reachability_cache);
    returns the job (its result a PlanAnswer, its `progress` the views evaluated) and the plan's
    budget (the most views it renders)."""
    from bestview_drake.offline.run import budget_of

    job = Job(f"plan: {method}", _plan, dump_scenario(scenario), scenario.source, method, str(out_dir), workers,
              reach_cache)
    return job, budget_of(scenario, method)


def _plan(progress, text: str, source: str, method: str, out_dir: str, workers: int, reach_cache: bool) -> PlanAnswer:
    from bestview_drake.offline.run import plan

    scenario = scenario_from_text(text, source)
    pool = CountingPool(scenario, workers, progress)
    try:
        result = plan(scenario, method, Path(out_dir), progress=False, pool=pool, reachability_cache=reach_cache)
    finally:
        pool.close()
    return PlanAnswer(Path(out_dir), result.summary)


@dataclass(frozen=True)
class InspectionAnswer:
    """What an inspection's process sends back (world frame, metres).

    Fields:
        out_dir: its outputs (verdict.json, scan.ply, octomap.bt, recording/).
        summary: the verdict's line (`Verdict.summary`); status: pass, fail, undetermined, missing.
        occupied_W: (N, 3) the OctoMap's occupied voxel centres; resolution_m: its voxel size.
        lower_W, upper_W: (M, 3) the corners of the obstacle boxes (what the CAD does not explain).
        p_WS_path: (K, 3) the sensor's positions at the start and after each move, in order.
        p_WQ: (P, 3) the last scan; q: the arm's last configuration (7,).
    """

    out_dir: Path
    summary: str
    status: str
    occupied_W: np.ndarray
    resolution_m: float
    lower_W: np.ndarray
    upper_W: np.ndarray
    p_WS_path: np.ndarray
    p_WQ: np.ndarray
    q: np.ndarray | None


def start_inspection(scenario: Scenario, plan_dir: Path, truth_file: Path | None, out_dir: Path) -> Job:
    """`online.run.run_inspection` (the twin of the cell with the truth file's part pose and
    obstacles) on the plan in plan_dir, its outputs and recording into out_dir, in a process;
    the job's result is an InspectionAnswer."""
    return Job("inspection", _inspect, dump_scenario(scenario), scenario.source, str(plan_dir),
               None if truth_file is None else str(truth_file), str(out_dir))


def _inspect(progress, text: str, source: str, plan_dir: str, truth_file: str | None, out_dir: str):
    from bestview_drake.io.atomic import atomic_dir
    from bestview_drake.online.run import run_inspection
    from bestview_drake.twin.truth import load_truth

    scenario = scenario_from_text(text, source)
    truth = load_truth(truth_file) if truth_file is not None else None
    with atomic_dir(out_dir) as tmp:
        run = run_inspection(scenario, plan_dir, truth, tmp, None, record=tmp / "recording")
        path = recorded_path(tmp / "recording" / "recording.json", scenario)
    inspection = run.inspection
    occupancy = inspection.obstacle_map.occupancy
    capture = inspection.capture
    return InspectionAnswer(
        Path(out_dir), inspection.verdict.summary(), inspection.verdict.status,
        occupancy.voxel_centres(occupancy.occupied_voxels()), occupancy.resolution_m,
        np.asarray(inspection.obstacle_map.lower_W).reshape(-1, 3),
        np.asarray(inspection.obstacle_map.upper_W).reshape(-1, 3),
        path, np.zeros((0, 3)) if capture is None else np.asarray(capture.p_WQ),
        inspection.executions[-1].q if inspection.executions else None)


def recorded_path(manifest: Path, scenario: Scenario) -> np.ndarray:
    """(N, 3) the sensor's positions in W at the recording's start and after each move:
    p_WS = X_WB X_BE X_ES applied to the origin, with X_BE as the robot reported it."""
    data = json.loads(Path(manifest).read_text())
    X_WB = pose(scenario.robot.X_WB).GetAsMatrix4()
    X_ES = pose(scenario.sensor.X_ES).GetAsMatrix4()
    poses = [data["initial"]["X_BE"]] + [step["X_BE"] for step in data["steps"] if step["step"] == "move"]
    return np.array([(X_WB @ np.asarray(X_BE, dtype=float) @ X_ES)[:3, 3] for X_BE in poses])
