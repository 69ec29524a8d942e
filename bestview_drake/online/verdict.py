"""The verdict of an inspection: pass, fail or undetermined, with the deviation and the attempts.

The part's estimated pose X_WP_est is compared with the nominal X_WP_nom through the deviation
X_PnPe = X_WP_nom^-1 X_WP_est, the estimated part frame in the nominal one: its translation
(the offset of the part origin, expressed in the nominal part frame) and its rotation angle and
axis. The part passes when |p_PnPe| <= translation tolerance and angle <= rotation tolerance
(defaults 2 mm and 1 deg), else it fails with that deviation. When no view gives a match good
enough to judge (score under the threshold, no path, view blocked), the verdict is
"undetermined": never a guess.

`save_verdict_json` / `load_verdict_json` write and read the verdict (atomically). Lengths in
the JSON are mm where the name says so, else metres; angles in degrees; poses as
[x, y, z, qx, qy, qz, qw] (the views.csv layout).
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

PASS = "pass"
FAIL = "fail"
UNDETERMINED = "undetermined"
STATUSES = (PASS, FAIL, UNDETERMINED)

# Outcomes of one view.
UNREACHABLE = "unreachable"
BLOCKED = "blocked"
NO_PATH = "no path"
STOPPED = "stopped"
LOW_SCORE = "low score"
MATCHED = "matched"


@dataclass(frozen=True)
class Deviation:
    """The estimated part frame Pe in the nominal one Pn.

    Fields:
        translation_mm: p_PnPe, (3,) in the nominal part frame, mm.
        distance_mm: |p_PnPe|, mm.
        angle_deg: the angle of R_PnPe, degrees in [0, 180].
        axis: the unit axis of R_PnPe in Pn ((0, 0, 1) for a zero angle).
    """

    translation_mm: list[float]
    distance_mm: float
    angle_deg: float
    axis: list[float]


def deviation(X_WP_nominal: np.ndarray, X_WP_estimated: np.ndarray) -> Deviation:
    """The deviation of an estimated part pose (4, 4) from the nominal one (4, 4)."""
    X_PnPe = np.linalg.inv(np.asarray(X_WP_nominal, dtype=float)) @ np.asarray(X_WP_estimated, dtype=float)
    p = 1000.0 * X_PnPe[:3, 3]
    angle, axis = rotation_angle_axis(X_PnPe[:3, :3])
    return Deviation([float(v) for v in p], float(np.linalg.norm(p)), float(np.degrees(angle)), [float(v) for v in axis])


def rotation_angle_axis(R: np.ndarray) -> tuple[float, np.ndarray]:
    """(angle in radians in [0, pi], unit axis (3,)) of a 3x3 rotation; axis z for the identity."""
    from scipy.spatial.transform import Rotation

    rotvec = Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    return angle, (rotvec / angle if angle > 1e-12 else np.array([0.0, 0.0, 1.0]))


def within_tolerance(dev: Deviation, translation_mm: float, rotation_deg: float) -> bool:
    """Whether a deviation passes: distance <= translation_mm and angle <= rotation_deg."""
    return dev.distance_mm <= translation_mm and dev.angle_deg <= rotation_deg


@dataclass
class Attempt:
    """One view the inspection tried.

    Fields:
        rank: the view's rank in the plan (1 = best).
        phi_deg, theta_deg: the view on the sphere.
        outcome: UNREACHABLE, BLOCKED, NO_PATH, STOPPED, LOW_SCORE or MATCHED.
        detail: why, in words.
        planning_time_s: the motion planner's time (NaN if it did not plan).
        path_length_rad: joint-space length of the executed path (0 if none).
        executed_configurations: configurations the robot went through.
        min_clearance_m: the smallest true clearance during the motion (inf: nothing within
            the back end's report distance; NaN: not moved).
        score: the match score (NaN without a scan).
        match_time_s: the matcher's time (NaN without a scan).
        X_WP_estimated: the matched part pose (empty without a match).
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
        status: PASS, FAIL or UNDETERMINED.
        reason: the verdict in words.
        deviation: of the estimated pose from the nominal one (None when undetermined).
        translation_tolerance_mm, rotation_tolerance_deg: the tolerances applied.
        score: the score of the match judged (NaN when undetermined).
        view_rank: the rank of the view judged (0 when undetermined).
        X_WP_nominal, X_WP_estimated: [x, y, z, qx, qy, qz, qw] (estimated: empty when undetermined).
        attempts: every view tried, in order.
        octomap: the map summary.
        contacts: executed configurations that touched the cell (the back end's count).
        executed_configurations: all configurations executed.
        wall_time_s: the whole inspection.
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

    def summary(self) -> str:
        """One line for the terminal."""
        if self.deviation is None:
            return f"{self.status.upper()}: {self.reason}"
        d = self.deviation
        return (f"{self.status.upper()}: part off its nominal pose by {d.distance_mm:.2f} mm and "
                f"{d.angle_deg:.2f} deg (tolerances {self.translation_tolerance_mm:g} mm, "
                f"{self.rotation_tolerance_deg:g} deg), view #{self.view_rank}, score {self.score:.3f}")


def pose_list(X: np.ndarray) -> list[float]:
    """[x, y, z, qx, qy, qz, qw] of a (4, 4) pose (qw >= 0)."""
    from scipy.spatial.transform import Rotation

    X = np.asarray(X, dtype=float)
    quat = Rotation.from_matrix(X[:3, :3]).as_quat()  # x, y, z, w
    if quat[3] < 0:
        quat = -quat
    return [float(v) for v in (*X[:3, 3], *quat)]


def pose_matrix(values: list[float]) -> np.ndarray:
    """The (4, 4) pose of [x, y, z, qx, qy, qz, qw]."""
    from scipy.spatial.transform import Rotation

    X = np.eye(4)
    X[:3, :3] = Rotation.from_quat(values[3:7]).as_matrix()
    X[:3, 3] = values[:3]
    return X


def save_verdict_json(path: str | Path, verdict: Verdict) -> Path:
    """Writes the verdict as JSON, atomically (NaN and inf as null)."""
    return write_text_atomic(path, json.dumps(_jsonable(dataclasses.asdict(verdict)), indent=2) + "\n")


def load_verdict_json(path: str | Path) -> Verdict:
    """Reads a verdict written by `save_verdict_json`. Raises BestviewError for a bad file."""
    path = Path(path)
    if not path.is_file():
        raise BestviewError(f"{path}: verdict file not found")
    try:
        data = json.loads(path.read_text())
        deviation_data = data.pop("deviation")
        attempts = [Attempt(**_floats(a, Attempt)) for a in data.pop("attempts")]
        octomap = MapSummary(**data.pop("octomap"))
        verdict = Verdict(**_floats(data, Verdict), deviation=None if deviation_data is None else Deviation(**deviation_data),
                          attempts=attempts, octomap=octomap)
    except (ValueError, TypeError, KeyError) as e:
        raise BestviewError(f"{path}: not a verdict file: {e}") from None
    if verdict.status not in STATUSES:
        raise BestviewError(f"{path}: status: expected one of {', '.join(STATUSES)}, got {verdict.status!r}")
    return verdict


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _floats(data: dict, cls) -> dict:
    """The fields of data with null read back as NaN where the dataclass field is a float."""
    kinds = {f.name: f.type for f in dataclasses.fields(cls)}
    return {k: (math.nan if v is None and kinds.get(k) in ("float", float) else v) for k, v in data.items()}
