"""One view's pipeline, at the cost of its parts: render, D400 effects, world cloud, match.

`add_view_pipeline` adds the station (commanded through `panda.position`) and the SurfaceMatcher
to a diagram builder, from the station's prepared files (`station.assets`); the offline run's
diagram and every worker's diagram are built with it, so both evaluate a view the same way.
`evaluate_stages` pulls the pipeline's ports one after the other, so each stage's time is measured
on its own (`timing.timed_stages`; Drake caches each output, so the later stages reuse the
earlier ones' results):

    render   camera.depth_image_ideal (RgbdSensor)
    effects  camera.depth_image (D400 effects)
    cloud    camera.point_cloud (world-frame cloud)
    match    matcher.match (scene preparation, voting, ICP, score)

`Detectability` gives a rendered view's smallest detectable mounting errors per axis
(`evaluation.detectable_errors`, issue 13's point 5) from what its scan sees: the scan near the
part, voxelized as the inspection's fixture registration does (`inspection.fixture.voxel_m`),
split into the points on the part's surface at the matched pose (its nominal one when nothing was
found) and those on the fixture's CAD (the scene sampled near the part, its region cut out:
`perception.fixture.scene_fixture`; only when the inspection is fixture-referenced), each with
the surface's normal, weighted by the sensor's depth noise (`perception.twins.depth_sigma_1m`).

`ViewWorker` is what one worker process holds: a render-free station for reachability and the
pipeline's diagram, both from the files the calling process prepared; `run(task)` checks (if the
task's reachability is not known), renders and matches one view, and gives its detectable errors.
"""

from __future__ import annotations

import resource
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from bestview_drake.lifetimes import owned
from bestview_drake.offline.evaluation import detectable_errors, seen_surface
from bestview_drake.perception.matcher import Match
from bestview_drake.perception.model import SurfaceModel, part_model
from bestview_drake.perception.twins import depth_sigma_1m
from bestview_drake.planning.reachability import Reachability, reachability_checker
from bestview_drake.scenario import Scenario, pose
from bestview_drake.station.assets import StationAssets, prepare_assets
from bestview_drake.station.builder import camera_model, make_station
from bestview_drake.systems.surface_matcher import SurfaceMatcher
from bestview_drake.timing import timed_stages

#: The stages of a rendered view, in the order they are pulled, and the port of each.
STAGES = (("render", "camera.depth_image_ideal"), ("effects", "camera.depth_image"), ("cloud", "camera.point_cloud"))


def stage_models() -> tuple:
    """(stage, model value) of each stage's port, for a system that pulls them (ViewController)."""
    from pydrake.common.value import AbstractValue
    from pydrake.perception import PointCloud
    from pydrake.systems.sensors import ImageDepth32F

    models = {"render": ImageDepth32F(), "effects": ImageDepth32F(), "cloud": PointCloud()}
    return tuple((stage, AbstractValue.Make(models[stage])) for stage, _ in STAGES)


def add_view_pipeline(builder: DiagramBuilder, scenario: Scenario, model: SurfaceModel, meshcat=None, *,
                      assets: StationAssets | None = None):
    """Adds the station (input `panda.position`, built from `assets`; None: prepared here) and the
    matcher, connected; returns both.

    The matcher crops each scan to the region of interest around the part's nominal pose when
    `planner.use_roi` is set (offline the nominal pose is known).
    """
    station = builder.AddNamedSystem("station", make_station(scenario, meshcat, assets=assets, position_input=True))
    nominal = pose(scenario.part.X_WP).GetAsMatrix4() if scenario.planner.use_roi else None
    matcher = builder.AddNamedSystem("matcher", SurfaceMatcher(model, scenario.matching, X_CP_nominal=nominal))
    builder.Connect(station.GetOutputPort("camera.point_cloud"), matcher.GetInputPort("point_cloud"))
    builder.Connect(station.GetOutputPort("camera.body_pose_in_world"), matcher.GetInputPort("X_WS"))
    return station, matcher


def evaluate_stages(context, station, matcher) -> tuple[Match, dict[str, float]]:
    """Pulls the pipeline's stages in order; returns the match and each stage's wall time (s)."""
    station_context = station.GetMyContextFromRoot(context)
    stages = [(stage, lambda port=port: station.GetOutputPort(port).Eval(station_context)) for stage, port in STAGES]
    match = matcher.GetOutputPort("match")
    return timed_stages([*stages, ("match", lambda: match.Eval(matcher.GetMyContextFromRoot(context)))])


#: The detectability's voxels, x the fixture registration's (`Detectability.errors`).
COARSEN = 2


class Detectability:
    """The detectable errors of the views of one scenario (module docstring).

    Args:
        scenario: the loaded scenario (the part's nominal pose, the scene's CAD, the inspection's
            fixture settings, the matcher's noise and score distance).
        model: the part's surface model.
    """

    def __init__(self, scenario: Scenario, model: SurfaceModel):
        from scipy.spatial import cKDTree

        from bestview_drake.geometry.poses import apply
        from bestview_drake.perception.fixture import scene_fixture

        self._model, self._matching = model, scenario.matching
        self._config = scenario.inspection.fixture
        self.X_WP = pose(scenario.part.X_WP).GetAsMatrix4()
        self._p_Wc = apply(self.X_WP, model.p_PO[None])[0]
        self._part_tree = cKDTree(model.p_PD)
        self._distance_m = scenario.matching.score_distance_rel * model.diameter_m
        self._sigma_1m_m = depth_sigma_1m(scenario)
        self._fx_px = float(camera_model(scenario).K[0, 0])
        self._fixture = None
        if self._config.enabled:
            fixture = scene_fixture(scenario, model, self.X_WP, self._config)
            self._fixture = (fixture, cKDTree(fixture.p_WF)) if len(fixture.p_WF) else None

    def errors(self, p_WQ: np.ndarray, X_WS: np.ndarray, X_WP_match: np.ndarray | None = None) -> np.ndarray:
        """(6,) the view's detectable errors (`evaluation.detectable_errors`) from its scan p_WQ
        (N, 3), a depth image's cloud in the image's row-major order (non-finite rows: no return),
        taken at X_WS (4, 4), the part seen at X_WP_match (4, 4; None: its nominal pose)."""
        from bestview_drake.geometry.poses import apply
        from bestview_drake.perception.scene import voxel_down

        p_WS = np.asarray(X_WS, dtype=float)[:3, 3]
        # Voxels COARSEN x the registration's, each point standing for COARSEN^2 of its points
        # (its information COARSEN^2 times: the noise / COARSEN); every k-th pixel of a row, k
        # half the voxel over the pixels' pitch at the part's near side (a voxel that holds a
        # point still does).
        voxel_m = COARSEN * self._config.voxel_m
        range_m = max(float(np.linalg.norm(p_WS - self._p_Wc)) - self._model.diameter_m / 2, 0.05)
        stride = max(1, int(voxel_m * self._fx_px / (2 * range_m)))
        d = np.asarray(p_WQ[::stride], dtype=float) - self._p_Wc
        with np.errstate(invalid="ignore"):  # NaN rows (no return) compare false
            near = np.einsum("ij,ij->i", d, d) < self._config.radius_m**2
        if np.count_nonzero(near) < 6:
            return np.full(6, np.inf)
        p, _ = voxel_down(d[near] + self._p_Wc, None, voxel_m)
        X_WP = self.X_WP if X_WP_match is None else np.asarray(X_WP_match, dtype=float)
        X_PW = np.linalg.inv(X_WP)
        p_PQ, n_PQ = seen_surface(apply(X_PW, p), apply(X_PW, p_WS[None])[0], self._model.n_PD, self._part_tree,
                                  self._distance_m)
        p_WM, n_WM = apply(X_WP, p_PQ), n_PQ @ X_WP[:3, :3].T
        p_WF = n_WF = None
        if self._fixture is not None:
            fixture, tree = self._fixture
            outside = fixture.outside_part(p)
            p_WF, n_WF = seen_surface(p[outside], p_WS, fixture.n_WF, tree, self._distance_m)
        return detectable_errors(p_WM, n_WM, p_WS, self.X_WP, self._sigma_1m_m / COARSEN, p_WF, n_WF)


def scan_of(station, station_context) -> tuple[np.ndarray, np.ndarray]:
    """The station's world-frame scan (N, 3) and the sensor pose X_WS (4, 4) in a context."""
    cloud = station.GetOutputPort("camera.point_cloud").Eval(station_context)
    X_WS = station.GetOutputPort("camera.body_pose_in_world").Eval(station_context)
    return cloud.xyzs().T, X_WS.GetAsMatrix4()  # float32, a view: no copy


def view_detectable(detectability: Detectability, station, station_context, match: Match | None) -> np.ndarray:
    """The detectable errors of the view the station holds (its scan, the match's pose when found)."""
    p_WQ, X_WS = scan_of(station, station_context)
    found = match is not None and match.found
    return detectability.errors(p_WQ, X_WS, match.X_CP if found else None)


@dataclass(frozen=True)
class ViewTask:
    """A view for a worker: candidate index, X_WS (4, 4), its reachability if known, and the
    depth noise's draw (0: the seed's own; k > 0: a fresh one, `D400DepthEffects.set_noise_draw`)."""

    index: int
    X_WS: np.ndarray
    reach: Reachability | None = None
    draw: int = 0


@dataclass(frozen=True)
class ViewResult:
    """What a worker returns: the reachability (checked there if the task had none), the match
    (None if unreachable), the time of each stage (s, `check` included when checked, and
    `detectable`), the worker's peak resident memory (MB) and the view's detectable errors (6,)
    (None if unreachable)."""

    index: int
    reach: Reachability
    match: Match | None
    stages: dict = field(default_factory=dict)
    peak_rss_mb: float = 0.0
    detectable: np.ndarray | None = None


class ViewWorker:
    """A worker's station, matcher and reachability checker, built from the scenario.

    Args:
        scenario: the loaded scenario (mesh paths absolute).
        assets: the station's files the calling process prepared (`station.assets.prepare_assets`);
            None: prepared here.
    """

    def __init__(self, scenario: Scenario, assets: StationAssets | None = None):
        assets = prepare_assets(scenario) if assets is None else assets
        self._checker = reachability_checker(scenario, assets=assets)
        builder = DiagramBuilder()
        model = part_model(scenario)
        self._station, self._matcher = add_view_pipeline(builder, scenario, model, assets=assets)
        self._detectability = Detectability(scenario, model)
        builder.ExportInput(self._station.GetInputPort("panda.position"), "panda.position")
        self._diagram = owned(builder.Build())
        self._context = owned(self._diagram.CreateDefaultContext())
        self._q = self._diagram.GetInputPort("panda.position")
        self._d400 = self._station.GetSubsystemByName("d400")
        self._d400_context = self._d400.GetMyMutableContextFromRoot(self._context)

    def run(self, task: ViewTask) -> ViewResult:
        """Checks (when needed), renders and matches the task's view."""
        stages = {}
        reach = task.reach
        if reach is None:
            reach = self._checker.check(RigidTransform(task.X_WS))
            stages["check"] = reach.time_s
        match = detectable = None
        if reach.reachable:
            self._q.FixValue(self._context, reach.q)
            self._d400.set_noise_draw(self._d400_context, task.draw)
            match, times = evaluate_stages(self._context, self._station, self._matcher)
            stages.update(times)
            start = time.perf_counter()
            detectable = view_detectable(self._detectability, self._station,
                                         self._station.GetMyContextFromRoot(self._context), match)
            stages["detectable"] = time.perf_counter() - start
        return ViewResult(task.index, reach, match, stages, peak_rss_mb(), detectable)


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
