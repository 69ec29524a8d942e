"""load_mesh: formats, unit conversion, and messages that name the YAML file and field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from bestview_drake.errors import MeshError
from bestview_drake.io.meshes import load_mesh

SOURCE = Path("scenes/demo.yaml")


def _box_file(path: Path, extents) -> Path:
    trimesh.creation.box(extents=extents).export(path)
    return path


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb"])
def test_loads_formats_and_converts_millimetres(tmp_path, suffix):
    path = _box_file(tmp_path / f"part{suffix}", (80.0, 60.0, 50.0))
    mesh = load_mesh(path, units="mm", field="part.file", source=SOURCE)
    np.testing.assert_allclose(mesh.extents, [0.080, 0.060, 0.050])
    assert len(mesh.faces) == 12


def test_millimetre_mesh_declared_as_metres(tmp_path):
    path = _box_file(tmp_path / "x.stl", (80.0, 60.0, 50.0))
    with pytest.raises(MeshError) as info:
        load_mesh(path, units="m", field="part.file", source=SOURCE)
    message = str(info.value)
    assert message.startswith(f"{SOURCE}: part.file '{path}' is 111.8 m across with units 'm'")
    assert message.endswith("it looks like millimetres; set part.units: mm")


def test_metre_mesh_declared_as_millimetres(tmp_path):
    path = _box_file(tmp_path / "x.obj", (0.080, 0.060, 0.050))
    with pytest.raises(MeshError) as info:
        load_mesh(path, units="mm", field="scene.file", source=SOURCE)
    message = str(info.value)
    assert f"{SOURCE}: scene.file '{path}' is 0.00011 m across with units 'mm'" in message
    assert message.endswith("it looks like metres; set scene.units: m")


def test_implausible_size_in_any_units(tmp_path):
    path = _box_file(tmp_path / "dust.stl", (1e-6, 1e-6, 1e-6))
    expected = r"expected between 0.005 m and 10.0 m across; check the file and part.units"
    with pytest.raises(MeshError, match=expected):
        load_mesh(path, units="m", field="part.file", source=None)


def test_unknown_units(tmp_path):
    path = _box_file(tmp_path / "x.stl", (0.08, 0.06, 0.05))
    with pytest.raises(MeshError, match=r"demo.yaml: part.units is 'cm'.*expected one of 'm', 'mm'"):
        load_mesh(path, units="cm", field="part.file", source=SOURCE)


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("empty.obj", "", r"is empty \(0 bytes\): expected an OBJ mesh"),
        ("notes.obj", "just some text\nand more\n", "holds no triangles"),
        ("notes.stl", "just some text\n", "is not an STL file .neither ASCII 'solid' nor a binary STL of its size"),
        ("notes.txt", "just some text\n", "has the extension '.txt': expected a mesh file"),
    ],
)
def test_not_a_mesh(tmp_path, name, content, expected):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(MeshError, match=rf"demo.yaml: part.file '.*{name}' {expected}"):
        load_mesh(path, units="m", field="part.file", source=SOURCE)


def test_missing_file(tmp_path):
    with pytest.raises(MeshError, match=r"scene.file '.*gone.stl' does not exist"):
        load_mesh(tmp_path / "gone.stl", units="m", field="scene.file", source=SOURCE)
