"""An assembly's offline plan: candidate views around each part, one render per view judged for
every part it sees, then the fewest verdict-grade views and their route (issue 27).

    evaluator = AssemblyEvaluator(scenario)              # one station, one matcher per part
    figures, q, stats = evaluate_candidates(evaluator, poses)   # (M, N) each, (M, 7)
    plan = plan_assembly(figures, q, ...)                 # planning.assembly_plan

The station renders every part: the first as the station's part, the others as extra models
(`part_scenario`: with collision, so the IK and the transitions keep clear of them too). A
reachable view is rendered once (the render, the D400 effects and the world cloud are pulled once,
Drake caches them); each part with at least `MIN_POINTS_SEEN` scan points within its bounding
sphere at its nominal pose is matched by its own matcher (cropped to its own region of interest),
judged against its nominal pose (`offline.evaluation.judge`: correct, margin, objective) and its
detectable errors computed (`offline.view_pipeline.Detectability` of that part). A part a view does
not see costs no match: the cost of a view is about one render plus one match per part seen.

Candidates (`part_candidates`): for each part, a (phi, theta) grid on that part's view sphere
(the scenario's `view_sphere` centred on the part's bounding-box centre).

The transitions between views (`clear_path`) are the straight joint-space line when every
configuration along it (every `step_rad`) keeps the reachability clearance from the cell, else
the way through home when both its legs do, else none.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from bestview_drake.lifetimes import owned
from bestview_drake.offline.evaluation import judge_match
from bestview_drake.offline.view_pipeline import STAGES, Detectability
from bestview_drake.perception.model import part_model
from bestview_drake.planning.assembly_plan import PartFigures
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import FixedModelConfig, PartConfig, Scenario, part_tolerance, pose
from bestview_drake.station.builder import make_station
from bestview_drake.systems.surface_matcher import SurfaceMatcher
from bestview_drake.views import view_sphere

#: A part with fewer scan points than this within its bounding sphere is not seen (not matched).
MIN_POINTS_SEEN = 200
#: Where an absent part goes when it is the station's own part (the station always holds one): far
#: below the cell, beyond every camera's far plane (as `twin.truth.ABSENT_PART_DEPTH_M`).
ABSENT_DEPTH_M = 100.0
#: The colour of the parts the station renders as extra models (the station's part colour is its own).
PART_RGBA = [0.9, 0.55, 0.1, 1.0]


def part_scenario(scenario: Scenario, index: int, poses: dict | None = None) -> Scenario:
    """The scenario seen from part `index`: it is the station's part, the assembly's other parts
    are extra models (welded, colliding), its inspection tolerance the part's own.

    Args:
        poses: {name: RigidTransform or None} where the parts really are (`twin.truth.part_poses`;
            None: absent, left out, or for part `index` moved `ABSENT_DEPTH_M` below the cell);
            None: every part at its nominal pose.
    """
    from pydrake.common.schema import Transform

    def at(part):
        if poses is None:
            return part.X_WP
        X = poses[part.name]
        return Transform(X if X is not None else RigidTransform([0.0, 0.0, -ABSENT_DEPTH_M]))

    parts = scenario.parts
    own = parts[index]
    others = [FixedModelConfig(name=p.name, file=p.file, units=p.units, X_WM=at(p), color=list(PART_RGBA),
                               collision=True) for k, p in enumerate(parts)
              if k != index and (poses is None or poses[p.name] is not None)]
    inspection = dataclasses.replace(scenario.inspection,
                                     tolerance=part_tolerance(own, scenario.inspection.tolerance))
    return dataclasses.replace(scenario, part=PartConfig(file=own.file, units=own.units, X_WP=at(own)),
                               extra_models=[*scenario.extra_models, *others], inspection=inspection)


def check_overlaps(scenario: Scenario) -> None:
    """Refuses parts that share volume in the CAD (`geometry.overlap`): a part placed inside
    another is a mistake in the scenario. Raises ScenarioError naming the later part's X_WP."""
    from bestview_drake.errors import ScenarioError
    from bestview_drake.geometry.overlap import overlapping_parts
    from bestview_drake.io.meshes import load_mesh

    if len(scenario.parts) < 2:
        return
    source = Path(scenario.source) if scenario.source else None
    meshes = []
    for index, part in enumerate(scenario.parts):
        mesh = load_mesh(Path(part.file), units=part.units, field=f"parts[{index}].file", source=source).copy()
        mesh.apply_transform(pose(part.X_WP).GetAsMatrix4())
        meshes.append(mesh)
    names = [part.name for part in scenario.parts]
    for a, b, depth in overlapping_parts(meshes, names):
        index = names.index(b)
        raise ScenarioError(f"{scenario.source}: parts[{index}].X_WP: expected parts that do not overlap in the CAD, "
                            f"got {b} {1000 * depth:.1f} mm deep in {a}")


def part_candidates(scenario: Scenario, phi_count: int, theta_count: int) -> tuple[list[RigidTransform], list[int]]:
    """Sensor poses X_WS on each part's view sphere, a phi x theta grid each; and the part each
    pose was made for."""
    grid = candidate_grid(scenario, phi_count, theta_count)
    return [c.X_WS for c in grid], [c.owner for c in grid]


@dataclass(frozen=True)
class Candidate:
    """A candidate view: the sensor pose X_WS, the part whose view sphere it lies on (its index)
    and its angles on that sphere, degrees."""

    X_WS: RigidTransform
    owner: int
    phi_deg: float
    theta_deg: float


def candidate_grid(scenario: Scenario, phi_count: int, theta_count: int) -> list[Candidate]:
    """`part_candidates` with each candidate's part and angles: part by part, phi then theta."""
    grid = []
    for index in range(len(scenario.parts)):
        sphere = view_sphere(part_scenario(scenario, index))
        limits = sphere.limits
        for phi in np.linspace(limits.phi_min, limits.phi_max, phi_count):
            for theta in np.linspace(limits.theta_min, limits.theta_max, theta_count):
                grid.append(Candidate(sphere.sensor_pose(float(phi), float(theta)), index, float(np.degrees(phi)),
                                      float(np.degrees(theta))))
    return grid


@dataclass
class EvaluationStats:
    """What the candidates cost: views checked and rendered, matches run, seconds per stage, and
    why each unreachable candidate is (`unreachable`: candidate index -> the reachability check's
    reason). A search that keeps no unreachable candidate (BO) counts them per part instead
    (`around`: part index -> {"checked": views checked on its sphere, "reasons": {reason: count}})."""

    candidates: int = 0
    reachable: int = 0
    renders: int = 0
    matches: int = 0
    time_s: dict = dataclasses.field(default_factory=lambda: {"check": 0.0, "render": 0.0, "match": 0.0,
                                                                "detectable": 0.0})
    unreachable: dict = dataclasses.field(default_factory=dict)
    around: dict = dataclasses.field(default_factory=dict)


class AssemblyEvaluator:
    """One station that renders every part, a matcher and a detectability per part (module docstring).

    Args:
        scenario: a loaded scenario with its `parts`.
        poses: where the station puts the parts ({name: RigidTransform or None (absent)}, the
            truth's); the matchers still search near, and judge against, the nominal poses.
        check: refuse parts that overlap in the CAD (`check_overlaps`); False where the caller
            already did (the plan checks before it starts its workers).
    """

    def __init__(self, scenario: Scenario, poses: dict | None = None, check: bool = True):
        if check:
            check_overlaps(scenario)
        self.scenario = scenario
        whole = part_scenario(scenario, 0, poses)
        self.checker = reachability_checker(part_scenario(scenario, 0))
        builder = DiagramBuilder()
        self._station = builder.AddNamedSystem("station", make_station(whole, None, position_input=True))
        self._matchers, self._models, self._detectability, self._X_WP, self._centres = [], [], [], [], []
        for index, part in enumerate(scenario.parts):
            own = part_scenario(scenario, index)
            model = part_model(own)
            X_WP = pose(part.X_WP).GetAsMatrix4()
            nominal = X_WP if scenario.planner.use_roi else None
            matcher = builder.AddNamedSystem(f"matcher_{part.name}",
                                             SurfaceMatcher(model, scenario.matching, X_CP_nominal=nominal))
            builder.Connect(self._station.GetOutputPort("camera.point_cloud"), matcher.GetInputPort("point_cloud"))
            builder.Connect(self._station.GetOutputPort("camera.body_pose_in_world"), matcher.GetInputPort("X_WS"))
            self._matchers.append(matcher)
            self._models.append(model)
            self._detectability.append(Detectability(own, model))
            self._X_WP.append(X_WP)
            self._centres.append(X_WP[:3, :3] @ model.p_PO + X_WP[:3, 3])
        builder.ExportInput(self._station.GetInputPort("panda.position"), "panda.position")
        self._diagram = owned(builder.Build())
        self._context = owned(self._diagram.CreateDefaultContext())
        self._q = self._diagram.GetInputPort("panda.position")

    @property
    def parts(self) -> int:
        return len(self._matchers)

    def model(self, index: int):
        """Part `index`'s surface model (`perception.model.SurfaceModel`)."""
        return self._models[index]

    def evaluate(self, q: np.ndarray, stats: EvaluationStats) -> dict[str, np.ndarray]:
        """Renders the view at q (7,) once and judges every part it sees; (N,) arrays by name:
        objective, detectable_mm, detectable_deg, margin, match_s, score, correct (NaN: not seen)."""
        planner = self.scenario.planner
        n = self.parts
        out = {key: np.full(n, np.nan) for key in ("objective", "detectable_mm", "detectable_deg", "margin",
                                                   "match_s", "score", "correct", "found", "error_mm",
                                                   "error_deg")}
        self._q.FixValue(self._context, q)
        station_context = self._station.GetMyContextFromRoot(self._context)
        start = time.perf_counter()
        for _, port in STAGES:
            self._station.GetOutputPort(port).Eval(station_context)
        cloud = self._station.GetOutputPort("camera.point_cloud").Eval(station_context)
        X_WS = self._station.GetOutputPort("camera.body_pose_in_world").Eval(station_context).GetAsMatrix4()
        p_WQ = cloud.xyzs().T
        stats.time_s["render"] += time.perf_counter() - start
        stats.renders += 1
        finite = p_WQ[np.all(np.isfinite(p_WQ), axis=1)]
        for k in range(n):
            model = self._models[k]
            d = finite - self._centres[k]
            seen = np.count_nonzero(np.einsum("ij,ij->i", d, d) < (0.5 * model.diameter_m + 0.005) ** 2)
            if seen < MIN_POINTS_SEEN:
                continue
            start = time.perf_counter()
            match = self._matchers[k].GetOutputPort("match").Eval(self._matchers[k].GetMyContextFromRoot(self._context))
            stats.time_s["match"] += time.perf_counter() - start
            stats.matches += 1
            outcome = judge_match(match, self._X_WP[k], model, planner)
            start = time.perf_counter()
            detectable = self._detectability[k].errors(p_WQ, X_WS, match.X_CP if match.found else None)
            stats.time_s["detectable"] += time.perf_counter() - start
            out["objective"][k] = outcome.objective_score
            out["detectable_mm"][k] = float(np.max(detectable[:3]))
            out["detectable_deg"][k] = float(np.max(detectable[3:]))
            out["margin"][k] = outcome.margin
            out["match_s"][k] = outcome.match_time_s
            out["score"][k] = outcome.score
            out["correct"][k] = float(outcome.correct)
            out["found"][k] = float(match.found)
            out["error_mm"][k] = outcome.translation_error_mm  # against the nominal pose
            out["error_deg"][k] = outcome.rotation_error_deg
        return out

    def scan(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The world cloud p_WQ (N, 3) of the view at q (7,) (finite points only) and the sensor
        pose X_WS (4, 4): the render `evaluate` judges (Drake caches it for the same q)."""
        self._q.FixValue(self._context, q)
        station_context = self._station.GetMyContextFromRoot(self._context)
        cloud = self._station.GetOutputPort("camera.point_cloud").Eval(station_context)
        X_WS = self._station.GetOutputPort("camera.body_pose_in_world").Eval(station_context).GetAsMatrix4()
        p_WQ = cloud.xyzs().T
        return np.ascontiguousarray(p_WQ[np.all(np.isfinite(p_WQ), axis=1)]), X_WS

    def clear_path(self, step_rad: float = 0.05):
        """A `path_between` for `planning.assembly_plan`: the straight joint line when it keeps the
        reachability clearance all along, else through home when both legs do, else None."""
        clearance = self.scenario.reachability.min_distance_m
        q_home = np.asarray(self.scenario.robot.q_home, dtype=float)
        known: dict[tuple, bool] = {}

        def clear(a: np.ndarray, b: np.ndarray) -> bool:
            key = (tuple(np.round(a, 9)), tuple(np.round(b, 9)))
            if key not in known:
                steps = max(2, int(np.ceil(np.max(np.abs(b - a)) / step_rad)) + 1)
                known[key] = all(self.checker.min_distance_at(a + s * (b - a)) >= 0.5 * clearance
                                 for s in np.linspace(0.0, 1.0, steps))
            return known[key]

        def path_between(a: np.ndarray, b: np.ndarray):
            if clear(a, b):
                return np.vstack([a, b])
            if clear(a, q_home) and clear(q_home, b):
                return np.vstack([a, q_home, b])
            return None

        return path_between

    def tolerances(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) each part's tolerance, mm and degrees."""
        default = self.scenario.inspection.tolerance
        tolerances = [part_tolerance(p, default) for p in self.scenario.parts]
        return (np.array([t.translation_mm for t in tolerances]), np.array([t.rotation_deg for t in tolerances]))


def evaluate_candidates(evaluator: AssemblyEvaluator, poses: list[RigidTransform]):
    """Checks each candidate's reachability and evaluates the reachable ones for every part.

    Returns:
        figures: `PartFigures` (M, N) (NaN where unreachable or not seen); q: (M, 7), NaN rows
        unreachable; correct: (M, N) 1 / 0 / NaN; stats: `EvaluationStats`.
    """
    m, n = len(poses), evaluator.parts
    keys = ("objective", "detectable_mm", "detectable_deg", "margin", "match_s", "correct")
    arrays = {key: np.full((m, n), np.nan) for key in keys}
    q = np.full((m, 7), np.nan)
    stats = EvaluationStats(candidates=m)
    for i, X_WS in enumerate(poses):
        start = time.perf_counter()
        reach = evaluator.checker.check(X_WS)
        stats.time_s["check"] += time.perf_counter() - start
        if not reach.reachable:
            stats.unreachable[i] = reach.reason or "unreachable"
            continue
        stats.reachable += 1
        q[i] = reach.q
        result = evaluator.evaluate(reach.q, stats)
        for key in keys:
            arrays[key][i] = result[key]
    figures = PartFigures(arrays["objective"], arrays["detectable_mm"], arrays["detectable_deg"], arrays["margin"],
                          arrays["match_s"])
    return figures, q, arrays["correct"], stats
