"""The verdict's record: its statuses and outcomes, the deviation, the attempts, and its JSON file.

`save_verdict_json` / `load_verdict_json` write and read the verdict (atomically; files written
before the fixture referencing read with its fields empty). Lengths in the JSON are mm where the
name says so, else metres; angles in degrees; poses as [x, y, z, qx, qy, qz, qw] (the views.csv
layout). The rules that give a verdict are `online.verdict`'s.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.perception.measure import BASE, FIXTURE  # noqa: F401 (the verdict's references)

PASS = "pass"
FAIL = "fail"
MISSING = "missing"
UNDETERMINED = "undetermined"
STATUSES = (PASS, FAIL, MISSING, UNDETERMINED)

# Outcomes of one view.
UNREACHABLE = "unreachable"
BLOCKED = "blocked"
NO_PATH = "no path"
STOPPED = "stopped"
LOW_SCORE = "low score"
ABSENT = "absent"  # nothing that is the part near its nominal pose in this view
TWIN = "twin"  # the view cannot tell the part from a twin (a near-symmetry that is not exact)
MATCHED = "matched"

# What a judged deviation is measured against: FIXTURE or BASE (`perception.measure`).


@dataclass(frozen=True)
class Deviation:
    """The estimated part frame Pe in the nominal one Pn.

    Fields:
        translation_mm: p_PnPe, (3,) in the nominal part frame, mm.
        distance_mm: |p_PnPe|, mm.
        angle_deg: the angle of R_PnPe, degrees in [0, 180].
        axis: the unit axis of R_PnPe in Pn ((0, 0, 1) for a zero angle).
        translation_sigma_mm: (3,) the standard deviations of p_PnPe's components, mm (NaN: unknown).
        rotation_sigma_deg: (3,) of the rotation's components about Pn's axes, degrees.
        distance_sigma_mm: of the distance (along p_PnPe; the largest direction's for a zero offset).
        angle_sigma_deg: of the angle (about the axis; the largest for a zero angle).
    """

    translation_mm: list[float]
    distance_mm: float
    angle_deg: float
    axis: list[float]
    translation_sigma_mm: list[float] = field(default_factory=lambda: [math.nan] * 3)
    rotation_sigma_deg: list[float] = field(default_factory=lambda: [math.nan] * 3)
    distance_sigma_mm: float = math.nan
    angle_sigma_deg: float = math.nan


@dataclass
class Attempt:
    """One view the inspection tried.

    Fields:
        rank: the view's rank in the plan (1 = best).
        phi_deg, theta_deg: the view on the sphere.
        outcome: UNREACHABLE, BLOCKED, NO_PATH, STOPPED, LOW_SCORE, ABSENT, TWIN or MATCHED.
        detail: why, in words.
        planning_time_s: the motion planner's time (NaN if it did not plan).
        path_length_rad: joint-space length of the executed path (0 if none).
        executed_configurations: configurations the robot went through.
        min_clearance_m: the smallest true clearance during the motion (inf: nothing within
            the back end's report distance; NaN: not moved).
        score: the match score (NaN without a scan).
        match_time_s: the matcher's time (NaN without a scan).
        X_WP_estimated: the matched part pose (empty without a match).
        reference: what the pose was measured against: FIXTURE, BASE ("" without a scan).
        fixture_constraint: the fixture registration's constraint (NaN: not registered).
    """

    rank: int
    phi_deg: float
    theta_deg: float
    outcome: str
    detail: str = ""
    planning_time_s: float = math.nan
    path_length_rad: float = 0.0
    executed_configurations: int = 0
    min_clearance_m: float = math.nan
    score: float = math.nan
    match_time_s: float = math.nan
    X_WP_estimated: list[float] = field(default_factory=list)
    reference: str = ""
    fixture_constraint: float = math.nan


@dataclass
class FixtureSummary:
    """The fixture registration of the scan judged (`perception.fixture`).

    Fields:
        status: "registered" (the correction held: the deviation is fixture-referenced),
            "fallback" (the fixture not seen well enough: measured in the base frame) or "off".
        reason: why it fell back ("" otherwise).
        inliers: fixture points in the final fit.
        constraint: the smallest eigenvalue of the normalized information (threshold:
            inspection.fixture.min_constraint).
        rms_mm: the fit's weighted rms residual.
        correction_mm, correction_deg: how far the correction moves the part's nominal centre,
            and its angle.
        X_WR: [x, y, z, qx, qy, qz, qw] the correction's rigid part: the reported world in the
            true one (X_WS_corrected = X_WR X_WS_reported); empty unless registered.
        depth_scale: the depth's scale error the registration found (measured = (1 + scale)
            true; 0 when not estimated, NaN unless registered).
    """

    status: str = "off"
    reason: str = ""
    inliers: int = 0
    constraint: float = math.nan
    rms_mm: float = math.nan
    correction_mm: float = math.nan
    correction_deg: float = math.nan
    X_WR: list[float] = field(default_factory=list)
    depth_scale: float = math.nan


@dataclass
class MapSummary:
    """The OctoMap that the inspection planned with.

    Fields:
        clouds: clouds inserted along the scan trajectory.
        points: points inserted (after subsampling and the depth cut).
        occupied_voxels: occupied voxels of the map.
        unexpected_voxels: those left after the known-cell and self filters.
        obstacle_voxels: those with their shadows (`occupancy.fill_shadows`).
        obstacle_boxes: the boxes those voxels were merged into for collision checking.
        time_s: wall time of the mapping (motion, captures, insertion, filters).
    """

    clouds: int = 0
    points: int = 0
    occupied_voxels: int = 0
    unexpected_voxels: int = 0
    obstacle_voxels: int = 0
    obstacle_boxes: int = 0
    time_s: float = 0.0


@dataclass
class Verdict:
    """The result of an inspection.

    Fields:
        status: PASS, FAIL, MISSING or UNDETERMINED.
        reason: the verdict in words.
        deviation: of the estimated pose from the nominal one, the one judged (`reference`);
            None without a match judged (undetermined without one, always when missing).
        translation_tolerance_mm, rotation_tolerance_deg: the tolerances applied.
        score: the score of the match judged (NaN when undetermined).
        view_rank: the rank of the view judged (0 when undetermined).
        X_WP_nominal, X_WP_estimated: [x, y, z, qx, qy, qz, qw] (estimated: empty when undetermined).
        attempts: every view tried, in order.
        octomap: the map summary.
        contacts: executed configurations that touched the cell (the back end's count).
        executed_configurations: all configurations executed.
        wall_time_s: the whole inspection.
        reference: FIXTURE or BASE: what `deviation` is measured against ("" without one).
        deviation_fixture: relative to the assembly (the scan registered on the fixture); None
            when the fixture did not constrain the correction (or without a match).
        deviation_base: in the robot's base frame (the reported sensor pose); None without a match.
        fixture: the registration of the scan judged (None without a scan judged).
        uncertainty_sigmas: k of the intervals value +- k sigma the verdict judged.
        twin: the part's twin the verdict is about, in words ("180 deg about the part's axis
            (0.00, 0.00, 1.00)"): the part turned to it (fail), or the twin no view told it
            from (undetermined); "" otherwise.
    """

    status: str
    reason: str
    deviation: Deviation | None
    translation_tolerance_mm: float
    rotation_tolerance_deg: float
    score: float
    view_rank: int
    X_WP_nominal: list[float]
    X_WP_estimated: list[float]
    attempts: list[Attempt]
    octomap: MapSummary
    contacts: int
    executed_configurations: int
    wall_time_s: float
    reference: str = ""
    deviation_fixture: Deviation | None = None
    deviation_base: Deviation | None = None
    fixture: FixtureSummary | None = None
    uncertainty_sigmas: float = math.nan
    twin: str = ""

    def summary(self) -> str:
        """One line for the terminal."""
        if self.deviation is None:
            return f"{self.status.upper()}: {self.reason}"
        d = self.deviation
        turned = f"turned {self.twin} (its twin); " if self.twin and self.status == "fail" else ""
        line = (f"{self.status.upper()}: {turned}part off its nominal pose by {d.distance_mm:.2f} mm and "
                f"{d.angle_deg:.2f} deg ({self.reference or 'base'}-referenced")
        if not math.isnan(d.distance_sigma_mm):
            line += f", sigma {d.distance_sigma_mm:.3f} mm, {d.angle_sigma_deg:.3f} deg"
        line += (f"; tolerances {self.translation_tolerance_mm:g} mm, {self.rotation_tolerance_deg:g} deg), "
                 f"view #{self.view_rank}, score {self.score:.3f}")
        if self.reference == FIXTURE and self.deviation_base is not None:
            b = self.deviation_base
            line += f"; in the base frame {b.distance_mm:.2f} mm, {b.angle_deg:.2f} deg"
        elif self.fixture is not None and self.fixture.status == "fallback":
            line += f"; fixture not used: {self.fixture.reason}"
        return line


def save_verdict_json(path: str | Path, verdict: Verdict) -> Path:
    """Writes the verdict as JSON, atomically (NaN and inf as null)."""
    return write_text_atomic(path, json.dumps(jsonable(dataclasses.asdict(verdict)), indent=2) + "\n")


def load_verdict_json(path: str | Path) -> Verdict:
    """Reads a verdict written by `save_verdict_json`. Raises BestviewError for a bad file."""
    path = Path(path)
    if not path.is_file():
        raise BestviewError(f"{path}: verdict file not found")
    try:
        data = json.loads(path.read_text())
        deviations = {name: _deviation(data.pop(name, None))
                      for name in ("deviation", "deviation_fixture", "deviation_base")}
        attempts = [Attempt(**_floats(a, Attempt)) for a in data.pop("attempts")]
        octomap = MapSummary(**data.pop("octomap"))
        fixture = data.pop("fixture", None)
        verdict = Verdict(**_floats(data, Verdict), **deviations, attempts=attempts, octomap=octomap,
                          fixture=None if fixture is None else FixtureSummary(**_floats(fixture, FixtureSummary)))
    except (ValueError, TypeError, KeyError) as e:
        raise BestviewError(f"{path}: not a verdict file: {e}") from None
    if verdict.status not in STATUSES:
        raise BestviewError(f"{path}: status: expected one of {', '.join(STATUSES)}, got {verdict.status!r}")
    return verdict


def _deviation(data: dict | None) -> Deviation | None:
    if data is None:
        return None
    data = _floats(data, Deviation)
    for name in ("translation_sigma_mm", "rotation_sigma_deg"):  # null components: NaN
        if name in data:
            data[name] = [math.nan if v is None else v for v in data[name]]
    return Deviation(**data)


def jsonable(value):
    """A verdict's value for json.dumps: tuples as lists, numpy numbers as plain ones, NaN and inf as null."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _floats(data: dict, cls) -> dict:
    """The fields of data with null read back as NaN where the dataclass field is a float."""
    kinds = {f.name: f.type for f in dataclasses.fields(cls)}
    return {k: (math.nan if v is None and kinds.get(k) in ("float", float) else v) for k, v in data.items()}
