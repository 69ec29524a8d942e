"""Mesh files: read them with trimesh, convert their units, check that the units are plausible.

Every error is a `MeshError` whose message names the file (and, for a mesh named in a scenario, the
YAML file and field) and says what was expected.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.errors import MeshError

_log = logging.getLogger(__name__)

#: File extensions `read_mesh` accepts (trimesh loaders).
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".gltf", ".glb")

#: Metres per unit, for the `units` a scenario may give a mesh.
UNIT_SCALES = {"m": 1.0, "mm": 0.001}

#: Plausible bounding-box diagonal of a mesh, in metres (min, max).
PLAUSIBLE_SIZE_M = (0.005, 10.0)


def describe_mesh_file(path: Path, *, field: str | None = None, source: Path | None = None) -> str:
    """How messages name a mesh file: ``"scenes/demo.yaml: part.file 'x.stl'"`` or ``"mesh 'x.stl'"``."""
    name = f"{field} '{path}'" if field else f"mesh '{path}'"
    return f"{source}: {name}" if source is not None else name


def read_mesh(path: Path, *, field: str | None = None, source: Path | None = None) -> trimesh.Trimesh:
    """Reads a triangle mesh as it is stored (no unit conversion).

    Scenes (glTF, OBJ with several objects) are flattened into one mesh with their transforms applied.

    Args:
        path: an OBJ, STL, PLY, glTF or GLB file.
        field: the YAML field that named the file, for messages (e.g. ``"part.file"``).
        source: the YAML file that named it, for messages.

    Returns:
        The mesh, in the file's units, with duplicate vertices merged.

    Raises:
        MeshError: the file is missing, has an unsupported extension, cannot be parsed, has no
            triangles or has non-finite vertices.
    """
    path = Path(path)
    what = describe_mesh_file(path, field=field, source=source)
    if not path.exists():
        raise MeshError(f"{what} does not exist")
    if not path.is_file():
        raise MeshError(f"{what} is not a file: expected a mesh file")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(
            f"{what} has the extension '{path.suffix}': "
            f"expected a mesh file, one of {', '.join(MESH_SUFFIXES)}"
        )
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds of errors on bad input
        raise MeshError(f"{what} could not be read as a {suffix[1:].upper()} mesh: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{what} holds no triangles: expected a surface mesh")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{what} has non-finite vertex coordinates")
    return mesh


def _units_field(field: str) -> str:
    """The YAML field that gives a mesh's units: ``part.file`` -> ``part.units``."""
    parent, dot, _ = field.rpartition(".")
    return f"{parent}.units" if dot else "units"


def _format_metres(x: float) -> str:
    if x >= 1.0:
        return f"{x:.1f}"
    return np.format_float_positional(x, precision=2, unique=True, fractional=False, trim="-")


def load_mesh(path: Path, *, units: str, field: str, source: Path | None) -> trimesh.Trimesh:
    """Reads a mesh, converts it to metres and checks that its size is plausible.

    Args:
        path: an OBJ, STL, PLY, glTF or GLB file.
        units: the units of the file's coordinates, ``"m"`` or ``"mm"``.
        field: the YAML field that named the file (e.g. ``"part.file"``); its sibling ``units``
            field (``"part.units"``) is the one messages tell the user to set.
        source: the YAML file that named the mesh, or None; used in messages.

    Returns:
        The mesh in metres (a new object).

    Raises:
        MeshError: see `read_mesh`; also an unknown ``units``, or a bounding-box diagonal outside
            `PLAUSIBLE_SIZE_M` once converted (the message suggests the units that would fit).
    """
    path = Path(path)
    units_field = _units_field(field)
    if units not in UNIT_SCALES:
        prefix = f"{source}: " if source is not None else ""
        raise MeshError(
            f"{prefix}{units_field} is '{units}' for '{path}': "
            f"expected one of {', '.join(map(repr, UNIT_SCALES))}"
        )
    mesh = read_mesh(path, field=field, source=source)
    scale = UNIT_SCALES[units]
    if scale != 1.0:
        mesh.apply_scale(scale)
    size = float(np.linalg.norm(mesh.extents))
    low, high = PLAUSIBLE_SIZE_M
    if low <= size <= high:
        _log.debug("loaded %s: %d faces, %.3f m across", path, len(mesh.faces), size)
        return mesh
    what = describe_mesh_file(path, field=field, source=source)
    stem = f"{what} is {_format_metres(size)} m across with units '{units}'"
    fits = [u for u, s in UNIT_SCALES.items() if u != units and low <= size / scale * s <= high]
    if fits:
        name = {"m": "metres", "mm": "millimetres"}[fits[0]]
        raise MeshError(f"{stem}: it looks like {name}; set {units_field}: {fits[0]}")
    raise MeshError(
        f"{stem}: expected between {low} m and {high} m across; check the file and {units_field}"
    )
