"""The seen-fraction forecast (sensing/view_proxy.py) of every candidate view of a scenario.

The cell's surfaces come from the files the station renders (`station.assets`: the scene's render
mesh, or the Poisson mesh of a point-cloud scene; the part; the extra models given as mesh
files), posed in the world; an extra model given as SDF/URDF is left out (logged). The part's
samples are the matcher model's (`SurfaceModel.p_PM, n_PM`), posed at the nominal X_WP.
"""

from __future__ import annotations

import logging

import numpy as np
import trimesh

from bestview_drake.perception.model import SurfaceModel, symmetry_distance_m
from bestview_drake.perception.symmetry import telling_samples
from bestview_drake.scenario import Scenario, pose
from bestview_drake.sensing.view_proxy import seen_mask
from bestview_drake.station.assets import StationAssets, prepare_assets
from bestview_drake.station.builder import camera_model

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


def candidate_forecast(scenario: Scenario, model: SurfaceModel, p_WC: np.ndarray, p_WT: np.ndarray,
                       min_margin: float = 0.0, assets: StationAssets | None = None) -> np.ndarray:
    """The forecast (V,) in [0, 1] of the objective from camera positions p_WC (V, 3) looking at p_WT.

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

    def seen(p_PM, n_PM):
        step = max(1, int(np.ceil(len(p_PM) / MAX_SAMPLES)))
        p_WM = X_WP.multiply(p_PM[::step].T).T
        n_WM = (X_WP.rotation().matrix() @ n_PM[::step].T).T
        return seen_mask(p_WM, n_WM, p_WC, p_WT, triangles, half_fov, (camera.depth_min_m, camera.depth_max_m),
                         max_incidence_deg=grazing)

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
