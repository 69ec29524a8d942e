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


def forecast_samples(n: int) -> np.ndarray:
    """The indices of the model's n samples the forecast casts: every k-th, at most MAX_SAMPLES."""
    return np.arange(0, n, max(1, int(np.ceil(n / MAX_SAMPLES))))


def samples_seen(scenario: Scenario, p_PM: np.ndarray, n_PM: np.ndarray, p_WC: np.ndarray, p_WT: np.ndarray,
                 triangles: list[tuple[np.ndarray, np.ndarray]], *, R_WS: np.ndarray | None = None,
                 stereo: bool = True) -> np.ndarray:
    """(V, M) bool: which of the part's samples p_PM, n_PM (M, 3) (part frame, at the nominal X_WP)
    the scenario's sensor at p_WC (V, 3) looking at p_WT sees (`sensing.view_proxy.seen_mask`).

    R_WS (V, 3, 3) are the sensors' orientations (their roll places the second imager); None:
    looking at p_WT at the scenario's `view_sphere.roll_deg` (`look_at_rotations`). With `stereo`
    (and the D400's shadows on, `station.builder.d400_effects`) a sample counts as seen only if
    the right imager (`d400.second_imager_p_SR`) sees it too; False: the depth frame's imager
    alone (the forecast before issue 26, kept for bench/forecast).
    """
    X_WP = pose(scenario.part.X_WP)
    camera = camera_model(scenario)
    half_fov = min(np.arctan2(camera.width / 2, camera.K[0, 0]), np.arctan2(camera.height / 2, camera.K[1, 1]))
    effects = d400_effects(scenario)
    # The dropout's probability rises linearly from grazing_start_deg to grazing_full_deg: a cut at
    # the middle keeps as many samples, in expectation, as the dropout does.
    grazing = (effects.grazing_start_deg + effects.grazing_full_deg) / 2 if effects.grazing_dropout else 89.0
    p_WC = np.atleast_2d(np.asarray(p_WC, dtype=float))
    p_SR = second_imager_p_SR(effects) if stereo else None
    p_WI = None
    if p_SR is not None:
        if R_WS is None:
            R_WS = look_at_rotations(p_WC, p_WT, np.radians(scenario.view_sphere.roll_deg))
        p_WI = p_WC + np.asarray(R_WS, dtype=float).reshape(-1, 3, 3) @ p_SR
    p_WM = X_WP.multiply(np.asarray(p_PM, dtype=float).T).T
    n_WM = (X_WP.rotation().matrix() @ np.asarray(n_PM, dtype=float).T).T
    return seen_mask(p_WM, n_WM, p_WC, p_WT, triangles, half_fov, (camera.depth_min_m, camera.depth_max_m),
                     max_incidence_deg=grazing, p_WI=p_WI)


def candidate_forecast(scenario: Scenario, model: SurfaceModel, p_WC: np.ndarray, p_WT: np.ndarray,
                       min_margin: float = 0.0, assets: StationAssets | None = None, *,
                       R_WS: np.ndarray | None = None, stereo: bool = True) -> np.ndarray:
    """The forecast (V,) in [0, 1] of the objective from camera positions p_WC (V, 3) looking at p_WT
    with orientations R_WS (V, 3, 3) (None and `stereo`: see `samples_seen`).

    It is the part's seen fraction; for a near-symmetric part (`model.symmetries`) and a positive
    `min_margin` it is scaled as the objective is (offline/evaluation.py) by a forecast of the
    margin: for each near-symmetry S, the seen share of the model's samples that tell the part
    from its twin under S (`symmetry.telling_samples`), the smallest over S. A view that sees
    much of the part but not its keyway is forecast low, as it will score. The cell's surfaces
    are the station's files (`assets`; None: prepared here).
    """
    triangles = cell_triangles(scenario, assets)

    def seen(p_PM, n_PM):
        every = forecast_samples(len(p_PM))
        return samples_seen(scenario, p_PM[every], n_PM[every], p_WC, p_WT, triangles, R_WS=R_WS, stereo=stereo)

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
