"""The page's long runs in a background thread, so that the control loop stays live: a plan
through `offline.run.plan` (what `bestview plan` calls) and an inspection through
`online.run.run_inspection` (what `bestview inspect` calls).

A job is started once; the loop polls `done`, `progress()` and then `result` or `error` (a
BestviewError raised by the run, shown on the page; any other exception is logged with its
traceback and shown as one line).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bestview_drake.errors import BestviewError
from bestview_drake.scenario import Scenario, pose

_log = logging.getLogger(__name__)


class Job:
    """A function run once in a daemon thread.

    Args:
        name: what the page calls it ("plan: bo").
        run: the function; its return value is `result`.
    """

    def __init__(self, name: str, run):
        self.name = name
        self.result = None
        self.error: str | None = None
        self.started = time.monotonic()
        self.elapsed_s = 0.0
        self._run = run
        self._thread = threading.Thread(target=self._main, name=f"bestview-gui {name}", daemon=True)
        self._thread.start()

    def _main(self) -> None:
        try:
            self.result = self._run()
        except BestviewError as e:
            self.error = str(e)
        except Exception as e:  # shown on the page: the server keeps serving
            _log.exception("%s failed", self.name)
            self.error = f"{type(e).__name__}: {e}"
        finally:
            self.elapsed_s = time.monotonic() - self.started

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)


class CountingPool:
    """A worker pool (`offline.workers.LocalPool`) that counts the views it evaluated: the plan's
    progress. `plan(pool=...)` uses it as any pool (`workers`, `evaluate`, `close`).

    Args:
        scenario: the scenario the workers evaluate.
        workers: worker count (1: this process evaluates every view).
        budget: the views the plan renders at most.
    """

    def __init__(self, scenario: Scenario, workers: int, budget: int):
        from bestview_drake.offline.workers import LocalPool

        self._pool = LocalPool(scenario, workers)
        self.workers = self._pool.workers
        self.budget = budget
        self.evaluated = 0

    def evaluate(self, views) -> list:
        results = self._pool.evaluate(views)
        self.evaluated += len(views)
        return results

    def close(self) -> None:
        self._pool.close()


def start_plan(scenario: Scenario, method: str, out_dir: Path, workers: int = 1) -> tuple[Job, CountingPool]:
    """Runs `offline.run.plan` into out_dir in the background; returns the job (its result a
    `PlanResult`) and the pool whose `evaluated` / `budget` is the progress."""
    from bestview_drake.offline.run import budget_of, plan

    pool = CountingPool(scenario, workers, budget_of(scenario, method))

    def run():
        try:
            return plan(scenario, method, out_dir, progress=False, pool=pool, reachability_cache=True)
        finally:
            pool.close()

    return Job(f"plan: {method}", run), pool


@dataclass(frozen=True)
class InspectionResult:
    """An inspection's run (`online.run.InspectionRun`) and its path: the sensor positions (N, 3)
    in W at each configuration the robot was moved to, in order (from its recording)."""

    run: object
    p_WS_path: np.ndarray
    out_dir: Path


def start_inspection(scenario: Scenario, plan_dir: Path, truth_file: Path | None, out_dir: Path) -> Job:
    """Runs `online.run.run_inspection` (the twin of the cell, the truth file's part pose and
    obstacles) on the plan in plan_dir, its outputs and recording into out_dir; the job's result
    is an `InspectionResult`."""
    from bestview_drake.io.atomic import atomic_dir
    from bestview_drake.online.run import run_inspection
    from bestview_drake.twin.truth import load_truth

    def run():
        truth = load_truth(truth_file) if truth_file is not None else None
        with atomic_dir(out_dir) as tmp:
            inspection = run_inspection(scenario, plan_dir, truth, tmp, None, record=tmp / "recording")
            path = recorded_path(tmp / "recording" / "recording.json", scenario)
        return InspectionResult(inspection, path, out_dir)

    return Job("inspection", run)


def recorded_path(manifest: Path, scenario: Scenario) -> np.ndarray:
    """(N, 3) the sensor's positions in W at the recording's start and after each move:
    p_WS = X_WB X_BE X_ES applied to the origin, with X_BE as the robot reported it."""
    data = json.loads(Path(manifest).read_text())
    X_WB = pose(scenario.robot.X_WB).GetAsMatrix4()
    X_ES = pose(scenario.sensor.X_ES).GetAsMatrix4()
    poses = [data["initial"]["X_BE"]] + [step["X_BE"] for step in data["steps"] if step["step"] == "move"]
    return np.array([(X_WB @ np.asarray(X_BE, dtype=float) @ X_ES)[:3, 3] for X_BE in poses])
