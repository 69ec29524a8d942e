"""The cycle's match times as the inspection will spend them (issue 27, point 4).

The planner's own match (`offline.assembly.AssemblyEvaluator`: one global search in the part's
region of interest) is a fraction of what `bestview inspect` does with each part at a stop: the
fixture registration, the nominal and the free searches, the evidence and free-space tests, the
estimate's covariance (`perception.measure.Measurer`). So each chosen stop's parts are measured
by that very measurement on the plan's render of the stop, timed, and the cycle counts those
seconds (the render as the cell reports it, off by the stated sensor pose error: `as_reported`):

    times = measurement_times(evaluator, scenario, {view: [parts], ...}, q, pool)   # {(view, part): s}

Each part's Measurer is built once and warmed up (`Measurer.warm_up`: the compiled kernels'
loading is a station's start-up, not its cycle), as the inspection does before its route.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from bestview_drake.offline.assembly import AssemblyEvaluator, part_scenario
from bestview_drake.perception.measure import Measurer
from bestview_drake.scenario import Scenario

_log = logging.getLogger(__name__)


def part_measurer(scenario: Scenario, evaluator: AssemblyEvaluator, index: int) -> Measurer:
    """Part `index`'s measurement as the inspection builds it (its own cell and tolerance), warmed up."""
    own = part_scenario(scenario, index)
    measurer = Measurer(own, evaluator.model(index), own.inspection.fixture, own.inspection.use_roi)
    measurer.warm_up()
    return measurer


def as_reported(p_WQ: np.ndarray, X_WS: np.ndarray, scenario: Scenario,
                rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The render as a cell reports it: off by the sensor pose error the inspection states
    (`inspection.fixture.sensor_pose_sigma_mm` / `_deg`, one sigma along and about a random
    axis), so that the fixture registration does the work it does in a real cell (on the exact
    render it would converge at once). Returns p_RQ (N, 3) and X_RS (4, 4)."""
    from scipy.spatial.transform import Rotation

    fixture = scenario.inspection.fixture
    axis, direction = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    X_RW = np.eye(4)
    X_RW[:3, :3] = Rotation.from_rotvec(np.radians(fixture.sensor_pose_sigma_deg) * axis).as_matrix()
    X_RW[:3, 3] = 1e-3 * fixture.sensor_pose_sigma_mm * direction
    # the error about the sensor: X_RS = X_RW X_WS with the rotation about the sensor's origin
    p_WS = X_WS[:3, 3]
    X_RW[:3, 3] += p_WS - X_RW[:3, :3] @ p_WS
    return p_WQ @ X_RW[:3, :3].T + X_RW[:3, 3], X_RW @ X_WS


def measure_once(evaluator: AssemblyEvaluator, scenario: Scenario, measurers: dict, view: int, part: int,
                 q: np.ndarray) -> float:
    """Seconds of part `part`'s measurement (and the estimate at its pose) on the render at q (7,),
    as the cell reports it (`as_reported`, its error drawn from the scenario's seed, the view and
    the part: the same wherever it is timed); `measurers` caches the parts' Measurers."""
    p_WQ, X_WS = evaluator.scan(np.asarray(q, dtype=float))
    rng = np.random.default_rng([scenario.seed, view, part])
    p_RQ, X_RS = as_reported(p_WQ, X_WS, scenario, rng)
    if part not in measurers:
        measurers[part] = part_measurer(scenario, evaluator, part)
    measurer = measurers[part]
    tic = time.perf_counter()
    measurement = measurer.measure(p_RQ, X_RS)
    match = measurement.match
    measurer.estimate(measurement, match.X_CP if match.found else measurer.X_WP_nominal)
    return time.perf_counter() - tic


def measurement_times(evaluator: AssemblyEvaluator, scenario: Scenario, stops: dict[int, list[int]],
                      q: np.ndarray, pool=None) -> dict[tuple[int, int], float]:
    """Seconds of each (view, part) measurement of `stops` ({candidate index: part indices}) on
    the render at q[view] (q: (M, 7) radians): the measurement and the estimate at its pose. With
    a `pool` (`offline.assembly_pool.AssemblyPool`) the measurements run on its workers too."""
    tasks = [(view, part) for view, parts in stops.items() for part in parts]
    start = time.perf_counter()
    if pool is not None:
        seconds = pool.measure([(view, part, np.asarray(q[view], dtype=float)) for view, part in tasks])
    else:
        measurers: dict[int, Measurer] = {}
        seconds = [measure_once(evaluator, scenario, measurers, view, part, q[view]) for view, part in tasks]
    _log.info("the stops' measurements timed as the inspection runs them: %d in %.1f s", len(tasks),
              time.perf_counter() - start)
    return dict(zip(tasks, seconds))
