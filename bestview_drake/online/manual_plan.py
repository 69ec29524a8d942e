"""A hand-made plan folder: a views.csv of chosen views of the sphere, for tests and benchmarks.

`bestview plan` searches the views offline and scores them by matching; when the views are known
already (or the planner's runtime is not wanted), `write_manual_plan` writes the same file for
views given as (phi, theta) on the scenario's sphere: their sensor poses, reachability (checked
with the scenario's reachability checker) and the scores given, which only order them.
"""

from __future__ import annotations

import math
from pathlib import Path

from bestview_drake.geometry.transforms import xyz_quat
from bestview_drake.geometry.viewpoints import wrap_angle
from bestview_drake.io.views_csv import ViewRecord, save_views_csv
from bestview_drake.online.reader import VIEWS_FILE

METHOD = "manual"


def write_manual_plan(scenario, views: list[tuple[float, float, float]], plan_dir: str | Path, checker=None) -> Path:
    """Writes plan_dir/views.csv for views (phi_deg, theta_deg, score) of the scenario's sphere.

    Args:
        scenario: the loaded scenario (its view sphere and robot).
        views: (phi, theta) in degrees and a score in [0, 1] for each view.
        plan_dir: the folder to write (created).
        checker: a ReachabilityChecker to reuse (default: one made for the scenario).

    Returns:
        The path of the views file.
    """
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.views import view_sphere

    sphere = view_sphere(scenario)
    checker = checker or reachability_checker(scenario)
    records = []
    for iteration, (phi_deg, theta_deg, score) in enumerate(views):
        phi, theta = math.radians(phi_deg), wrap_angle(math.radians(theta_deg))
        X_WS = sphere.sensor_pose(phi, theta)
        reach = checker.check(X_WS)
        x, y, z, qx, qy, qz, qw = (float(v) for v in xyz_quat(X_WS))
        records.append(ViewRecord(
            x=x, y=y, z=z, qx=qx, qy=qy, qz=qz, qw=qw, reach=1 if reach.reachable else -1,
            score=float(score) if reach.reachable else 0.0, phi_deg=float(phi_deg), theta_deg=math.degrees(theta),
            cost=-float(score), iteration=iteration, method=METHOD, reason=reach.reason,
            correct=1 if reach.reachable else 0,
        ))
    return save_views_csv(Path(plan_dir) / VIEWS_FILE, records)
