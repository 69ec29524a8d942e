"""A scene mesh is convex-decomposed once per command (issue 14): the stations a command builds
share the cache entry, and processes that miss it together (a plan's workers on a cold cache)
wait for the first one's entry instead of decomposing again."""

import multiprocessing
import os
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor

import trimesh

from bestview_drake import demo_scene
from bestview_drake.cli import main
from bestview_drake.station import convex_pieces as cp


def _u_block(path):
    """A U of three boxes, 0.2 m across, as one watertight non-convex solid."""
    boxes = [((0.0, 0.0, 0.0), (0.2, 0.04, 0.1)), ((0.0, 0.0, 0.0), (0.04, 0.2, 0.1)),
             ((0.16, 0.0, 0.0), (0.2, 0.2, 0.1))]
    mesh = demo_scene.union([demo_scene.box_piece(lo, hi) for lo, hi in boxes])
    mesh.apply_translation([-0.1, -0.1, 0.0])
    mesh.export(path)
    return path


def _counting(monkeypatch, delay_s=0.0):
    calls = []

    def decompose(component, threshold, settings):
        calls.append(len(component.faces))
        time.sleep(delay_s)
        return [component.convex_hull]

    monkeypatch.setattr(cp, "_coacd_pieces", decompose)
    return calls


def test_a_plan_decomposes_the_scene_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    _u_block(tmp_path / "u.stl")
    trimesh.creation.box(extents=(0.06, 0.06, 0.06)).export(tmp_path / "part.obj")
    scenario = tmp_path / "u.yaml"
    scenario.write_text(textwrap.dedent("""\
        scene: {file: u.stl, X_WA: {translation: [0.6, 0.0, 0.0]}}
        part: {file: part.obj, X_WP: {translation: [0.6, 0.0, 0.15]}}
        sensor: {noise: {enabled: false}}
        planner: {grid_n_phi: 2, grid_n_theta: 2}
        """))
    calls = _counting(monkeypatch)
    # Three stations of the cell: the reachability checker's, the view pipeline's, scene.html's.
    assert main(["plan", str(scenario), "--method", "grid", "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    assert len(calls) == 1


def _decompose_counted(mesh_file, cache_dir, count_file, delay_s):
    """In a spawned process: convex_pieces with CoACD replaced by a slow hull that counts its calls."""
    def decompose(component, threshold, settings):
        with open(count_file, "a") as f:
            f.write("decomposed\n")
        time.sleep(delay_s)  # long enough for the other process to miss the cache too
        return [component.convex_hull]

    cp._coacd_pieces = decompose
    return [str(p) for p in cp.convex_pieces(mesh_file, cache_dir)]


def test_processes_that_miss_the_cache_together_decompose_once(tmp_path):
    mesh_file = _u_block(tmp_path / "u.obj")
    count_file = tmp_path / "count.txt"
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        for ready in [pool.submit(os.getpid) for _ in range(2)]:  # both started before either decomposes
            ready.result()
        futures = [pool.submit(_decompose_counted, mesh_file, tmp_path / "cache", count_file, 2.0) for _ in range(2)]
        results = [future.result() for future in futures]
    assert count_file.read_text().splitlines() == ["decomposed"]
    assert results[0] == results[1] and results[0]
