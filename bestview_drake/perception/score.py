"""The match score in [0, 1], like HALCON's surface matching score.

HALCON's `find_surface_model` scores a pose by the fraction of the model's sampled points that lie
on the scene surface (thesis section 4.6). `score_pose` counts the dense model points (the whole
part, seen or not) that, at the pose, have a scene point within the inlier tolerance whose
normal differs from theirs by less than `score_normal_deg`. The tolerance is `score_distance_rel`
x d widened by the scan's depth noise at the point's range (`inlier_tolerance_m`, `noise.py`), so
that a correct match on a noisy sensor scores as one on a clean sensor does. The score is normalized: 1 is a part
seen from everywhere at once, and a single view of a closed part reaches about 0.5 at best.
The visible-fraction variant divides by the model points the viewpoint sees instead
(`visibility.visible_from`, the scene cloud as occluder): it tells how well the seen part fits,
whatever the view.

One addition to HALCON's definition: a pose whose matched points leave a motion free (the part's
largest face lying in a table, an L-shaped part in the corner of a wall) is not a match: both
scores are 0 when `pose_constraint` is below `min_constraint`. Without it a scene without the
part but with a plane scores the share of the part's largest face (0.25 for the demo part).

A second: the model points the sensor saw through (`visibility.seen_through`: in front of the rest
of the part, with the scene's nearest point in their pixel more than twice the inlier tolerance
behind them) are taken off the matched count: a part at that pose would have hidden what the
sensor measured. A correct pose has almost none; a pose fitted to clutter half-sunk into the
table, or floating in front of a wall, loses what it gained there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.geometry.poses import apply
from bestview_drake.perception.grid import nearest_within
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.noise import inlier_distance_m
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.perception.visibility import depth_buffers, through_in, visible_in
from bestview_drake.scenario.matching import MatcherConfig


@dataclass(frozen=True)
class Score:
    """How well a pose fits the scene.

    Fields:
        score: matched / total, in [0, 1].
        score_visible: matched visible points / visible points, in [0, 1] (0 when none is visible).
        matched: model points on the scene surface.
        visible: model points the viewpoint sees.
        total: dense model points.
        constraint: how well the matched points pin the pose down (`pose_constraint`).
        through: model points the sensor saw through (`visibility.seen_through`), taken off both
            scores.
    """

    score: float
    score_visible: float
    matched: int
    visible: int
    total: int
    constraint: float
    through: int = 0


def inlier_tolerance_m(p_CM: np.ndarray, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig) -> np.ndarray:
    """(M,) the inlier tolerance (metres) at the points p_CM (M, 3): score_distance_rel x d widened by
    noise_sigmas x the scene's depth noise at their range from the viewpoint (`noise.inlier_distance_m`)."""
    return inlier_distance_m(np.linalg.norm(p_CM - scene.p_CV, axis=1), scene.noise,
                             config.score_distance_rel * model.diameter_m, config.noise_sigmas)


def surface_matches(X_CP: np.ndarray, model: SurfaceModel, scene: SceneCloud, scene_tree: cKDTree | None,
                    config: MatcherConfig) -> np.ndarray:
    """Mask (D,) of the dense model points that lie on the scene surface at the pose X_CP: a scene
    point within `inlier_tolerance_m` whose normal is within score_normal_deg of theirs.

    The nearest scene point is looked up on the scene's grid (`SceneCloud.grid_Q`), or in
    scene_tree (a KD-tree of scene.p_CQ; default scene.tree_Q) when the scene has none; both give
    the same points."""
    p_CM = apply(X_CP, model.p_PD)
    return _on_surface(p_CM, model.n_PD @ X_CP[:3, :3].T, inlier_tolerance_m(p_CM, model, scene, config), scene,
                       scene_tree, config)


def _on_surface(p_CM: np.ndarray, n_CM: np.ndarray, tolerance: np.ndarray, scene: SceneCloud,
                scene_tree: cKDTree | None, config: MatcherConfig) -> np.ndarray:
    """`surface_matches` of the model points p_CM, n_CM (D, 3) at the pose, tolerances (D,)."""
    if scene.grid_Q is not None:
        nearest = nearest_within(scene.grid_Q, p_CM, tolerance)
        found = nearest >= 0
    else:
        gap, nearest = (scene_tree or scene.tree_Q).query(p_CM, distance_upper_bound=float(tolerance.max()))
        found = np.isfinite(gap) & (gap <= tolerance)
    matched = np.zeros(len(p_CM), dtype=bool)
    matched[found] = (np.einsum("ij,ij->i", n_CM[found], scene.n_CQ[nearest[found]])
                      > math.cos(math.radians(config.score_normal_deg)))
    return matched


def pose_constraint(p_CM: np.ndarray, n_CM: np.ndarray, radius_m: float) -> float:
    """How well points on a surface pin down a pose: the smallest eigenvalue of their information.

    The point-to-plane residual of a point p with normal n moves by J dx for a small motion
    dx = (rotation, translation), J = [(p - c) x n / radius, n] with c the points' centroid
    (Gelfand, Ikemoto, Rusinkiewicz and Levoy, "Geometrically stable sampling for the ICP
    algorithm", 3DIM 2003). The smallest eigenvalue of mean(J^T J) is 0 when some motion leaves
    every residual unchanged: points on one plane (3 free motions), on two planes (sliding along
    their edge), on a cylinder (turning about and sliding along its axis).

    Args:
        p_CM, n_CM: (M, 3) points and unit normals.
        radius_m: the length that makes rotations comparable with translations (d / 2).

    Returns:
        The smallest eigenvalue, in [0, 1]-ish; 0 for fewer than 6 points.
    """
    if len(p_CM) < 6:
        return 0.0
    J = np.hstack([np.cross(p_CM - p_CM.mean(axis=0), n_CM) / radius_m, n_CM])
    return float(np.linalg.eigvalsh(J.T @ J / len(J))[0])


def score_pose(X_CP: np.ndarray, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig,
               scene_tree: cKDTree | None = None, *, visibility: bool = True) -> Score:
    """The score of a pose of the part in the scene, and its visible-fraction variant.

    Args:
        X_CP: (4, 4) pose of the part frame P in the cloud frame C.
        model: the part.
        scene: the prepared scene.
        config: score_distance_rel, noise_sigmas, score_normal_deg, min_constraint, scene_voxel_rel.
        scene_tree: KD-tree of scene.p_CQ; default scene.tree_Q.
        visibility: compute the visible-fraction variant (else score_visible and visible are 0).
    """
    total = len(model.p_PD)
    if len(scene.p_CQ) == 0:
        return Score(0.0, 0.0, 0, 0, total, 0.0)
    p_CM, n_CM = apply(X_CP, model.p_PD), model.n_PD @ X_CP[:3, :3].T
    tolerances = inlier_tolerance_m(p_CM, model, scene, config)
    matched = _on_surface(p_CM, n_CM, tolerances, scene, scene_tree, config)
    tolerance = float(np.median(tolerances))
    pixel_m = 2 * max(config.scene_voxel_rel * model.diameter_m,
                      scene.noise.spacing_1m_m * float(np.linalg.norm(p_CM.mean(axis=0) - scene.p_CV)))
    buffers = depth_buffers(p_CM, n_CM, scene.p_CQ, scene.p_CV, pixel_m)
    visible = visible_in(buffers, tolerance) if visibility else np.zeros(total, dtype=bool)
    seen = int(visible.sum())
    through = int(through_in(buffers, 2 * tolerance).sum())
    constraint = pose_constraint(p_CM[matched], n_CM[matched], model.diameter_m / 2)
    if constraint < config.min_constraint:
        return Score(0.0, 0.0, int(matched.sum()), seen, total, constraint, through)
    on = max(0, int(matched.sum()) - through)
    return Score(on / total, max(0, int((matched & visible).sum()) - through) / seen if seen else 0.0,
                 int(matched.sum()), seen, total, constraint, through)
