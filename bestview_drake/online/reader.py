"""The reader node (thesis section 5.4): the plan's views, best first, unreachable ones skipped.

The offline plan (`bestview plan`) writes `OUT/views.csv`, one row per evaluated view with its
sensor pose X_WS (x y z qx qy qz qw), reachability index (1 / -1) and matching score. The thesis
sorts the rows by score and drops the unreachable ones; the offline evaluation also knows whether
each match was correct (against the nominal part pose), so the order is `io.views_csv.ranked`'s:
correct matches by score first, then the others by score.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.geometry.transforms import xyz_quat_transform
from bestview_drake.io.views_csv import ViewRecord, load_views_csv, ranked

#: The file of a plan folder that holds the views.
VIEWS_FILE = "views.csv"
#: ... and its summary (the plan's seed).
SUMMARY_FILE = "summary.json"


@dataclass(frozen=True)
class PlannedView:
    """One view to try: its rank (1 = best), the record it came from and the sensor pose X_WS."""

    rank: int
    record: ViewRecord
    X_WS: RigidTransform

    @property
    def label(self) -> str:
        """'#1 (phi 55.0, theta -116.0 deg)'."""
        return f"#{self.rank} (phi {self.record.phi_deg:.1f}, theta {self.record.theta_deg:.1f} deg)"


def record_pose(record: ViewRecord, where: str = "") -> RigidTransform:
    """X_WS of a record. Raises BestviewError for a non-finite position or a zero quaternion."""
    xyz = np.array([record.x, record.y, record.z], dtype=float)
    xyzw = np.array([record.qx, record.qy, record.qz, record.qw], dtype=float)
    if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(xyzw)) and np.linalg.norm(xyzw) > 1e-6):
        raise BestviewError(f"{where}: expected a finite position and a non-zero quaternion, got "
                            f"x y z = {xyz.tolist()}, qx qy qz qw = {xyzw.tolist()}")
    return xyz_quat_transform(xyz, xyzw)


def planned_views(records: list[ViewRecord], where: str = "views") -> list[PlannedView]:
    """The reachable records, best first (`ranked`), with their sensor poses."""
    views = []
    for record in ranked(records):
        if record.reach != 1:
            continue
        views.append(PlannedView(len(views) + 1, record, record_pose(record, f"{where}: view {record.iteration}")))
    return views


def load_plan(plan_dir: str | Path) -> list[PlannedView]:
    """The views of a plan folder (its views.csv), best first, unreachable ones left out.

    Raises:
        BestviewError: no views.csv in the folder, a malformed row, or no reachable view.
    """
    plan_dir = Path(plan_dir)
    path = plan_dir / VIEWS_FILE
    if not plan_dir.is_dir():
        raise BestviewError(f"{plan_dir}: plan folder not found (expected the --out folder of `bestview plan`)")
    if not path.is_file():
        raise BestviewError(f"{plan_dir}: no {VIEWS_FILE} in the plan folder "
                            "(expected the --out folder of `bestview plan`)")
    records = load_views_csv(path)
    views = planned_views(records, str(path))
    if not views:
        raise BestviewError(f"{path}: none of its {len(records)} views is reachable (reach = 1); "
                            "nothing to inspect from")
    return views



def plan_seed(plan_dir: str | Path) -> int | None:
    """The seed the plan checked its views' reachability with (its summary.json's `seed`): the
    inspection's IK restarts use it too, so that a view gets one reachability answer. None when
    the folder has no summary (a hand-made plan) or it does not say."""
    import json

    path = Path(plan_dir) / SUMMARY_FILE
    try:
        seed = json.loads(path.read_text()).get("seed")
    except (OSError, ValueError, AttributeError):
        return None
    return int(seed) if isinstance(seed, int) and not isinstance(seed, bool) else None
