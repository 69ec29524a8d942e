"""What a newcomer hits (issue 28): each case of the issue's table, on the real command line.

A bad input is one line naming the file or flag and what it is, exit 2, nothing left behind;
a batch keeps the plans it finished; a second run into a folder being written is refused.
"""

from __future__ import annotations

import csv
import json
import logging
import shutil
import subprocess
import sys

import numpy as np
import pytest

from bestview_drake.cli import main
from bestview_drake.cli.match import MAX_SCAN_POINTS, check_scan_count
from bestview_drake.errors import BestviewError, PointCloudError
from bestview_drake.io.atomic import OutputBusy, output_lock
from bestview_drake.offline import batch
from bestview_drake.offline import run as offline_run
from bestview_drake.offline.compare import cell_key
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario, overlay_of
from tests.test_bad_input_cli import SMALL_GRID, _left_behind, _one_line, _plan_folder, no_station  # noqa: F401


# --- meshes that are not meshes: one line from the main process, before any worker starts ----------

def _png(path):
    from PIL import Image

    Image.new("RGB", (8, 8), (200, 30, 30)).save(path, format="PNG")


MESHES = {
    "0-byte file": (lambda p: p.write_bytes(b""), "is empty (0 bytes): expected an OBJ mesh"),
    "PNG renamed .obj": (_png, "is a PNG image, not an OBJ mesh"),
    "directory": (lambda p: p.mkdir(), "is a directory"),
}


@pytest.mark.parametrize("case", list(MESHES))
def test_a_part_file_that_is_no_mesh_is_one_line_before_the_workers(box_scenario, tmp_path, capfd, no_station, case):
    make, words = MESHES[case]
    scenario = box_scenario(SMALL_GRID)
    (tmp_path / "part.obj").unlink()
    make(tmp_path / "part.obj")
    out = tmp_path / "out"
    assert main(["plan", str(scenario), "--method", "grid", "--workers", "2", "--out", str(out)]) == 2
    captured = capfd.readouterr()  # the file descriptors: a worker's traceback would land there
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bestview: error: "), captured.err
    assert "part.file" in lines[0] and "part.obj" in lines[0] and words in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out
    assert not out.exists() and not _left_behind(tmp_path)


def test_a_binary_stl_and_a_real_obj_still_load(tmp_path):
    import trimesh

    from bestview_drake.io.meshes import read_mesh

    box = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    for name in ("box.stl", "box.obj", "box.ply", "box.glb"):
        box.export(tmp_path / name)
        assert len(read_mesh(tmp_path / name).faces) == 12, name


# --- plan-batch: every scenario and mesh checked first; a failed plan named, the others kept ------

def test_plan_batch_checks_every_mesh_before_any_plan(box_scenario, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(batch, "run_job", lambda job: pytest.fail(f"{job.scenario} was planned before the check"))
    good = box_scenario(SMALL_GRID, name="good.yaml")
    _png(tmp_path / "image.obj")
    bad = box_scenario(SMALL_GRID, name="bad.yaml")
    bad.write_text(bad.read_text().replace("file: part.obj", "file: image.obj"))
    out = tmp_path / "batch"
    assert main(["plan-batch", str(good), str(bad), "--workers", "1", "--out", str(out)]) == 2
    _one_line(capsys, "bad.yaml", "part.file", "image.obj", "is a PNG image")
    assert not out.exists() and not _left_behind(tmp_path)


def test_plan_batch_keeps_the_plans_it_finished_and_names_the_failed_one(box_scenario, tmp_path, capsys, monkeypatch):
    real_plan = offline_run.plan

    def fails_for_b(scenario, *args, **kwargs):
        if scenario.source.endswith("b.yaml"):
            raise BestviewError(f"{scenario.source}: the plan failed half-way")
        return real_plan(scenario, *args, **kwargs)

    monkeypatch.setattr(offline_run, "plan", fails_for_b)
    paths = [box_scenario(SMALL_GRID, name=f"{name}.yaml") for name in "ab"]
    out = tmp_path / "batch"
    assert main(["plan-batch", *map(str, paths), "--method", "grid", "--workers", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "1 of 2 plans failed (b)" in err and str(out / "batch.csv") in err, err
    with open(out / "batch.csv") as f:
        rows = {row["name"]: row for row in csv.DictReader(f)}
    assert rows["a"]["error"] == "" and int(rows["a"]["evaluations"]) > 0
    assert "the plan failed half-way" in rows["b"]["error"] and rows["b"]["evaluations"] == ""
    assert (out / "a" / "views.csv").is_file() and not (out / "b").exists()


# --- sense --phi outside [0, 180] ------------------------------------------------------------------

@pytest.mark.parametrize("phi", ["500", "-1", "180.5"])
def test_sense_phi_outside_0_to_180_is_an_input_error(tmp_path, capsys, no_station, phi):
    out = tmp_path / "sense"
    assert main(["sense", str(tmp_path / "x.yaml"), "--phi", phi, "--theta", "0", "--out", str(out)]) == 2
    _one_line(capsys, "--phi", "0 to 180 degrees", phi)
    assert not out.exists() and not _left_behind(tmp_path)


# --- compare of plans of different cells -----------------------------------------------------------

def _summary(run, scenario, cell):
    summary = json.loads((run / "summary.json").read_text())
    summary.update(scenario=scenario, **({"cell": cell} if cell else {}))
    (run / "summary.json").write_text(json.dumps(summary))


@pytest.mark.parametrize("cells, warned", [(("k1", "k1"), False), (("k1", "k2"), True),
                                           ((None, None), True)])  # no key (older plans): by the file
def test_compare_warns_when_the_cells_differ(tmp_path, capsys, caplog, cells, warned):
    runs = [_plan_folder(tmp_path / name) for name in ("grid", "bo")]
    for run, scenario, cell in zip(runs, ("cells/demo.yaml", "cells/occluded.yaml"), cells):
        _summary(run, scenario, cell)
    with caplog.at_level(logging.WARNING):
        assert main(["compare", *map(str, runs)]) == 0
    assert "| grid |" in capsys.readouterr().out.replace(str(runs[0]), "grid")  # the table, all the same
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    if warned:
        assert len(warnings) == 1 and "cells/demo.yaml" in warnings[0] and "cells/occluded.yaml" in warnings[0]
        assert str(runs[1]) in warnings[0] and "different problems" in warnings[0]
    else:
        assert warnings == []


def test_the_cell_key_follows_the_cell_not_the_paths_nor_the_planner(tmp_path):
    demo = load_scenario(SCENES_DIR / "demo.yaml")
    shutil.copytree(SCENES_DIR / "meshes", tmp_path / "meshes")
    shutil.copy(SCENES_DIR / "demo.yaml", tmp_path / "demo.yaml")
    copy = load_scenario(tmp_path / "demo.yaml", [overlay_of({"seed": 7, "planner.method": "grid"})], "a test")
    assert cell_key(copy) == cell_key(demo)  # another folder, seed and method: the same problem
    assert cell_key(load_scenario(SCENES_DIR / "demo_occluded.yaml")) != cell_key(demo)
    moved = load_scenario(tmp_path / "demo.yaml", [overlay_of({"view_sphere.radius": 0.45})], "a test")
    assert cell_key(moved) != cell_key(demo)
    with open(tmp_path / "meshes" / "demo_part.obj", "a") as f:
        f.write("# edited\n")
    assert cell_key(load_scenario(tmp_path / "demo.yaml")) != cell_key(demo)  # the files' contents count


# --- match: a scan of implausible size --------------------------------------------------------------

def test_match_refuses_a_scan_of_more_points_than_the_sensor_has_pixels(tmp_path, capsys):
    import trimesh

    from bestview_drake.io.pointclouds import save_ply

    assert MAX_SCAN_POINTS == 1280 * 720  # the D415's and D435's largest depth image
    trimesh.creation.box(extents=(0.06, 0.04, 0.02)).export(tmp_path / "part.obj")
    rng = np.random.default_rng(0)
    scan = save_ply(tmp_path / "big.ply", rng.uniform(-0.5, 0.5, (MAX_SCAN_POINTS + 1, 3)) + [0, 0, 1])
    assert main(["match", "--model", str(tmp_path / "part.obj"), "--scene", str(scan)]) == 2
    _one_line(capsys, "--scene", scan, f"{MAX_SCAN_POINTS + 1:,} points", f"{MAX_SCAN_POINTS:,} pixels")
    check_scan_count(MAX_SCAN_POINTS, scan)  # a full frame is a scan
    with pytest.raises(PointCloudError):
        check_scan_count(MAX_SCAN_POINTS + 1, scan)


def test_a_large_voting_logs_its_progress(tmp_path, caplog, monkeypatch):
    import trimesh

    from bestview_drake.perception import ppf
    from bestview_drake.perception.matcher import match_surface
    from bestview_drake.perception.model import load_model
    from bestview_drake.scenario.matching import MatcherConfig

    box = trimesh.creation.box(extents=(0.06, 0.04, 0.02))
    p_CQ = trimesh.sample.sample_surface(box, 3000, seed=0)[0] + [0.0, 0.0, 0.5]
    model = load_model(box, MatcherConfig(cache_dir=str(tmp_path)))
    monkeypatch.setattr(ppf, "LOUD_PAIRS", 0)  # every voting counts as large
    with caplog.at_level(logging.INFO, logger="bestview_drake.perception.ppf"):
        match = match_surface(model, p_CQ, config=MatcherConfig(cache_dir=str(tmp_path)))
    messages = [r.getMessage() for r in caplog.records]
    assert any("candidate pairs" in m for m in messages)
    assert [m.split(" %")[0] for m in messages if "%" in m][-1] == "voting: 100"
    assert match.found  # the progress changes nothing


# --- two runs into one --out ------------------------------------------------------------------------

HOLD = "import sys, time\nfrom bestview_drake.io.atomic import output_lock\nwith output_lock(sys.argv[1]):\n" \
       "    print('held', flush=True)\n    time.sleep(120)\n"


@pytest.fixture
def held_out(tmp_path):
    """An output folder whose lock another process holds: (folder, that process)."""
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    yield out, holder
    holder.kill()
    holder.wait()


@pytest.mark.parametrize("command", ["plan", "sense"])
def test_a_second_run_into_a_folder_being_written_is_refused(box_scenario, tmp_path, capsys, no_station, held_out,
                                                             command):
    out, holder = held_out
    argv = {"plan": ["plan", str(box_scenario(SMALL_GRID)), "--method", "grid", "--workers", "1", "--out", str(out)],
            "sense": ["sense", str(box_scenario()), "--phi", "30", "--theta", "0", "--out", str(out)]}[command]
    assert main(argv) == 2
    _one_line(capsys, "--out", str(out), "is being written by process", str(holder.pid))
    assert not out.exists() and not _left_behind(tmp_path)


def test_the_lock_of_a_killed_run_does_not_block(held_out):
    out, holder = held_out
    with pytest.raises(OutputBusy):
        with output_lock(out):
            pass
    holder.kill()
    holder.wait()
    lock = out.parent / f".{out.name}.lock"
    assert lock.is_file()  # killed: its lock file is left, its lock is not
    with output_lock(out):
        with output_lock(out):  # re-entrant in one process (a command, then the plan it calls)
            assert "process" in lock.read_text()
    assert not lock.exists()
