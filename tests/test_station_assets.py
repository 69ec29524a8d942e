"""The station's mesh files are prepared once per command (`station/assets.py`, issue 24): the
stations of a plan, a worker's included, build from the prepared paths and read no mesh."""

import pickle
import textwrap

import pytest
import trimesh

from bestview_drake import demo_scene
from bestview_drake.cli import main
from bestview_drake.offline.view_pipeline import ViewWorker
from bestview_drake.scenario import load_scenario
from bestview_drake.station import convex_pieces as cp
from bestview_drake.station import drake_meshes
from bestview_drake.station.assets import prepare_assets
from bestview_drake.station.builder import make_station


@pytest.fixture
def u_cell(tmp_path, monkeypatch):
    """A U-shaped scene (non-convex: decomposed) and a box part, cached in tmp_path/cache."""
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    boxes = [((0.0, 0.0, 0.0), (0.2, 0.04, 0.1)), ((0.0, 0.0, 0.0), (0.04, 0.2, 0.1)),
             ((0.16, 0.0, 0.0), (0.2, 0.2, 0.1))]
    scene = demo_scene.union([demo_scene.box_piece(lo, hi) for lo, hi in boxes])
    scene.apply_translation([-0.1, -0.1, 0.0])
    scene.export(tmp_path / "u.stl")
    trimesh.creation.box(extents=(0.06, 0.06, 0.06)).export(tmp_path / "part.stl")
    path = tmp_path / "u.yaml"
    path.write_text(textwrap.dedent("""\
        scene: {file: u.stl, X_WA: {translation: [0.6, 0.0, 0.0]}}
        part: {file: part.stl, X_WP: {translation: [0.6, 0.0, 0.15]}}
        sensor: {noise: {enabled: false}, width: 64, height: 48}
        planner: {grid_n_phi: 2, grid_n_theta: 2}
        """))
    # CoACD stands aside: the U becomes two pieces (its hull twice), fast.
    monkeypatch.setattr(cp, "_coacd_pieces", lambda component, threshold, settings: [component.convex_hull] * 2)
    return path


def _count_mesh_entries(monkeypatch) -> dict:
    """Counts every conversion (`drake_obj`, which names the file first) and every convex-pieces
    look-up (`convex_pieces`, which keys its cache entry once), wherever they are called from."""
    counts = {"drake_obj": 0, "convex_pieces": 0}
    describe, key = drake_meshes.describe_mesh_file, cp._cache_key

    def counted_describe(*args, **kwargs):
        counts["drake_obj"] += 1
        return describe(*args, **kwargs)

    def counted_key(*args, **kwargs):
        counts["convex_pieces"] += 1
        return key(*args, **kwargs)

    monkeypatch.setattr(drake_meshes, "describe_mesh_file", counted_describe)
    monkeypatch.setattr(cp, "_cache_key", counted_key)
    return counts


def _refuse_mesh_entries(monkeypatch) -> None:
    def refuse(*args, **kwargs):
        raise AssertionError("a mesh was converted or decomposed after the assets were prepared")

    monkeypatch.setattr(drake_meshes, "describe_mesh_file", refuse)
    monkeypatch.setattr(cp, "_cache_key", refuse)


def test_a_plan_converts_and_decomposes_each_mesh_once(u_cell, tmp_path, monkeypatch):
    counts = _count_mesh_entries(monkeypatch)
    # Three stations (reachability, the view pipeline, scene.html): the scene and the part are
    # each converted once, the scene decomposed once.
    assert main(["plan", str(u_cell), "--method", "grid", "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    assert counts == {"drake_obj": 2, "convex_pieces": 1}


def test_stations_and_workers_build_from_the_prepared_files_alone(u_cell, monkeypatch):
    scenario = load_scenario(u_cell)
    assets = prepare_assets(scenario)
    assert len(assets.scene.collision) == 2 and assets.part.collision == (assets.part.visual,)
    assert pickle.loads(pickle.dumps(assets)) == assets  # what a worker process gets
    _refuse_mesh_entries(monkeypatch)
    station = make_station(scenario, assets=assets, render=False)
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    names = {inspector.GetName(g) for g in inspector.GetAllGeometryIds()}
    assert {"scene::scene_visual", "scene::scene_collision_0", "scene::scene_collision_1", "part::part_visual",
            "part::part_collision_0"} <= names
    assert "scene::scene_collision_2" not in names and "part::part_collision_1" not in names
    ViewWorker(scenario, assets)  # its reachability station and its rendering one


def test_assets_of_other_files_are_refused(u_cell, tmp_path):
    scenario = load_scenario(u_cell)
    assets = prepare_assets(scenario)
    other = tmp_path / "other.yaml"
    other.write_text(u_cell.read_text().replace("part.stl", "u.stl"))
    with pytest.raises(ValueError, match="other mesh files"):
        make_station(load_scenario(other), assets=assets, render=False)
