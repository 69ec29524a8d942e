"""Two more part shapes for the matching benchmark, and scenarios that mount them in the demo cell.

Both are built from exact primitives with manifold3d, in a frame P whose origin is the centre of the
part's bottom face (like the demo part), metres, and neither maps onto itself by a rotation:

- "angle_bracket": an L-shaped bracket (70 x 50 mm base leg and a 45 mm upright leg, 8 mm thick)
  with an off-centre triangular rib, a hole in each leg and a chamfered corner: flat faces and sharp
  edges.
- "valve_body": a horizontal cylinder (36 mm diameter, 84 mm long) with an axial bore on a
  60 x 36 mm foot, an off-centre vertical boss and a cut corner of the foot: curved faces.

`write_scenarios(out_dir)` writes each mesh and a scenario that is scenes/demo.yaml with the part
replaced (same assembly, same mounting spot, a different yaw).
"""

from __future__ import annotations

import re
from pathlib import Path

import manifold3d
import numpy as np
import trimesh

from bestview_drake.demo_scene import save_obj
from bestview_drake.paths import SCENES_DIR

_SEGMENTS = 48


def _mesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    mesh = solid.to_mesh64()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts), process=True)


def _box(lo, hi) -> manifold3d.Manifold:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return manifold3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def _cylinder_z(radius: float, z0: float, z1: float, x: float, y: float) -> manifold3d.Manifold:
    return manifold3d.Manifold.cylinder(z1 - z0, radius, circular_segments=_SEGMENTS).translate((x, y, z0))


def angle_bracket() -> trimesh.Trimesh:
    """The L-shaped bracket, in P (see the module docstring)."""
    solid = _box((-0.035, -0.025, 0.0), (0.035, 0.025, 0.008)) + _box((-0.035, -0.025, 0.0), (-0.027, 0.025, 0.045))
    rib = manifold3d.CrossSection([np.array([[0.0, 0.0], [0.030, 0.0], [0.0, 0.032]])])
    # The rib's profile lies in x-z: extrude along z, then turn it up (y -> z) and move it off centre.
    rib = manifold3d.Manifold.extrude(rib, 0.006).rotate((90.0, 0.0, 0.0)).translate((-0.027, 0.012, 0.008))
    solid += rib
    solid -= _cylinder_z(0.004, -0.001, 0.010, 0.015, -0.010)
    hole = manifold3d.Manifold.cylinder(0.012, 0.005, circular_segments=_SEGMENTS).rotate((0.0, 90.0, 0.0))
    solid -= hole.translate((-0.037, -0.010, 0.028))
    corner = manifold3d.Manifold.cube((0.03, 0.03, 0.02)).rotate((0.0, 0.0, 45.0)).translate((0.035, -0.046, -0.005))
    solid -= corner
    return _mesh(solid)


def valve_body() -> trimesh.Trimesh:
    """The valve body, in P (see the module docstring)."""
    axis_z, radius = 0.026, 0.018
    body = manifold3d.Manifold.cylinder(0.084, radius, circular_segments=_SEGMENTS).rotate((0.0, 90.0, 0.0))
    solid = body.translate((-0.042, 0.0, axis_z)) + _box((-0.030, -0.018, 0.0), (0.030, 0.018, 0.010))
    solid += _cylinder_z(0.010, axis_z, 0.058, 0.016, 0.0)
    bore = manifold3d.Manifold.cylinder(0.090, 0.010, circular_segments=_SEGMENTS).rotate((0.0, 90.0, 0.0))
    solid -= bore.translate((-0.045, 0.0, axis_z))
    solid -= _cylinder_z(0.005, 0.030, 0.060, 0.016, 0.0)
    solid -= _box((0.020, 0.008, -0.001), (0.031, 0.019, 0.011))
    return _mesh(solid)


#: name -> (builder, yaw of the part on the mounting spot, degrees).
PARTS = {"angle_bracket": (angle_bracket, -20.0), "valve_body": (valve_body, 60.0)}


def write_scenarios(out_dir: Path) -> dict[str, Path]:
    """Writes each extra part's mesh and scenario into out_dir; returns the scenario files by name."""
    out_dir.mkdir(parents=True, exist_ok=True)
    demo = (SCENES_DIR / "demo.yaml").read_text()
    scenarios = {}
    for name, (build, yaw) in PARTS.items():
        mesh_path = (out_dir / f"{name}.obj").resolve()
        save_obj(build(), mesh_path, comment=f"bench/matching part {name}, frame P, metres")
        text = demo.replace("meshes/demo_part.obj", str(mesh_path))
        text = re.sub(r"rotation: !Rpy \{deg: \[0\.0, 0\.0, 30\.0\]\}", f"rotation: !Rpy {{deg: [0.0, 0.0, {yaw}]}}", text)
        for key in ("file: meshes/", "collision_file: meshes/"):
            text = text.replace(key, key.replace("meshes/", f"{SCENES_DIR}/meshes/"))
        path = out_dir / f"{name}.yaml"
        path.write_text(text)
        scenarios[name] = path
    return scenarios
