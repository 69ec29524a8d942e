"""A corpus of messy meshes, made here (no outside files), as users export them.

Each `CorpusMesh` is one defect (or the issue's tote-and-pillar scene), in metres, centred on the
origin in x and y with something at (0, 0) whose top is at ``top_z`` (what a camera looking down
at the origin sees first), and what the pipeline should make of it. `write_corpus_mesh` writes it
as STL, PLY, OBJ, GLB or glTF (JSON, buffer embedded) keeping the defect (the OBJ writer is ours,
so that split vertices get per-face normals as CAD exporters write them; the STL writer too, so
that degenerate and NaN triangles are stored as given).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from trimesh.exchange.gltf import export_gltf

FORMATS = (".stl", ".ply", ".obj", ".glb", ".gltf")


@dataclass(frozen=True)
class CorpusMesh:
    """One mesh of the corpus and what is expected of it.

    Fields:
        name: file stem.
        vertices: (V, 3) float, metres (before `scale`).
        faces: (F, 3) int.
        per_face_normals: the OBJ gets one normal per face and a vertex copy per face corner.
        scale: multiplies the coordinates when written (1000: a mesh in millimetres).
        top_z: height (m) of the surface above (0, 0), None where it cannot be rendered.
        pieces: convex pieces expected (None: refused, see ``refused``; a pair: at least, at most).
        refused: regex of the MeshError of loading (``load``) or of collision (``collision``).
        refused_at: "load", "collision" or "" (not refused).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    per_face_normals: bool = False
    scale: float = 1.0
    top_z: float | None = None
    pieces: tuple[int, int] | None = None
    refused: str = ""
    refused_at: str = ""


def _box(lo, hi) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=np.subtract(hi, lo))
    box.apply_translation(np.add(lo, hi) / 2.0)
    return box


def _join(meshes, merge: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of meshes in one array, coincident vertices merged when ``merge``."""
    mesh = trimesh.util.concatenate(meshes)
    if merge:
        mesh.merge_vertices()
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def tote_and_pillar() -> CorpusMesh:
    """The issue's scene: a tote (a floor and four walls, touching boxes) and a cylindrical pillar."""
    walls = [
        _box((-0.15, -0.10, 0.00), (0.15, 0.10, 0.01)),  # floor
        _box((-0.15, -0.10, 0.01), (-0.14, 0.10, 0.12)),
        _box((0.14, -0.10, 0.01), (0.15, 0.10, 0.12)),
        _box((-0.14, -0.10, 0.01), (0.14, -0.09, 0.12)),
        _box((-0.14, 0.09, 0.01), (0.14, 0.10, 0.12)),
    ]
    pillar = trimesh.creation.cylinder(radius=0.03, height=0.3, sections=32)
    pillar.apply_translation((0.25, 0.0, 0.15))
    v, f = _join([*walls, pillar])
    return CorpusMesh("tote_and_pillar", v, f, top_z=0.01, pieces=(6, 6))


def open_shell() -> CorpusMesh:
    """An open-top tote as a single surface (no thickness): it stands for its hull."""
    box = _box((-0.1, -0.08, 0.0), (0.1, 0.08, 0.1))
    top = box.face_normals[:, 2] > 0.5
    return CorpusMesh("open_shell", np.asarray(box.vertices), np.asarray(box.faces[~top]), top_z=0.0, pieces=(1, 1))


def split_vertices() -> CorpusMesh:
    """A box whose every face has its own vertices (and, in OBJ, its own normal)."""
    box = _box((-0.1, -0.1, 0.0), (0.1, 0.1, 0.05))
    box.unmerge_vertices()
    return CorpusMesh(
        "split_vertices", np.asarray(box.vertices), np.asarray(box.faces), per_face_normals=True, top_z=0.05,
        pieces=(1, 1),
    )


def flipped_normals() -> CorpusMesh:
    """A box turned inside out (every face wound backwards) and one with every other face flipped."""
    inside_out = _box((-0.1, -0.1, 0.0), (0.1, 0.1, 0.04))
    inside_out.invert()
    mixed = _box((0.15, -0.05, 0.0), (0.25, 0.05, 0.1))
    faces = mixed.faces.copy()
    faces[::2] = faces[::2, ::-1]
    v, f = _join([inside_out, trimesh.Trimesh(mixed.vertices, faces, process=False)], merge=False)
    return CorpusMesh("flipped_normals", v, f, top_z=0.04, pieces=(2, 2))


def non_manifold() -> CorpusMesh:
    """Two boxes sharing an edge (four faces on it) and a fin triangle hanging off a box edge."""
    a = _box((-0.05, -0.1, 0.0), (0.05, 0.1, 0.06))
    b = _box((0.05, -0.1, 0.06), (0.15, 0.1, 0.12))  # touches a along the edge x = 0.05, z = 0.06
    fin = trimesh.Trimesh([[-0.05, -0.1, 0.06], [-0.05, 0.1, 0.06], [-0.15, 0.0, 0.06]], [[0, 1, 2]])
    v, f = _join([a, b, fin])
    return CorpusMesh("non_manifold", v, f, top_z=0.06, pieces=(2, 2))


def several_bodies() -> CorpusMesh:
    """Three separate boxes and a non-convex L-shaped solid (decomposed by CoACD)."""
    import manifold3d

    boxes = [_box((-0.05, -0.05, 0.0), (0.05, 0.05, 0.03)), _box((0.1, 0.1, 0.0), (0.15, 0.15, 0.05)),
             _box((-0.2, 0.1, 0.0), (-0.15, 0.15, 0.05))]
    legs = [manifold3d.Manifold.cube((0.1, 0.03, 0.03)), manifold3d.Manifold.cube((0.03, 0.03, 0.1))]
    out = (legs[0] + legs[1]).translate((0.1, -0.2, 0.0)).to_mesh()
    ell = trimesh.Trimesh(out.vert_properties[:, :3], out.tri_verts)
    v, f = _join([*boxes, ell], merge=False)
    return CorpusMesh("several_bodies", v, f, top_z=0.03, pieces=(5, 12))


def degenerate_faces() -> CorpusMesh:
    """A box with zero-area triangles (collinear corners, a repeated vertex) and a duplicate triangle."""
    box = _box((-0.1, -0.1, 0.0), (0.1, 0.1, 0.05))
    v = np.vstack([box.vertices, [[0.0, 0.0, 0.05], [0.05, 0.0, 0.05], [0.1, 0.0, 0.05]]])
    n = len(box.vertices)
    extra = np.array([[n, n + 1, n + 2], [0, 0, 1], box.faces[3]])
    return CorpusMesh("degenerate_faces", v, np.vstack([box.faces, extra]), top_z=0.05, pieces=(1, 1))


def millimetres() -> CorpusMesh:
    """A 200 x 200 x 50 mm block written in millimetres (the scenario declares metres)."""
    box = _box((-0.1, -0.1, 0.0), (0.1, 0.1, 0.05))
    return CorpusMesh(
        "millimetres", np.asarray(box.vertices), np.asarray(box.faces), scale=1000.0, top_z=0.05, pieces=(1, 1),
        refused=r"it looks like millimetres; set scene.units: mm", refused_at="load",
    )


def some_nan_vertices() -> CorpusMesh:
    """A box and a stray triangle with a NaN vertex (a scanner's or a broken exporter's)."""
    box = _box((-0.1, -0.1, 0.0), (0.1, 0.1, 0.05))
    v = np.vstack([box.vertices, [[np.nan, np.nan, np.nan]]])
    return CorpusMesh("some_nan_vertices", v, np.vstack([box.faces, [[0, 1, 8]]]), top_z=0.05, pieces=(1, 1))


def huge(subdivisions: int = 4) -> CorpusMesh:
    """A slab and a finely tessellated sphere beside it: 20 * 4^subdivisions + 12 triangles (5132 for 4)."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.08)
    sphere.apply_translation((0.2, 0.0, 0.08))
    slab = _box((-0.1, -0.1, -0.02), (0.1, 0.1, 0.0))
    v, f = _join([sphere, slab], merge=False)
    return CorpusMesh("huge", v, f, top_z=0.0, pieces=(2, 2))


def no_faces() -> CorpusMesh:
    """Vertices and no triangle."""
    return CorpusMesh(
        "no_faces", np.asarray(_box((0, 0, 0), (0.1, 0.1, 0.1)).vertices), np.zeros((0, 3), dtype=np.int64),
        refused=r"holds no triangles", refused_at="load",
    )


def only_nan_vertices() -> CorpusMesh:
    """Triangles whose every vertex is NaN."""
    return CorpusMesh(
        "only_nan_vertices", np.full((4, 3), np.nan), np.array([[0, 1, 2], [0, 2, 3]]),
        refused=r"has only non-finite \(NaN or infinite\) vertex coordinates", refused_at="load",
    )


def flat_sheet() -> CorpusMesh:
    """A 0.3 x 0.3 m sheet of zero thickness: it renders, but has no volume to collide with."""
    sheet = trimesh.Trimesh([[-0.15, -0.15, 0.02], [0.15, -0.15, 0.02], [0.15, 0.15, 0.02], [-0.15, 0.15, 0.02]],
                            [[0, 1, 2], [0, 2, 3]])
    return CorpusMesh(
        "flat_sheet", np.asarray(sheet.vertices), np.asarray(sheet.faces), top_z=0.02,
        refused=r"has no component with a volume \(1 flat\)", refused_at="collision",
    )


def corpus() -> list[CorpusMesh]:
    """Every mesh of the corpus (`huge` at its small, test size)."""
    return [
        tote_and_pillar(), open_shell(), split_vertices(), flipped_normals(), non_manifold(), several_bodies(),
        degenerate_faces(), millimetres(), some_nan_vertices(), huge(), no_faces(), only_nan_vertices(),
        flat_sheet(),
    ]


def write_corpus_mesh(mesh: CorpusMesh, path: Path) -> Path:
    """Writes a corpus mesh as STL, PLY, OBJ, GLB or glTF (by ``path``'s suffix), keeping its defect."""
    path = Path(path)
    v, f = np.asarray(mesh.vertices, dtype=np.float64) * mesh.scale, np.asarray(mesh.faces, dtype=np.int64)
    suffix = path.suffix.lower()
    if suffix == ".stl":
        _write_stl(path, v, f)
    elif suffix == ".obj":
        _write_obj(path, v, f, mesh.per_face_normals)
    elif suffix in (".ply", ".glb", ".gltf"):
        data = trimesh.PointCloud(v) if len(f) == 0 else trimesh.Trimesh(v, f, process=False, validate=False)
        if suffix == ".gltf":  # one JSON file, its buffer embedded
            path.write_bytes(export_gltf(trimesh.Scene(data), embed_buffers=True)["model.gltf"])
        else:
            path.write_bytes(data.export(file_type=suffix[1:]))
    else:
        raise ValueError(f"unknown format {suffix}")
    return path


def _normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        return np.nan_to_num(n / np.linalg.norm(n, axis=1, keepdims=True))


def _write_stl(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    """Binary STL, triangle by triangle as given (degenerate and NaN ones too)."""
    record = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attr", "<u2")])
    data = np.zeros(len(f), dtype=record)
    if len(f):
        data["normal"] = _normals(v, f)
        data["corners"] = v[f]
    path.write_bytes(b"corpus".ljust(80, b" ") + np.uint32(len(f)).tobytes() + data.tobytes())


def _write_obj(path: Path, v: np.ndarray, f: np.ndarray, per_face_normals: bool) -> None:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
    if per_face_normals:
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in _normals(v, f).tolist()]
        lines += [f"f {a + 1}//{i + 1} {b + 1}//{i + 1} {c + 1}//{i + 1}" for i, (a, b, c) in enumerate(f.tolist())]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f.tolist()]
    path.write_text("\n".join(lines) + "\n")
