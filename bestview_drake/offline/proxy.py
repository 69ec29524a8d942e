"""The seen-fraction forecast (sensing/view_proxy.py) of every candidate view of a scenario.

The cell's surfaces come from the files the station renders (`station.assets`: the scene's render
mesh, or the Poisson mesh of a point-cloud scene; the part; the extra models given as mesh
files), posed in the world; an extra model given as SDF/URDF is left out (logged). The part's
samples are the matcher model's (`SurfaceModel.p_PM, n_PM`), posed at the nominal X_WP. The
sensor's second imager is where the station's D400 effects put it (`station.builder.d400_effects`,
`sensing.d400.second_imager_p_SR`: the scenario's baseline, on the +x side of the depth frame),
so the forecast knows where the occlusion shadows fall.
"""

from __future__ import annotations

import logging

import numpy as np
import trimesh

from bestview_drake.geometry.viewpoints import sensor_pose
from bestview_drake.perception.model import SurfaceModel, symmetry_distance_m
from bestview_drake.perception.symmetry import telling_samples
from bestview_drake.scenario import Scenario, pose
from bestview_drake.sensing.d400 import second_imager_p_SR
from bestview_drake.sensing.view_proxy import seen_mask
from bestview_drake.station.assets import StationAssets, prepare_assets
from bestview_drake.station.builder import camera_model, d400_effects

_log = logging.getLogger(__name__)


def cell_triangles(scenario: Scenario, assets: StationAssets | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """(vertices (K, 3), faces (F, 3)) in the world frame of the scene, the part and the extra
    models that are mesh files, from the station's files (`assets`; None: prepared here)."""
    assets = prepare_assets(scenario) if assets is None else assets.check(scenario)
    bodies = [(assets.scene.visual, scenario.scene.X_WA), (assets.part.visual, scenario.part.X_WP)]
    for extra, files in zip(scenario.extra_models, assets.extras):
        if files is not None:
            bodies.append((files.visual, extra.X_WM))
        else:
            _log.debug("view forecast: extra model %s is not a mesh file; left out", extra.file)
    triangles = []
    for obj, X in bodies:
        mesh = trimesh.load(obj, force="mesh", process=False)
        vertices = pose(X).multiply(np.asarray(mesh.vertices, dtype=float).T).T
        triangles.append((vertices, np.asarray(mesh.faces)))
    return triangles


#: At most this many of the model's samples are cast (every k-th): the fraction's error is about
#: 1/sqrt(256) = 6 % of itself, far below the differences between views that matter.
MAX_SAMPLES = 256


def look_at_rotations(p_WC: np.ndarray, p_WT: np.ndarray, roll_rad: float) -> np.ndarray:
    """R_WS (V, 3, 3) of sensors at p_WC (V, 3) looking at p_WT ((3,) or (V, 3)) with the view
    sphere's convention (`geometry.viewpoints.sensor_pose`) and one roll, radians."""
    p_WC = np.atleast_2d(np.asarray(p_WC, dtype=float))
    p_WT = np.broadcast_to(np.asarray(p_WT, dtype=float), p_WC.shape)
    e_r = p_WC - p_WT
    e_r /= np.linalg.norm(e_r, axis=1, keepdims=True)
    phi, theta = np.arccos(np.clip(e_r[:, 2], -1.0, 1.0)), np.arctan2(e_r[:, 1], e_r[:, 0])
    return np.array([sensor_pose(a, b, np.zeros(3), 1.0, roll_rad).rotation().matrix() for a, b in zip(phi, theta)])


def candidate_forecast(scenario: Scenario, model: SurfaceModel, p_WC: np.ndarray, p_WT: np.ndarray,
                       min_margin: float = 0.0, assets: StationAssets | None = None, *,
                       R_WS: np.ndarray | None = None, stereo: bool = True) -> np.ndarray:
    """The forecast (V,) in [0, 1] of the objective from camera positions p_WC (V, 3) looking at p_WT.

    R_WS (V, 3, 3) are the sensors' orientations (their roll places the second imager); None:
    looking at p_WT at the scenario's `view_sphere.roll_deg` (`look_at_rotations`). With `stereo`
    (and the D400's shadows on) a sample counts as seen only if the right imager sees it too;
    False: the depth frame's imager alone (the forecast before issue 26, kept for
    bench/forecast).

    It is the part's seen fraction; for a near-symmetric part (`model.symmetries`) and a positive
    `min_margin` it is scaled as the objective is (offline/evaluation.py) by a forecast of the
    margin: for each near-symmetry S, the seen share of the model's samples that tell the part
    from its twin under S (`symmetry.telling_samples`), the smallest over S. A view that sees
    much of the part but not its keyway is forecast low, as it will score. The cell's surfaces
    are the station's files (`assets`; None: prepared here).
    """
    X_WP = pose(scenario.part.X_WP)
    camera = camera_model(scenario)
    half_fov = min(np.arctan2(camera.width / 2, camera.K[0, 0]), np.arctan2(camera.height / 2, camera.K[1, 1]))
    grazing = scenario.sensor.noise.grazing_start_deg if scenario.sensor.noise.enabled else 89.0
    triangles = cell_triangles(scenario, assets)
    p_WC = np.atleast_2d(np.asarray(p_WC, dtype=float))
    p_SR = second_imager_p_SR(d400_effects(scenario)) if stereo else None
    p_WI = None
    if p_SR is not None:
        if R_WS is None:
            R_WS = look_at_rotations(p_WC, p_WT, np.radians(scenario.view_sphere.roll_deg))
        p_WI = p_WC + np.asarray(R_WS, dtype=float).reshape(-1, 3, 3) @ p_SR

    def seen(p_PM, n_PM):
        step = max(1, int(np.ceil(len(p_PM) / MAX_SAMPLES)))
        p_WM = X_WP.multiply(p_PM[::step].T).T
        n_WM = (X_WP.rotation().matrix() @ n_PM[::step].T).T
        return seen_mask(p_WM, n_WM, p_WC, p_WT, triangles, half_fov, (camera.depth_min_m, camera.depth_max_m),
                         max_incidence_deg=grazing, p_WI=p_WI)

    fraction = seen(model.p_PM, model.n_PM).mean(axis=1)
    if min_margin <= 0 or not model.symmetries:
        return fraction
    distance = symmetry_distance_m(model, scenario.matching)
    margin = np.full(len(fraction), np.inf)
    for S in model.symmetries:
        telling = telling_samples(model.p_PM, model.n_PM, S, distance, scenario.matching.score_normal_deg)
        share = telling.mean()
        seen_share = seen(model.p_PM[telling], model.n_PM[telling]).mean(axis=1) * share if share else 0.0
        margin = np.minimum(margin, seen_share)
    return fraction * np.clip(margin / min_margin, 0.0, 1.0)
