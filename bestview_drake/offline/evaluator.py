"""The evaluation of a view at the cost of its parts: render, D400 effects, world cloud, match.

`add_view_pipeline` adds the station (commanded through `panda.position`) and the SurfaceMatcher
to a diagram builder; the offline run's diagram and every worker's diagram are built with it, so
both evaluate a view the same way. `evaluate_stages` pulls the pipeline's ports one after the
other, so each stage's time is measured on its own (Drake caches each output, so the later
stages reuse the earlier ones' results):

    render   camera.depth_image_ideal (RgbdSensor)
    effects  camera.depth_image (D400 effects)
    cloud    camera.point_cloud (world-frame cloud)
    match    matcher.match (scene preparation, voting, ICP, score)

`ViewWorker` is what one worker process holds: a render-free station for reachability and the
pipeline's diagram; `run(task)` checks (if the task's reachability is not known), renders and
matches one view.
"""

from __future__ import annotations

import resource
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from bestview_drake.config import Scenario, pose
from bestview_drake.io.meshes import load_mesh
from bestview_drake.perception.matcher import Match
from bestview_drake.perception.model import SurfaceModel, load_model
from bestview_drake.planning.reachability import Reachability, reachability_checker
from bestview_drake.station.builder import make_station
from bestview_drake.systems.surface_matcher import SurfaceMatcher

#: The stages of a rendered view, in the order they are pulled, and the port of each.
STAGES = (("render", "camera.depth_image_ideal"), ("effects", "camera.depth_image"), ("cloud", "camera.point_cloud"))


def stage_models() -> tuple:
    """(stage, model value) of each stage's port, for a system that pulls them (ViewController)."""
    from pydrake.common.value import AbstractValue
    from pydrake.perception import PointCloud
    from pydrake.systems.sensors import ImageDepth32F

    models = {"render": ImageDepth32F(), "effects": ImageDepth32F(), "cloud": PointCloud()}
    return tuple((stage, AbstractValue.Make(models[stage])) for stage, _ in STAGES)


def part_model(scenario: Scenario) -> SurfaceModel:
    """The part's surface model (trained PPF table, cached on disk by content)."""
    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=source)
    return load_model(mesh, scenario.matching)


def add_view_pipeline(builder: DiagramBuilder, scenario: Scenario, model: SurfaceModel, meshcat=None):
    """Adds the station (input `panda.position`) and the matcher, connected; returns both.

    The matcher crops each scan to the region of interest around the part's nominal pose when
    `planner.use_roi` is set (offline the nominal pose is known).
    """
    station = builder.AddNamedSystem("station", make_station(scenario, meshcat, position_input=True))
    nominal = pose(scenario.part.X_WP).GetAsMatrix4() if scenario.planner.use_roi else None
    matcher = builder.AddNamedSystem("matcher", SurfaceMatcher(model, scenario.matching, X_CP_nominal=nominal))
    builder.Connect(station.GetOutputPort("camera.point_cloud"), matcher.GetInputPort("point_cloud"))
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), matcher.GetInputPort("X_WS"))
    return station, matcher


def evaluate_stages(context, station, matcher) -> tuple[Match, dict[str, float]]:
    """Pulls the pipeline's stages in order; returns the match and each stage's wall time (s)."""
    times = {}
    station_context = station.GetMyContextFromRoot(context)
    for stage, port in STAGES:
        start = time.perf_counter()
        station.GetOutputPort(port).Eval(station_context)
        times[stage] = time.perf_counter() - start
    start = time.perf_counter()
    match = matcher.GetOutputPort("match").Eval(matcher.GetMyContextFromRoot(context))
    times["match"] = time.perf_counter() - start
    return match, times


@dataclass(frozen=True)
class ViewTask:
    """A view for a worker: candidate index, X_WS (4, 4), and its reachability if known."""

    index: int
    X_WS: np.ndarray
    reach: Reachability | None = None


@dataclass(frozen=True)
class ViewResult:
    """What a worker returns: the reachability (checked there if the task had none), the match
    (None if unreachable), the time of each stage (s, `check` included when checked) and the
    worker's peak resident memory (MB)."""

    index: int
    reach: Reachability
    match: Match | None
    stages: dict = field(default_factory=dict)
    peak_rss_mb: float = 0.0


class ViewWorker:
    """A worker's station, matcher and reachability checker, built from the scenario.

    Args:
        scenario: the loaded scenario (mesh paths absolute).
    """

    def __init__(self, scenario: Scenario):
        self._checker = reachability_checker(scenario)
        builder = DiagramBuilder()
        self._station, self._matcher = add_view_pipeline(builder, scenario, part_model(scenario))
        builder.ExportInput(self._station.GetInputPort("panda.position"), "panda.position")
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._q = self._diagram.GetInputPort("panda.position")

    def run(self, task: ViewTask) -> ViewResult:
        """Checks (when needed), renders and matches the task's view."""
        stages = {}
        reach = task.reach
        if reach is None:
            reach = self._checker.check(RigidTransform(task.X_WS))
            stages["check"] = reach.time_s
        match = None
        if reach.reachable:
            self._q.FixValue(self._context, reach.q)
            match, times = evaluate_stages(self._context, self._station, self._matcher)
            stages.update(times)
        return ViewResult(task.index, reach, match, stages, peak_rss_mb())


def peak_rss_mb() -> float:
    """This process's peak resident memory, MB.

    Linux's VmHWM (/proc/self/status) belongs to the process's own address space; getrusage's
    ru_maxrss carries the parent's peak over fork and exec, so a worker spawned by a big process
    (pytest) would report the parent's figure. ru_maxrss (kB) only where /proc is missing.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
