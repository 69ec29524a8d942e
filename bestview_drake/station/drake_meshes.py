"""Scene and part meshes as files Drake can read, checked, repaired and cached.

Drake reads OBJ (and glTF, VTK) but not STL or PLY, and its renderer needs OBJ normals. `drake_obj`
reads a user mesh with `load_mesh` (existence, faces, repairs, decimation, plausible units, naming
the scenario field on failure) and returns an OBJ file in metres: the file itself when it already
is one (in metres, with normals) that needed no repair, else the repaired mesh written to the
cache. A point-cloud PLY (points, no faces: a reconstructed scene) becomes a Poisson mesh to
render, or collision boxes when it is named by a `collision_file` field
(`station.cloud_meshes.cloud_obj`).

The cache is keyed by the file's content and units: next to each OBJ a small JSON file records
what was learnt reading the mesh (triangles, convex-hull volume), so a station built again (a run
builds one to render and one to check reachability) neither parses nor repairs the mesh again.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np

from bestview_drake.errors import MeshError, PointCloudError
from bestview_drake.io.atomic import atomic_path
from bestview_drake.io.meshes import describe_mesh_file, load_mesh
from bestview_drake.io.pointclouds import is_point_cloud_file
from bestview_drake.station.cloud_meshes import cloud_obj
from bestview_drake.station.convex_pieces import hull_volume, is_flat

_log = logging.getLogger(__name__)

#: Bump when the conversion changes: old cache entries are then ignored.
_VERSION = 2
#: A PLY without faces is a point-cloud scene only with at least this many points (a scan has
#: hundreds of thousands); fewer is a mesh that lost its faces.
MIN_CLOUD_POINTS = 1000


def drake_obj(
    mesh_file: str | Path, *, units: str, field: str, source: Path | None, cache_dir: Path, solid: bool = False
) -> Path:
    """An OBJ file in metres, with normals, for a scene or part mesh.

    Args:
        mesh_file: the user's mesh (OBJ, STL, PLY, glTF), or a point-cloud PLY.
        units: "m" or "mm", the units of mesh_file.
        field: the scenario field naming the file, for error messages (e.g. "part.file").
        source: the scenario file, for error messages.
        cache_dir: where converted copies are kept (in ``cache_dir / "meshes"``).
        solid: the mesh must enclose a volume (its convex hull stands for it in collision queries).

    Raises:
        MeshError: see `load_mesh`; a point-cloud PLY that gives no surface; with ``solid``, a
            flat mesh (its convex hull has no volume).
    """
    mesh_file = Path(mesh_file)
    what = describe_mesh_file(mesh_file, field=field, source=source)
    if is_point_cloud_file(mesh_file):
        points = _ply_vertex_count(mesh_file)
        if points < MIN_CLOUD_POINTS:
            raise MeshError(
                f"{what} holds no triangles, and its {points} points are too few for a point-cloud scene "
                f"(at least {MIN_CLOUD_POINTS}): expected a surface mesh or a scanned cloud"
            )
        try:
            return cloud_obj(mesh_file, units=units, field=field, source=source, cache_dir=cache_dir)[0]
        except PointCloudError as exc:
            raise MeshError(f"{what} holds no triangles and, as a point cloud, {exc}") from None
    if not mesh_file.is_file():
        load_mesh(mesh_file, units=units, field=field, source=source)  # raises the MeshError naming it
    key = hashlib.sha256(mesh_file.read_bytes() + f"|{units}|{_VERSION}".encode()).hexdigest()[:16]
    stem = Path(cache_dir) / "meshes" / f"{mesh_file.stem}_{key}"
    info = _read_info(stem.with_suffix(".json"))
    if info is None:
        info = _convert(mesh_file, stem, units=units, field=field, source=source)
    else:
        _log.debug("%s: OBJ from the cache %s", what, info["obj"] or "(the file itself)")
    if solid and is_flat(info["hull_volume_m3"], info["diagonal_m"]):
        raise MeshError(
            f"{what} is flat: its convex hull has no volume, and it needs a body for collision queries; "
            "expected a solid mesh"
        )
    return Path(info["obj"]) if info["obj"] else mesh_file


def _convert(mesh_file: Path, stem: Path, *, units: str, field: str, source: Path | None) -> dict:
    """Reads and repairs the mesh, writes the OBJ and its JSON record.

    The record's ``obj`` is empty when the file itself is used (an OBJ in metres, with normals, that
    needed no repair): a copy of it elsewhere, with the same content, then uses itself.
    """
    mesh = load_mesh(mesh_file, units=units, field=field, source=source)
    repairs = mesh.metadata["repairs"]
    as_is = (
        mesh_file.suffix.lower() == ".obj" and units == "m" and not repairs.changed_surface()
        and _has_normals(mesh_file)
    )
    obj = stem.with_suffix(".obj")
    if not as_is:
        with atomic_path(obj) as tmp:
            mesh.export(tmp, file_type="obj", include_normals=True, include_texture=False)
    info = {
        "obj": "" if as_is else str(obj), "source": str(mesh_file), "units": units, "faces": int(len(mesh.faces)),
        "hull_volume_m3": hull_volume(np.asarray(mesh.vertices)),
        "diagonal_m": float(np.linalg.norm(mesh.extents)), "repairs": repairs.describe(),
    }
    with atomic_path(stem.with_suffix(".json")) as tmp:
        Path(tmp).write_text(json.dumps(info, indent=1))
    return info


def _read_info(path: Path) -> dict | None:
    """The cache entry's record, or None when it is missing, broken or its OBJ is gone."""
    try:
        info = json.loads(path.read_text())
        ok = (not info["obj"] or Path(info["obj"]).is_file()) and float(info["hull_volume_m3"]) >= 0 \
            and float(info["diagonal_m"]) >= 0
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return info if ok else None


def _ply_vertex_count(path: Path) -> int:
    """The vertex count in a PLY file's header (0 when it has none)."""
    with open(path, "rb") as f:
        header = f.read(4096).split(b"end_header")[0].decode("ascii", errors="replace")
    for line in header.splitlines():
        words = line.split()
        if len(words) == 3 and words[:2] == ["element", "vertex"] and words[2].isdigit():
            return int(words[2])
    return 0


def _has_normals(obj_file: Path) -> bool:
    """Whether an OBJ file has vertex normals (`vn` lines), which Drake's renderer requires."""
    with open(obj_file, "rb") as f:
        return any(line.startswith(b"vn ") for line in f)

