"""Pose refinement: point-to-plane ICP of the scene onto the model (Open3D).

Like HALCON's sparse and dense pose refinement (thesis section 4.6), the distances from the scene
points to the planes of their closest model points are minimized (Chen and Medioni 1992; the
point-to-plane ICP of Open3D, with a Tukey kernel). The model's normals are exact (from the mesh),
so the scene is the moving cloud. Before each stage, scene points whose closest model point is
farther than the stage's distance or whose normal disagrees with it are left out (Rusinkiewicz and
Levoy 2001's normal compatibility): the support under a part lies on the plane of its bottom face
but faces the other way, and would otherwise pull the pose. Three stages shrink the distance from
0.1 d, the accuracy of a PPF pose, to the score's inlier tolerance at the part's range (which
follows the scan's depth noise, `noise.py`; no stage is narrower than it); like HALCON, the first two (on a
subsample of the scene) refine every hypothesis, the last (on all scene points) only the best.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d

from bestview_drake.geometry.poses import apply, invert
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.noise import inlier_distance_m
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.scenario.matching import MatcherConfig

#: The correspondence distances of the coarse stages, x d.
COARSE_STAGES_REL = (0.1, 0.04)
#: Scene points used by the coarse stages (a stride subsample); the fine stage uses all.
COARSE_POINTS = 3000


def refine_pose(X_CP: np.ndarray, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig,
                target: o3d.geometry.PointCloud, *, fine: bool, coarse_points: int = COARSE_POINTS) -> np.ndarray:
    """Refines a pose of the part in the scene.

    Args:
        X_CP: (4, 4) initial pose of the part frame P in the cloud frame C.
        model: the part.
        scene: the prepared scene (its dense points and normals are used).
        config: the matcher settings (score_distance_rel, noise_sigmas, score_normal_deg, icp_iterations).
        target: the model's dense cloud as an Open3D cloud with normals (`icp_target`).
        fine: run the fine stage (all scene points, the score tolerance) instead of the coarse
            ones (COARSE_STAGES_REL, a subsample).
        coarse_points: about how many scene points the coarse stages use.

    Returns:
        (4, 4) the refined X_CP; X_CP itself when too few points correspond.
    """
    d = model.diameter_m
    centre = apply(X_CP, model.p_PO[None])[0]
    tolerance = float(inlier_distance_m(np.linalg.norm(centre - scene.p_CV), scene.noise, config.score_distance_rel * d,
                                        config.noise_sigmas))
    stages = [tolerance] if fine else [max(rel * d, tolerance) for rel in COARSE_STAGES_REL]
    cos_max = math.cos(math.radians(config.score_normal_deg))
    X_PC = invert(X_CP)
    near = np.linalg.norm(scene.p_CQ - centre, axis=1) < 0.5 * d + stages[0]
    p_CQ, n_CQ = scene.p_CQ[near], scene.n_CQ[near]
    stride = 1 if fine else max(1, len(p_CQ) // coarse_points)
    p_CQ, n_CQ = p_CQ[::stride], n_CQ[::stride]
    for distance in stages:
        p_PQ = apply(X_PC, p_CQ)
        n_PQ = n_CQ @ X_PC[:3, :3].T
        gap, nearest = model.tree_D.query(p_PQ, distance_upper_bound=distance)
        found = np.isfinite(gap)
        agree = np.zeros(len(p_PQ), dtype=bool)
        agree[found] = np.einsum("ij,ij->i", n_PQ[found], model.n_PD[nearest[found]]) > cos_max
        if agree.sum() < 6:
            break
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_PQ[agree]))
        result = o3d.pipelines.registration.registration_icp(
            source, target, distance, np.eye(4),
            o3d.pipelines.registration.TransformationEstimationPointToPlane(
                o3d.pipelines.registration.TukeyLoss(k=distance)),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=config.icp_iterations))
        X_PC = np.asarray(result.transformation) @ X_PC
    return invert(X_PC)


def icp_target(model: SurfaceModel, every: int = 1) -> o3d.geometry.PointCloud:
    """The model's dense points (every `every`-th) with their mesh normals, the fixed cloud of the ICP."""
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model.p_PD[::every]))
    target.normals = o3d.utility.Vector3dVector(model.n_PD[::every])
    return target
