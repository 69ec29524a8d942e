"""Scene and part meshes as files Drake can read, checked and cached.

Drake reads OBJ (and glTF, VTK) but not STL or PLY, and its renderer needs OBJ normals. `drake_obj` checks a user mesh with
`load_mesh` (existence, faces, plausible units, naming the scenario field on failure) and returns
an OBJ file in metres: the file itself when it already is one, else a converted copy in the cache,
written atomically and keyed by the file's content. A point-cloud PLY (points, no faces: a
reconstructed scene) becomes a Poisson mesh to render, or collision boxes when it is named by a
`collision_file` field (`reconstruction.meshing.cloud_obj`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import trimesh

from bestview_drake.io.atomic import atomic_path
from bestview_drake.io.meshes import load_mesh
from bestview_drake.reconstruction.meshing import cloud_obj, is_point_cloud_file


def drake_obj(
    mesh_file: str | Path, *, units: str, field: str, source: Path | None, cache_dir: Path
) -> tuple[Path, trimesh.Trimesh]:
    """Returns (an OBJ file in metres, the mesh in metres) for a scene or part mesh.

    Args:
        mesh_file: the user's mesh (OBJ, STL, PLY, glTF), or a point-cloud PLY.
        units: "m" or "mm", the units of mesh_file.
        field: the scenario field naming the file, for error messages (e.g. "part.file").
        source: the scenario file, for error messages.
        cache_dir: where converted copies are kept.
    """
    mesh_file = Path(mesh_file)
    if is_point_cloud_file(mesh_file):
        return cloud_obj(mesh_file, units=units, field=field, source=source, cache_dir=cache_dir)
    mesh = load_mesh(mesh_file, units=units, field=field, source=source)
    if mesh_file.suffix.lower() == ".obj" and units == "m" and _has_normals(mesh_file):
        return mesh_file, mesh
    key = hashlib.sha256(mesh_file.read_bytes() + units.encode()).hexdigest()[:16]
    out = cache_dir / "meshes" / f"{mesh_file.stem}_{key}.obj"
    if not out.exists():
        with atomic_path(out) as tmp:
            mesh.export(tmp, file_type="obj", include_normals=True, include_texture=False)
    return out, mesh


def _has_normals(obj_file: Path) -> bool:
    """Whether an OBJ file has vertex normals (`vn` lines), which Drake's renderer requires."""
    with open(obj_file, "rb") as f:
        return any(line.startswith(b"vn ") for line in f)
