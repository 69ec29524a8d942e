"""Two more part shapes for the matching benchmark, and scenarios that mount them in the demo cell.

Both come from the package's part library (bestview_drake/suite/parts.py, shared with the scene
suite), built from exact primitives with manifold3d, in a frame P whose origin is the centre of
the part's bottom face (like the demo part), metres, and neither maps onto itself by a rotation:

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

from bestview_drake.demo_scene import save_obj
from bestview_drake.paths import SCENES_DIR
from bestview_drake.suite.parts import angle_bracket, valve_body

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
