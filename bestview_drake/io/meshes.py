"""Mesh files: read them with trimesh, repair what can be repaired, convert their units, check them.

Meshes come as users have them: exported from CAD with split vertices (one copy per face, as STL
and OBJs with per-face normals store them), open shells, bodies turned inside out, degenerate
faces, several bodies in one file, millions of triangles. `read_mesh` reads a file as it is
stored (``process=False``) and `repair_mesh` then:

- drops the triangles that have a non-finite (NaN or infinite) vertex;
- merges duplicate vertices, whatever their normals or texture coordinates;
- drops degenerate (zero-area, repeated-index) and duplicate triangles;
- turns back every closed, consistently wound body whose volume is negative (inside out);
- decimates (quadric error) a mesh of more than `MAX_FACES` triangles to `MAX_FACES`.

It refuses, with a `MeshError` that names the file (and, for a mesh named in a scenario, the YAML
file and field) and says what was expected: a file that is missing, of another format, unparsable
or bigger than `REFUSE_BYTES`; a mesh with no triangle, only non-finite vertices, or more than
`REFUSE_FACES` triangles; units that make it implausibly big or small (`load_mesh`). Open shells,
non-manifold edges and inconsistent winding are kept as they are: rendering does not mind them,
and `station.convex_pieces` takes them into account.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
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

#: A mesh with more triangles is decimated to this many when read (rendering a scene and its
#: collision geometry need no more; 1 M triangles is about 70 MB as an OBJ).
MAX_FACES = 1_000_000
#: A mesh with more triangles is refused (reading it takes several GB of memory).
REFUSE_FACES = 20_000_000
#: A file bigger than this (bytes) is refused before it is parsed.
REFUSE_BYTES = 2 * 1024**3


@dataclass(frozen=True)
class Repairs:
    """What `repair_mesh` changed in a mesh (counts; 0 where nothing was done).

    Fields:
        non_finite_faces: triangles dropped because a vertex had a NaN or infinite coordinate.
        merged_vertices: duplicate vertices merged into others.
        degenerate_faces: zero-area triangles and triangles that repeat a vertex, dropped.
        duplicate_faces: triangles that repeat another one's vertices, dropped.
        inverted_bodies: closed bodies that were inside out (negative volume), turned back.
        decimated_from: the triangle count before decimation (0: not decimated).
    """

    non_finite_faces: int = 0
    merged_vertices: int = 0
    degenerate_faces: int = 0
    duplicate_faces: int = 0
    inverted_bodies: int = 0
    decimated_from: int = 0

    def changed_surface(self) -> bool:
        """Whether a triangle was dropped, turned or moved (merging vertices alone changes nothing)."""
        return bool(
            self.non_finite_faces or self.degenerate_faces or self.duplicate_faces
            or self.inverted_bodies or self.decimated_from
        )

    def describe(self) -> str:
        """``"merged 12 duplicate vertices, dropped 2 degenerate triangles"``, or ``""``."""
        def n(count: int, one: str, many: str) -> str:
            return f"{count:,} {one if count == 1 else many}"

        parts = [
            (self.non_finite_faces,
             f"dropped {n(self.non_finite_faces, 'triangle', 'triangles')} with non-finite vertices"),
            (self.merged_vertices, f"merged {n(self.merged_vertices, 'duplicate vertex', 'duplicate vertices')}"),
            (self.degenerate_faces,
             f"dropped {n(self.degenerate_faces, 'degenerate triangle', 'degenerate triangles')}"),
            (self.duplicate_faces, f"dropped {n(self.duplicate_faces, 'duplicate triangle', 'duplicate triangles')}"),
            (self.inverted_bodies, f"turned {n(self.inverted_bodies, 'inside-out body', 'inside-out bodies')} back"),
            (self.decimated_from, f"decimated from {self.decimated_from:,} triangles"),
        ]
        return ", ".join(text for count, text in parts if count)


def describe_mesh_file(path: Path, *, field: str | None = None, source: Path | None = None) -> str:
    """How messages name a mesh file: ``"scenes/demo.yaml: part.file 'x.stl'"`` or ``"mesh 'x.stl'"``."""
    name = f"{field} '{path}'" if field else f"mesh '{path}'"
    return f"{source}: {name}" if source is not None else name


def read_mesh(
    path: Path,
    *,
    field: str | None = None,
    source: Path | None = None,
    max_faces: int | None = None,
    refuse_faces: int | None = None,
) -> trimesh.Trimesh:
    """Reads a triangle mesh and repairs it (`repair_mesh`); no unit conversion.

    Scenes (glTF, OBJ with several objects) are flattened into one mesh with their transforms applied.

    Args:
        path: an OBJ, STL, PLY, glTF or GLB file.
        field: the YAML field that named the file, for messages (e.g. ``"part.file"``).
        source: the YAML file that named it, for messages.
        max_faces: more triangles than this are decimated to this many (None: `MAX_FACES`).
        refuse_faces: more triangles than this are refused (None: `REFUSE_FACES`).

    Returns:
        The repaired mesh, in the file's units; ``mesh.metadata["repairs"]`` is its `Repairs`.

    Raises:
        MeshError: the file is missing, has an unsupported extension, is bigger than
            `REFUSE_BYTES`, cannot be parsed, or `repair_mesh` refuses it.
    """
    path = Path(path)
    max_faces = MAX_FACES if max_faces is None else max_faces
    refuse_faces = REFUSE_FACES if refuse_faces is None else refuse_faces
    what = describe_mesh_file(path, field=field, source=source)
    if not path.exists():
        raise MeshError(f"{what} does not exist")
    if path.is_dir():
        raise MeshError(f"{what} is a directory: expected a mesh file")
    if not path.is_file():
        raise MeshError(f"{what} is not a file: expected a mesh file")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(
            f"{what} has the extension '{path.suffix}': "
            f"expected a mesh file, one of {', '.join(MESH_SUFFIXES)}"
        )
    size = path.stat().st_size
    if size > REFUSE_BYTES:
        raise MeshError(
            f"{what} is {size / 2**30:.1f} GiB: more than the {REFUSE_BYTES / 2**30:.0f} GiB this tool "
            f"reads; decimate it first (to at most {max_faces:,} triangles)"
        )
    if size == 0:
        raise MeshError(f"{what} is empty (0 bytes): expected {_a_mesh(suffix)}")
    other = other_format(path, suffix)
    if other:
        raise MeshError(f"{what} is {other}, not {_a_mesh(suffix)}")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds of errors on bad input
        raise MeshError(f"{what} could not be read as a {suffix[1:].upper()} mesh: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{what} holds no triangles: expected a surface mesh")
    mesh, repairs = repair_mesh(mesh, what=what, max_faces=max_faces, refuse_faces=refuse_faces)
    if repairs.describe():
        log = _log.warning if repairs.changed_surface() else _log.info
        log("%s: %s; %s triangles left", what, repairs.describe(), f"{len(mesh.faces):,}")
    mesh.metadata["repairs"] = repairs
    return mesh


#: File signatures (leading bytes) of formats users mistake for meshes, and their names.
_SIGNATURES = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"), (b"GIF8", "a GIF image"),
    (b"BM", "a BMP image"), (b"II*\x00", "a TIFF image"), (b"MM\x00*", "a TIFF image"), (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive (a 3MF, STEP-zip or Office file?)"), (b"\x1f\x8b", "a gzip archive"),
    (b"7z\xbc\xaf", "a 7-Zip archive"), (b"\x7fELF", "a program (ELF)"),
    (b"ISO-10303-21", "a STEP file (CAD: export a mesh)"), (b"\xd0\xcf\x11\xe0", "an Office or SolidWorks file"),
    (b"<?xml", "an XML file"), (b"<html", "an HTML page"), (b"<!DOCTYPE", "an HTML page"),
)


def other_format(path: Path, suffix: str) -> str | None:
    """What the file at `path` is when its first bytes say it is not a mesh of its extension
    `suffix` (".obj", ...): ``"a PNG image"``, ``"binary data"``; None when it may be one."""
    with open(path, "rb") as f:
        head = f.read(4096)
    size = path.stat().st_size
    for magic, name in _SIGNATURES:
        if head.startswith(magic) or (magic[:1] in b"<I" and head.lstrip().startswith(magic)):
            if not (suffix == ".stl" and len(head) >= 84 and _binary_stl_size(head) == size):
                return name
    if suffix == ".obj" and b"\x00" in head:
        return "binary data (an OBJ is text)"
    if suffix == ".ply" and not head.startswith(b"ply"):
        return "not a PLY file (it does not start with 'ply')"
    if suffix == ".glb" and not head.startswith(b"glTF"):
        return "not a GLB file (it does not start with 'glTF')"
    if suffix == ".gltf" and not head.lstrip().startswith(b"{"):
        return "not a glTF file (expected JSON)"
    if suffix == ".stl" and not head.lstrip().lower().startswith(b"solid") and _binary_stl_size(head) != size:
        return "not an STL file (neither ASCII 'solid' nor a binary STL of its size)"
    return None


def _a_mesh(suffix: str) -> str:
    """``"an OBJ mesh"``, ``"a PLY mesh"``, ... for a file extension."""
    name = {".gltf": "glTF"}.get(suffix, suffix[1:].upper())
    return f"{'an' if name[0] in 'AEIOSF' else 'a'} {name} mesh"


def _binary_stl_size(head: bytes) -> int:
    """The size a binary STL with the header `head` (its first 84 bytes) has: 84 + 50 per triangle."""
    return 84 + 50 * int.from_bytes(head[80:84], "little") if len(head) >= 84 else -1


def repair_mesh(
    mesh: trimesh.Trimesh, *, what: str, max_faces: int = MAX_FACES, refuse_faces: int = REFUSE_FACES
) -> tuple[trimesh.Trimesh, Repairs]:
    """The repairs listed in the module docstring, in that order.

    Args:
        mesh: a mesh as read (vertices (V, 3), faces (F, 3)), in any units.
        what: how messages name the mesh (`describe_mesh_file`).
        max_faces: more triangles than this are decimated to this many.
        refuse_faces: more triangles than this are refused.

    Returns:
        (a new repaired mesh, what was repaired).

    Raises:
        MeshError: no triangle, only non-finite vertices, no triangle with finite vertices, only
            degenerate triangles, or more than ``refuse_faces`` triangles.
    """
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if len(faces) == 0:
        raise MeshError(f"{what} holds no triangles: expected a surface mesh")
    if len(faces) > refuse_faces:
        raise MeshError(
            f"{what} has {len(faces):,} triangles: more than the {refuse_faces:,} this tool reads; "
            f"decimate it first (to at most {max_faces:,} triangles)"
        )
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.any():
        raise MeshError(f"{what} has only non-finite (NaN or infinite) vertex coordinates: expected a surface mesh")
    keep = finite[faces].all(axis=1)
    if not keep.any():
        raise MeshError(f"{what} has no triangle whose vertices are all finite: expected a surface mesh")
    result = trimesh.Trimesh(vertices, faces[keep], process=False, validate=False)
    result.remove_unreferenced_vertices()
    before = len(result.vertices)
    result.merge_vertices(merge_tex=True, merge_norm=True)
    merged = before - len(result.vertices)
    nondegenerate = result.nondegenerate_faces()
    degenerate = int((~nondegenerate).sum())
    result.update_faces(nondegenerate)
    unique = result.unique_faces()
    duplicate = int((~unique).sum())
    result.update_faces(unique)
    if len(result.faces) == 0:
        raise MeshError(f"{what} has only degenerate (zero-area) triangles: expected a surface mesh")
    result.remove_unreferenced_vertices()
    inverted = _turn_inverted_bodies(result)
    decimated_from = 0
    if len(result.faces) > max_faces:
        decimated_from = len(result.faces)
        result = decimate(result, max_faces)
    repairs = Repairs(
        non_finite_faces=int((~keep).sum()), merged_vertices=merged, degenerate_faces=degenerate,
        duplicate_faces=duplicate, inverted_bodies=inverted, decimated_from=decimated_from,
    )
    return result, repairs


def face_components(mesh: trimesh.Trimesh) -> np.ndarray:
    """The connected body of each face: (F,) labels 0..n-1, faces joined across manifold edges only.

    Two faces are joined when they share an edge that no other face uses (trimesh's
    ``face_adjacency``), so bodies touching along an edge or at a vertex stay apart. Uses scipy's
    connected components (trimesh's ``split`` would fill holes, which needs networkx).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(mesh.faces)
    pairs = mesh.face_adjacency
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def _closed_faces(mesh: trimesh.Trimesh) -> np.ndarray:
    """(F,) bool: every edge of the face is shared with exactly one other face, wound the other way."""
    edges = np.asarray(mesh.edges, dtype=np.int64)  # (3F, 2) directed, face i owns rows 3i..3i+2
    low, high = edges.min(axis=1), edges.max(axis=1)
    _, inverse, counts = np.unique(low * (int(high.max()) + 1) + high, return_inverse=True, return_counts=True)
    forward = np.bincount(inverse, weights=(edges[:, 0] < edges[:, 1]).astype(float), minlength=len(counts))
    good = (counts == 2) & (forward == 1)
    return good[inverse].reshape(-1, 3).all(axis=1)


def _turn_inverted_bodies(mesh: trimesh.Trimesh) -> int:
    """Turns back, in place, the closed bodies with a negative volume; returns how many there were."""
    labels = face_components(mesh)
    n = int(labels.max()) + 1
    triangles = mesh.triangles  # (F, 3, 3)
    signed = np.einsum("ij,ij->i", triangles[:, 0], np.cross(triangles[:, 1], triangles[:, 2])) / 6.0
    volume = np.bincount(labels, weights=signed, minlength=n)
    open_faces = np.bincount(labels, weights=(~_closed_faces(mesh)).astype(float), minlength=n)
    inverted = (open_faces == 0) & (volume < 0.0)
    if not inverted.any():
        return 0
    faces = mesh.faces.copy()
    flip = inverted[labels]
    faces[flip] = faces[flip][:, ::-1]
    mesh.faces = faces
    return int(inverted.sum())


def decimate(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """The mesh decimated to at most ``max_faces`` triangles (quadric error metric).

    Garland and Heckbert, "Surface Simplification Using Quadric Error Metrics", SIGGRAPH 1997, in
    Forstmann's Fast-Quadric-Mesh-Simplification (pip package ``fast-simplification``): 2 M
    triangles to 1 M in about 4 s, where Open3D's takes 40 s.
    """
    import fast_simplification

    vertices, faces = fast_simplification.simplify(
        np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64),
        target_count=int(max_faces),
    )
    result = trimesh.Trimesh(vertices, faces, process=False, validate=False)
    result.update_faces(result.nondegenerate_faces())
    result.remove_unreferenced_vertices()
    return result

def units_field_of(field: str) -> str:
    """The field that gives a mesh's units: ``part.file`` -> ``part.units``, ``--model`` -> ``--model-units``."""
    if field.startswith("--"):
        return f"{field}-units"
    parent, dot, _ = field.rpartition(".")
    return f"{parent}.units" if dot else "units"


def _format_metres(x: float) -> str:
    if x >= 1.0:
        return f"{x:.1f}"
    return np.format_float_positional(x, precision=2, unique=True, fractional=False, trim="-")


def load_mesh(
    path: Path, *, units: str, field: str, source: Path | None,
    max_faces: int | None = None, refuse_faces: int | None = None,
) -> trimesh.Trimesh:
    """Reads and repairs a mesh (`read_mesh`), converts it to metres and checks that its size is plausible.

    Args:
        path: an OBJ, STL, PLY, glTF or GLB file.
        units: the units of the file's coordinates, ``"m"`` or ``"mm"``.
        field: the YAML field that named the file (e.g. ``"part.file"``); its sibling ``units``
            field (``"part.units"``) is the one messages tell the user to set.
        source: the YAML file that named the mesh, or None; used in messages.
        max_faces, refuse_faces: see `read_mesh`.

    Returns:
        The mesh in metres (a new object).

    Raises:
        MeshError: see `read_mesh`; also an unknown ``units``, or a bounding-box diagonal outside
            `PLAUSIBLE_SIZE_M` once converted (the message suggests the units that would fit).
    """
    path = Path(path)
    units_field = units_field_of(field)
    if units not in UNIT_SCALES:
        prefix = f"{source}: " if source is not None else ""
        raise MeshError(
            f"{prefix}{units_field} is '{units}' for '{path}': "
            f"expected one of {', '.join(map(repr, UNIT_SCALES))}"
        )
    mesh = read_mesh(path, field=field, source=source, max_faces=max_faces, refuse_faces=refuse_faces)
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
