"""Convex pieces of a mesh, for Drake's collision queries.

Drake treats a mesh collision geometry as its convex hull, so a non-convex mesh (a U-shaped bracket)
must be given as several convex pieces. `convex_pieces` splits the mesh into its connected
components, keeps the components that are already convex, decomposes the others with CoACD
(Wei et al., "Approximate Convex Decomposition for 3D Meshes with Collision-Aware Concavity and Tree
Search", SIGGRAPH 2022; pip package ``coacd``), and caches the pieces as OBJ files.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.errors import MeshError
from bestview_drake.io.meshes import read_mesh

_log = logging.getLogger(__name__)

#: Bump when the algorithm or the file layout changes: old cache entries are then ignored.
_CACHE_VERSION = 1
_MANIFEST = "manifest.json"
#: A component is convex when its volume is within this fraction of its convex hull's volume.
CONVEX_VOLUME_RTOL = 0.01
#: For an open (not watertight) component: its vertices and face centroids must lie within this
#: fraction of the hull's diagonal from the hull's surface.
CONVEX_SURFACE_RTOL = 0.002
#: CoACD's random seed: the decomposition is the same every run.
COACD_SEED = 0


def _hull_surface_distance(hull: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Distance (m) from points inside a convex hull to its surface; (N, 3) -> (N,)."""
    normals = hull.face_normals  # (F, 3), outward
    offsets = np.einsum("ij,ij->i", normals, hull.triangles[:, 0, :])  # (F,)
    depth = offsets[None, :] - points @ normals.T  # (N, F), >= 0 inside
    return np.clip(depth.min(axis=1), 0.0, None)


def is_convex(component: trimesh.Trimesh) -> bool:
    """Whether one connected component is convex, to the tolerances of this module.

    A watertight component is convex when its volume is within `CONVEX_VOLUME_RTOL` of its hull's.
    An open one (its volume is undefined) is taken as convex when all its vertices and face
    centroids lie on its hull's surface, within `CONVEX_SURFACE_RTOL` of the hull's diagonal.

    Args:
        component: one connected component.

    Returns:
        True when the component may stand for its convex hull.
    """
    try:
        hull = component.convex_hull
    except Exception:  # qhull fails on flat or degenerate input
        return False
    if hull.volume <= 0.0:
        return False
    if component.is_watertight and component.is_winding_consistent:
        return abs(hull.volume - abs(component.volume)) <= CONVEX_VOLUME_RTOL * hull.volume
    points = np.vstack([component.vertices, component.triangles_center])
    tolerance = CONVEX_SURFACE_RTOL * float(np.linalg.norm(hull.extents))
    return bool(np.all(_hull_surface_distance(hull, points) <= tolerance))


def _coacd_pieces(component: trimesh.Trimesh, threshold: float) -> list[trimesh.Trimesh]:
    import coacd  # optional heavy backend, needed only for non-convex input

    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(
            np.asarray(component.vertices, dtype=np.float64), np.asarray(component.faces, dtype=np.int32)
        ),
        threshold=threshold,
        seed=COACD_SEED,
    )
    return [trimesh.convex.convex_hull(np.asarray(vertices)) for vertices, _ in result]


def _cache_key(content: bytes, suffix: str, scale: float, decompose: bool, threshold: float) -> str:
    digest = hashlib.sha256(content)
    params = {
        "v": _CACHE_VERSION, "suffix": suffix, "scale": scale, "decompose": decompose, "threshold": threshold
    }
    digest.update(json.dumps(params, sort_keys=True).encode())
    return digest.hexdigest()


def _read_cache(entry: Path) -> list[Path] | None:
    try:
        manifest = json.loads((entry / _MANIFEST).read_text())
        paths = [entry / name for name in manifest["pieces"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return paths if paths and all(p.is_file() for p in paths) else None


def _compute_pieces(
    mesh: trimesh.Trimesh, *, decompose: bool, threshold: float, name: str
) -> list[trimesh.Trimesh]:
    components = mesh.split(only_watertight=False)
    pieces: list[trimesh.Trimesh] = []
    for index, component in enumerate(components):
        try:
            flat = component.convex_hull.volume <= 0.0
        except Exception:  # qhull fails on flat or degenerate input
            flat = True
        if flat:
            _log.warning("%s: component %d of %d is flat; it is left out", name, index + 1, len(components))
            continue
        if is_convex(component):
            pieces.append(component.convex_hull)
            continue
        if not decompose:
            _log.warning("%s: component %d is not convex; using its hull (decompose=False)", name, index + 1)
            pieces.append(component.convex_hull)
            continue
        start = time.perf_counter()
        parts = _coacd_pieces(component, threshold)
        _log.info(
            "%s: component %d of %d is not convex; CoACD (threshold %.3f) gave %d pieces in %.1f s",
            name, index + 1, len(components), threshold, len(parts), time.perf_counter() - start,
        )
        pieces.extend(parts)
    return pieces


def convex_pieces(
    mesh_file: Path, cache_dir: Path, *, scale: float = 1.0, decompose: bool = True, threshold: float = 0.05
) -> list[Path]:
    """Convex pieces of a mesh, one OBJ file per piece, cached.

    The mesh is split into connected components. A component that is already convex (see
    `is_convex`) becomes one piece (its convex hull); a non-convex one is decomposed by CoACD (seeded:
    the same pieces every run), or replaced by its convex hull when ``decompose`` is False.

    The files are cached in ``cache_dir / <key>/``, where the key is the SHA-256 of the file's content
    and of the parameters. A cache entry is written into a temporary folder and renamed into place,
    so an interrupted run never leaves a partial entry.

    Args:
        mesh_file: an OBJ, STL, PLY, glTF or GLB file.
        cache_dir: folder of the cache, created if missing.
        scale: factor applied to the file's coordinates, e.g. 0.001 for millimetres; the pieces are
            written in the scaled units (metres).
        decompose: whether to run CoACD on the non-convex components.
        threshold: CoACD's concavity threshold (0.01 .. 1; smaller gives more, finer pieces).

    Returns:
        The OBJ files of the pieces, in a stable order.

    Raises:
        MeshError: the file is missing, is not a mesh, or is empty.
        ValueError: ``scale`` is not positive or ``threshold`` is outside (0, 1].
    """
    mesh_file, cache_dir = Path(mesh_file), Path(cache_dir)
    if not scale > 0.0:
        raise ValueError(f"scale must be positive, got {scale}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    if not mesh_file.is_file():
        read_mesh(mesh_file)  # raises the MeshError that names the file
    content = mesh_file.read_bytes()
    key = _cache_key(content, mesh_file.suffix.lower(), float(scale), bool(decompose), float(threshold))
    entry = cache_dir / key
    cached = _read_cache(entry)
    if cached is not None:
        _log.debug("%s: %d convex pieces from the cache %s", mesh_file, len(cached), entry)
        return cached

    mesh = read_mesh(mesh_file)  # raises MeshError naming the file
    if scale != 1.0:
        mesh.apply_scale(scale)
    pieces = _compute_pieces(mesh, decompose=decompose, threshold=threshold, name=str(mesh_file))
    if not pieces:
        raise MeshError(f"mesh '{mesh_file}' has no component with a volume: expected a solid mesh")

    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key[:12]}-", dir=cache_dir))
    try:
        names = [f"piece_{i:03d}.obj" for i in range(len(pieces))]
        for name, piece in zip(names, pieces):
            text = piece.export(
                file_type="obj", include_normals=False, include_color=False, include_texture=False
            )
            (tmp / name).write_text(text)
        manifest = {
            "source": str(mesh_file), "scale": scale, "decompose": decompose, "threshold": threshold,
            "pieces": names,
        }
        (tmp / _MANIFEST).write_text(json.dumps(manifest, indent=1))
        if entry.exists():  # a stale or broken entry: replace it
            shutil.rmtree(entry, ignore_errors=True)
        try:
            os.rename(tmp, entry)
        except OSError:
            if _read_cache(entry) is None:  # nobody else wrote a good entry meanwhile
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _log.info("%s: %d convex pieces written to %s", mesh_file, len(pieces), entry)
    return [entry / name for name in names]
