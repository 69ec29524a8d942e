"""Procedural assemblies (issue 27): several parts on one fixture, each judged by its own verdict.

    python -m bestview_drake.suite.assemblies scenes/assembly

writes, for each assembly of `ASSEMBLIES`,

- meshes/<part>.obj: each part's mesh in its frame P (one file for all the copies of a part);
- meshes/<assembly>_fixture.obj and meshes/<assembly>_fixture_collision.obj: the fixture (the
  scene) unioned for rendering, and its convex boxes, one connected component each;
- <assembly>.yaml: the scenario with `parts:` (the demo's sensor, robot and reachability);
- <assembly>_truth.yaml: every part where it should be (the correct mounting);
- <assembly>_wrong_truth.yaml: the first part shifted 4 mm, the second missing, the third turned
  20 degrees about its axis (the wrong mountings), the rest correct; the tolerances
  (`TOLERANCES`) lie below both.

The assemblies:

- `bracket_bolts`: a 200 x 120 mm bracket plate with a 60 mm rib along its middle and four
  tab-washer bolts at its corners, each turned its own way (the tab makes a bolt's turn about its
  axis visible); the rib hides the two bolts behind it from one side.
- `housing_connectors`: a 180 x 100 x 60 mm housing with three pin connectors: two on its top,
  turned 0 and 90 degrees, and one on its front face (`suite.parts.pin_connector`: the fourth pin
  tells a half turn apart, so the connectors are near-symmetric).

- `housing_six_connectors`: a 240 x 120 x 60 mm housing with six pin connectors: four on its top,
  each turned its own way, one on its front face (-y) and one on its end facing the robot (-x).
- `tote_parts`: twelve parts of the library (`suite.parts`) on the floor of a 380 x 280 mm tote
  with 70 mm walls, in three rows of four: the walls hide the parts along them from low views, the
  two bottles (86-90 mm high) hide the connector between them from the side, and seven of them
  are near-symmetric (a half turn maps them onto themselves but for one small feature).

Every part sits on its fixture's surface (touching, not overlapping), and the numbers are written
with fixed formats, so two runs give identical bytes.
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

from bestview_drake.demo_scene import box_piece, concatenate, save_obj, union
from bestview_drake.suite.generate import CELL_YAML
from bestview_drake.suite.parts import PARTS, pin_connector, to_trimesh

_log = logging.getLogger(__name__)

#: The fixture's origin A in the world, metres (the demo's: 0.5 m in front of the Panda).
X_WA_TRANSLATION = (0.5, 0.0, 0.0)
_SEGMENTS = 48


def tab_bolt() -> trimesh.Trimesh:
    """A bolt as it stands on a plate (an M20): a 36 mm washer 3 mm thick with a 14 x 8 mm lock tab
    along +x (its tip 30 mm from the axis), a hexagonal head 30 mm across corners and 12 mm high,
    and a 20 mm stud end 8 mm above the head. Frame P: the axis is z, the washer's bottom at z = 0.
    (A 24 mm bolt at 0.5 m gives the matcher too few points to pin its pose down: its score's
    constraint test flips with the noise.)"""
    washer = manifold3d.Manifold.cylinder(0.003, 0.018, circular_segments=_SEGMENTS)
    tab = manifold3d.Manifold.cube((0.014, 0.008, 0.003)).translate((0.016, -0.004, 0.0))
    head = manifold3d.Manifold.cylinder(0.012, 0.015, circular_segments=6).translate((0.0, 0.0, 0.003))
    stud = manifold3d.Manifold.cylinder(0.008, 0.010, circular_segments=_SEGMENTS).translate((0.0, 0.0, 0.015))
    return to_trimesh(washer + tab + head + stud)


#: The parts' meshes by file stem: the tab bolt and the part library's.
MESHES = {"tab_bolt": tab_bolt, "pin_connector": pin_connector,
          **{name: part.build for name, part in PARTS.items() if name != "pin_connector"}}


@dataclass(frozen=True)
class PlacedPart:
    """A part of an assembly: its name, its mesh's stem, its pose in A (x, y, z m; roll, pitch, yaw deg)."""

    name: str
    mesh: str
    pose_A: tuple[float, float, float, float, float, float]


#: The parts' tolerances by mesh (translation mm, rotation deg): a small part's turn is seen less
#: well than its shift (a 24 mm bolt's detectable turn was 1.5-7 degrees where its shift was 0.5-1 mm).
#: The library's larger parts (50-90 mm) show their turn better: 4 degrees.
TOLERANCES = {"tab_bolt": (2.0, 8.0), "pin_connector": (2.0, 6.0),
              **{name: (2.0, 4.0) for name in PARTS if name != "pin_connector"}}
#: The wrong mounting's shift (mm) and turn (degrees), beyond every tolerance.
WRONG_SHIFT_MM, WRONG_TURN_DEG = 4.0, 20.0


@dataclass(frozen=True)
class Assembly:
    """An assembly: its fixture's boxes in A (min corner, max corner, m) and its parts."""

    name: str
    description: str
    boxes: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]
    parts: tuple[PlacedPart, ...]


ASSEMBLIES = (
    Assembly(
        "bracket_bolts", "a bracket plate with a rib and four tab-washer bolts",
        boxes=(((-0.10, -0.06, 0.0), (0.10, 0.06, 0.010)),      # the plate
               ((-0.08, -0.005, 0.010), (0.08, 0.005, 0.070))),  # the rib along x
        parts=(PlacedPart("bolt_1", "tab_bolt", (-0.065, -0.035, 0.010, 0, 0, 20)),
               PlacedPart("bolt_2", "tab_bolt", (0.065, -0.035, 0.010, 0, 0, 110)),
               PlacedPart("bolt_3", "tab_bolt", (0.065, 0.035, 0.010, 0, 0, 200)),
               PlacedPart("bolt_4", "tab_bolt", (-0.065, 0.035, 0.010, 0, 0, 290))),
    ),
    Assembly(
        "housing_connectors", "a housing with two connectors on top and one on its front face",
        boxes=(((-0.09, -0.05, 0.0), (0.09, 0.05, 0.060)),),
        parts=(PlacedPart("conn_top_a", "pin_connector", (-0.045, 0.0, 0.060, 0, 0, 0)),
               PlacedPart("conn_top_b", "pin_connector", (0.045, 0.010, 0.060, 0, 0, 90)),
               # on the front face (-y of A, towards the robot's... right side): P's z along -y of A
               PlacedPart("conn_front", "pin_connector", (0.0, -0.050, 0.030, 90, 0, 0))),
    ),
    Assembly(
        "housing_six_connectors", "a housing with four connectors on top, one on its front face and one on its end",
        boxes=(((-0.12, -0.06, 0.0), (0.12, 0.06, 0.060)),),
        parts=(PlacedPart("conn_1", "pin_connector", (-0.075, -0.030, 0.060, 0, 0, 0)),
               PlacedPart("conn_2", "pin_connector", (0.000, 0.030, 0.060, 0, 0, 90)),
               PlacedPart("conn_3", "pin_connector", (0.075, -0.030, 0.060, 0, 0, 180)),
               PlacedPart("conn_4", "pin_connector", (0.075, 0.033, 0.060, 0, 0, 270)),
               # on the front face (-y of A): P's z along -y of A
               PlacedPart("conn_front", "pin_connector", (-0.040, -0.060, 0.030, 90, 0, 0)),
               # on the end facing the robot (-x of A): P's z along -x of A, its pins' row vertical
               PlacedPart("conn_end", "pin_connector", (-0.120, 0.0, 0.030, 0, -90, 0))),
    ),
    Assembly(
        "tote_parts", "twelve library parts on the floor of a tote with 70 mm walls",
        boxes=(((-0.196, -0.146, 0.0), (0.196, 0.146, 0.006)),      # the floor
               ((-0.196, -0.146, 0.006), (0.196, -0.140, 0.076)),   # the walls: front (-y),
               ((-0.196, 0.140, 0.006), (0.196, 0.146, 0.076)),     # back (+y),
               ((-0.196, -0.140, 0.006), (-0.190, 0.140, 0.076)),   # near the robot (-x),
               ((0.190, -0.140, 0.006), (0.196, 0.140, 0.076))),    # far (+x)
        parts=(PlacedPart("keyed_flange", "keyed_flange", (-0.1425, -0.093, 0.006, 0, 0, 15)),
               PlacedPart("plate", "demo_part", (-0.0475, -0.093, 0.006, 0, 0, 0)),
               PlacedPart("valve", "valve_body", (0.0475, -0.093, 0.006, 0, 0, 90)),
               PlacedPart("bracket", "angle_bracket", (0.1425, -0.093, 0.006, 0, 0, 180)),
               PlacedPart("bottle_tab", "tabbed_bottle", (-0.1425, 0.0, 0.006, 0, 0, 0)),
               PlacedPart("connector_a", "pin_connector", (-0.0475, 0.0, 0.006, 0, 0, 0)),
               PlacedPart("bottle_nozzle", "nozzle_bottle", (0.0475, 0.0, 0.006, 0, 0, 45)),
               PlacedPart("block", "chamfered_block", (0.1425, 0.0, 0.006, 0, 0, 90)),
               PlacedPart("cylinder", "keyed_cylinder", (-0.1425, 0.093, 0.006, 0, 0, 30)),
               PlacedPart("oval", "tabbed_oval", (-0.0475, 0.093, 0.006, 0, 0, 0)),
               PlacedPart("connector_b", "pin_connector", (0.0475, 0.093, 0.006, 0, 0, 90)),
               PlacedPart("bolt", "tab_bolt", (0.1425, 0.093, 0.006, 0, 0, 60))),
    ),
)


def _pose_yaml(pose: tuple[float, ...]) -> str:
    x, y, z, roll, pitch, yaw = pose
    return (f"{{translation: [{x + 0.0:.4f}, {y + 0.0:.4f}, {z + 0.0:.4f}], "
            f"rotation: !Rpy {{deg: [{roll + 0.0:.2f}, {pitch + 0.0:.2f}, {yaw + 0.0:.2f}]}}}}")


def world_pose(pose_A: tuple[float, ...]) -> tuple[float, ...]:
    """A pose in A as a pose in W (A is translated only)."""
    x, y, z, *rpy = pose_A
    ax, ay, az = X_WA_TRANSLATION
    return (x + ax, y + ay, z + az, *rpy)


def _wrong(assembly: Assembly) -> dict[str, tuple[bool, tuple[float, ...] | None, str]]:
    """The wrong mounting: the first part shifted WRONG_SHIFT_MM along x of A, the second missing, the
    third turned WRONG_TURN_DEG about its own z; by name: (present, pose in W or None, what)."""
    first, second, third = assembly.parts[:3]
    x, y, z, r, p, yaw = world_pose(first.pose_A)
    R = _rpy_matrix(third.pose_A[3:]) @ _rpy_matrix((0.0, 0.0, WRONG_TURN_DEG))  # about the part's own z
    return {first.name: (True, (x + WRONG_SHIFT_MM / 1000, y, z, r, p, yaw), f"shifted {WRONG_SHIFT_MM:g} mm along x"),
            second.name: (False, None, "missing"),
            third.name: (True, (*world_pose(third.pose_A)[:3], *_matrix_rpy(R)),
                         f"turned {WRONG_TURN_DEG:g} deg about its axis")}


def _rpy_matrix(rpy_deg) -> np.ndarray:
    r, p, y = np.radians(rpy_deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx  # Drake's RollPitchYaw: R = Rz(y) Ry(p) Rx(r)


def _matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    pitch = math.asin(-max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return tuple(round(math.degrees(a), 2) for a in (roll, pitch, yaw))


def scenario_text(assembly: Assembly) -> str:
    parts = "\n".join(f"  - {{name: {p.name}, file: meshes/{p.mesh}.obj, X_WP: {_pose_yaml(world_pose(p.pose_A))},\n"
                      f"     tolerance: {{translation_mm: {TOLERANCES[p.mesh][0]:.1f}, "
                      f"rotation_deg: {TOLERANCES[p.mesh][1]:.1f}}}}}" for p in assembly.parts)
    ax, ay, az = X_WA_TRANSLATION
    return f"""\
# Assembly {assembly.name}: {assembly.description} ({len(assembly.parts)} parts).
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/{assembly.name}_fixture.obj
  collision_file: meshes/{assembly.name}_fixture_collision.obj   # {len(assembly.boxes)} convex pieces
  units: m
  X_WA: {{translation: [{ax:.4f}, {ay:.4f}, {az:.4f}]}}
parts:
{parts}
view_sphere:          # closer than the demo's 0.5 m: the parts are small
  radius: 0.4
  phi_deg: [5.0, 90.0]
  theta_deg: [-150.0, 150.0]
{CELL_YAML}"""


def truth_text(assembly: Assembly, wrong: bool) -> str:
    if not wrong:
        return (f"# The real {assembly.name}, every part where it should be (the correct mounting).\n"
                "# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.\n"
                "parts: []\nseed: 1\n")
    lines = [f"# The real {assembly.name}, mounted wrong: "
             + "; ".join(f"{name} {what}" for name, (_, _, what) in _wrong(assembly).items()) + ".",
             "# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.",
             "parts:"]
    for name, (present, pose, _) in _wrong(assembly).items():
        lines.append(f"  - {{name: {name}, present: false}}" if not present
                     else f"  - {{name: {name}, X_WP: {_pose_yaml(pose)}}}")
    return "\n".join(lines) + "\nseed: 1\n"


def write_assembly(assembly: Assembly, out_dir: Path) -> dict[str, Path]:
    """Writes one assembly's meshes, scenario and truths into out_dir; returns the files by key."""
    meshes = out_dir / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    files = {"scenario": out_dir / f"{assembly.name}.yaml", "truth": out_dir / f"{assembly.name}_truth.yaml",
             "wrong_truth": out_dir / f"{assembly.name}_wrong_truth.yaml",
             "fixture": meshes / f"{assembly.name}_fixture.obj",
             "collision": meshes / f"{assembly.name}_fixture_collision.obj"}
    for stem in sorted({p.mesh for p in assembly.parts}):
        files[stem] = meshes / f"{stem}.obj"
        save_obj(MESHES[stem](), files[stem], comment=f"bestview_drake assembly part {stem}, frame P")
    pieces = [box_piece(lo, hi) for lo, hi in assembly.boxes]
    save_obj(union(pieces), files["fixture"], comment=f"bestview_drake assembly {assembly.name}: fixture, frame A")
    save_obj(concatenate(pieces), files["collision"],
             comment=f"bestview_drake assembly {assembly.name}: fixture's convex pieces, frame A")
    files["scenario"].write_text(scenario_text(assembly), encoding="ascii")
    files["truth"].write_text(truth_text(assembly, wrong=False), encoding="ascii")
    files["wrong_truth"].write_text(truth_text(assembly, wrong=True), encoding="ascii")
    return files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bestview_drake.suite.assemblies",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path, help="folder for the scenarios and meshes (scenes/assembly)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    for assembly in ASSEMBLIES:
        files = write_assembly(assembly, args.out_dir)
        _log.info("%s: %s", assembly.name, files["scenario"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
