"""How good a reconstruction is, where the true surface is known (simulation, or a CAD to compare with).

- accuracy: the distance from each reconstructed point to the true surface (median, 90th
  percentile, mean), millimetres;
- completeness: the fraction of uniformly spaced samples of a reference surface (the scene as
  designed) that have a reconstructed point within `coverage_distance_m`. Surfaces no scan can see
  (the underside of the base plate) keep it below 1: compare it between reconstructions.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from bestview_drake.io.meshes import load_mesh
from bestview_drake.scenario import Scenario, pose


@dataclass(frozen=True)
class SurfaceError:
    """Accuracy (mm) and completeness (fraction) of a reconstructed cloud."""

    points: int
    median_mm: float
    p90_mm: float
    mean_mm: float
    coverage: float
    coverage_distance_mm: float

    def as_dict(self) -> dict:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def surface_distances(p_Q: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Unsigned distance (N,) in metres from points p_Q (N, 3) to a triangle mesh, same frame (Open3D's exact query)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    distances = scene.compute_distance(o3d.core.Tensor(np.asarray(p_Q, dtype=np.float32)))
    return distances.numpy().astype(float)


def surface_error(p_Q: np.ndarray, true_surface: trimesh.Trimesh, reference_samples: np.ndarray,
                  coverage_distance_m: float = 0.003) -> SurfaceError:
    """Accuracy against true_surface and completeness of reference_samples (M, 3), all in one frame."""
    d = surface_distances(p_Q, true_surface)
    nearest, _ = cKDTree(p_Q).query(reference_samples, k=1, distance_upper_bound=coverage_distance_m)
    return SurfaceError(
        points=int(len(p_Q)),
        median_mm=float(1000 * np.median(d)),
        p90_mm=float(1000 * np.percentile(d, 90)),
        mean_mm=float(1000 * d.mean()),
        coverage=float(np.isfinite(nearest).mean()),
        coverage_distance_mm=1000 * coverage_distance_m,
    )


def scene_mesh_in_world(scenario: Scenario) -> trimesh.Trimesh:
    """The scenario's scene mesh (without the part) at X_WA, metres."""
    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.scene.file), units=scenario.scene.units, field="scene.file", source=source)
    return mesh.apply_transform(pose(scenario.scene.X_WA).GetAsMatrix4())


def true_scene_mesh(scenario: Scenario, truth=None) -> trimesh.Trimesh:
    """The real cell without the part, in the world: the scene, the scenario's mesh extra models and
    the truth's obstacles (boxes and meshes). SDFormat/URDF extra models are left out."""
    source = Path(scenario.source) if scenario.source else None
    meshes = [scene_mesh_in_world(scenario)]
    for index, extra in enumerate(scenario.extra_models):
        if Path(extra.file).suffix.lower() in (".sdf", ".urdf", ".xml"):
            continue
        mesh = load_mesh(Path(extra.file), units=extra.units, field=f"extra_models[{index}].file", source=source)
        meshes.append(mesh.apply_transform(pose(extra.X_WM).GetAsMatrix4()))
    for index, obstacle in enumerate(truth.obstacles if truth is not None else []):
        X_WO = obstacle.X_WO.GetDeterministicValue().GetAsMatrix4()
        if obstacle.box:
            mesh = trimesh.creation.box(extents=obstacle.box)
        else:
            mesh = load_mesh(Path(obstacle.file), units=obstacle.units, field=f"obstacles[{index}].file",
                             source=Path(truth.source) if truth.source else None)
        meshes.append(mesh.apply_transform(X_WO))
    return trimesh.util.concatenate(meshes)
