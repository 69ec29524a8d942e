"""`bestview inspect` on an assembly: the plan's route executed on a cell, one verdict per part (issue 27).

    plan folder (assembly_plan.csv of `bestview plan` on an assembly) ─► the stops in route order
    scenario ─► one Measurer per part (that part at its nominal pose, the others as extra models)
    the twin: scenario + truth (each part present, absent or at its pose; the cell's errors) ─► SimCell
    for each stop, in route order:
        the path from where the arm is (the straight joint line when it keeps the reachability
        clearance on the known cell, else through home, as the plan timed it) ─► execute
            (the twin stops on contact: every part still open is undetermined, the route ends)
        one capture; for each part whose next view this stop is (the parts it `judges`, and the
        parts left open elsewhere that it `rescans`), the part's own scan rules
        (`verdict.view_ruling`, the one-part rules, with that part's facts and tolerances):
            pass / fail / missing ─► the part's verdict
            undetermined, or no verdict yet (low score, absent once, a twin not told) ─► the part's
                next view, if the plan has one for it (its `rescans` stops, later stops first) and
                the cycle budget allows it; else its verdict (`verdict.conclusion` when no view
                gave one)
    a part still open whose next view is a stop already passed ─► that stop revisited before home,
        when the budget allows (the projected cycle: measured so far + the way there, its settle,
        capture and match, the way home)
    home.

The cycle measured: each motion's time is the executed path timed by ruckig under the arm's limits
(`planning.motion_time.path_time`, as the plan and the Franka driver time it); the settle and
capture are the scenario's `assembly.cycle` (the twin has no settling arm and no exposure); each
match is its measured wall time (every part measured at that stop; each part's measurement warmed
up once before the route, `Measurer.warm_up`, as a station's start-up). A budget (`--cycle-budget-s`,
`assembly.cycle.budget_s`) limits the rescans only: the route itself is always run.

A part the plan judges at no stop is undetermined ("the plan has no verdict-grade view for it"),
unless some stop rescans it.

Outputs (written by `write_assembly_verdicts`, each file atomically): verdict.json (the overall
status, one entry per part in the scenario's order: a `verdict_file.Verdict` with its name, the
stops measured and the view judged; and the cycle measured, stop by stop) and verdicts.csv (one
row per part: status, deviation and its interval value +- k sigma, tolerances, reason).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.geometry.poses import pose_list
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.online.verdict import conclusion, part_facts, view_ruling
from bestview_drake.online.verdict_file import (
    ABSENT,
    FAIL,
    MISSING,
    PASS,
    STOPPED,
    TWIN,
    UNDETERMINED,
    Attempt,
    MapSummary,
    Verdict,
    jsonable,
)
from bestview_drake.scenario import FixedModelConfig, PartConfig, Scenario, part_tolerance, pose

_log = logging.getLogger(__name__)

#: The plan's stops (`offline.assembly_run`'s PLAN_CSV).
PLAN_CSV = "assembly_plan.csv"
#: The plan's summary (its cycle, for comparison).
SUMMARY_JSON = "summary.json"
#: The outputs.
VERDICT_JSON = "verdict.json"
VERDICTS_CSV = "verdicts.csv"
#: Where an absent part goes when it is the twin station's own part (as `offline.assembly.ABSENT_DEPTH_M`).
ABSENT_DEPTH_M = 100.0
#: The overall status of an assembly, worst first (its exit status is the one-part inspect's for it).
SEVERITY = (FAIL, MISSING, UNDETERMINED, PASS)
#: The colour of the parts rendered as extra models.
PART_RGBA = [0.9, 0.55, 0.1, 1.0]
_COLUMNS = ("stop", "view", "judges", "rescans", "motion_s", "settle_s", "capture_s", "match_s")


class AssemblyPlanError(BestviewError):
    """A plan folder that is not an assembly plan of this scenario (one line: the file and what)."""


@dataclass(frozen=True)
class Stop:
    """One stop of the plan's route: its number (1 = first), the candidate view, the sensor pose
    X_WS, the IK solution q (7,) radians, the parts it judges and those it could rescan (names),
    and the plan's times, seconds."""

    stop: int
    view: int
    phi_deg: float
    theta_deg: float
    X_WS: RigidTransform
    q: np.ndarray
    judges: tuple[str, ...]
    rescans: tuple[str, ...]
    planned_s: float


def load_assembly_plan(plan_dir: str | Path, names: list[str]) -> tuple[list[Stop], np.ndarray, dict]:
    """The plan's stops in route order, the home configuration (7,) and its summary ({} without one).

    Raises:
        AssemblyPlanError: no assembly_plan.csv, a column missing, a bad number, or a part the
            scenario does not have (naming the file, the row and the field).
    """
    path = Path(plan_dir) / PLAN_CSV
    if not path.is_file():
        raise AssemblyPlanError(f"{path}: not found; expected the folder of `bestview plan` on an assembly "
                                f"(its {PLAN_CSV})")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    needed = (*_COLUMNS, "phi_deg", "theta_deg", "x", "y", "z", "qx", "qy", "qz", "qw", "total_s",
              *(f"q{i}" for i in range(7)))
    if not rows or rows[-1].get("view") != "home":
        raise AssemblyPlanError(f"{path}: expected the stops in route order, then a `home` row")
    missing = [c for c in needed if c not in rows[0]]
    if missing:
        raise AssemblyPlanError(f"{path}: column {missing[0]}: expected {PLAN_CSV}'s columns ({', '.join(needed)})")
    stops = []
    for index, row in enumerate(rows[:-1], start=2):
        try:
            q = np.array([float(row[f"q{i}"]) for i in range(7)])
            p = [float(row[k]) for k in ("x", "y", "z")]
            qx, qy, qz, qw = (float(row[k]) for k in ("qx", "qy", "qz", "qw"))
            view, planned = int(row["view"]), float(row["total_s"])
            phi, theta = float(row["phi_deg"]), float(row["theta_deg"])
        except ValueError as e:
            raise AssemblyPlanError(f"{path}: row {index}: expected numbers in every pose, q and time column "
                                    f"({e})") from None
        from pydrake.common.eigen_geometry import Quaternion

        X_WS = RigidTransform(Quaternion(qw, qx, qy, qz) if abs(math.hypot(qw, qx, qy, qz) - 1) < 1e-3
                              else Quaternion(1, 0, 0, 0), p)
        judges = tuple(n for n in row["judges"].split(";") if n)
        rescans = tuple(n for n in row["rescans"].split(";") if n)
        for name in (*judges, *rescans):
            if name not in names:
                raise AssemblyPlanError(f"{path}: row {index}: part {name!r}: not a part of the scenario "
                                        f"({', '.join(names)}); expected the plan of this assembly")
        stops.append(Stop(index - 1, view, phi, theta, X_WS, q, judges, rescans, planned))
    home = rows[-1]
    q_home = np.array([float(home[f"q{i}"]) for i in range(7)])
    summary_path = Path(plan_dir) / SUMMARY_JSON
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    return stops, q_home, summary


def seen_from(scenario: Scenario, index: int, poses: dict | None = None) -> Scenario:
    """The scenario with part `index` as the station's part and the others as colliding extra
    models (`offline.assembly.part_scenario`'s cell), its inspection tolerance the part's own.

    Args:
        poses: {name: RigidTransform or None (absent: left out, or for part `index` moved
            ABSENT_DEPTH_M below the cell)}; None: every part at its nominal pose.
    """

    def at(part):
        if poses is None:
            return part.X_WP
        X = poses[part.name]
        return Transform(X if X is not None else RigidTransform([0.0, 0.0, -ABSENT_DEPTH_M]))

    own = scenario.parts[index]
    others = [FixedModelConfig(name=p.name, file=p.file, units=p.units, X_WM=at(p), color=list(PART_RGBA),
                               collision=True) for k, p in enumerate(scenario.parts)
              if k != index and (poses is None or poses[p.name] is not None)]
    inspection = dataclasses.replace(scenario.inspection,
                                     tolerance=part_tolerance(own, scenario.inspection.tolerance))
    return dataclasses.replace(scenario, part=PartConfig(file=own.file, units=own.units, X_WP=at(own)),
                               extra_models=[*scenario.extra_models, *others], inspection=inspection)


@dataclass
class _Part:
    """One part's inspection in progress: its measurer and facts, the views it may still be
    measured at (stop indices, in the order to try), its attempts and its verdict once given."""

    name: str
    scenario: Scenario
    measurer: object
    facts: object
    views: list[int]
    attempts: list[Attempt] = field(default_factory=list)
    stops: list[int] = field(default_factory=list)
    absences: int = 0
    ambiguous: list = field(default_factory=list)
    ruling: object = None  # (ruling, stop) of the last UNDETERMINED status (kept if no view decides)
    verdict: Verdict | None = None
    judged_stop: int = 0  # the plan's stop whose scan gave the verdict (0: none)


@dataclass(frozen=True)
class StopTime:
    """One stop the cell made (or the way home): the plan's stop number (0: home), the candidate
    view, why ("route", "revisit" or "home"), the parts measured there, its seconds."""

    stop: int
    view: int | str
    kind: str
    parts: list[str]
    motion_s: float
    settle_s: float
    capture_s: float
    match_s: float

    @property
    def total_s(self) -> float:
        return self.motion_s + self.settle_s + self.capture_s + self.match_s


@dataclass(frozen=True)
class AssemblyInspection:
    """The verdicts by part (the scenario's order; a verdict's `view_rank` is the plan's candidate
    index of the view judged, 0 also for none: `judged_stop` tells), the plan's stop that judged
    each part (0: none), the stops made and the cycle's budget."""

    verdicts: dict[str, Verdict]
    judged_stop: dict[str, int]
    stops: list[StopTime]
    budget_s: float | None
    planned_cycle_s: float | None
    rescans: int
    wall_time_s: float

    @property
    def cycle_s(self) -> float:
        return sum(s.total_s for s in self.stops)

    @property
    def status(self) -> str:
        """The worst of the parts' statuses (SEVERITY)."""
        statuses = {v.status for v in self.verdicts.values()}
        return next(s for s in SEVERITY if s in statuses)


def twin_cell_scenario(scenario: Scenario, truth) -> Scenario:
    """The scenario the twin builds its real cell from: every part where the truth puts it
    (`twin.truth.part_poses`; the first as the station's part, which `twin.cell.real_cell` places
    at its actual pose)."""
    from bestview_drake.twin.truth import TruthConfig, part_poses

    return seen_from(scenario, 0, part_poses(scenario, truth or TruthConfig()))


def run_assembly_inspection(scenario: Scenario, plan_dir: str | Path, truth=None, budget_s: float | None = None,
                            cache_dir: Path | None = None) -> AssemblyInspection:
    """Executes the plan's route on the twin of the real cell (module docstring).

    Args:
        scenario: the loaded assembly scenario (the cell as designed).
        plan_dir: the folder of `bestview plan` on it (assembly_plan.csv).
        truth: the real cell (`twin.truth.load_truth`: each part present, absent or at its pose;
            the cell's errors); None: the cell as designed.
        budget_s: the cycle budget, seconds (None: `assembly.cycle.budget_s`, which may be None:
            no limit on the rescans).
    """
    from bestview_drake.online.run import inspection_config
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell

    config = inspection_config(scenario)
    twin = twin_cell_scenario(scenario, truth)
    cell = SimCell(real_cell(twin, truth, cache_dir), config.motion.resolution_rad, config.motion.speed_rad_s)
    return inspect_assembly(scenario, plan_dir, cell.robot, cell.camera, budget_s, cache_dir)


def inspect_assembly(scenario: Scenario, plan_dir: str | Path, robot, camera, budget_s: float | None = None,
                     cache_dir: Path | None = None) -> AssemblyInspection:
    """Executes the plan's route with a cell's Robot and Camera (`hardware.interfaces`) and judges
    every part (module docstring); `run_assembly_inspection`'s arguments otherwise."""
    from bestview_drake.perception.measure import Measurer
    from bestview_drake.perception.model import part_model
    from bestview_drake.planning.motion_time import path_time
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.station.arms import ARMS

    start = time.perf_counter()
    names = [p.name for p in scenario.parts]
    stops, q_home, summary = load_assembly_plan(plan_dir, names)
    cycle = scenario.assembly.cycle
    budget_s = cycle.budget_s if budget_s is None else budget_s
    arm, speed = ARMS[scenario.robot.model], cycle.speed_factor
    checker = reachability_checker(seen_from(scenario, 0), cache_dir)
    clearance = scenario.reachability.min_distance_m

    def clear(a, b, step_rad=0.05):
        steps = max(2, int(np.ceil(np.max(np.abs(b - a)) / step_rad)) + 1)
        return all(checker.min_distance_at(a + s * (b - a)) >= 0.5 * clearance for s in np.linspace(0, 1, steps))

    def path_to(a, b):
        """The plan's transition (`offline.assembly.AssemblyEvaluator.clear_path`): straight, else via home."""
        if clear(a, b) or np.allclose(b, q_home) or np.allclose(a, q_home):
            return np.vstack([a, b])
        return np.vstack([a, q_home, b])

    parts: list[_Part] = []
    for index, name in enumerate(names):
        own = seen_from(scenario, index)
        model = part_model(own)
        measurer = Measurer(own, model, own.inspection.fixture, own.inspection.use_roi)
        measurer.warm_up()  # the kernels loaded at start-up, not in the first stop's cycle
        judged_at = [k for k, s in enumerate(stops) if name in s.judges]
        rescan_at = [k for k, s in enumerate(stops) if name in s.rescans and k not in judged_at]
        first = judged_at[0] if judged_at else (rescan_at[0] if rescan_at else None)
        later = [k for k in rescan_at if first is not None and k > first]
        earlier = [k for k in rescan_at if first is not None and k < first]
        views = ([first] if first is not None else []) + later + earlier
        parts.append(_Part(name, own, measurer, part_facts(measurer, model, own.matching), views))

    made: list[StopTime] = []
    rescans = 0

    def spent() -> float:
        return sum(s.total_s for s in made)

    def projected_ok(extra_s: float, rest_s: float) -> bool:
        return budget_s is None or spent() + extra_s + rest_s <= budget_s + 1e-9

    def open_parts():
        return [p for p in parts if p.verdict is None]

    def measure_at(k: int, measured: list[_Part], capture) -> float:
        """Each part's scan rules at stop k; returns the matches' seconds."""
        stop, match_s = stops[k], 0.0
        for part in measured:
            t0 = time.perf_counter()
            measurement = part.measurer.measure(capture.p_WQ, capture.X_WS.GetAsMatrix4(),
                                                part.scenario.inspection.min_score)
            ruling = view_ruling(measurement, part.facts, part.scenario.inspection,
                                 lambda X_WP, p=part, m=measurement: p.measurer.estimate(m, X_WP), part.absences)
            match_s += time.perf_counter() - t0
            attempt = Attempt(stop.view, stop.phi_deg, stop.theta_deg, ruling.outcome, ruling.detail,
                              score=float(measurement.match.score), match_time_s=time.perf_counter() - t0,
                              reference=measurement.reference, X_WP_estimated=ruling.X_WP_estimated)
            part.attempts.append(attempt)
            part.stops.append(stop.stop)
            part.views.remove(k)
            if ruling.outcome == ABSENT:
                part.absences += 1
            if ruling.outcome == TWIN:
                part.ambiguous.append((stop.view, ruling.twin, ruling.margin))
            _log.info("stop %d (view %d), %s: %s", stop.stop, stop.view, part.name, ruling.detail)
            if ruling.status in (PASS, FAIL, MISSING):
                part.verdict = _verdict(part, ruling.status, ruling.reason, ruling.score,
                                        stop.view if ruling.of_view else 0, **ruling.judged)
                part.judged_stop = stop.stop if ruling.of_view else 0
            elif ruling.status == UNDETERMINED:
                part.ruling = (ruling, stop)
        return match_s

    def visit(k: int, kind: str, measured: list[_Part]) -> bool:
        """Moves to stop k, captures and measures; False when the robot stopped."""
        path = path_to(robot.joints(), stops[k].q)
        execution = robot.execute(path)
        motion_s = path_time(path, arm, speed)
        if not execution.completed:
            made.append(StopTime(stops[k].stop, stops[k].view, kind, [], motion_s, 0.0, 0.0, 0.0))
            for part in open_parts():
                part.attempts.append(Attempt(stops[k].view, stops[k].phi_deg, stops[k].theta_deg, STOPPED,
                                             execution.reason))
                part.verdict = _verdict(part, UNDETERMINED, f"the robot stopped on its way to stop {stops[k].stop} "
                                                            f"(view {stops[k].view}): {execution.reason}")
            return False
        t0 = time.perf_counter()
        capture = camera.capture()
        _log.debug("capture %.3f s (the cycle counts assembly.cycle.capture_s)", time.perf_counter() - t0)
        match_s = measure_at(k, measured, capture)
        made.append(StopTime(stops[k].stop, stops[k].view, kind, [p.name for p in measured], motion_s,
                             cycle.settle_s, cycle.capture_s, match_s))
        return True

    def rest_after(k: int) -> float:
        return sum(s.planned_s for s in stops[k + 1:]) + _home_leg_s(stops, summary)

    def match_estimate(part: _Part) -> float:
        times = [a.match_time_s for a in part.attempts if math.isfinite(a.match_time_s)]
        return max(times) if times else cycle.match_s

    running = True
    for k, stop in enumerate(stops):
        due = [p for p in open_parts() if p.views and p.views[0] == k]
        measured = []
        for part in due:
            if not part.attempts or len(part.attempts) < scenario.inspection.max_views and projected_ok(
                    match_estimate(part), rest_after(k) + stop.planned_s):
                measured.append(part)
                rescans += bool(part.attempts)
            else:
                part.views.clear()
        if not visit(k, "route", measured):
            running = False
            break
    # Parts still open whose next view is a stop already passed: revisit it before home.
    while running:
        due = [p for p in open_parts() if p.views and len(p.attempts) < scenario.inspection.max_views]
        if not due:
            break
        k = due[0].views[0]
        measured = [p for p in due if p.views[0] == k]
        q_here = robot.joints()
        there = path_time(path_to(q_here, stops[k].q), arm, speed)
        back = path_time(path_to(stops[k].q, q_home), arm, speed)
        cost = there + cycle.settle_s + cycle.capture_s + sum(match_estimate(p) for p in measured)
        if not projected_ok(cost, back):
            _log.info("no revisit of stop %d for %s: the cycle would exceed its budget %.2f s", stops[k].stop,
                      ", ".join(p.name for p in measured), budget_s)
            for p in due:
                p.views.clear()
            break
        rescans += len(measured)
        running = visit(k, "revisit", measured)
    if running:
        path = path_to(robot.joints(), q_home)
        execution = robot.execute(path)
        made.append(StopTime(0, "home", "home", [], path_time(path, arm, speed), 0.0, 0.0, 0.0))
        if not execution.completed:
            _log.warning("the robot stopped on its way home: %s", execution.reason)
    for part in open_parts():
        if part.ruling is not None:
            ruling, stop = part.ruling
            part.verdict = _verdict(part, ruling.status, ruling.reason, ruling.score, stop.view, **ruling.judged)
            part.judged_stop = stop.stop
        elif not part.attempts:
            part.verdict = _verdict(part, UNDETERMINED, "the plan has no verdict-grade view for it (parts.csv): "
                                                        "not scanned")
        else:
            status, reason, twin = conclusion(part.attempts, part.ambiguous, part.absences, part.scenario.inspection,
                                              part.facts)
            part.verdict = _verdict(part, status, reason, twin=twin)
    wall = time.perf_counter() - start
    result = AssemblyInspection({p.name: p.verdict for p in parts}, {p.name: p.judged_stop for p in parts}, made,
                                budget_s, summary.get("cycle_s"), rescans, wall)
    _log.info("assembly: %s; cycle %.2f s measured (planned %s)", result.status, result.cycle_s,
              summary.get("cycle_s"))
    return result


def _home_leg_s(stops: list[Stop], summary: dict) -> float:
    """The plan's way home, seconds (its cycle less its stops)."""
    cycle_s = summary.get("cycle_s")
    if cycle_s is None:
        return 0.0
    return max(0.0, float(cycle_s) - sum(s.planned_s for s in stops))


def _verdict(part: _Part, status: str, reason: str, score: float = math.nan, view: int = 0, **judged) -> Verdict:
    tol = part.scenario.inspection.tolerance
    return Verdict(status=status, reason=reason, deviation=judged.pop("deviation", None),
                   translation_tolerance_mm=tol.translation_mm, rotation_tolerance_deg=tol.rotation_deg,
                   score=float(score), view_rank=int(view), X_WP_nominal=pose_list(part.facts.X_WP_nominal),
                   X_WP_estimated=judged.pop("X_WP_estimated", []), attempts=part.attempts, octomap=MapSummary(),
                   contacts=0, executed_configurations=0, wall_time_s=0.0,
                   uncertainty_sigmas=part.scenario.inspection.uncertainty_sigmas, **judged)


def verdict_rows(result: AssemblyInspection) -> list[dict]:
    """verdicts.csv's rows: one per part, in the scenario's order."""
    rows = []
    for name, v in result.verdicts.items():
        d, k = v.deviation, v.uncertainty_sigmas
        stop = result.judged_stop[name]
        row = {"part": name, "status": v.status, "stop": stop or "", "view": v.view_rank if stop else "",
               "views_scanned": ";".join(str(a.rank) for a in v.attempts), "distance_mm": "",
               "distance_interval_mm": "", "angle_deg": "", "angle_interval_deg": "",
               "tolerance_mm": v.translation_tolerance_mm, "tolerance_deg": v.rotation_tolerance_deg,
               "score": v.score, "reference": v.reference,
               "reason": v.reason}
        if d is not None:
            row.update(distance_mm=d.distance_mm, angle_deg=d.angle_deg,
                       distance_interval_mm=_interval(d.distance_mm, d.distance_sigma_mm, k),
                       angle_interval_deg=_interval(d.angle_deg, d.angle_sigma_deg, k))
        rows.append(row)
    return rows


def _interval(value: float, sigma: float, k: float) -> str:
    if not (math.isfinite(sigma) and math.isfinite(k)):
        return ""
    return f"{max(0.0, value - k * sigma):.3f}..{value + k * sigma:.3f}"


def cycle_record(result: AssemblyInspection) -> dict:
    """verdict.json's `cycle`: measured, its breakdown, the plan's, the budget, the stops made."""
    keys = ("motion_s", "settle_s", "capture_s", "match_s")
    return {"measured_s": result.cycle_s,
            "breakdown_s": {key: sum(getattr(s, key) for s in result.stops) for key in keys},
            "planned_s": result.planned_cycle_s, "budget_s": result.budget_s,
            "within_budget": None if result.budget_s is None else result.cycle_s <= result.budget_s,
            "rescans": result.rescans,
            "stops": [{**dataclasses.asdict(s), "total_s": s.total_s} for s in result.stops]}


def write_assembly_verdicts(out_dir: str | Path, result: AssemblyInspection, scenario: Scenario,
                            plan_dir: str | Path) -> dict[str, Path]:
    """verdict.json and verdicts.csv into out_dir, each atomically; returns them by name."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    record = {"scenario": str(scenario.source), "plan": str(plan_dir), "status": result.status,
              "parts": [{"name": name, "stop": result.judged_stop[name], **dataclasses.asdict(v)}
                        for name, v in result.verdicts.items()],
              "cycle": cycle_record(result), "wall_time_s": result.wall_time_s}
    rows = verdict_rows(result)
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) and math.isfinite(v) else
                             "" if isinstance(v, float) else v) for k, v in row.items()})
    return {"verdict": write_text_atomic(out_dir / VERDICT_JSON, json.dumps(jsonable(record), indent=2) + "\n"),
            "verdicts": write_text_atomic(out_dir / VERDICTS_CSV, text.getvalue())}
