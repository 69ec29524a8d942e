"""The messy-mesh corpus (tests/mesh_corpus.py) in every format: each mesh loads, decomposes for
collision and renders through the station, or is refused with one line naming the file and field.
"""

from __future__ import annotations

import dataclasses
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bestview_drake import cli
from bestview_drake.errors import MeshError
from bestview_drake.io import meshes
from bestview_drake.scenario import load_scenario
from bestview_drake.station import convex_pieces as cp
from bestview_drake.station import drake_meshes
from bestview_drake.station.builder import make_station
from tests import mesh_corpus
from tests.mesh_corpus import FORMATS, write_corpus_mesh

CORPUS = {mesh.name: mesh for mesh in mesh_corpus.corpus()}
CASES = [(name, fmt) for name in CORPUS for fmt in FORMATS]
RENDERED = [(name, fmt) for name, fmt in CASES if not CORPUS[name].refused_at]


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("corpus")
    for name, fmt in CASES:
        write_corpus_mesh(CORPUS[name], folder / f"{name}{fmt}")
    write_corpus_mesh(CORPUS["split_vertices"], folder / "part.obj")
    return folder


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory) -> Path:
    """One cache for the module's stations (the Panda is converted once)."""
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def camera_xy(corpus_dir, cache_dir) -> tuple[np.ndarray, float]:
    """((x, y) of the camera at the home configuration, its height), metres; it looks straight down."""
    diagram = make_station(load_scenario(_scenario(corpus_dir, "split_vertices.stl", (0.0, 0.0))), cache_dir=cache_dir)
    X_WS = diagram.GetOutputPort("camera.body_pose_in_world").Eval(diagram.CreateDefaultContext())
    np.testing.assert_allclose(X_WS.rotation().matrix()[:, 2], [0.0, 0.0, -1.0], atol=1e-6)
    return X_WS.translation()[:2], float(X_WS.translation()[2])


def _scenario(folder: Path, scene: str, xy, *, units: str = "m", part: str = "part.obj", extra: str = "") -> Path:
    """A scenario with `scene` under the camera at (x, y) and a small 64 x 48 sensor; the part far behind."""
    path = folder / f"scenario_{Path(scene).stem}_{Path(scene).suffix[1:]}_{units}_{Path(part).stem}.yaml"
    path.write_text(textwrap.dedent(f"""\
        scene: {{file: {scene}, units: {units}, X_WA: {{translation: [{xy[0]}, {xy[1]}, 0.0]}}}}
        part: {{file: {part}, X_WP: {{translation: [-0.6, 0.0, 0.0]}}}}
        sensor: {{width: 64, height: 48, noise: {{enabled: false}}}}
        """) + extra)
    return path


def _centre_depth(diagram) -> float:
    depth = diagram.GetOutputPort("camera.depth_image_ideal").Eval(diagram.CreateDefaultContext()).data[:, :, 0]
    h, w = depth.shape
    return float(np.median(depth[h // 2 - 2:h // 2 + 2, w // 2 - 2:w // 2 + 2]))


@pytest.mark.parametrize(("name", "fmt"), CASES)
def test_loads_repaired_or_refused(corpus_dir, name, fmt):
    corpus = CORPUS[name]
    path = corpus_dir / f"{name}{fmt}"
    if corpus.refused_at == "load":
        with pytest.raises(MeshError, match=rf"^demo.yaml: scene.file '{re.escape(str(path))}' .*{corpus.refused}"):
            meshes.load_mesh(path, units="m", field="scene.file", source=Path("demo.yaml"))
        return
    mesh = meshes.load_mesh(path, units="m", field="scene.file", source=None)
    assert np.isfinite(mesh.vertices).all()
    assert mesh.nondegenerate_faces().all() and mesh.unique_faces().all()
    assert len(mesh.vertices) == len(np.unique(mesh.vertices, axis=0))  # split vertices merged
    repairs = mesh.metadata["repairs"]
    if name in ("split_vertices", "degenerate_faces", "some_nan_vertices"):
        assert mesh.is_watertight and len(mesh.faces) == 12
        assert mesh.volume == pytest.approx(0.2 * 0.2 * 0.05, rel=1e-6)
    if name == "degenerate_faces":
        assert (repairs.degenerate_faces, repairs.duplicate_faces) == (2, 1)
    if name == "some_nan_vertices":
        assert repairs.non_finite_faces == 1
    if name == "flipped_normals":
        assert repairs.inverted_bodies == 1
        inside_out = mesh.submesh([np.flatnonzero(meshes.face_components(mesh) == 0)], append=True)
        assert inside_out.volume == pytest.approx(0.2 * 0.2 * 0.04, rel=1e-6)  # positive again


@pytest.mark.parametrize(("name", "fmt"), CASES)
def test_decomposes_for_collision_or_says_why_not(corpus_dir, tmp_path, name, fmt):
    corpus = CORPUS[name]
    path = corpus_dir / f"{name}{fmt}"
    scale = 1.0 / corpus.scale  # the units are the scenario's business: millimetres decompose once scaled
    if corpus.refused_at and corpus.scale == 1.0:
        with pytest.raises(MeshError, match=rf"^mesh '{re.escape(str(path))}' .*{corpus.refused}"):
            cp.convex_pieces(path, tmp_path)
        return
    pieces = [trimesh.load(p, force="mesh") for p in cp.convex_pieces(path, tmp_path, scale=scale)]
    low, high = corpus.pieces
    assert low <= len(pieces) <= high
    for piece in pieces:
        assert piece.is_watertight and piece.volume == pytest.approx(piece.convex_hull.volume, rel=1e-6)


@pytest.mark.parametrize(("name", "fmt"), RENDERED)
def test_renders_through_the_station(corpus_dir, cache_dir, camera_xy, name, fmt):
    xy, height = camera_xy
    scenario = load_scenario(_scenario(corpus_dir, f"{name}{fmt}", xy))
    diagram = make_station(scenario, cache_dir=cache_dir)
    assert _centre_depth(diagram) == pytest.approx(height - CORPUS[name].top_z, abs=1e-3)


def test_millimetres_render_when_declared(corpus_dir, cache_dir, camera_xy):
    xy, height = camera_xy
    diagram = make_station(load_scenario(_scenario(corpus_dir, "millimetres.stl", xy, units="mm")), cache_dir=cache_dir)
    assert _centre_depth(diagram) == pytest.approx(height - 0.05, abs=1e-3)


@pytest.mark.parametrize(("name", "fmt"), [(n, f) for n, f in CASES if CORPUS[n].refused_at])
def test_station_refuses_with_the_file_and_field(corpus_dir, cache_dir, name, fmt):
    path = _scenario(corpus_dir, f"{name}{fmt}", (0.3, 0.0))
    expected = rf"^{re.escape(str(path))}: scene.file '.*{name}{re.escape(fmt)}' .*{CORPUS[name].refused}"
    with pytest.raises(MeshError, match=expected):
        make_station(load_scenario(path), cache_dir=cache_dir)


def test_flat_sheet_renders_without_collision(corpus_dir, cache_dir, camera_xy):
    # A flat scene cannot collide, but it renders as an extra model with collision off.
    xy, height = camera_xy
    extra = f"""\
extra_models:
  - {{name: sheet, file: flat_sheet.ply, collision: false, X_WM: {{translation: [{xy[0]}, {xy[1]}, 0.0]}}}}
"""
    path = _scenario(corpus_dir, "split_vertices.obj", (-0.6, 0.5), extra=extra)
    diagram = make_station(load_scenario(path), cache_dir=cache_dir)
    assert _centre_depth(diagram) == pytest.approx(height - 0.02, abs=1e-3)


def test_flat_part_is_refused(corpus_dir, cache_dir):
    path = _scenario(corpus_dir, "split_vertices.obj", (0.3, 0.0), part="flat_sheet.obj")
    with pytest.raises(MeshError, match=r"part.file '.*flat_sheet.obj' is flat: its convex hull has no volume"):
        make_station(load_scenario(path), cache_dir=cache_dir)


def test_huge_mesh_is_decimated_or_refused(corpus_dir, cache_dir, camera_xy, monkeypatch):
    path = corpus_dir / "huge.stl"
    full = meshes.read_mesh(path)
    assert len(full.faces) == 5132
    small = meshes.read_mesh(path, max_faces=2000)
    assert len(small.faces) <= 2000 and small.metadata["repairs"].decimated_from == 5132
    np.testing.assert_allclose(small.bounds, full.bounds, atol=2e-3)
    with pytest.raises(MeshError, match=r"huge.stl' has 5,132 triangles: more than the 5,000 this tool reads"):
        meshes.read_mesh(path, refuse_faces=5000)
    # Through the station with a cheap threshold: decimated, and it still renders where it should.
    monkeypatch.setattr(meshes, "MAX_FACES", 2000)
    xy, height = camera_xy
    scenario = load_scenario(_scenario(corpus_dir, "huge.ply", xy))
    diagram = make_station(scenario, cache_dir=cache_dir / "decimated")
    assert _centre_depth(diagram) == pytest.approx(height - CORPUS["huge"].top_z, abs=2e-3)
    obj = next((cache_dir / "decimated" / "meshes").glob("huge_*.obj"))
    assert len(trimesh.load(obj, force="mesh").faces) <= 2000


def test_meshes_are_read_and_decomposed_once_per_run(corpus_dir, cache_dir, camera_xy, monkeypatch):
    # `bestview sense` builds a station to render and one to check reachability.
    bodies = CORPUS["several_bodies"]  # moved up 1 mm: content of its own, a cache entry of its own
    path = write_corpus_mesh(dataclasses.replace(bodies, vertices=bodies.vertices + [0.0, 0.0, 0.001]),
                             corpus_dir / "once.obj")
    calls = {"load": [], "read": [], "coacd": []}

    def counting(name, function):
        def wrapper(*args, **kwargs):
            calls[name].append(Path(args[0]).name if name != "coacd" else len(args[0].faces))
            return function(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(drake_meshes, "load_mesh", counting("load", drake_meshes.load_mesh))
    monkeypatch.setattr(cp, "read_mesh", counting("read", cp.read_mesh))
    monkeypatch.setattr(cp, "_coacd_pieces", counting("coacd", cp._coacd_pieces))
    scenario = load_scenario(_scenario(corpus_dir, "once.obj", camera_xy[0]))
    make_station(scenario, cache_dir=cache_dir)
    make_station(scenario, cache_dir=cache_dir, render=False)
    assert calls["load"].count("once.obj") == 1  # parsed and repaired once, for the OBJ Drake renders
    assert len(calls["read"]) == 1 and len(calls["coacd"]) == 1  # decomposed once: one CoACD run (the L)


def test_cli_prints_one_line_and_exits_2(corpus_dir, cache_dir, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("BESTVIEW_CACHE", str(cache_dir))
    path = _scenario(corpus_dir, "only_nan_vertices.stl", (0.3, 0.0))
    code = cli.main(["sense", str(path), "--phi", "30", "--theta", "0", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1
    assert err.startswith(f"bestview: error: {path}: scene.file '")
    assert "only_nan_vertices.stl' has only non-finite" in err



def test_obj_with_normals_needing_no_repair_is_rendered_as_it_is(corpus_dir, tmp_path):
    # split_vertices.obj has per-face normals and needs only merging: Drake gets the file itself
    # (flat shading kept); a copy elsewhere with the same content gets itself, not the first one.
    original = corpus_dir / "split_vertices.obj"
    kwargs = dict(units="m", field="scene.file", source=None, cache_dir=tmp_path / "cache")
    assert drake_meshes.drake_obj(original, **kwargs) == original
    copy = tmp_path / "copy.obj"
    copy.write_bytes(original.read_bytes())
    assert drake_meshes.drake_obj(copy, **kwargs) == copy
    # Repaired (degenerate triangles dropped) or in millimetres: a converted copy in the cache.
    repaired = drake_meshes.drake_obj(corpus_dir / "degenerate_faces.obj", **kwargs)
    assert repaired.parent == tmp_path / "cache" / "meshes" and len(trimesh.load(repaired).faces) == 12
