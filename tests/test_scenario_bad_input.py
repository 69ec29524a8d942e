"""Bad scenario files and options: one line that names the file and the field, exit status 2.

Each case gave a traceback or a silently wrong value before the scenario layer checked it: a
non-UTF-8 file, a rotation matrix, NaN angles or positions, a zero rotation axis (which scaled the
part by cos(angle)), a key given twice (the last one won), a NaN or negative alpha, and a bad
`inspection` section that `bestview plan` did not look at.
"""

import math

import pytest

from bestview_drake.cli import main
from bestview_drake.errors import ScenarioError
from bestview_drake.scenario import apply_overlay, load_scenario


def _plan(path, tmp_path, capsys, *options) -> tuple[int, str]:
    """`bestview plan PATH --out ...`: its exit status and its one line of stderr."""
    status = main(["plan", str(path), "--out", str(tmp_path / "out"), "--method", "random", *options])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return status, err[0]


def _part_pose(box_scenario, pose_text: str, name: str = "bad.yaml"):
    """The box scenario with the part's X_WP replaced by `pose_text`."""
    path = box_scenario(name=name)
    path.write_text(path.read_text().replace("X_WP: {translation: [0.6, 0.0, 0.1]}", f"X_WP: {pose_text}"))
    return path


@pytest.mark.parametrize("pose_text, field, words", [
    ("{translation: [0.6, 0.0, 0.1], rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}", "part.X_WP.rotation",
     "a rotation matrix is not read"),
    ("{translation: [0.6, 0.0, 0.1], rotation: !Rpy {deg: [.nan, 0, 30]}}", "part.X_WP.rotation.deg[0]", "nan"),
    ("{translation: [0.6, 0.0, 0.1], rotation: !AngleAxis {angle_deg: 30, axis: [0, 0, 0]}}",
     "part.X_WP.rotation.axis", "non-zero axis"),
    ("{translation: [.nan, 0.0, 0.1]}", "part.X_WP.translation[0]", "nan"),
    ("{translation: [0.6, 0.0, 0.1], rotation: {deg: [0, 0, 30]}}", "part.X_WP.rotation", "without a tag"),
    ("{translation: [0.6, 0.0, 0.1], rotation: !Quaternion {w: 1, x: 0, y: 0, z: 0}}", "part.X_WP.rotation",
     "got !Quaternion {"),
])
def test_a_bad_pose_names_the_file_and_the_field(box_scenario, tmp_path, capsys, pose_text, field, words):
    path = _part_pose(box_scenario, pose_text)
    status, line = _plan(path, tmp_path, capsys)
    assert status == 2
    assert f"{path}: {field}: expected" in line and words in line, line


def test_a_non_utf8_file(box_scenario, tmp_path, capsys):
    path = box_scenario(name="latin1.yaml")
    path.write_bytes(path.read_bytes() + "# café\n".encode("latin-1"))
    status, line = _plan(path, tmp_path, capsys)
    assert status == 2
    assert f"{path}: line 9: not UTF-8 text (byte 0xe9)" in line, line


def test_a_key_given_twice(box_scenario, tmp_path, capsys):
    path = box_scenario("seed: 1\nplanner: {random_views: 3}\nseed: 2\n", name="twice.yaml")
    status, line = _plan(path, tmp_path, capsys)
    assert status == 2
    assert f"{path}: line 11: key 'seed' given twice (first on line 9)" in line, line


def test_a_key_given_twice_in_a_section(box_scenario):
    path = box_scenario("view_sphere:\n  radius: 0.5\n  radius: 0.7\n", name="twice.yaml")
    with pytest.raises(ScenarioError, match=r"twice.yaml: line 11: key 'radius' given twice \(first on line 10\)"):
        load_scenario(path)


def test_a_merge_key_may_be_overridden(box_scenario):
    """`<<: *anchor` brings keys in; a key beside it overrides them (no duplicate)."""
    path = box_scenario("_base: &base {radius: 0.5, roll_deg: 10.0}\n", name="anchor.yaml")
    path.write_text(path.read_text().replace("_base: &base", "view_sphere: &base") +
                    "planner: {random_views: 3}\n")
    assert load_scenario(path).view_sphere.roll_deg == 10.0


@pytest.mark.parametrize("alpha, shown", [("-5", "-5.0"), ("1e400", "inf")])
def test_plan_alpha_out_of_range(box_scenario, tmp_path, capsys, alpha, shown):
    path = box_scenario(name="box.yaml")
    status, line = _plan(path, tmp_path, capsys, "--alpha", alpha)
    assert status == 2
    assert "alpha" in line and ("planner.bo.alpha" in line or "--alpha" in line), line
    if "planner.bo.alpha" in line:
        assert f"{path} with the command line: planner.bo.alpha: expected a number >= 0, got {shown}" in line


def test_plan_alpha_nan(box_scenario, tmp_path, capsys):
    status, line = _plan(box_scenario(), tmp_path, capsys, "--alpha", "nan")
    assert status == 2 and "alpha" in line and "nan" in line, line


@pytest.mark.parametrize("alpha, shown", [(math.nan, "nan"), (-5.0, "-5.0")])
def test_an_overlay_alpha_names_the_file_and_the_field(box_scenario, alpha, shown):
    path = box_scenario()
    scenario = load_scenario(path)
    with pytest.raises(ScenarioError) as error:
        apply_overlay(scenario, {"planner": {"bo": {"alpha": alpha}}}, "the command line")
    assert str(error.value).startswith(f"{path} with the command line: planner.bo.alpha: expected")
    assert shown in str(error.value)


def test_plan_rejects_a_bad_inspection_section(box_scenario, tmp_path, capsys):
    path = box_scenario("inspection: {max_views: 0}\n", name="inspection.yaml")
    status, line = _plan(path, tmp_path, capsys)
    assert status == 2
    assert f"{path}: inspection.max_views: expected an integer >= 1, got 0" in line, line


def test_a_bad_reconstruction_section_fails_at_load(box_scenario):
    path = box_scenario("reconstruction: {path: {scans: 0}}\n", name="recon.yaml")
    with pytest.raises(ScenarioError, match=r"recon.yaml: reconstruction.path.scans: expected at least 1 scan, got 0"):
        load_scenario(path)
