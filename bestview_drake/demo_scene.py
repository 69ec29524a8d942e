"""Procedural demo scene: a part to inspect and the assembly that hides it.

The scene follows the thesis' test set-up (section 6.2, "Model and Scene"): the part is mounted inside
an assembly so that it is hidden from most viewpoints and visible from a few; section 6.6 ("High
Occlusion Level Scene Analysis") adds a box that blocks some of the best views.

Frames (all lengths in metres, z up):

- P, the part frame: origin at the centre of the part's bottom face (the centre of its 80 x 60 mm
  bounding rectangle).
- A, the assembly frame: origin at the centre of the assembly's bottom face. The assembly's base
  plate lies on the table (z = 0) and its top face is at z = `BASE_PLATE_TOP_Z`.
- W, the world (Panda base) frame. The demo places A at `X_WA_DEMO` (0.5 m in front of the robot).

Geometry, in A (see `assembly_pieces`): a 0.36 x 0.30 x 0.02 m base plate; a U-shaped bracket around
the mounting spot (a back wall on +y, two arms on -x and +x) whose open side faces -y (the robot's
right); a roof over the back of the mounting spot; a pillar in front of the opening on the +x side.
Azimuths below are measured in A from +x towards +y, elevations from the base plate. The part is
fully visible through the opening from the -y side (azimuth 255..270 degrees at every elevation up
to 75 degrees, and 225..315 degrees at elevations 65..75 degrees) and hidden from about 80 % of the
upper hemisphere: from the top (roof), the back (+y), the sides (arms) and the front right (pillar).
The occluder box (`occluder_piece`) stands in the opening like a fin and hides the +x half of the part
from the front views below about 65 degrees elevation, so the best views move to azimuth 240..255
degrees and elevation 65..75 degrees (thesis section 6.6: the box leaves a valley where the best views
were).

Every solid is built from exact primitives with manifold3d, and the OBJ files are written with a fixed
number format, so two runs give identical bytes.

Run ``python -m bestview_drake.demo_scene OUT_DIR`` to write the meshes.
"""

from __future__ import annotations

import argparse
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import manifold3d
import numpy as np
import trimesh

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PoseRpy:
    """A rigid pose as a translation and Drake's roll-pitch-yaw angles.

    The rotation is R = Rz(yaw) @ Ry(pitch) @ Rx(roll), the convention of
    `pydrake.math.RollPitchYaw` and of `!Rpy` in model directives.

    Attributes:
        translation: (3,) metres.
        rpy_deg: (3,) roll, pitch, yaw in degrees.
    """

    translation: tuple[float, float, float]
    rpy_deg: tuple[float, float, float]

    def as_matrix(self) -> np.ndarray:
        """Returns the (4, 4) homogeneous transform."""
        roll, pitch, yaw = np.radians(self.rpy_deg)
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        R_x = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
        R_y = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        R_z = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        X = np.eye(4)
        X[:3, :3] = R_z @ R_y @ R_x
        X[:3, 3] = self.translation
        return X


#: Top face of the assembly's base plate, in A (m).
BASE_PLATE_TOP_Z = 0.020

#: Gap between the part's bottom face and the base plate (m). The part is held a little above the
#: plate so that it never touches the assembly: a contact would make distance queries ambiguous.
MOUNT_CLEARANCE = 0.0005

#: Nominal pose of the part in the assembly, X_AP: on the base plate inside the U-shaped bracket,
#: yawed by 30 degrees so that no edge of the part is parallel to a wall.
X_AP_NOMINAL = PoseRpy(
    translation=(0.0, 0.02, BASE_PLATE_TOP_Z + MOUNT_CLEARANCE),
    rpy_deg=(0.0, 0.0, 30.0),
)

#: Pose of the assembly in the world used by the demo scenario, X_WA: 0.5 m in front of the Panda.
X_WA_DEMO = PoseRpy(translation=(0.50, 0.0, 0.0), rpy_deg=(0.0, 0.0, 0.0))

# ---- Part dimensions (m), in P. -------------------------------------------------------------------
_PLATE_SIZE = (0.080, 0.060)  # x, y
_PLATE_THICKNESS = 0.010
_PLATE_CORNER_RADIUS = 0.004  # rounded vertical edges
_CHAMFER_LEG = 0.012  # the +x +y corner is cut at 45 degrees, 12 mm along each edge
_HOLE_CENTRES = ((0.030, 0.020), (-0.030, 0.020), (-0.030, -0.020), (0.030, -0.020))
_HOLE_RADIUS = 0.00275  # M5 clearance holes
_BOSS_CENTRE = (-0.008, 0.0)  # off centre: the part has no symmetry
_BOSS_RADIUS = 0.015
_BOSS_TOP_Z = 0.050
_BOSS_TOP_FILLET = 0.003  # convex round on the boss' top edge
_BOSS_FOOT_FILLET = 0.003  # concave fillet between the boss and the plate
_BORE_RADIUS = 0.006
_ARC_SEGMENTS = 8  # segments per quarter circle of a fillet
_ROUND_SEGMENTS = 64  # segments of a full circle (boss, bore)
_HOLE_SEGMENTS = 32

# ---- Assembly pieces (m), in A: name -> (min corner, max corner) of a box. -------------------------
# Pieces that stand on the plate reach 1 mm into it (and the walls 10 mm into the roof) so that the
# union is one solid: touching faces alone would leave it as separate shells.
_EMBED = 0.001
_Z0 = BASE_PLATE_TOP_Z - _EMBED
_ASSEMBLY_BOXES: tuple[tuple[str, tuple[float, float, float], tuple[float, float, float]], ...] = (
    ("base_plate", (-0.18, -0.15, 0.0), (0.18, 0.15, BASE_PLATE_TOP_Z)),
    ("back_wall", (-0.09, 0.09, _Z0), (0.09, 0.11, 0.21)),
    ("arm_minus_x", (-0.09, -0.10, _Z0), (-0.07, 0.095, 0.21)),
    ("arm_plus_x", (0.07, -0.10, _Z0), (0.09, 0.095, 0.21)),
    ("roof", (-0.095, 0.0, 0.20), (0.095, 0.115, 0.22)),
)
#: The pillar: a vertical cylinder in front of the opening, (x, y) centre, radius, z range.
_PILLAR = ((0.055, -0.125), 0.016, (_Z0, 0.26))
_PILLAR_SEGMENTS = 32
#: The occluder of section 6.6: a box 0.04 (x) by 0.12 (y) by 0.15 m (z) standing on the base plate
#: in the opening, like a fin pointing away from the part (its bottom 1 mm inside the plate). It
#: hides the +x half of the part from the front views.
_OCCLUDER_BOX = ((-0.005, -0.148, _Z0), (0.035, -0.028, BASE_PLATE_TOP_Z + 0.15))

#: Output file names, by key.
FILE_NAMES = {
    "part": "demo_part.obj",
    "assembly": "demo_assembly.obj",
    "assembly_collision": "demo_assembly_collision.obj",
    "occluder": "demo_occluder.obj",
    "assembly_occluded": "demo_assembly_occluded.obj",
    "assembly_occluded_collision": "demo_assembly_occluded_collision.obj",
}


def _to_manifold(mesh: trimesh.Trimesh) -> manifold3d.Manifold:
    solid = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.ascontiguousarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.ascontiguousarray(mesh.faces, dtype=np.uint64),
        )
    )
    if solid.status() != manifold3d.Error.NoError:
        raise RuntimeError(f"manifold3d rejected a primitive: {solid.status()}")
    return solid


def _to_trimesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    mesh = solid.to_mesh64()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=True)


def _arc(centre: tuple[float, float], radius: float, deg0: float, deg1: float) -> list[list[float]]:
    """Points of a circular arc from deg0 to deg1 (both included), (r, z) profile coordinates."""
    angles = np.radians(np.linspace(deg0, deg1, _ARC_SEGMENTS + 1))
    return [[centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a)] for a in angles]


def _boss() -> manifold3d.Manifold:
    """The boss, revolved from its (r, z) profile: foot fillet, cylinder, rounded top edge."""
    z_low = _PLATE_THICKNESS / 2  # reach into the plate so that the union is well posed
    R, rf, rt = _BOSS_RADIUS, _BOSS_FOOT_FILLET, _BOSS_TOP_FILLET
    profile = [[0.0, z_low], [R + rf, z_low]]
    profile += _arc((R + rf, _PLATE_THICKNESS + rf), rf, 270.0, 180.0)  # concave foot fillet
    profile += _arc((R - rt, _BOSS_TOP_Z - rt), rt, 0.0, 90.0)  # convex top round
    profile += [[0.0, _BOSS_TOP_Z]]
    section = manifold3d.CrossSection([np.array(profile)])
    boss = manifold3d.Manifold.revolve(section, circular_segments=_ROUND_SEGMENTS)
    return boss.translate((_BOSS_CENTRE[0], _BOSS_CENTRE[1], 0.0))


def _base_plate() -> manifold3d.Manifold:
    """The part's base plate: a rectangle with one chamfered corner and rounded vertical edges."""
    hx, hy = _PLATE_SIZE[0] / 2, _PLATE_SIZE[1] / 2
    c = _CHAMFER_LEG
    outline = np.array([[-hx, -hy], [hx, -hy], [hx, hy - c], [hx - c, hy], [-hx, hy]])
    section = manifold3d.CrossSection([outline])
    r = _PLATE_CORNER_RADIUS
    n = 4 * _ARC_SEGMENTS
    section = section.offset(-r, manifold3d.JoinType.Round, circular_segments=n)
    section = section.offset(r, manifold3d.JoinType.Round, circular_segments=n)
    return manifold3d.Manifold.extrude(section, _PLATE_THICKNESS)


def make_part() -> trimesh.Trimesh:
    """Builds the part to inspect, in P.

    A 80 x 60 x 10 mm base plate with one chamfered corner (+x, +y), rounded vertical edges and four
    M5 through-holes, and an off-centre cylindrical boss (30 mm diameter, up to z = 50 mm) with a
    12 mm through-bore, a rounded top edge and a foot fillet. Nothing maps the part onto itself, so
    its pose is unique.

    Returns:
        A watertight mesh with outward normals, metres.
    """
    solid = _base_plate() + _boss()
    height = _BOSS_TOP_Z + 0.002
    for x, y in _HOLE_CENTRES:
        hole = manifold3d.Manifold.cylinder(height, _HOLE_RADIUS, circular_segments=_HOLE_SEGMENTS)
        solid -= hole.translate((x, y, -0.001))
    bore = manifold3d.Manifold.cylinder(height, _BORE_RADIUS, circular_segments=_ROUND_SEGMENTS)
    solid -= bore.translate((_BOSS_CENTRE[0], _BOSS_CENTRE[1], -0.001))
    return _to_trimesh(solid)


def box_piece(min_corner: tuple[float, ...], max_corner: tuple[float, ...]) -> trimesh.Trimesh:
    """An axis-aligned box between two (3,) corners (m), as a watertight mesh."""
    lo, hi = np.asarray(min_corner, dtype=float), np.asarray(max_corner, dtype=float)
    centre = trimesh.transformations.translation_matrix((lo + hi) / 2)
    return trimesh.creation.box(extents=hi - lo, transform=centre)


def assembly_pieces() -> list[trimesh.Trimesh]:
    """The assembly's convex primitives (boxes and a cylinder), in A, not unioned.

    Returns:
        One watertight convex mesh per piece: base plate, back wall, the two arms, roof, pillar.
    """
    pieces = [box_piece(lo, hi) for _, lo, hi in _ASSEMBLY_BOXES]
    (x, y), radius, (z0, z1) = _PILLAR
    pillar = trimesh.creation.cylinder(
        radius=radius,
        height=z1 - z0,
        sections=_PILLAR_SEGMENTS,
        transform=trimesh.transformations.translation_matrix((x, y, (z0 + z1) / 2)),
    )
    pieces.append(pillar)
    return pieces


def occluder_piece() -> trimesh.Trimesh:
    """The occluding box of the thesis' section 6.6, in A: 0.04 x 0.12 x 0.15 m on the base plate."""
    return box_piece(*_OCCLUDER_BOX)


def union(pieces: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Boolean union of watertight meshes (manifold3d).

    Args:
        pieces: watertight meshes, all in one frame.

    Returns:
        The union, a watertight mesh in the same frame.
    """
    solids = [_to_manifold(p) for p in pieces]
    return _to_trimesh(manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add))


def concatenate(pieces: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Concatenates meshes without merging them: each piece stays its own connected component."""
    return trimesh.util.concatenate(pieces)


def save_obj(mesh: trimesh.Trimesh, path: Path, *, comment: str) -> None:
    """Writes a mesh as a Wavefront OBJ with a fixed number format (identical bytes every run).

    Args:
        mesh: the mesh; its vertices are written in metres with 0.1 micrometre resolution.
        path: the output file.
        comment: one line written as a header comment.
    """
    lines = [f"# {comment}", f"# {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, metres"]
    vertices = np.round(np.asarray(mesh.vertices, dtype=np.float64), 7) + 0.0  # no "-0.0000000"
    lines += [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(mesh.faces)]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


def write_demo_scene(out_dir: Path) -> dict[str, Path]:
    """Generates the demo scene's meshes into ``out_dir``.

    Args:
        out_dir: output folder, created if missing.

    Returns:
        The written files by key (see `FILE_NAMES`): the part (in P), the assembly, its convex pieces,
        the occluder, the occluded assembly and its convex pieces (all in A).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    pieces = assembly_pieces()
    occluder = occluder_piece()
    meshes = {
        "part": (make_part(), "demo part, frame P (origin at the centre of the bottom face)"),
        "assembly": (union(pieces), "demo assembly without the part, frame A"),
        "assembly_collision": (concatenate(pieces), "demo assembly as convex pieces, frame A"),
        "occluder": (occluder, "demo occluder box, frame A"),
        "assembly_occluded": (union([*pieces, occluder]), "demo assembly with the occluder, frame A"),
        "assembly_occluded_collision": (
            concatenate([*pieces, occluder]),
            "demo assembly with the occluder as convex pieces, frame A",
        ),
    }
    written = {}
    for key, (mesh, comment) in meshes.items():
        path = out_dir / FILE_NAMES[key]
        save_obj(mesh, path, comment=f"bestview_drake {comment}")
        _log.info("wrote %s (%d faces)", path, len(mesh.faces))
        written[key] = path
    return written


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m bestview_drake.demo_scene OUT_DIR``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path, help="folder for the OBJ files, e.g. scenes/meshes")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    write_demo_scene(args.out_dir)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
