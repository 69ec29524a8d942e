"""Parts that overlap in the CAD: two parts of an assembly whose solids share volume (issue 27's
bad input: a part placed inside another is a mistake in the scenario, not a mounting to judge).

Two parts overlap when surface points of one lie inside the other's solid deeper than `depth_m`
(parts that touch, a bolt on its plate, do not). Each part is sampled (`samples` points of its
surface, seeded), only the pairs whose bounding boxes meet are tested, and "inside" is trimesh's
ray test (a watertight mesh; the suite's and the assemblies' parts are), "deeper" the distance to
the other's surface.

    overlapping_parts(meshes_W [trimesh.Trimesh in W], names) -> [(name_a, name_b, depth_m)]
"""

from __future__ import annotations

import numpy as np
import trimesh

#: Points of one part deeper than this inside another make the pair overlap, metres.
DEPTH_M = 0.0005


def overlapping_parts(meshes_W: list[trimesh.Trimesh], names: list[str], depth_m: float = DEPTH_M,
                      samples: int = 2000, seed: int = 0) -> list[tuple[str, str, float]]:
    """The pairs of parts that share volume, each with the deepest point found, metres.

    Args:
        meshes_W: each part's mesh in the world frame (posed at its X_WP).
        names: the parts' names, in the same order.
        depth_m: points shallower than this count as touching.
        samples: surface points per part.
    """
    if len(meshes_W) != len(names):
        raise ValueError(f"expected one name per mesh, got {len(names)} names for {len(meshes_W)} meshes")
    rng = np.random.default_rng(seed)
    points = [trimesh.sample.sample_surface(mesh, samples, seed=int(rng.integers(2**31)))[0] for mesh in meshes_W]
    bounds = [mesh.bounds for mesh in meshes_W]
    found = []
    for a in range(len(meshes_W)):
        for b in range(a + 1, len(meshes_W)):
            if np.any(bounds[a][0] > bounds[b][1] + depth_m) or np.any(bounds[b][0] > bounds[a][1] + depth_m):
                continue
            deepest = max(_depth_inside(points[a], meshes_W[b]), _depth_inside(points[b], meshes_W[a]))
            if deepest > depth_m:
                found.append((names[a], names[b], deepest))
    return found


def _depth_inside(points: np.ndarray, mesh: trimesh.Trimesh) -> float:
    """The deepest of `points` (K, 3) inside the solid `mesh`, metres (0 when none is inside)."""
    lo, hi = mesh.bounds
    near = points[np.all((points >= lo) & (points <= hi), axis=1)]
    if len(near) == 0:
        return 0.0
    inside = near[mesh.contains(near)]
    if len(inside) == 0:
        return 0.0
    _, distance, _ = trimesh.proximity.closest_point(mesh, inside)
    return float(np.max(distance))
