"""The surface model of a part given as a point cloud (a scanned part without a mesh).

A cloud is turned into the same `SurfaceModel` a mesh gives (`perception.model`): its points and
normals thinned by normals (`sampling.thin_by_normals`) at `sampling_rel` x d for the pairs and at
`dense_sampling_rel` x d for ICP and the score, d the largest distance between two points. A
cloud sparser than a spacing is kept as it is at that spacing.

Normals. The PLY's normals are used when it has them (they must face out of the part). Otherwise
they are estimated by PCA of the neighbours within `normal_radius_rel` x d (`scene.estimate_normals`)
and oriented outward by Hoppe et al.'s propagation ("Surface reconstruction from unorganized points",
SIGGRAPH 1992, section 3.3): over the minimum spanning tree of the k-nearest-neighbour graph
weighted by 1 - |n_i . n_j|, each normal takes the side of its parent's. The sign of each connected
piece is fixed at its point farthest from the piece's centroid, where the outward direction is
known: the sphere about the centroid through that point holds the whole piece, so its surface
normal there points away from the centroid. Unlike "away from the centroid" for every point, this
orients concave parts (a bracket's inner faces, a bore) right.

Limits: a wall thinner than the neighbourhood (the k nearest points reach the other side) can take
its two sides' normals the same way; a single-view scan of a part (one side, open) is oriented
away from its own centroid, not towards the sensor that took it: store the scan's normals in the
PLY (facing the sensor, as the matcher's scene normals do) for such a model.
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

from bestview_drake.errors import PointCloudError
from bestview_drake.perception.model import SurfaceModel, cached_model, load_model, points_diameter, settings_key
from bestview_drake.perception.ppf import train_ppf
from bestview_drake.perception.sampling import thin_by_normals
from bestview_drake.scenario.matching import MatcherConfig

_log = logging.getLogger(__name__)

#: Neighbours of each point in the graph of Hoppe's propagation.
ORIENT_NEIGHBOURS = 10


def orient_outward(p: np.ndarray, n: np.ndarray, neighbours: int = ORIENT_NEIGHBOURS) -> np.ndarray:
    """Normals n (N, 3) of a closed-ish cloud p (N, 3) flipped to face outward (module docstring).

    Args:
        p: (N, 3) points, metres.
        n: (N, 3) unit normals, either sign.
        neighbours: k of the k-nearest-neighbour graph.

    Returns:
        (N, 3) the normals, each n or -n.
    """
    p, n = np.asarray(p, dtype=float), np.asarray(n, dtype=float)
    count = len(p)
    if count < 2:
        return n.copy()
    k = min(neighbours, count - 1)
    _, index = cKDTree(p).query(p, k=k + 1)
    rows, cols = np.repeat(np.arange(count), k), index[:, 1:].reshape(-1)
    weight = 1.0 - np.abs(np.einsum("ij,ij->i", n[rows], n[cols])) + 1e-9  # > 0: an edge stays an edge.
    graph = coo_matrix((weight, (rows, cols)), shape=(count, count)).tocsr()
    tree = minimum_spanning_tree(graph.maximum(graph.T))
    pieces, label = connected_components(tree, directed=False)
    sign = np.zeros(count)
    for piece in range(pieces):
        members = np.flatnonzero(label == piece)
        centre = p[members].mean(axis=0)
        seed = members[np.argmax(np.linalg.norm(p[members] - centre, axis=1))]
        sign[seed] = 1.0 if n[seed] @ (p[seed] - centre) >= 0 else -1.0
        order, parent = breadth_first_order(tree, seed, directed=False, return_predecessors=True)
        for i in order[1:]:  # parents come first in breadth-first order
            j = parent[i]
            sign[i] = sign[j] if n[i] @ n[j] >= 0 else -sign[j]
    return n * sign[:, None]


def cloud_normals(p_PQ: np.ndarray, config: MatcherConfig) -> tuple[np.ndarray, np.ndarray]:
    """PCA normals of a model cloud oriented outward: (points kept (M, 3), normals (M, 3)).

    Points with fewer than 3 neighbours within the radius max(normal_radius_rel x d, 3 x the median
    point spacing) get no normal and are dropped.
    """
    from bestview_drake.perception.scene import estimate_normals

    p_PQ = np.asarray(p_PQ, dtype=float)
    spacing = float(np.median(cKDTree(p_PQ).query(p_PQ, k=2)[0][:, 1]))
    radius = max(config.normal_radius_rel * points_diameter(p_PQ), 3.0 * spacing)
    n = -estimate_normals(p_PQ, radius, p_PQ.mean(axis=0))  # away from the centroid: a first guess
    keep = np.linalg.norm(n, axis=1) > 0.5
    return p_PQ[keep], orient_outward(p_PQ[keep], n[keep])


def cloud_key(p_PQ: np.ndarray, n_PQ: np.ndarray | None, config: MatcherConfig) -> str:
    """The cache key of a cloud model: its points and normals (metres) and the settings."""
    digest = hashlib.sha256(b"cloud")
    digest.update(np.ascontiguousarray(p_PQ, dtype=np.float64).tobytes())
    if n_PQ is not None:
        digest.update(np.ascontiguousarray(n_PQ, dtype=np.float64).tobytes())
    digest.update(f"{config.normal_radius_rel}|{ORIENT_NEIGHBOURS}".encode())
    return settings_key(digest, config)


def build_cloud_model(p_PQ: np.ndarray, n_PQ: np.ndarray | None, config: MatcherConfig) -> SurfaceModel:
    """Thins the cloud (normals estimated when None) and trains the PPF table (no cache).

    Args:
        p_PQ: (N, 3) the part's points in its frame P, metres.
        n_PQ: (N, 3) their outward normals, or None.
        config: the matcher settings.

    Raises:
        PointCloudError: fewer than 10 points with a normal, or all points coincide.
    """
    start = time.perf_counter()
    p_PQ = np.asarray(p_PQ, dtype=float)
    finite = np.all(np.isfinite(p_PQ), axis=1)
    if finite.sum() < 10:
        raise PointCloudError(f"part cloud: {finite.sum()} points with a normal; expected a scanned part (10 or more)")
    if not points_diameter(p_PQ[finite]) > 0:  # before the normals' radius, which would be 0
        raise PointCloudError("part cloud: all points coincide; expected a part with a size")
    if n_PQ is None:
        p, n = cloud_normals(p_PQ[finite], config)
    else:
        n_PQ = np.asarray(n_PQ, dtype=float)
        length = np.linalg.norm(n_PQ, axis=1)
        ok = finite & np.isfinite(length) & (length > 1e-9)
        p, n = p_PQ[ok], n_PQ[ok] / length[ok, None]
    if len(p) < 10:
        raise PointCloudError(f"part cloud: {len(p)} points with a normal; expected a scanned part (10 or more)")
    d = points_diameter(p)
    if not d > 0:
        raise PointCloudError("part cloud: all points coincide; expected a part with a size")
    p_PM, n_PM = thin_by_normals(p, n, config.sampling_rel * d)
    p_PD, n_PD = thin_by_normals(p, n, config.dense_sampling_rel * d)
    table = train_ppf(p_PM, n_PM, config.sampling_rel * d, math.radians(config.angle_step_deg), d)
    elapsed = time.perf_counter() - start
    _log.info("trained the surface model of a %d-point cloud (normals %s): %d pair points, %d dense points, %.2f s",
              len(p_PQ), "given" if n_PQ is not None else "estimated", len(p_PM), len(p_PD), elapsed)
    return SurfaceModel(d, (p.min(axis=0) + p.max(axis=0)) / 2, p_PM, n_PM, p_PD, n_PD, table,
                        cloud_key(p_PQ, n_PQ, config), elapsed, cKDTree(p_PD))


def load_cloud_model(p_PQ: np.ndarray, n_PQ: np.ndarray | None, config: MatcherConfig,
                     cache_dir: Path | None = None) -> SurfaceModel:
    """The model of a part cloud from the cache, or built (`build_cloud_model`) and written to it."""
    return cached_model(cloud_key(p_PQ, n_PQ, config), lambda: build_cloud_model(p_PQ, n_PQ, config), config,
                        cache_dir)


def load_part_model(path: Path, *, units: str, field: str, source: Path | None, config: MatcherConfig,
                    cache_dir: Path | None = None) -> SurfaceModel:
    """The model of a part file: a mesh (OBJ, STL, PLY with faces, glTF) or a PLY point cloud.

    Args:
        path: the file; a PLY without faces is a cloud (`io.pointclouds.is_point_cloud_file`).
        units: "m" or "mm"; field, source: what named the file, for messages.
        config: the matcher settings; cache_dir: see `perception.model.load_model`.

    Raises:
        MeshError: an unreadable file or implausible units (see `io.meshes.load_mesh`, `io.pointclouds.load_cloud`).
    """
    from bestview_drake.io.meshes import load_mesh
    from bestview_drake.io.pointclouds import is_point_cloud_file, load_cloud

    if is_point_cloud_file(path):
        p_PQ, n_PQ = load_cloud(Path(path), units=units, field=field, source=source)
        return load_cloud_model(p_PQ, n_PQ, config, cache_dir)
    return load_model(load_mesh(Path(path), units=units, field=field, source=source), config, cache_dir)
