"""Pose refinement: point-to-plane ICP of the scene onto the model.

Like HALCON's sparse and dense pose refinement (thesis section 4.6), the distances from the scene
points to the planes of their closest model points are minimized (Chen and Medioni 1992; Open3D's
point-to-plane ICP with a Tukey kernel, `registration_icp`, step for step: `_icp_kernel`, compiled
with numba, the closest points looked up on a cell grid of the model, `grid.PointGrid`). The model's
normals are exact (from the mesh), so the scene is the moving cloud. Before each stage, scene points
whose closest model point is farther than the stage's distance or whose normal disagrees with it are
left out (Rusinkiewicz and Levoy 2001's normal compatibility): the support under a part lies on the
plane of its bottom face but faces the other way, and would otherwise pull the pose. Three stages
shrink the distance from 0.1 d, the accuracy of a PPF pose, to the score's inlier tolerance at the
part's range (which follows the scan's depth noise, `noise.py`; no stage is narrower than it); like
HALCON, the first two (on a subsample of the scene) refine every hypothesis, the last (on all scene
points) only the best.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bestview_drake.geometry.poses import apply, invert
from bestview_drake.geometry.small_solve import solve_in_place
from bestview_drake.perception.grid import PointGrid, nearest_one, nearest_within, point_grid
from bestview_drake.perception.model import GRID_CELL_REL, SurfaceModel
from bestview_drake.perception.noise import inlier_distance_m
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.scenario.matching import MatcherConfig

#: The correspondence distances of the coarse stages, x d.
COARSE_STAGES_REL = (0.1, 0.04)
#: Scene points used by the coarse stages (a stride subsample); the fine stage uses all.
COARSE_POINTS = 3000


def refine_pose(X_CP: np.ndarray, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig,
                target: PointGrid, *, fine: bool, coarse_points: int = COARSE_POINTS) -> np.ndarray:
    """Refines a pose of the part in the scene.

    Args:
        X_CP: (4, 4) initial pose of the part frame P in the cloud frame C.
        model: the part.
        scene: the prepared scene (its dense points and normals are used).
        config: the matcher settings (score_distance_rel, noise_sigmas, score_normal_deg, icp_iterations).
        target: the model's dense points with their normals on a grid (`icp_target`).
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
        nearest = nearest_within(model.grid_D, p_PQ, distance)
        found = nearest >= 0
        agree = np.zeros(len(p_PQ), dtype=bool)
        agree[found] = np.einsum("ij,ij->i", n_PQ[found], model.n_PD[nearest[found]]) > cos_max
        if agree.sum() < 6:
            break
        update = _icp_kernel(np.ascontiguousarray(p_PQ[agree]), target.arrays(), np.ascontiguousarray(target.n),
                             float(distance), int(config.icp_iterations))
        X_PC = update @ X_PC
    return invert(X_PC)


def icp_target(model: SurfaceModel, every: int = 1) -> PointGrid:
    """The model's dense points (every `every`-th) with their mesh normals on a grid (cells of
    GRID_CELL_REL x d; all of them: `SurfaceModel.grid_D`): the fixed cloud of the ICP."""
    if every == 1:
        return model.grid_D
    return point_grid(model.p_PD[::every], model.n_PD[::every], GRID_CELL_REL * model.diameter_m)


#: Open3D's ICPConvergenceCriteria defaults: an iteration that changes the fitness and the inlier
#: rms by less than these ends the stage.
RELATIVE_FITNESS, RELATIVE_RMSE = 1e-6, 1e-6


@numba.njit(cache=True, nogil=True)
def _icp_kernel(p_source, target, n_target, distance_m, iterations):
    """(4, 4) the motion that point-to-plane ICP finds for the points p_source (S, 3) onto the
    target (`PointGrid.arrays()`, normals n_target in the same order), as Open3D's
    `registration_icp(source, target, distance_m, I, TransformationEstimationPointToPlane(
    TukeyLoss(k=distance_m)), ICPConvergenceCriteria(max_iteration=iterations))`: the closest
    target point within distance_m of each source point; the Gauss-Newton step of the Tukey-weighted
    residuals r = (s - t) . n_t with J = (s x n_t, n_t) (no step when det(J^T W J) < 1e-6, as
    Open3D's SolveLinearSystemPSD), the motion R_z R_y R_x and t of it; until the fitness and the
    inlier rms change by less than RELATIVE_FITNESS and RELATIVE_RMSE."""
    n_source = len(p_source)
    p = p_source.copy()
    X = np.eye(4)
    nearest = np.full(n_source, -1, np.int64)
    fitness, rmse = _correspond(p, target, distance_m, nearest)
    tp = target[0]
    for _ in range(iterations):
        A = np.zeros((6, 6))
        b = np.zeros(6)
        J = np.zeros(6)
        count = 0
        for i in range(n_source):
            j = nearest[i]
            if j < 0:
                continue
            count += 1
            nx, ny, nz = n_target[j, 0], n_target[j, 1], n_target[j, 2]
            sx, sy, sz = p[i, 0], p[i, 1], p[i, 2]
            r = (sx - tp[j, 0]) * nx + (sy - tp[j, 1]) * ny + (sz - tp[j, 2]) * nz
            e = abs(r)
            w = 0.0 if e > distance_m else (1.0 - (e / distance_m) ** 2) ** 2
            J[0], J[1], J[2] = sy * nz - sz * ny, sz * nx - sx * nz, sx * ny - sy * nx
            J[3], J[4], J[5] = nx, ny, nz
            for u in range(6):
                b[u] += J[u] * w * r
                for v in range(6):
                    A[u, v] += J[u] * w * J[v]
        update = np.eye(4)
        if count > 0:
            ok, x = _solve6(A, -b)
            if ok:
                update = _motion(x)
        X = update @ X
        for i in range(n_source):
            sx, sy, sz = p[i, 0], p[i, 1], p[i, 2]
            for a in range(3):
                p[i, a] = update[a, 0] * sx + update[a, 1] * sy + update[a, 2] * sz + update[a, 3]
        new_fitness, new_rmse = _correspond(p, target, distance_m, nearest)
        done = abs(fitness - new_fitness) < RELATIVE_FITNESS and abs(rmse - new_rmse) < RELATIVE_RMSE
        fitness, rmse = new_fitness, new_rmse
        if done:
            break
    return X


@numba.njit(cache=True, nogil=True)
def _correspond(p, target, distance_m, nearest):
    """The closest target point within distance_m of each point p (S, 3) into nearest (S,), -1
    when none; returns Open3D's fitness (the share with one) and inlier rms (0 when none)."""
    count, total = 0, 0.0
    for i in range(len(p)):
        j, gap = nearest_one(p[i, 0], p[i, 1], p[i, 2], distance_m, target)
        nearest[i] = j
        if j >= 0:
            count += 1
            total += gap
    if count == 0:
        return 0.0, 0.0
    return count / len(p), math.sqrt(total / count)


@numba.njit(cache=True, nogil=True)
def _solve6(A, b):
    """(ok, x): A x = b for a symmetric (6, 6) A (`geometry.small_solve`); ok false (x 0) when
    |det A| < 1e-6 or is not finite, as Open3D's SolveLinearSystemPSD."""
    M = A.copy()
    x = b.copy()
    det = solve_in_place(M, x)
    if not (abs(det) >= 1e-6 and math.isfinite(det)):
        return False, np.zeros(6)
    return True, x


@numba.njit(cache=True, nogil=True)
def _motion(x):
    """(4, 4) the motion of the step x = (alpha, beta, gamma, t): R_z(gamma) R_y(beta) R_x(alpha), t
    (Open3D's TransformVector6dToMatrix4d)."""
    ca, sa = math.cos(x[0]), math.sin(x[0])
    cb, sb = math.cos(x[1]), math.sin(x[1])
    cg, sg = math.cos(x[2]), math.sin(x[2])
    X = np.eye(4)
    X[0, 0], X[0, 1], X[0, 2] = cg * cb, cg * sb * sa - sg * ca, cg * sb * ca + sg * sa
    X[1, 0], X[1, 1], X[1, 2] = sg * cb, sg * sb * sa + cg * ca, sg * sb * ca - cg * sa
    X[2, 0], X[2, 1], X[2, 2] = -sb, cb * sa, cb * ca
    X[0, 3], X[1, 3], X[2, 3] = x[3], x[4], x[5]
    return X
