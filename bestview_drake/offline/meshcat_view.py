"""The plan in Meshcat: the cell, the evaluated views coloured by score, the best camera's frustum;
and before any plan, the candidate views coloured by reachability (`show_candidates`).

The robot stands at the best view's IK solution. Reachable views are coloured by their
objective score (viridis: dark = 0, yellow = the best), unreachable ones are small and red.
`show_plan` draws into a Drake `Meshcat` (a server: `bestview plan --meshcat`, the GUI) or into a
`StaticMeshcat` (no server), which `bestview plan` saves as scene.html with `plan_legend`.
"""

from __future__ import annotations

import logging

import numpy as np
from matplotlib import colormaps
from pydrake.geometry import Meshcat, Rgba
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud

from bestview_drake.geometry.transforms import xyz_quat_transform
from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.io.views_csv import ViewRecord, objective, ranked
from bestview_drake.offline.static_meshcat import StaticMeshcat, legend
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import Scenario
from bestview_drake.station.assets import StationAssets, prepare_assets
from bestview_drake.station.builder import PART_COLOR, SCENE_COLOR, camera_model, make_station
from bestview_drake.views import view_sphere

_log = logging.getLogger(__name__)


def show_candidates(meshcat: Meshcat, scenario: Scenario, n_phi: int, n_theta: int) -> tuple[int, int]:
    """The cell with the robot at home and the n_phi x n_theta candidate views of the sphere, green
    where the robot can put the sensor and red where not (`bestview view`); (reachable, total)."""
    assets = prepare_assets(scenario)
    diagram = make_station(scenario, meshcat, assets=assets, render=False)
    diagram.ForcedPublish(diagram.CreateDefaultContext())
    sphere = view_sphere(scenario)
    checker = reachability_checker(scenario, assets=assets)
    grid = sphere_grid(sphere.limits, n_phi, n_theta)
    reachable, unreachable = [], []
    for index, (phi, theta) in enumerate(grid):
        X_WS = sphere.sensor_pose(phi, theta)
        (reachable if checker.check(X_WS).reachable else unreachable).append(X_WS.translation())
        if (index + 1) % 50 == 0 or index + 1 == len(grid):
            _log.info("reachability %d/%d views checked", index + 1, len(grid))
    for name, points, color in (("reachable", reachable, Rgba(0.1, 0.8, 0.2, 1.0)),
                                ("unreachable", unreachable, Rgba(0.9, 0.1, 0.1, 1.0))):
        cloud = PointCloud(len(points))
        if points:
            cloud.mutable_xyzs()[:] = np.array(points).T
        meshcat.SetObject(f"/candidate_views/{name}", cloud, point_size=0.02, rgba=color)
    meshcat.SetCameraPose(sphere.p_WC + np.array([-0.9, -1.2, 0.9]), sphere.p_WC)
    return len(reachable), len(grid)


def show_plan(meshcat: Meshcat, scenario: Scenario, records: list[ViewRecord], q_best: np.ndarray | None,
              assets: StationAssets | None = None) -> None:
    """Draws the plan into `meshcat`, a Drake Meshcat or a StaticMeshcat (see the module docstring),
    the cell from the station's files (`assets`; None: prepared here)."""
    static = isinstance(meshcat, StaticMeshcat)
    diagram = make_station(scenario, None if static else meshcat, assets=assets, render=False)
    context = diagram.CreateDefaultContext()
    if q_best is not None:
        plant = diagram.GetSubsystemByName("plant")
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), plant.GetModelInstanceByName("panda"), q_best)
    if static:
        scene_graph = diagram.GetSubsystemByName("scene_graph")
        meshcat.draw_illustration(scene_graph, scene_graph.GetMyContextFromRoot(context))
    else:
        diagram.ForcedPublish(context)
    reachable = [r for r in records if r.reach == 1]
    unreachable = [r for r in records if r.reach != 1]
    if reachable:
        scores = np.array([r.score if r.correct else 0.0 for r in reachable])
        top = max(scores.max(), 1e-9)
        colors = colormaps["viridis"](scores / top)[:, :3]
        cloud = PointCloud(len(reachable), fields=_xyz_rgb_fields())
        cloud.mutable_xyzs()[:] = np.array([[r.x, r.y, r.z] for r in reachable]).T
        cloud.mutable_rgbs()[:] = (255 * colors.T).astype(np.uint8)
        meshcat.SetObject("/plan/views", cloud, point_size=0.02)
    if unreachable:
        cloud = PointCloud(len(unreachable))
        cloud.mutable_xyzs()[:] = np.array([[r.x, r.y, r.z] for r in unreachable]).T
        meshcat.SetObject("/plan/unreachable", cloud, point_size=0.012, rgba=Rgba(0.9, 0.1, 0.1, 1.0))
    best = next((r for r in ranked(records) if r.reach == 1 and r.correct), None)
    if best is not None:
        X_WS = xyz_quat_transform([best.x, best.y, best.z], [best.qx, best.qy, best.qz, best.qw])
        camera = camera_model(scenario)
        start, end = frustum_segments(X_WS, camera.K, camera.width, camera.height, depth=0.25)
        meshcat.SetLineSegments("/plan/best_frustum", start, end, 2.0, Rgba(1.0, 0.8, 0.0, 1.0))
    p_WC = view_sphere(scenario).p_WC
    meshcat.SetCameraPose(p_WC + np.array([-0.6, -1.1, 0.8]), p_WC)


#: CSS stops of matplotlib's viridis (0, 0.25, 0.5, 0.75, 1), for the legend's colour bar.
VIRIDIS_CSS = "linear-gradient(to right, #440154, #3b528b, #21918c, #5ec962, #fde725)"


def plan_legend(records: list[ViewRecord]) -> str:
    """The legend of the plan's scene (scene.html): what each colour and line is."""
    reachable = [r for r in records if r.reach == 1]
    top = max((objective(r) if r.correct else 0.0 for r in reachable), default=0.0)
    css = lambda color: "rgb({},{},{})".format(*(int(255 * c) for c in color[:3]))  # noqa: E731
    items = [
        (VIRIDIS_CSS, f"views checked and rendered ({len(reachable)}), coloured by objective score: dark 0, "
                      f"yellow the best ({top:.3f}); a wrong match scores 0"),
        ("rgb(230,26,26)", f"views the robot cannot reach ({len(records) - len(reachable)})"),
        ("rgb(255,204,0)", "the best view's camera: its field of view to 0.25 m"),
        ("#f2f2f2", "the robot, at the best view"),
        (css(SCENE_COLOR), "the cell (scene mesh)"),
        (css(PART_COLOR), "the part, at its nominal pose"),
    ]
    return legend(items, "bestview plan: the views on the sphere around the part",
                  "Drag to turn, scroll to zoom, right-drag to pan. report.html has the numbers.")


def frustum_segments(X_WS: RigidTransform, K: np.ndarray, width: int, height: int, depth: float):
    """The 8 edges of a camera frustum to `depth` metres as (3, 8) start and end points in W."""
    corners_px = np.array([[0, 0], [width, 0], [width, height], [0, height]], dtype=float)
    rays = np.column_stack([(corners_px[:, 0] - K[0, 2]) / K[0, 0], (corners_px[:, 1] - K[1, 2]) / K[1, 1], np.ones(4)])
    far = X_WS.multiply((depth * rays).T)  # (3, 4)
    origin = np.repeat(X_WS.translation()[:, None], 4, axis=1)
    start = np.hstack([origin, far])
    end = np.hstack([far, np.roll(far, -1, axis=1)])
    return start, end


def _xyz_rgb_fields():
    from pydrake.perception import BaseField, Fields

    return Fields(BaseField.kXYZs | BaseField.kRGBs)
