"""Bad input to `bestview match` (issue 12): one line naming the file and the field, exit 2, no traceback.

Each case spoils a tiny synthetic BOP folder (tests/test_bop.py's fixture) or a mesh and drives the CLI.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from bestview_drake.cli import main
from tests.test_bop import IMAGE, OBJ, SCENE, SCENE_DIR, dataset  # noqa: F401 (the fixture)


def _remove(relative):
    return lambda d: (d / relative).unlink()


def _set(relative, key, field, value):
    def spoil(d):
        data = json.loads((d / relative).read_text())
        data[key][field] = value
        (d / relative).write_text(json.dumps(data))
    return spoil


def _model_in_metres(d):
    """The model file rewritten in metres while models_info keeps its diameter in mm."""
    path = d / "models" / f"obj_{OBJ:06d}.ply"
    trimesh.load(path, force="mesh").apply_scale(0.001).export(path)


MATCH = ["match", "--bop", "{d}", "--obj", str(OBJ)]
CASES = {
    "scene_gt.json missing": (_remove(f"{SCENE_DIR}/scene_gt.json"), MATCH, ["scene_gt.json", "missing"]),
    "scene_camera.json missing": (_remove(f"{SCENE_DIR}/scene_camera.json"), MATCH + ["--frame", f"{SCENE}/{IMAGE}"],
                                  ["scene_camera.json", "missing"]),
    "scene_gt_info.json missing": (_remove(f"{SCENE_DIR}/scene_gt_info.json"), MATCH, ["scene_gt_info.json", "missing"]),
    "depth missing": (_remove(f"{SCENE_DIR}/depth/{IMAGE:06d}.png"), MATCH, [f"depth/{IMAGE:06d}.png", "missing"]),
    "models_info.json missing": (_remove("models/models_info.json"), MATCH, ["models_info.json", "missing"]),
    "model missing": (_remove(f"models/obj_{OBJ:06d}.ply"), MATCH, [f"obj_{OBJ:06d}.ply", "missing"]),
    "split missing": (lambda d: None, MATCH + ["--split", "val"], ["val", "split folder"]),
    "no such image": (lambda d: None, MATCH + ["--frame", f"{SCENE}/{IMAGE + 1}"], ["scene_gt.json", f"image {IMAGE + 1}"]),
    "no such scene": (lambda d: None, MATCH + ["--frame", f"{SCENE + 1}/{IMAGE}"], [f"{SCENE + 1:06d}", f"scene {SCENE + 1}"]),
    "object not in the frame": (lambda d: None, ["match", "--bop", "{d}", "--obj", str(OBJ + 1)],
                                ["scene_gt.json", f"no object {OBJ + 1}"]),
    "depth scale 0": (_set(f"{SCENE_DIR}/scene_camera.json", str(IMAGE), "depth_scale", 0), MATCH,
                      ["scene_camera.json", f'"{IMAGE}".depth_scale', "> 0"]),
    "diameter 0": (_set("models/models_info.json", str(OBJ), "diameter", 0), MATCH,
                   ["models_info.json", f'"{OBJ}".diameter']),
    "model in metres, info in mm": (_model_in_metres, MATCH, [f"obj_{OBJ:06d}.ply", "units", "diameter"]),
    "mesh in mm declared in metres": (lambda d: None,
                                      MATCH + ["--model", f"{{d}}/models/obj_{OBJ:06d}.ply", "--model-units", "m"],
                                      [f"obj_{OBJ:06d}.ply", "--model", "millimetres", "--model-units: mm"]),
    "depth image with scale 0": (lambda d: None, ["match", "--model", f"{{d}}/models/obj_{OBJ:06d}.ply",
                                                  "--model-units", "mm", "--depth", f"{{d}}/{SCENE_DIR}/depth/{IMAGE:06d}.png",
                                                  "--intrinsics", f"{{d}}/{SCENE_DIR}/scene_camera.json",
                                                  "--depth-scale", "0"], ["--depth-scale", "> 0"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_line_and_exit_2(dataset, capsys, monkeypatch, tmp_path, case):  # noqa: F811
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    spoil, argv, names = CASES[case]
    spoil(dataset)
    capsys.readouterr()
    assert main([a.replace("{d}", str(dataset)) for a in argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("bestview: error: "), captured.err
    for name in names:
        assert name in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out


def test_no_traceback_from_the_real_entry_point(dataset):  # noqa: F811
    (dataset / SCENE_DIR / "scene_gt.json").unlink()
    result = subprocess.run([sys.executable, "-m", "bestview_drake.cli", "match", "--bop", str(dataset), "--obj", str(OBJ)],
                            capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "scene_gt.json" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_the_unspoilt_folder_matches(dataset, capsys, monkeypatch, tmp_path):  # noqa: F811
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    assert main(["match", "--bop", str(dataset), "--obj", str(OBJ), "--json"]) in (0, 1)
    record = json.loads(capsys.readouterr().out)
    assert np.array(record["X_CP"] if record["found"] else record["X_CP_rejected"]).shape == (4, 4)


# Issue 14: the command line's bad inputs, found by a user trial. Each is one line naming the file
# or flag and what was expected, exit 2 (1 where the README says so), no traceback, and nothing
# half written: a command writes its --out through io.atomic.atomic_dir.

import os  # noqa: E402
import textwrap  # noqa: E402
from pathlib import Path  # noqa: E402

from bestview_drake.io.atomic import atomic_dir  # noqa: E402
from bestview_drake.io.views_csv import ViewRecord, save_views_csv  # noqa: E402
from bestview_drake.offline import run as offline_run  # noqa: E402
from bestview_drake.station import builder  # noqa: E402

SMALL_GRID = "planner: {grid_n_phi: 2, grid_n_theta: 2}\n"


def _one_line(capsys, *names):
    """The command's stderr: one line, `bestview: error: ...`, naming every one of `names`."""
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bestview: error: "), captured.err
    for name in names:
        assert str(name) in lines[0], lines[0]
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


def _left_behind(folder: Path) -> list[str]:
    """Temporary output folders (`atomic_dir`'s) left in `folder`."""
    return [p.name for p in folder.iterdir() if ".incomplete-" in p.name or ".old-" in p.name]


@pytest.fixture
def no_station(monkeypatch):
    """Fails the test if a command builds a station: its input check must come before any work."""
    def built(*args, **kwargs):
        raise AssertionError("a station was built before the input was checked")

    monkeypatch.setattr(builder, "make_station", built)


def _writing_commands(scenario: Path, out: Path, tmp_path: Path) -> dict[str, list[str]]:
    return {
        "sense": ["sense", str(scenario), "--phi", "30", "--theta", "0", "--out", str(out)],
        "plan": ["plan", str(scenario), "--method", "grid", "--workers", "1", "--out", str(out)],
        "plan-batch": ["plan-batch", str(scenario), "--workers", "1", "--out", str(out)],
        "inspect": ["inspect", str(scenario), "--plan", str(tmp_path / "plan"), "--no-meshcat", "--out", str(out)],
        "reconstruct": ["reconstruct", str(scenario), "--auto", "--scans", "2", "--out", str(out)],
        "calibrate": ["calibrate", str(scenario), "--simulate", "--out", str(out)],
    }


COMMANDS = ["sense", "plan", "plan-batch", "inspect", "reconstruct", "calibrate"]


@pytest.mark.parametrize("command", COMMANDS)
def test_out_that_is_a_file_is_refused_before_any_work(box_scenario, tmp_path, capsys, no_station, command):
    scenario = box_scenario(SMALL_GRID)
    out = tmp_path / "out.txt"
    out.write_text("the user's file\n")
    assert main(_writing_commands(scenario, out, tmp_path)[command]) == 2
    _one_line(capsys, "--out", out, "is a file", "expected a folder")
    assert out.read_text() == "the user's file\n"
    assert not _left_behind(tmp_path)


@pytest.fixture
def read_only_folder(tmp_path):
    """A folder this process cannot write: chmod 0555, or for root (who writes through permission
    bits) /proc, which nobody can create files in."""
    if os.geteuid() == 0:
        yield Path("/proc")
        return
    folder = tmp_path / "read_only"
    folder.mkdir()
    folder.chmod(0o555)
    yield folder
    folder.chmod(0o755)


@pytest.mark.parametrize("command", COMMANDS)
def test_out_in_a_read_only_folder_is_refused_before_any_work(box_scenario, tmp_path, capsys, no_station,
                                                               read_only_folder, command):
    scenario = box_scenario(SMALL_GRID)
    out = read_only_folder / "bestview_out"
    assert main(_writing_commands(scenario, out, tmp_path)[command]) == 2
    _one_line(capsys, "--out", out, read_only_folder, "read-only")
    assert not out.exists()


def _plan_folder(folder: Path) -> Path:
    """A small `bestview plan` output folder: views.csv (three views) and summary.json."""
    folder.mkdir()
    records = [ViewRecord(0.6, 0.0, 0.6, 0.0, 1.0, 0.0, 0.0, reach, score, phi, 0.0, -100.0 * score, i, "grid", reason,
                          correct=int(score > 0))
               for i, (reach, score, phi, reason) in enumerate([(1, 0.8, 20.0, ""), (1, 0.5, 40.0, ""),
                                                                (-1, 0.0, 80.0, "joint limits")])]
    save_views_csv(folder / "views.csv", records)
    (folder / "summary.json").write_text(json.dumps({"method": "grid", "evaluations": 2, "wall_time_s": 1.5,
                                                     "thesis_mode": False}, indent=2))
    return folder


def _truncate(path: Path, fraction: float = 0.85) -> None:
    text = path.read_text()
    path.write_text(text[: int(len(text) * fraction)])


def test_compare_of_an_intact_run_works(tmp_path, capsys):
    run = _plan_folder(tmp_path / "grid")
    assert main(["compare", str(run), str(run)]) == 0
    assert "| grid |" in capsys.readouterr().out.replace(str(run), "grid")


@pytest.mark.parametrize("name, words", [("summary.json", ["not valid JSON", "truncated"]),
                                         ("views.csv", ["fields, expected", "truncated"])])
def test_compare_of_a_truncated_file_is_one_line(tmp_path, capsys, name, words):
    run = _plan_folder(tmp_path / "grid")
    _truncate(run / name)
    assert main(["compare", str(run)]) == 2
    _one_line(capsys, run / name, *words)


def test_compare_of_a_summary_without_its_keys_is_one_line(tmp_path, capsys):
    run = _plan_folder(tmp_path / "grid")
    (run / "summary.json").write_text('{"method": "grid"}')
    assert main(["compare", str(run)]) == 2
    _one_line(capsys, run / "summary.json", "evaluations", "a number")


def test_inspect_with_a_truncated_plan_is_one_line_before_any_work(box_scenario, tmp_path, capsys, no_station):
    scenario = box_scenario()
    plan = _plan_folder(tmp_path / "plan")
    _truncate(plan / "views.csv")
    out = tmp_path / "inspect"
    assert main(["inspect", str(scenario), "--plan", str(plan), "--no-meshcat", "--out", str(out)]) == 2
    _one_line(capsys, plan / "views.csv", "truncated")
    assert not out.exists() and not _left_behind(tmp_path)


def test_a_scan_in_millimetres_read_as_metres_is_named(tmp_path, capsys):
    from bestview_drake.io.pointclouds import save_ply

    part = trimesh.creation.box(extents=(0.06, 0.04, 0.02))
    part.export(tmp_path / "part.obj")
    p_CQ = trimesh.sample.sample_surface(part, 2000, seed=0)[0] + [0.0, 0.0, 0.5]
    scan = save_ply(tmp_path / "scan_mm.ply", 1000 * p_CQ)
    assert main(["match", "--model", str(tmp_path / "part.obj"), "--scene", str(scan)]) == 2
    _one_line(capsys, "--scene", scan, "millimetres", "--scene-units mm")
    # Declared in millimetres, the same file matches (the check passes a plausible scan).
    assert main(["match", "--model", str(tmp_path / "part.obj"), "--scene", str(scan), "--scene-units", "mm"]) in (0, 1)
    assert "Traceback" not in capsys.readouterr().err


BAD_NUMBERS = {
    "view --n-phi -3": (["view", "{s}", "--n-phi", "-3"], ["--n-phi", "a positive integer (>= 1)", "-3"]),
    "view --n-theta 0": (["view", "{s}", "--n-theta", "0"], ["--n-theta", "a positive integer (>= 1)"]),
    "sense --roll nan": (["sense", "{s}", "--phi", "30", "--theta", "0", "--roll", "nan", "--out", "{o}"],
                         ["--roll", "a finite number", "nan"]),
    "sense --phi inf": (["sense", "{s}", "--phi", "inf", "--theta", "0", "--out", "{o}"], ["--phi", "a finite number"]),
    "plan --alpha nan": (["plan", "{s}", "--alpha", "nan", "--out", "{o}"], ["--alpha", "a finite number"]),
    "plan --workers 0": (["plan", "{s}", "--workers", "0", "--out", "{o}"], ["--workers", "a positive integer (>= 1)"]),
    "plan --seed -1": (["plan", "{s}", "--seed", "-1", "--out", "{o}"], ["--seed", "an integer >= 0"]),
    "match --viewpoint nan": (["match", "--model", "{s}", "--scene", "{s}", "--viewpoint", "0", "nan", "0"],
                              ["--viewpoint", "a finite number"]),
    "match --depth-scale inf": (["match", "--model", "{s}", "--depth", "{s}", "--depth-scale", "inf"],
                                ["--depth-scale", "a finite number"]),
    "inspect --duration nan": (["inspect", "{s}", "--plan", "{o}", "--duration", "nan", "--out", "{o}"],
                               ["--duration", "seconds >= 0"]),
    "inspect --port 0": (["inspect", "{s}", "--plan", "{o}", "--port", "0", "--out", "{o}"], ["--port", "1 to 65535"]),
    "reconstruct --voxel -1": (["reconstruct", "{s}", "--auto", "--voxel", "-1", "--out", "{o}"], ["--voxel", "> 0"]),
    "reconstruct --center nan": (["reconstruct", "{s}", "--auto", "--center", "0", "nan", "0", "--out", "{o}"],
                                 ["--center", "a finite number"]),
    "calibrate --tag-size nan": (["calibrate", "{s}", "--simulate", "--tag-size", "nan", "--out", "{o}"],
                                 ["--tag-size", "a finite number"]),
    "calibrate --pixel-noise -1": (["calibrate", "{s}", "--simulate", "--pixel-noise", "-1", "--out", "{o}"],
                                   ["--pixel-noise", ">= 0"]),
}


@pytest.mark.parametrize("case", list(BAD_NUMBERS))
def test_a_bad_number_is_refused_where_it_is_parsed(tmp_path, capsys, case):
    argv, words = BAD_NUMBERS[case]
    out = tmp_path / "out"
    assert main([a.replace("{s}", str(tmp_path / "x.yaml")).replace("{o}", str(out)) for a in argv]) == 2
    line = _one_line(capsys, *words)
    assert f"bestview {argv[0]} --help" in line  # where to read the usage
    assert not out.exists()


def test_a_bad_number_from_the_real_entry_point_is_one_line(tmp_path):
    result = subprocess.run([sys.executable, "-m", "bestview_drake.cli", "view", str(tmp_path / "x.yaml"),
                             "--n-phi", "-3"], capture_output=True, text=True)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.count("\n") == 1 and "--n-phi" in result.stderr, result.stderr


def test_plan_surface_from_a_missing_folder_fails_before_planning(box_scenario, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(offline_run, "plan", lambda *a, **k: pytest.fail("planned before --surface-from was checked"))
    missing = tmp_path / "no_grid_run"
    out = tmp_path / "out"
    assert main(["plan", str(box_scenario()), "--surface-from", str(missing), "--out", str(out)]) == 2
    _one_line(capsys, "--surface-from", missing, "views.csv")
    assert not out.exists()


def test_calibrate_with_too_few_poses_fails_before_rendering(box_scenario, tmp_path, capsys, no_station):
    out = tmp_path / "calib"
    assert main(["calibrate", str(box_scenario()), "--simulate", "--poses", "2", "--out", str(out)]) == 2
    _one_line(capsys, "--poses 2", "at least 3")
    assert not out.exists() and not _left_behind(tmp_path)


def test_an_interrupted_plan_leaves_no_complete_looking_folder(box_scenario, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("BESTVIEW_CACHE", str(tmp_path / "cache"))
    scenario = box_scenario(SMALL_GRID)
    argv = ["plan", str(scenario), "--method", "grid", "--workers", "1", "--out", str(tmp_path / "out")]
    real_report = offline_run.write_report

    def interrupted(out_dir, *args, **kwargs):
        assert (out_dir / "views.csv").is_file()  # half the outputs written
        raise KeyboardInterrupt

    monkeypatch.setattr(offline_run, "write_report", interrupted)
    assert main(argv) == 130
    assert not (tmp_path / "out").exists() and not _left_behind(tmp_path)
    # A folder of an earlier run is left as it was, not half replaced.
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine\n")
    assert main(argv) == 130
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["notes.txt"] and not _left_behind(tmp_path)
    # The run to its end: every output in place, the other files kept.
    monkeypatch.setattr(offline_run, "write_report", real_report)
    assert main(argv) == 0
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert {"views.csv", "summary.json", "report.html", "scene.html", "notes.txt"} <= names
    assert not _left_behind(tmp_path)


def test_a_plan_with_nothing_reachable_exits_1_with_its_outputs_complete(tmp_path, capsys):
    from bestview_drake.paths import SCENES_DIR

    text = (SCENES_DIR / "demo.yaml").read_text().replace("meshes/", f"{SCENES_DIR}/meshes/")
    text = text.replace("translation: [0.50, 0.02, 0.0205]", "translation: [1.60, 0.02, 0.0205]")  # 1.6 m out
    scenario = tmp_path / "far.yaml"
    scenario.write_text(text + "planner: {grid_n_phi: 2, grid_n_theta: 2}\n")
    out = tmp_path / "out"
    assert main(["plan", str(scenario), "--method", "grid", "--out", str(out), "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unreachable from every view" in err[0] and str(out / "views.csv") in err[0]
    assert {"views.csv", "summary.json", "report.html"} <= {p.name for p in out.iterdir()}
    assert not _left_behind(tmp_path)


def test_atomic_dir_replaces_a_folder_only_when_the_block_ends(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        with atomic_dir(out) as tmp:
            (tmp / "a.txt").write_text("new")
            assert tmp.parent == out.parent and ".incomplete-" in tmp.name
            raise RuntimeError("killed")
    assert not out.exists() and not _left_behind(tmp_path)
    out.mkdir()
    (out / "a.txt").write_text("old")
    (out / "b.txt").write_text("other run's")
    with atomic_dir(out) as tmp:
        (tmp / "a.txt").write_text("new")
        assert (out / "a.txt").read_text() == "old"  # not in place before the end
    assert (out / "a.txt").read_text() == "new" and (out / "b.txt").read_text() == "other run's"
    assert not _left_behind(tmp_path)


def test_out_that_is_the_current_folder_is_refused(tmp_path, capsys, monkeypatch, no_station):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "x.yaml").write_text(textwrap.dedent("scene: {file: x.obj}\n"))
    assert main(["sense", "x.yaml", "--phi", "30", "--theta", "0", "--out", "."]) == 2
    _one_line(capsys, "--out .", "current folder")


def test_a_depth_image_with_the_wrong_scale_is_named(tmp_path, capsys):
    import cv2

    trimesh.creation.box(extents=(0.06, 0.04, 0.02)).export(tmp_path / "part.obj")
    depth_mm = np.full((48, 64), 500, dtype=np.uint16)  # a wall 0.5 m away, in millimetres
    cv2.imwrite(str(tmp_path / "depth.png"), depth_mm)
    (tmp_path / "K.json").write_text(json.dumps({"fx": 60.0, "fy": 60.0, "cx": 32.0, "cy": 24.0}))
    argv = ["match", "--model", str(tmp_path / "part.obj"), "--depth", str(tmp_path / "depth.png"),
            "--intrinsics", str(tmp_path / "K.json")]
    assert main(argv + ["--depth-scale", "1"]) == 2  # read as metres: 500 m away
    _one_line(capsys, "--depth", "depth.png", "--depth-scale 1", "--depth-scale 0.001")
    assert main(argv) in (0, 1)  # the default scale (millimetres) passes the check
    assert "Traceback" not in capsys.readouterr().err
