"""The Franka Emika Panda from the pip package `example-robot-data`, made Drake-readable.

Drake reads neither STL nor COLLADA, so at first use the arm's meshes are converted to OBJ
(trimesh + pycollada) and a URDF that points at them is written into a cache folder. The
Franka Hand and its fingers are left out: the camera flange replaces the gripper on
`panda_link8`, whose frame is the end-effector frame E of the thesis (equation 4.5). The visual
meshes are decimated to a tenth (`decimate`); the collision meshes are kept as they are.

The SRDF's `disable_collisions` pairs are read by `srdf_disabled_pairs` and applied as
collision filters by the station builder.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
import tempfile
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.errors import BestviewError
from bestview_drake.paths import cache_dir as cache_root

_log = logging.getLogger(__name__)

ARM_LINKS = tuple(f"panda_link{i}" for i in range(9))
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
END_EFFECTOR_LINK = "panda_link8"
# Bumped whenever the conversion below changes, so that old caches are not reused.
_CONVERSION_VERSION = "6"
#: The COLLADA visuals have 127k triangles (30 MB of OBJ), which Meshcat sends to every browser
#: that connects; a tenth of them (about 1.2 MB) keeps the arm's outline.
VISUAL_FACE_FRACTION = 0.1
VISUAL_MIN_FACES = 200


def default_cache_dir() -> Path:
    """The folder where converted models are cached: $BESTVIEW_CACHE or ~/.cache/bestview_drake."""
    return cache_root()


def panda_description_dir() -> Path:
    """The `panda_description` folder inside the installed example-robot-data package."""
    import sysconfig

    candidates = [
        Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data",
        Path(sysconfig.get_paths()["platlib"]) / "cmeel.prefix" / "share" / "example-robot-data",
    ]
    for root in candidates:
        path = root / "robots" / "panda_description"
        if (path / "urdf" / "panda.urdf").exists():
            return path
    raise BestviewError(
        "The Panda model was not found: install the pip package 'example-robot-data' "
        f"(looked in {', '.join(str(c) for c in candidates)})"
    )


def srdf_disabled_pairs(srdf_file: Path | None = None) -> list[tuple[str, str]]:
    """The link pairs whose collisions the SRDF disables, restricted to the arm's links."""
    srdf_file = srdf_file or panda_description_dir() / "srdf" / "panda.srdf"
    root = ET.parse(srdf_file).getroot()
    pairs = []
    for element in root.iter("disable_collisions"):
        a, b = element.get("link1"), element.get("link2")
        if a in ARM_LINKS and b in ARM_LINKS:
            pairs.append((a, b))
    return pairs


def panda_urdf(cache_dir: Path | None = None) -> Path:
    """Returns the path of a Drake-readable Panda arm URDF, converting the meshes at first use.

    The conversion is written into a temporary folder and renamed into place, so an interrupted
    first run never leaves a half-written cache.
    """
    source = panda_description_dir()
    urdf_in = source / "urdf" / "panda.urdf"
    key = hashlib.sha256(urdf_in.read_bytes() + _CONVERSION_VERSION.encode()).hexdigest()[:16]
    out_dir = (cache_dir or default_cache_dir()) / f"panda_{key}"
    urdf_out = out_dir / "panda_arm.urdf"
    if urdf_out.exists():
        return urdf_out
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    _log.info("Converting the Panda meshes to OBJ into %s (first use only)", out_dir)
    tmp_dir = Path(tempfile.mkdtemp(prefix=".panda_", dir=out_dir.parent))
    try:
        _write_arm_urdf(urdf_in, source / "meshes", tmp_dir)
        try:
            tmp_dir.rename(out_dir)
        except OSError:  # Another process finished first: use its copy.
            shutil.rmtree(tmp_dir, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp_dir, ignore_errors=True)
        raise
    return urdf_out


def _write_arm_urdf(urdf_in: Path, mesh_dir: Path, out_dir: Path) -> None:
    """Writes the arm-only URDF with OBJ meshes into out_dir."""
    tree = ET.parse(urdf_in)
    robot = tree.getroot()
    for child in list(robot):
        if child.tag == "link" and child.get("name") not in ARM_LINKS:
            robot.remove(child)
        elif child.tag == "joint" and child.find("child").get("link") not in ARM_LINKS:
            robot.remove(child)
    for joint in robot.findall("joint"):
        for unsupported in joint.findall("safety_controller"):  # Drake ignores it noisily.
            joint.remove(unsupported)
    for link in robot.findall("link"):
        name = link.get("name")
        stem = name.replace("panda_", "")
        for collision in link.findall("collision"):
            mesh = collision.find("geometry/mesh")
            obj = out_dir / f"{stem}_collision.obj"
            trimesh.load(mesh_dir / "collision" / f"{stem}.stl", force="mesh").export(obj)
            mesh.set("filename", obj.name)
        for visual in link.findall("visual"):
            link.remove(visual)
            for index, (rgba, obj) in enumerate(_convert_visual(mesh_dir / "visual" / f"{stem}.dae", out_dir, stem)):
                element = ET.SubElement(link, "visual", name=f"{stem}_visual_{index}")
                ET.SubElement(ET.SubElement(element, "geometry"), "mesh", filename=obj.name)
                material = ET.SubElement(element, "material", name=f"{stem}_color_{index}")
                ET.SubElement(material, "color", rgba=" ".join(f"{c:.3f}" for c in rgba))
    tree.write(out_dir / "panda_arm.urdf")


def _convert_visual(dae_file: Path, out_dir: Path, stem: str) -> list[tuple[np.ndarray, Path]]:
    """Splits a COLLADA visual into one OBJ per colour; returns (rgba in [0,1], OBJ path) pairs."""
    scene = trimesh.load(dae_file)
    by_color: dict[tuple, list[trimesh.Trimesh]] = defaultdict(list)
    for mesh in scene.dump():
        material = getattr(mesh.visual, "material", None)
        color = getattr(material, "main_color", None)
        rgba = tuple(int(c) for c in (color if color is not None else (200, 200, 200, 255)))
        by_color[rgba].append(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    outputs = []
    for index, (rgba, meshes) in enumerate(sorted(by_color.items())):
        obj = out_dir / f"{stem}_visual_{index}.obj"
        mesh = decimate(trimesh.util.concatenate(meshes), VISUAL_FACE_FRACTION, VISUAL_MIN_FACES)
        mesh.export(obj, include_normals=True, include_color=False, include_texture=False)
        outputs.append((np.array(rgba) / 255.0, obj))
    return outputs


def decimate(mesh: trimesh.Trimesh, fraction: float, min_faces: int) -> trimesh.Trimesh:
    """Quadric edge-collapse decimation (open3d) to `fraction` of the faces, at least `min_faces`.

    Duplicated vertices are merged first; normals are smoothed across edges sharper than 30 deg
    only, so that flat faces stay flat.
    """
    import open3d as o3d

    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces)  # merges duplicated vertices
    target = max(int(len(mesh.faces) * fraction), min_faces)
    if target < len(mesh.faces):
        simple = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(mesh.vertices), o3d.utility.Vector3iVector(mesh.faces)
        ).simplify_quadric_decimation(target)
        mesh = trimesh.Trimesh(np.asarray(simple.vertices), np.asarray(simple.triangles))
    return trimesh.graph.smooth_shade(mesh, angle=np.radians(30.0))
