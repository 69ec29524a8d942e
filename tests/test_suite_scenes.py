"""The scene suite (scenes/suite/): generator determinism, loadable files, parts, reachable views."""

import csv
import filecmp
import math

import numpy as np
import pytest
import trimesh

from bestview_drake.paths import REPO_DIR
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.suite.generate import SUITE_DIR, SUITE_FILE, SuiteError, generate, load_suite
from bestview_drake.suite.parts import PARTS, symmetric_difference_m3
from bestview_drake.twin.truth import load_truth

SUITE = load_suite(SUITE_FILE)
NAMES = [entry.name for entry in SUITE.scenes]
#: Scenes the slower tests run on: three parts, three fixture kinds, three placements.
SAMPLE = ["keyed_cylinder_bracket_near", "bottle_shelf_right", "demo_plate_low"]


def test_suite_covers_parts_fixtures_and_placements():
    assert len(SUITE.scenes) >= 12
    assert len({e.part for e in SUITE.scenes}) >= 6
    assert {e.fixture for e in SUITE.scenes} == {"u_bracket", "shelf", "tote", "clamp", "bolted_plate"}
    assert {"left", "right", "near", "far", "low", "high"} <= {e.placement for e in SUITE.scenes}
    assert sum(e.occluders > 0 for e in SUITE.scenes) >= 6
    assert set(SAMPLE) <= set(NAMES)


def test_generator_gives_the_committed_bytes_twice(tmp_path):
    first, second = tmp_path / "a", tmp_path / "b"
    generate(SUITE_FILE, first, only=SAMPLE)
    generate(SUITE_FILE, second, only=SAMPLE)
    files = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert len(files) == 5 * len(SAMPLE)  # part, render, collision, scenario, truth
    for rel in files:
        assert (first / rel).read_bytes() == (second / rel).read_bytes(), rel
        assert filecmp.cmp(first / rel, SUITE_DIR / rel, shallow=False), f"{rel} differs from the committed file"


@pytest.mark.parametrize("name", NAMES)
def test_committed_scene_loads_and_its_truth_is_a_wrong_mounting(name):
    scenario = load_scenario(SUITE_DIR / f"{name}.yaml")
    truth = load_truth(SUITE_DIR / f"{name}_truth.yaml")
    nominal, actual = pose(scenario.part.X_WP), truth.part_X_WP.GetDeterministicValue()
    offset_mm = np.abs(actual.translation() - nominal.translation()) * 1000
    assert np.all((offset_mm[:2] >= 1.9) & (offset_mm[:2] <= 5.1)) and offset_mm[2] < 1e-6
    angle = math.degrees(nominal.rotation().inverse().multiply(actual.rotation()).ToAngleAxis().angle())
    assert 1.9 <= angle <= 4.1
    faces = sum(len(trimesh.load(f, force="mesh").faces) for f in (scenario.part.file, scenario.scene.file))
    assert faces < 5000
    # The part stands clear of the fixture: its nominal and actual poses are inside no piece.
    pieces = trimesh.load(scenario.scene.collision_file, force="mesh").split(only_watertight=False)
    part = trimesh.load(scenario.part.file, force="mesh")
    for X in (nominal, actual):
        p_WQ = trimesh.transform_points(part.vertices, X.GetAsMatrix4())
        p_AQ = trimesh.transform_points(p_WQ, pose(scenario.scene.X_WA).inverse().GetAsMatrix4())
        for piece in pieces:
            assert not np.any(piece.contains(p_AQ)), name


@pytest.mark.parametrize("name", [n for n, p in PARTS.items() if p.symmetry is not None])
def test_near_symmetric_part_differs_from_its_turned_copy_by_its_feature(name):
    part = PARTS[name]
    mesh = part.build()
    symmetry = part.symmetry
    difference = symmetric_difference_m3(mesh, symmetry.axis, symmetry.angle_deg)
    # The feature where it is and its image where it is not: twice its volume (0.25 to 1.3 cm^3;
    # issue 23's key and pin the smallest), a figure that is 0 without the feature and far larger
    # for a part that is not near-symmetric.
    assert difference == pytest.approx(2 * symmetry.feature_volume_m3, rel=0.1)
    assert 2e-7 < difference < 0.03 * mesh.volume


@pytest.mark.parametrize("name", [n for n, p in PARTS.items() if p.symmetry is None])
def test_asymmetric_part_is_far_from_its_turned_copy(name):
    mesh = PARTS[name].build()
    assert mesh.is_watertight
    assert symmetric_difference_m3(mesh, (0.0, 0.0, 1.0), 180.0) > 0.1 * mesh.volume


def test_suite_file_errors_name_the_field(tmp_path):
    text = SUITE_FILE.read_text().replace("part: valve_body", "part: teapot", 1)
    bad = tmp_path / "suite.yaml"
    bad.write_text(text)
    with pytest.raises(SuiteError, match=r"scenes\[3\]\.part: expected one of .*'teapot'"):
        load_suite(bad)


def _best_views():
    """The best view (most part pixels) of each scene in bench/suite/checks.csv."""
    best = {}
    with open(REPO_DIR / "bench" / "suite" / "checks.csv") as f:
        for row in csv.DictReader(f):
            if row["scene"] not in best or int(row["part_pixels"]) > int(best[row["scene"]]["part_pixels"]):
                best[row["scene"]] = row
    return best


@pytest.mark.parametrize("name", SAMPLE)
def test_a_grid_view_is_reachable_and_sees_the_part(name):
    from bestview_drake.suite.check import SceneChecker

    row = _best_views()[name]
    view = SceneChecker(load_scenario(SUITE_DIR / f"{name}.yaml")).view(float(row["phi_deg"]), float(row["theta_deg"]))
    assert view.reachable, view
    assert view.part_pixels >= 500
    assert view.part_pixels == pytest.approx(int(row["part_pixels"]), rel=0.05)


def test_a_suite_of_other_parts_and_placements(tmp_path):
    # A part the library does not have (an STL in millimetres) in every fixture kind, at a placement
    # the committed suite does not use: the generator sizes each fixture around it.
    part = trimesh.creation.cylinder(radius=30.0, height=70.0, sections=24)
    part.apply_translation((0.0, 0.0, 35.0))
    part.export(tmp_path / "drum.stl")
    scenes = "\n".join(
        f"  - {{name: drum_{kind}, seed: {i}, part: drum.stl, units: mm, fixture: {kind}, placement: aside, occluders: 2}}"
        for i, kind in enumerate(["u_bracket", "shelf", "tote", "clamp", "bolted_plate"]))
    suite_file = tmp_path / "suite.yaml"
    suite_file.write_text("placements:\n  aside: {position: [0.45, 0.25, 0.10], opening_deg: [-100.0, -80.0]}\n"
                          f"scenes:\n{scenes}\n")
    written = generate(suite_file, tmp_path / "out")
    assert len(written) == 5
    for path in written:
        scenario = load_scenario(path)
        assert scenario.part.file.endswith("part_drum.obj")
        X_AP = pose(scenario.scene.X_WA).inverse() @ pose(scenario.part.X_WP)
        p_AQ = trimesh.transform_points(trimesh.load(scenario.part.file, force="mesh").vertices, X_AP.GetAsMatrix4())
        for piece in trimesh.load(scenario.scene.collision_file, force="mesh").split(only_watertight=False):
            assert not np.any(piece.contains(p_AQ)), path.name
        assert load_truth(path.with_name(path.stem + "_truth.yaml")).part_present
    bad = suite_file.read_text().replace("units: mm", "units: inch", 1)
    suite_file.write_text(bad)
    with pytest.raises(SuiteError, match=r"scenes\[0\]\.units: expected 'm' or 'mm'"):
        load_suite(suite_file)
