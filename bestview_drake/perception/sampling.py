"""Normal-aware subsampling of oriented point clouds (Vidal et al. 2018).

A plain voxel grid averages the points of a voxel into one, which blurs the two sides of an edge
into a point with a meaningless normal. Vidal, Lin and Martí ("6D pose estimation using an improved
method based on point pair features", ICCAR 2018) keep several points in a voxel when their normals
differ by more than a threshold. `thin_by_normals` does that in rounds, vectorized over the voxels:
in each round the first point left in every voxel is a seed, and the points left in its voxel whose
normal is within `max_angle_deg` of the seed's join it. Each group becomes one point with the mean
position and the mean normal.
"""

from __future__ import annotations

import hashlib
import math
import zipfile
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.io.atomic import atomic_path
from bestview_drake.paths import cache_dir as cache_root
from bestview_drake.sensing.hpr import sample_surface_uniform

#: Vidal et al.'s normal threshold for keeping two points of one voxel.
NORMAL_ANGLE_DEG = 30.0


def thin_by_normals(p: np.ndarray, n: np.ndarray, spacing_m: float,
                    max_angle_deg: float = NORMAL_ANGLE_DEG) -> tuple[np.ndarray, np.ndarray]:
    """Subsamples an oriented cloud to about one point per voxel and normal direction.

    Args:
        p: (N, 3) points, metres.
        n: (N, 3) unit normals.
        spacing_m: voxel edge, metres.
        max_angle_deg: points of a voxel whose normals differ by more than this stay apart.

    Returns:
        (M, 3) points (mean of each group) and (M, 3) unit normals (normalized mean), ordered by
        voxel, deterministic for a given input.
    """
    p = np.asarray(p, dtype=float)
    n = np.asarray(n, dtype=float)
    if len(p) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    cell = np.floor(p / spacing_m).astype(np.int64)
    cell -= cell.min(axis=0)
    extent = cell.max(axis=0) + 1
    _, voxel = np.unique((cell[:, 0] * extent[1] + cell[:, 1]) * extent[2] + cell[:, 2], return_inverse=True)
    order = np.argsort(voxel, kind="stable")
    p, n, voxel = p[order], n[order], voxel[order]
    group = np.full(len(p), -1, dtype=np.int64)
    left = np.arange(len(p))
    cos_max = math.cos(math.radians(max_angle_deg))
    groups = 0
    while len(left):
        voxels, first = np.unique(voxel[left], return_index=True)
        seed_of_voxel = np.empty(voxel[-1] + 1, dtype=np.int64)
        seed_of_voxel[voxels] = left[first]
        seed = seed_of_voxel[voxel[left]]
        joins = np.einsum("ij,ij->i", n[left], n[seed]) >= cos_max
        joins[first] = True
        rank = np.searchsorted(voxels, voxel[left[joins]])
        group[left[joins]] = groups + rank
        groups += len(voxels)
        left = left[~joins]
    count = np.bincount(group)
    mean_p = np.stack([np.bincount(group, p[:, i]) for i in range(3)], axis=1) / count[:, None]
    sum_n = np.stack([np.bincount(group, n[:, i]) for i in range(3)], axis=1)
    length = np.linalg.norm(sum_n, axis=1)
    keep = length > 1e-9 * count
    return mean_p[keep], sum_n[keep] / length[keep, None]


def sample_oriented(mesh: trimesh.Trimesh, spacing_m: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Samples a mesh's surface uniformly, then thins it by normals to about `spacing_m`.

    The surface is first sampled at a quarter of the spacing (uniform by area,
    `sample_surface_uniform`), so the voxel means are close to the surface and every voxel the
    surface crosses gets a point.

    Args:
        mesh: the part, metres, outward face normals.
        spacing_m: sampling distance, metres.
        seed: seed of the uniform sampling.

    Returns:
        (M, 3) points and (M, 3) unit normals from the mesh faces, in the mesh frame.
    """
    p, n = sample_surface_uniform(mesh, spacing_m / 4.0, seed)
    return thin_by_normals(p, n, spacing_m)


#: Bump when sample_oriented's output changes for the same inputs (the cache keys carry it).
SAMPLES_VERSION = 1


def cached_samples(mesh_file: Path, units: str, load, spacing_m: float, seed: int,
                   cache_dir: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """`sample_oriented(load(), spacing_m, seed)`, kept on disk by the file's bytes, the spacing and the
    seed: a scene's CAD is sampled once, not in every plan, worker and inspection (3 s for a
    0.5 m^2 cell at 1 mm).

    Args:
        mesh_file, units: the mesh file and its units (its bytes and the units are the key; `load`
            reads it as the caller needs).
        load: () -> trimesh.Trimesh, called on a miss only.
        spacing_m, seed: see `sample_oriented`.
        cache_dir: default $BESTVIEW_CACHE/samples (or ~/.cache/bestview_drake/samples).
    """
    folder = Path(cache_dir or cache_root() / "samples")
    digest = hashlib.sha256(Path(mesh_file).read_bytes())
    digest.update(f"v{SAMPLES_VERSION} {units} {spacing_m!r} {seed}".encode())
    path = folder / f"samples_{digest.hexdigest()[:24]}.npz"
    try:
        with np.load(path) as stored:
            return stored["p"], stored["n"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        pass
    p, n = sample_oriented(load(), spacing_m, seed)
    with atomic_path(path) as tmp:  # a reader sees the whole file or none
        np.savez(tmp, p=p, n=n)
    return p, n
