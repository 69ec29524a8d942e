"""The `bestview` command line: sense writes a scan, bad input gives one clear line."""

import json
import subprocess
import sys

import numpy as np
import pytest

from bestview_drake.cli import main
from bestview_drake.io.pointclouds import load_ply


def test_help_lists_the_subcommands():
    result = subprocess.run([sys.executable, "-m", "bestview_drake.cli", "--help"], capture_output=True, text=True)
    assert result.returncode == 0
    assert "view" in result.stdout and "sense" in result.stdout


def test_sense_writes_a_scan_of_the_demo(demo_yaml, tmp_path, capsys):
    assert main(["sense", str(demo_yaml), "--phi", "55", "--theta", "244", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "reachable: yes" in out and "theta=-116.0" in out
    ply = tmp_path / "scan_phi55_theta-116.ply"
    points, _ = load_ply(ply)
    assert len(points) > 100_000
    record = json.loads((tmp_path / "scan_phi55_theta-116.json").read_text())
    assert record["reachable"] and len(record["q"]) == 7 and record["points"] == len(points)
    # The sensor sits on the sphere of radius 0.5 m around the part's centre.
    p = np.array([record["sensor_pose"][k] for k in "xyz"])
    assert 0.3 < p[2] < 0.4 and np.linalg.norm(p - points.mean(axis=0)) < 1.0
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_sense_thesis_view_model(demo_yaml, tmp_path):
    assert main(["sense", str(demo_yaml), "--phi", "55", "--theta", "244", "--view-model", "hpr", "--out", str(tmp_path)]) == 0
    points, _ = load_ply(tmp_path / "scan_phi55_theta-116.ply")
    assert len(points) > 1000


def test_unreachable_view_scans_nothing(demo_yaml, tmp_path, capsys):
    assert main(["sense", str(demo_yaml), "--phi", "90", "--theta", "0", "--out", str(tmp_path)]) == 1
    assert "nothing scanned" in capsys.readouterr().out
    assert not list(tmp_path.glob("*.ply"))


def test_bad_scenario_is_one_line_not_a_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scene: {file: x.obj}\nview_sphere: {radius: -1}\n")
    result = subprocess.run(
        [sys.executable, "-m", "bestview_drake.cli", "sense", str(bad), "--phi", "10", "--theta", "0"],
        capture_output=True, text=True,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith("bestview: error:") and str(bad) in result.stderr


def test_sense_thesis_view_model_on_a_reconstructed_cloud_scene(tmp_path):
    from bestview_drake.paths import SCENES_DIR

    scenario = SCENES_DIR / "demo_reconstructed.yaml"
    assert main(["sense", str(scenario), "--phi", "55", "--theta", "244", "--view-model", "hpr", "--out", str(tmp_path)]) == 0
    points, _ = load_ply(tmp_path / "scan_phi55_theta-116.ply")
    assert len(points) > 1000
