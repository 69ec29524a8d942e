"""The scenario loader: types, defaults and one clear message per bad input."""

import numpy as np
import pytest

from bestview_drake.errors import BestviewError, ScenarioError
from bestview_drake.scenario import dump_scenario, load_scenario, pose
from bestview_drake.station.builder import make_station
from tests.conftest import write_box


def test_defaults_follow_tables_4_5_and_6_1(box_scenario):
    scenario = load_scenario(box_scenario())
    assert scenario.view_sphere.radius == 0.5
    assert scenario.view_sphere.phi_deg == [5.0, 90.0]
    assert scenario.view_sphere.theta_deg == [-150.0, 150.0]
    assert scenario.sensor.preset == "D415"
    np.testing.assert_allclose(pose(scenario.sensor.X_ES).translation(), [-0.02, 0.0, 0.05285])
    np.testing.assert_allclose(pose(scenario.sensor.X_ES).rotation().matrix(), np.eye(3))
    assert scenario.sensor.resolved("baseline_m") == 0.055
    assert scenario.sensor.resolved("hfov_deg") == pytest.approx(69.4)


def test_preset_override_and_round_trip(box_scenario, tmp_path):
    path = box_scenario("view_sphere: {radius: 0.6, phi_deg: [10, 80]}\n")
    text = path.read_text().replace("sensor:\n", "sensor:\n  preset: D435\n  width: 640\n")
    path.write_text(text)
    scenario = load_scenario(path)
    assert scenario.sensor.resolved("width") == 640 and scenario.sensor.resolved("height") == 720
    assert scenario.sensor.resolved("baseline_m") == 0.05
    again = tmp_path / "again.yaml"
    again.write_text(dump_scenario(scenario))
    reloaded = load_scenario(again)
    assert reloaded.view_sphere.radius == 0.6 and reloaded.view_sphere.phi_deg == [10.0, 80.0]
    assert reloaded.sensor.preset == "D435" and reloaded.sensor.width == 640
    np.testing.assert_allclose(
        pose(reloaded.part.X_WP).GetAsMatrix4(), pose(scenario.part.X_WP).GetAsMatrix4()
    )


@pytest.mark.parametrize(
    "extra, words",
    [
        ("view_sphere: {radiuss: 0.5}\n", ["unknown key 'view_sphere.radiuss'"]),
        ("sensor2: {}\n", ["unknown key 'sensor2'"]),
        ("robot: {X_WB: {translation: [0, 0, 0], rotaton: {}}}\n", ["unknown key 'robot.X_WB.rotaton'"]),
        ("view_sphere: {radius: big}\n", ["view_sphere.radius", "expected a number"]),
        ("seed: 1.5\n", ["seed", "expected an integer"]),
        ("view_sphere: {radius: 0.0}\n", ["view_sphere.radius", "> 0"]),
        ("view_sphere: {radius: -1}\n", ["view_sphere.radius", "> 0"]),
        ("view_sphere: {phi_deg: [90, 5]}\n", ["view_sphere.phi_deg", "out of order"]),
        ("view_sphere: {theta_deg: [10, 10]}\n", ["view_sphere.theta_deg", "out of order"]),
        ("view_sphere: {phi_deg: [5]}\n", ["view_sphere.phi_deg", "[min, max]"]),
        ("sensor: {preset: D455}\n", ["sensor.preset", "D415", "D435"]),
        ("robot: {q_home: [0, 0, 0]}\n", ["robot.q_home", "7 joint angles"]),
        ("reachability: {restarts: -1}\n", ["reachability.restarts"]),
        ("view_sphere: {roll_range_deg: [90, -90]}\n", ["view_sphere.roll_range_deg", "out of order"]),
        ("view_sphere: {roll_range_deg: [-200, 0]}\n", ["view_sphere.roll_range_deg", "[-180.0, 180.0]"]),
        ("view_sphere: {radius_range: [0.6, 0.4]}\n", ["view_sphere.radius_range", "out of order"]),
        ("view_sphere: {radius_range: [0.1, 0.5]}\n", ["view_sphere.radius_range", "depth range"]),
    ],
)
def test_bad_values_name_the_file_and_field(box_scenario, extra, words):
    path = box_scenario(extra.replace("sensor: {preset: D455}\n", ""), name="bad.yaml")
    if "D455" in extra:
        path.write_text(path.read_text().replace("sensor:\n", "sensor:\n  preset: D455\n"))
    with pytest.raises(ScenarioError) as error:
        load_scenario(path)
    message = str(error.value)
    assert str(path) in message
    for word in words:
        assert word in message, message


def test_missing_mesh_file_names_the_field(box_scenario):
    path = box_scenario(base="scene: {file: nowhere.obj}\npart: {file: part.obj}\n")
    with pytest.raises(ScenarioError, match=r"scene\.file: file 'nowhere.obj' not found"):
        load_scenario(path)


def test_missing_scenario_and_broken_yaml(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "none.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("scene: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(broken)


def test_millimetre_mesh_declared_as_metres(box_scenario, tmp_path):
    write_box(tmp_path / "part_mm.stl", (0.06, 0.06, 0.06), scale=1000.0)
    path = box_scenario(name="mm.yaml")
    path.write_text(path.read_text().replace("file: part.obj", "file: part_mm.stl"))
    with pytest.raises(BestviewError) as error:
        make_station(load_scenario(path), render=False)
    assert "part.file" in str(error.value) and "mm" in str(error.value)
    # Declaring the units fixes it.
    path.write_text(path.read_text().replace("file: part_mm.stl", "file: part_mm.stl\n  units: mm"))
    make_station(load_scenario(path), render=False)


def test_metre_mesh_declared_as_millimetres(box_scenario):
    path = box_scenario(name="m_as_mm.yaml")
    path.write_text(path.read_text().replace("file: part.obj", "file: part.obj\n  units: mm"))
    with pytest.raises(BestviewError) as error:
        make_station(load_scenario(path), render=False)
    assert "part.file" in str(error.value) and "units" in str(error.value)


@pytest.mark.parametrize("content", [b"", b"this is not a mesh\n", b"solid empty\nendsolid empty\n"])
def test_broken_or_empty_mesh(box_scenario, tmp_path, content):
    (tmp_path / "broken.stl").write_bytes(content)
    path = box_scenario(name="broken_mesh.yaml")
    path.write_text(path.read_text().replace("file: part.obj", "file: broken.stl"))
    with pytest.raises(BestviewError) as error:
        make_station(load_scenario(path), render=False)
    assert "part.file" in str(error.value) and "broken.stl" in str(error.value)


def test_extra_models_are_checked(box_scenario):
    path = box_scenario("extra_models:\n  - {name: scene, file: part.obj}\n", name="dup.yaml")
    with pytest.raises(ScenarioError, match=r"extra_models\[0\]\.name"):
        load_scenario(path)
    path = box_scenario("extra_models:\n  - {name: tag, file: tag.obj}\n", name="missing.yaml")
    with pytest.raises(ScenarioError, match=r"extra_models\[0\]\.file: file 'tag.obj' not found"):
        load_scenario(path)
    path = box_scenario("extra_models:\n  - {name: tag, fiel: tag.obj}\n", name="typo.yaml")
    with pytest.raises(ScenarioError, match=r"unknown key 'extra_models\[0\]\.fiel'"):
        load_scenario(path)
