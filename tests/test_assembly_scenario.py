"""An assembly's scenario (`parts:`) and truth (each part by name), and the one-part shorthand.

`part:` loads as the one-element `parts` named "part"; `parts:` sets `part` to the first part, so
the one-part workflows read `scenario.part` either way. Each mistake is one line naming the file
and the dotted field.
"""

import textwrap

import numpy as np
import pytest

from bestview_drake.cli import main
from bestview_drake.errors import ScenarioError
from bestview_drake.scenario import (
    apply_overlay,
    dump_scenario,
    is_one_part,
    load_scenario,
    overlay_of,
    part_tolerance,
    scenario_from_text,
)
from bestview_drake.twin.truth import TruthError, actual_part_pose, load_truth, part_poses

BASE = textwrap.dedent("""\
    scene:
      file: block.stl
      X_WA: {translation: [0.6, 0.0, 0.0]}
    sensor:
      noise: {enabled: false}
    """)

PARTS = textwrap.dedent("""\
    parts:
      - {name: bolt_1, file: part.obj, X_WP: {translation: [0.55, -0.1, 0.1]}}
      - {name: bolt_2, file: part.obj, X_WP: {translation: [0.55, 0.1, 0.1]},
         tolerance: {translation_mm: 1.0, rotation_deg: 0.5}}
      - {name: plate, file: block.stl, X_WP: {translation: [0.6, 0.0, 0.0], rotation: !Rpy {deg: [0, 0, 90]}}}
    """)


def _assembly(box_scenario, parts: str = PARTS, name: str = "assembly.yaml", extra: str = ""):
    return box_scenario(base=BASE + parts + extra, name=name)


def test_the_shorthand_is_a_one_element_list(box_scenario):
    scenario = load_scenario(box_scenario())
    assert [p.name for p in scenario.parts] == ["part"]
    assert scenario.parts[0].file == scenario.part.file
    assert np.allclose(scenario.parts[0].X_WP.translation, [0.6, 0.0, 0.1])
    assert is_one_part(scenario)
    assert part_tolerance(scenario.parts[0], scenario.inspection.tolerance) == scenario.inspection.tolerance
    # written back as `part:` alone, and an overlay of the part moves it in both forms
    text = dump_scenario(scenario)
    assert "parts: []" in text
    moved = apply_overlay(scenario, overlay_of({"part.X_WP": {"translation": [0.1, 0.2, 0.3]}}), "a test")
    assert np.allclose(moved.parts[0].X_WP.translation, [0.1, 0.2, 0.3])
    assert np.allclose(moved.part.X_WP.translation, [0.1, 0.2, 0.3])


def test_an_assembly_loads_its_parts_and_round_trips(box_scenario):
    path = _assembly(box_scenario)
    scenario = load_scenario(path)
    assert [p.name for p in scenario.parts] == ["bolt_1", "bolt_2", "plate"]
    assert scenario.parts[0].file == scenario.parts[1].file  # one mesh, two parts
    assert scenario.parts[2].file.endswith("block.stl") and scenario.parts[2].file.startswith("/")
    assert scenario.part.file == scenario.parts[0].file  # the first part for the one-part code
    assert np.allclose(scenario.part.X_WP.translation, [0.55, -0.1, 0.1])
    assert not is_one_part(scenario)
    tolerance = scenario.inspection.tolerance
    assert part_tolerance(scenario.parts[0], tolerance) == tolerance
    assert part_tolerance(scenario.parts[1], tolerance).translation_mm == 1.0
    again = scenario_from_text(dump_scenario(scenario), str(path))
    assert [p.name for p in again.parts] == ["bolt_1", "bolt_2", "plate"]
    assert again.parts[1].tolerance.rotation_deg == 0.5
    assert np.allclose(again.part.X_WP.translation, scenario.part.X_WP.translation)
    overlaid = apply_overlay(scenario, overlay_of({"seed": 4, "assembly.cover.objective_fraction": 0.9}), "a test")
    assert overlaid.seed == 4 and overlaid.assembly.cover.objective_fraction == 0.9
    assert [p.name for p in overlaid.parts] == ["bolt_1", "bolt_2", "plate"]


@pytest.mark.parametrize("parts, field, words", [
    (PARTS.replace("name: bolt_2", "name: bolt_1"), "parts[1].name", "unique among the parts (parts[0] is 'bolt_1'"),
    (PARTS.replace("name: plate", "name: ''"), "parts[2].name", "a name of letters"),
    (PARTS.replace("name: plate", "name: panda"), "parts[2].name", "other than the station's"),
    (PARTS.replace("[0.6, 0.0, 0.0], rotation: !Rpy {deg: [0, 0, 90]}", "[0.6, .nan, 0.0]"),
     "parts[2].X_WP.translation[1]", "nan"),
    (PARTS.replace("rotation: !Rpy {deg: [0, 0, 90]}", "rotation: !AngleAxis {angle_deg: 3, axis: [0, 0, 0]}"),
     "parts[2].X_WP.rotation.axis", "non-zero axis"),
    (PARTS.replace("translation_mm: 1.0", "translation_mm: -1.0"), "parts[1].tolerance.translation_mm",
     "a tolerance > 0"),
    (PARTS.replace("file: block.stl", "file: nowhere.stl"), "parts[2].file", "not found"),
    (PARTS.replace("units: m", "") .replace("{name: plate,", "{name: plate, units: cm,"), "parts[2].units",
     "'m' or 'mm'"),
    (PARTS + "part: {file: part.obj}\n", "part", "either part: (one part) or parts: (an assembly), got both"),
    (PARTS + "assembly: {cover: {objective_fraction: 1.5}}\n", "assembly.cover.objective_fraction",
     "a fraction in (0, 1]"),
    (PARTS + "assembly: {cycle: {settle_s: -0.1}}\n", "assembly.cycle.settle_s", "a time in [0, 60]"),
])
def test_a_bad_part_names_the_file_and_the_field(box_scenario, parts, field, words):
    path = _assembly(box_scenario, parts)
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    line = str(caught.value)
    assert "\n" not in line
    assert line.startswith(f"{path}: {field}") and words in line, line


def test_a_part_named_as_an_extra_model(box_scenario):
    extra = "extra_models:\n  - {name: plate, file: part.obj}\n"
    with pytest.raises(ScenarioError, match=r"parts\[2\]\.name: expected a name other than .* extra models'"):
        load_scenario(_assembly(box_scenario, extra=extra))


def test_cli_duplicate_part_names_exit_2_with_one_line(box_scenario, tmp_path, capsys):
    path = _assembly(box_scenario, PARTS.replace("name: plate", "name: bolt_2"))
    status = main(["plan", str(path), "--out", str(tmp_path / "out"), "--method", "random"])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert f"{path}: parts[2].name: expected a name unique among the parts" in err[0], err


# The truth: each part by name.

def _truth(tmp_path, text: str):
    path = tmp_path / "truth.yaml"
    path.write_text(textwrap.dedent(text))
    return load_truth(path)


def test_the_truth_gives_each_part_present_absent_or_its_pose(box_scenario, tmp_path):
    scenario = load_scenario(_assembly(box_scenario))
    truth = _truth(tmp_path, """\
        parts:
          - {name: bolt_2, present: false}
          - {name: plate, X_WP: {translation: [0.601, 0.002, 0.0]}}
        """)
    poses = part_poses(scenario, truth)
    assert list(poses) == ["bolt_1", "bolt_2", "plate"]
    assert np.allclose(poses["bolt_1"].translation(), [0.55, -0.1, 0.1])  # not named: nominal
    assert poses["bolt_2"] is None
    assert np.allclose(poses["plate"].translation(), [0.601, 0.002, 0.0])
    assert np.allclose(poses["plate"].rotation().matrix(), np.eye(3))  # the truth's pose, not the nominal's turn
    assert np.allclose(actual_part_pose(scenario, truth).translation(), [0.55, -0.1, 0.1])


def test_the_one_part_truth_still_reads(box_scenario, tmp_path):
    scenario = load_scenario(box_scenario())
    moved = _truth(tmp_path, "part_X_WP: {translation: [0.61, 0.0, 0.1]}\n")
    assert np.allclose(part_poses(scenario, moved)["part"].translation(), [0.61, 0.0, 0.1])
    assert np.allclose(actual_part_pose(scenario, moved).translation(), [0.61, 0.0, 0.1])
    assert part_poses(scenario, _truth(tmp_path, "part_present: false\n")) == {"part": None}
    by_name = _truth(tmp_path, "parts: [{name: part, present: false}]\n")
    assert actual_part_pose(scenario, by_name) is None


@pytest.mark.parametrize("text, field, words", [
    ("parts: [{name: a}, {name: a}]\n", "parts[1].name", "a part's name, given once"),
    ("parts: [{name: a}]\npart_present: false\n", "parts", "either parts: (by name) or part_present"),
    ("parts: [{name: a, present: false, X_WP: {translation: [0, 0, 0]}}]\n", "parts[0].X_WP",
     "no pose for a part that is not present"),
])
def test_a_bad_truth_part_names_the_file_and_the_field(tmp_path, text, field, words):
    with pytest.raises(TruthError) as caught:
        _truth(tmp_path, text)
    assert str(caught.value).startswith(f"{tmp_path / 'truth.yaml'}: {field}: expected") and words in str(caught.value)


def test_a_truth_naming_a_part_the_scenario_lacks(box_scenario, tmp_path):
    scenario = load_scenario(_assembly(box_scenario))
    truth = _truth(tmp_path, "parts: [{name: bolt_1}, {name: bolt_9, present: false}]\n")
    with pytest.raises(TruthError) as caught:
        part_poses(scenario, truth)
    assert str(caught.value) == (f"{tmp_path / 'truth.yaml'}: parts[1].name: expected one of the scenario's parts "
                                 "(bolt_1, bolt_2, plate), got 'bolt_9'")
