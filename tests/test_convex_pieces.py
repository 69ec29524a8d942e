"""Convex pieces for Drake collision: components kept as they are, CoACD for the rest, a cache."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bestview_drake import demo_scene
from bestview_drake.errors import MeshError
from bestview_drake.paths import SCENES_DIR
from bestview_drake.station import convex_pieces as cp

ASSEMBLY_COLLISION = SCENES_DIR / "meshes" / "demo_assembly_collision.obj"


def _u_mesh() -> trimesh.Trimesh:
    """A U of three 20 mm thick boxes, 0.1 m across, as one watertight (non-convex) solid."""
    boxes = [
        ((0.0, 0.0, 0.0), (0.1, 0.02, 0.1)),
        ((0.0, 0.0, 0.0), (0.02, 0.1, 0.1)),
        ((0.08, 0.0, 0.0), (0.1, 0.1, 0.1)),
    ]
    return demo_scene.union([demo_scene.box_piece(lo, hi) for lo, hi in boxes])


def _load(path: Path) -> trimesh.Trimesh:
    return trimesh.load(path, force="mesh")


def _assert_convex(mesh: trimesh.Trimesh) -> None:
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(mesh.convex_hull.volume, rel=1e-6)


@pytest.fixture(scope="module")
def u_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("u") / "u.obj"
    _u_mesh().export(path)
    return path


@pytest.fixture(scope="module")
def u_decomposed(u_file, tmp_path_factory):
    """(cache dir, pieces, seconds) of the first CoACD decomposition of the U."""
    cache = tmp_path_factory.mktemp("cache")
    start = time.perf_counter()
    pieces = cp.convex_pieces(u_file, cache)
    return cache, pieces, time.perf_counter() - start


def test_convex_components_are_used_directly(tmp_path, monkeypatch):
    monkeypatch.setattr(cp, "_coacd_pieces", lambda *a: pytest.fail("CoACD ran on convex pieces"))
    pieces = cp.convex_pieces(ASSEMBLY_COLLISION, tmp_path)
    expected = demo_scene.assembly_pieces()
    assert len(pieces) == len(expected) == 6
    meshes = [_load(p) for p in pieces]
    for mesh in meshes:
        _assert_convex(mesh)
    volumes = sorted(m.volume for m in meshes)
    assert volumes == pytest.approx(sorted(m.volume for m in expected), rel=1e-5)


def test_non_convex_mesh_goes_through_coacd(u_decomposed, u_file):
    _, pieces, _ = u_decomposed
    assert not cp.is_convex(_load(u_file))
    assert len(pieces) >= 2
    meshes = [_load(p) for p in pieces]
    for mesh in meshes:
        _assert_convex(mesh)
    # Together the pieces cover the U, not its hull (a single hull would be 0.001 m^3).
    total = sum(m.volume for m in meshes)
    assert total == pytest.approx(_load(u_file).volume, rel=0.15)


def test_cache_is_reused(u_decomposed, u_file, monkeypatch):
    cache, pieces, first_s = u_decomposed
    monkeypatch.setattr(cp, "_coacd_pieces", lambda *a: pytest.fail("the cache was not used"))
    start = time.perf_counter()
    again = cp.convex_pieces(u_file, cache)
    second_s = time.perf_counter() - start
    assert again == pieces
    assert second_s < 0.2 and second_s < first_s / 5, (first_s, second_s)
    # One entry, no temporary folder left behind.
    assert [p.name for p in cache.iterdir()] == [pieces[0].parent.name]


def test_cache_key_depends_on_parameters(u_file, tmp_path):
    hull = cp.convex_pieces(u_file, tmp_path, decompose=False)
    assert len(hull) == 1
    assert _load(hull[0]).volume == pytest.approx(0.001, rel=1e-6)
    scaled = cp.convex_pieces(u_file, tmp_path, decompose=False, scale=1000.0)
    assert scaled[0].parent != hull[0].parent
    np.testing.assert_allclose(_load(scaled[0]).extents, [100.0, 100.0, 100.0])


def test_interrupted_run_leaves_no_cache_entry(u_file, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(trimesh.Trimesh, "export", broken)
    with pytest.raises(KeyboardInterrupt):
        cp.convex_pieces(u_file, tmp_path, decompose=False)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    assert len(cp.convex_pieces(u_file, tmp_path, decompose=False)) == 1


def test_open_convex_component_counts_as_convex():
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2])  # one side missing
    assert not open_box.is_watertight
    assert cp.is_convex(open_box)
    u = _u_mesh()
    assert not cp.is_convex(trimesh.Trimesh(u.vertices, u.faces[:-1]))


def test_missing_file_raises_mesh_error(tmp_path):
    with pytest.raises(MeshError, match="nothing.obj' does not exist"):
        cp.convex_pieces(tmp_path / "nothing.obj", tmp_path / "cache")


@pytest.mark.parametrize("content", ["", "this is not a mesh\n"])
def test_empty_or_text_file_raises_mesh_error(tmp_path, content):
    path = tmp_path / "bad.obj"
    path.write_text(content)
    with pytest.raises(MeshError, match="bad.obj"):
        cp.convex_pieces(path, tmp_path / "cache")


def test_logs_the_decomposition(u_file, tmp_path, caplog):
    caplog.set_level(logging.INFO, logger=cp.__name__)
    cp.convex_pieces(u_file, tmp_path, decompose=False)
    assert "convex pieces written" in caplog.text


def test_flat_components_are_left_out(tmp_path):
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    sheet = trimesh.Trimesh([[1, 0, 0], [1.1, 0, 0], [1, 0.1, 0]], [[0, 1, 2]])
    path = tmp_path / "box_and_sheet.obj"
    trimesh.util.concatenate([box, sheet]).export(path)
    assert len(cp.convex_pieces(path, tmp_path / "cache")) == 1
    sheet.export(tmp_path / "sheet.obj")
    with pytest.raises(MeshError, match="sheet.obj' has no component with a volume"):
        cp.convex_pieces(tmp_path / "sheet.obj", tmp_path / "cache")


def test_an_entry_written_meanwhile_by_another_process_is_used_not_deleted(tmp_path, monkeypatch):
    # Two planner processes on a cold cache: both miss, both decompose; the second to finish must
    # keep the first one's entry (the first is reading its files), not replace it.
    boxes = trimesh.util.concatenate([trimesh.creation.box(extents=(0.1, 0.1, 0.1)),
                                      trimesh.creation.box(extents=(0.1, 0.1, 0.1),
                                                           transform=trimesh.transformations.translation_matrix((0.3, 0, 0)))])
    mesh_file = tmp_path / "two_boxes.obj"
    boxes.export(mesh_file)
    first = cp.convex_pieces(mesh_file, tmp_path / "cache")
    stamps = [p.stat().st_mtime_ns for p in first]
    real = cp._read_cache
    calls = []

    def miss_once(entry):  # the second process's first look finds nothing yet
        calls.append(entry)
        return None if len(calls) == 1 else real(entry)

    monkeypatch.setattr(cp, "_read_cache", miss_once)
    second = cp.convex_pieces(mesh_file, tmp_path / "cache")
    assert second == first and [p.stat().st_mtime_ns for p in first] == stamps
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.startswith(".")]  # no temporary left
