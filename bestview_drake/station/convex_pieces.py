"""Convex pieces of a mesh, for Drake's collision queries.

Drake treats a mesh collision geometry as its convex hull, so a non-convex mesh (a U-shaped bracket)
must be given as several convex pieces. `convex_pieces` reads and repairs the mesh
(`io.meshes.read_mesh`: duplicate vertices merged, degenerate faces dropped, inside-out bodies
turned back, huge meshes decimated), splits it into its bodies (faces joined across manifold
edges: bodies that touch along an edge or at a vertex stay apart, and no hole is filled), leaves
out the flat ones (no volume), keeps the bodies that are already convex, decomposes the others with
CoACD (Wei et al., "Approximate Convex Decomposition for 3D Meshes with Collision-Aware Concavity
and Tree Search", SIGGRAPH 2022; pip package ``coacd``; an open or non-manifold body is made
manifold by CoACD's own preprocessing), and caches the pieces as OBJ files, keyed by the file's
content and the settings: a mesh is decomposed once, whatever the number of stations built. Processes
that miss the same entry at once (a plan's worker processes on a cold cache) take turns on a lock
file: the first decomposes, the others wait and read its entry.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import logging
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import trimesh

from bestview_drake.errors import MeshError
from bestview_drake.io.meshes import decimate, describe_mesh_file, face_components, read_mesh

_log = logging.getLogger(__name__)

#: Bump when the algorithm or the file layout changes: old cache entries are then ignored.
_CACHE_VERSION = 2
_MANIFEST = "manifest.json"
#: A component is convex when its volume is within this fraction of its convex hull's volume.
CONVEX_VOLUME_RTOL = 0.01
#: For an open (not watertight) component: its vertices and face centroids must lie within this
#: fraction of the hull's diagonal from the hull's surface.
CONVEX_SURFACE_RTOL = 0.002
#: A body is flat when its hull's volume is at most this fraction of its diagonal cubed.
FLAT_RTOL = 1e-9
#: CoACD's random seed: the decomposition is the same every run.
COACD_SEED = 0
#: Points tested against the hull's planes at a time (bounds the memory of `is_convex`).
_CHUNK = 20000


@dataclass(frozen=True)
class CoacdSettings:
    """CoACD's settings besides the concavity threshold (the names of ``coacd.run_coacd``).

    Fields:
        preprocess_resolution: voxel resolution of the manifold preprocessing (open or
            non-manifold input).
        resolution: surface samples for the concavity.
        mcts_iterations, mcts_max_depth, mcts_nodes: the tree search of the cutting planes.
        max_faces: a body with more triangles is decimated to this many first. CoACD's time grows
            with the triangles, its pieces do not: on a torus, 20,000 triangles take 45 s, 5,000
            take 16 s, both give 12 pieces.
    """

    preprocess_resolution: int = 50
    resolution: int = 2000
    mcts_iterations: int = 150
    mcts_max_depth: int = 3
    mcts_nodes: int = 20
    max_faces: int = 5000


#: The settings `convex_pieces` uses when none are given (CoACD's own defaults).
DEFAULT_COACD = CoacdSettings()


def hull_volume(points: np.ndarray) -> float:
    """Volume (units cubed) of the convex hull of (N, 3) points; 0 when they are flat or too few."""
    try:
        return float(trimesh.convex.convex_hull(np.asarray(points, dtype=np.float64)).volume)
    except Exception:  # qhull fails on flat or degenerate input
        return 0.0


def is_flat(volume: float, diagonal: float) -> bool:
    """Whether a body whose hull has this volume and diagonal has no volume (`FLAT_RTOL`)."""
    return not volume > FLAT_RTOL * diagonal**3 or diagonal <= 0.0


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
    centroids lie on its hull's surface, within `CONVEX_SURFACE_RTOL` of the hull's diagonal
    (so an open box, or a box with a missing face, stands for its hull).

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
    tolerance = CONVEX_SURFACE_RTOL * float(np.linalg.norm(hull.extents))
    for points in (component.vertices, component.triangles_center):
        for start in range(0, len(points), _CHUNK):
            if np.any(_hull_surface_distance(hull, points[start:start + _CHUNK]) > tolerance):
                return False
    return True


def _coacd_pieces(component: trimesh.Trimesh, threshold: float, settings: CoacdSettings) -> list[trimesh.Trimesh]:
    import coacd  # optional heavy backend, needed only for non-convex input

    if len(component.faces) > settings.max_faces:
        component = decimate(component, settings.max_faces)
    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(
            np.asarray(component.vertices, dtype=np.float64), np.asarray(component.faces, dtype=np.int32)
        ),
        threshold=threshold,
        preprocess_resolution=settings.preprocess_resolution,
        resolution=settings.resolution,
        mcts_iterations=settings.mcts_iterations,
        mcts_max_depth=settings.mcts_max_depth,
        mcts_nodes=settings.mcts_nodes,
        seed=COACD_SEED,
    )
    return [trimesh.convex.convex_hull(np.asarray(vertices)) for vertices, _ in result]


def _cache_key(
    content: bytes, suffix: str, scale: float, decompose: bool, threshold: float, settings: CoacdSettings
) -> str:
    digest = hashlib.sha256(content)
    params = {
        "v": _CACHE_VERSION, "suffix": suffix, "scale": scale, "decompose": decompose, "threshold": threshold,
        "coacd": dataclasses.asdict(settings),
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


def _components(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """The bodies of a mesh (`io.meshes.face_components`), largest first, each with its own vertices."""
    labels = face_components(mesh)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)
    groups.sort(key=len, reverse=True)
    bodies = []
    for faces in groups:
        body = trimesh.Trimesh(mesh.vertices, mesh.faces[faces], process=False, validate=False)
        body.remove_unreferenced_vertices()
        bodies.append(body)
    return bodies


def _compute_pieces(
    mesh: trimesh.Trimesh, *, decompose: bool, threshold: float, settings: CoacdSettings, name: str
) -> tuple[list[trimesh.Trimesh], int]:
    """(the convex pieces, the number of flat bodies left out)."""
    components = _components(mesh)
    pieces: list[trimesh.Trimesh] = []
    flat = 0
    for index, component in enumerate(components):
        try:
            volume = component.convex_hull.volume  # cached: is_convex and the piece reuse it
        except Exception:  # qhull fails on flat or degenerate input
            volume = 0.0
        if len(component.faces) < 4 or is_flat(volume, float(np.linalg.norm(component.extents))):
            flat += 1
            continue
        if is_convex(component):
            pieces.append(component.convex_hull)
            continue
        if not decompose:
            _log.warning("%s: body %d is not convex; using its hull (decompose=False)", name, index + 1)
            pieces.append(component.convex_hull)
            continue
        start = time.perf_counter()
        try:
            parts = _coacd_pieces(component, threshold, settings)
        except Exception as exc:  # whatever CoACD cannot handle: the hull is the conservative answer
            _log.warning("%s: CoACD failed on body %d (%s); using its convex hull", name, index + 1, exc)
            parts = []
        parts = parts or [component.convex_hull]
        _log.info(
            "%s: body %d of %d (%d triangles%s) is not convex; CoACD (threshold %.3f) gave %d pieces in %.1f s",
            name, index + 1, len(components), len(component.faces), ", open" if not component.is_watertight else "",
            threshold, len(parts), time.perf_counter() - start,
        )
        pieces.extend(parts)
    if flat:
        _log.warning("%s: %d of %d bodies are flat (no volume); they are left out of collision", name, flat,
                     len(components))
    return pieces, flat


def convex_pieces(
    mesh_file: Path,
    cache_dir: Path,
    *,
    scale: float = 1.0,
    decompose: bool = True,
    threshold: float = 0.05,
    settings: CoacdSettings | None = None,
    name: str | None = None,
) -> list[Path]:
    """Convex pieces of a mesh, one OBJ file per piece, cached.

    The mesh is read and repaired, then split into bodies. A flat body is left out; a body that is
    already convex (see `is_convex`) becomes one piece (its convex hull); a non-convex one is
    decomposed by CoACD (seeded: the same pieces every run), or replaced by its convex hull when
    ``decompose`` is False or CoACD fails on it.

    The files are cached in ``cache_dir / <key>/``, where the key is the SHA-256 of the file's content
    and of the parameters. A cache entry is written into a temporary folder and renamed into place,
    so an interrupted run never leaves a partial entry. A cache hit reads only the file's bytes.

    Args:
        mesh_file: an OBJ, STL, PLY, glTF or GLB file.
        cache_dir: folder of the cache, created if missing.
        scale: factor applied to the file's coordinates, e.g. 0.001 for millimetres; the pieces are
            written in the scaled units (metres).
        decompose: whether to run CoACD on the non-convex components.
        threshold: CoACD's concavity threshold (0.01 .. 1; smaller gives more, finer pieces).
        settings: CoACD's other settings (None: `DEFAULT_COACD`).
        name: how messages name the mesh (e.g. ``"scenes/x.yaml: scene.file 'tote.obj'"``);
            default ``"mesh '<mesh_file>'"``.

    Returns:
        The OBJ files of the pieces, in a stable order.

    Raises:
        MeshError: the file is missing, is not a mesh, is refused by `read_mesh`, or has no body
            with a volume.
        ValueError: ``scale`` is not positive or ``threshold`` is outside (0, 1].
    """
    mesh_file, cache_dir = Path(mesh_file), Path(cache_dir)
    settings = DEFAULT_COACD if settings is None else settings
    name = name or describe_mesh_file(mesh_file)
    if not scale > 0.0:
        raise ValueError(f"scale must be positive, got {scale}")
    if not 0.0 < threshold <= 1.0:
        raise ValueError(f"threshold must be in (0, 1], got {threshold}")
    if not mesh_file.is_file():
        read_mesh(mesh_file)  # raises the MeshError that names the file
    content = mesh_file.read_bytes()
    key = _cache_key(content, mesh_file.suffix.lower(), float(scale), bool(decompose), float(threshold), settings)
    del content
    entry = cache_dir / key
    cached = _read_cache(entry)
    if cached is not None:
        _log.debug("%s: %d convex pieces from the cache %s", name, len(cached), entry)
        return cached
    with _entry_lock(cache_dir, key):
        cached = _read_cache(entry)  # written by another process while this one waited
        if cached is not None:
            _log.debug("%s: %d convex pieces from the cache %s (written meanwhile)", name, len(cached), entry)
            return cached
        return _decompose_into(entry, mesh_file, scale=scale, decompose=decompose, threshold=threshold,
                               settings=settings, name=name)


@contextlib.contextmanager
def _entry_lock(cache_dir: Path, key: str) -> Iterator[None]:
    """Holds the cache entry's lock (an exclusive flock on ``cache_dir/<key>.lock``) for the block.

    The holder removes the lock file before it lets go: the processes waiting on it then find the
    entry written, and none is left in the cache folder.
    """
    cache_dir.mkdir(parents=True, exist_ok=True)
    path = cache_dir / f"{key}.lock"
    with open(path, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                path.unlink()
            fcntl.flock(lock, fcntl.LOCK_UN)


def _decompose_into(entry: Path, mesh_file: Path, *, scale: float, decompose: bool, threshold: float,
                    settings: CoacdSettings, name: str) -> list[Path]:
    """Reads and decomposes the mesh, writes the cache entry; returns its pieces' files."""
    cache_dir, key = entry.parent, entry.name
    try:
        mesh = read_mesh(mesh_file)
    except MeshError as exc:  # name the user's file, not a converted copy
        raise MeshError(str(exc).replace(describe_mesh_file(mesh_file), name, 1)) from None
    if scale != 1.0:
        mesh.apply_scale(scale)
    pieces, flat = _compute_pieces(mesh, decompose=decompose, threshold=threshold, settings=settings, name=name)
    if not pieces:
        raise MeshError(
            f"{name} has no component with a volume ({flat} flat): expected a solid mesh for collision queries"
        )

    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key[:12]}-", dir=cache_dir))
    try:
        names = [f"piece_{i:03d}.obj" for i in range(len(pieces))]
        for piece_name, piece in zip(names, pieces):
            text = piece.export(
                file_type="obj", include_normals=False, include_color=False, include_texture=False
            )
            (tmp / piece_name).write_text(text)
        manifest = {
            "source": str(mesh_file), "scale": scale, "decompose": decompose, "threshold": threshold,
            "coacd": dataclasses.asdict(settings), "pieces": names,
        }
        (tmp / _MANIFEST).write_text(json.dumps(manifest, indent=1))
        written = _read_cache(entry)
        if written is not None:  # another process (a planner worker) wrote it meanwhile: use that one,
            shutil.rmtree(tmp, ignore_errors=True)  # never delete an entry another process reads
            return written
        if entry.exists():  # a broken entry: replace it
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
    _log.info("%s: %d convex pieces written to %s", name, len(pieces), entry)
    return [entry / piece_name for piece_name in names]
