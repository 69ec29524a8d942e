"""A scenario round-trips through its YAML, and an overlay is the same change made in the file."""

import pytest

from bestview_drake.errors import ScenarioError
from bestview_drake.io.typed_yaml import TaggedMapping, merge_yaml
from bestview_drake.scenario import apply_overlay, dump_scenario, load_scenario, overlay_of, pose

#: Every section set away from its defaults, poses in both rotation forms.
SECTIONS = """\
view_sphere: {radius: 0.6, phi_deg: [10, 80], roll_range_deg: [-30, 30]}
sensor: {preset: D435, width: 640, noise: {enabled: false}, X_ES: {translation: [-0.02, 0.0, 0.05], rotation: !AngleAxis {angle_deg: 2, axis: [0, 0, 1]}}}
robot: {X_WB: {translation: [0.0, 0.0, 0.01], rotation: !Rpy {deg: [0, 0, 5]}}}
planner: {method: grid, grid_n_phi: 4, cost: {function: J1}, bo: {alpha: 1000.0}}
matching: {backend: fpfh, sampling_rel: 0.04}
inspection: {max_views: 3, tolerance: {translation_mm: 1.5}, motion: {planner: AORRTC}}
reconstruction: {voxel_size_m: 0.003, path: {scans: 4}, sensor_poses: [{translation: [0.5, 0.0, 0.5]}]}
seed: 7
"""


BOX = """\
scene: {file: block.stl, X_WA: {translation: [0.6, 0.0, 0.0]}}
part: {file: part.obj, X_WP: {translation: [0.6, 0.0, 0.1], rotation: !Rpy {deg: [0, 0, 30]}}}
"""


def test_a_dumped_scenario_loads_back_equal(box_scenario, tmp_path):
    scenario = load_scenario(box_scenario(base=BOX + SECTIONS))
    again = tmp_path / "again.yaml"
    again.write_text(dump_scenario(scenario))
    reloaded = load_scenario(again)
    assert dump_scenario(reloaded) == dump_scenario(scenario)
    assert reloaded.planner == scenario.planner and reloaded.matching == scenario.matching
    assert reloaded.inspection == scenario.inspection and reloaded.seed == 7
    assert pose(reloaded.sensor.X_ES).IsExactlyEqualTo(pose(scenario.sensor.X_ES))


def test_the_demo_round_trips(demo_yaml, tmp_path):
    scenario = load_scenario(demo_yaml)
    again = tmp_path / "demo_again.yaml"
    again.write_text(dump_scenario(scenario))
    assert dump_scenario(load_scenario(again)) == dump_scenario(scenario)


CHANGE = {"planner": {"bo": {"alpha": 2e4}, "method": "random"}, "view_sphere": {"theta_deg": [-90.0, 90.0]},
          "robot": {"X_WB": {"translation": [0.0, 0.1, 0.0]}}, "seed": 3}
IN_THE_FILE = ("planner: {method: random, bo: {alpha: 20000.0}}\nview_sphere: {theta_deg: [-90.0, 90.0]}\n"
               "robot: {X_WB: {translation: [0.0, 0.1, 0.0]}}\nseed: 3\n")


def test_an_overlay_equals_the_same_change_in_the_file(box_scenario):
    edited = load_scenario(box_scenario(IN_THE_FILE, name="edited.yaml"))
    path = box_scenario(name="plain.yaml")
    overlaid = apply_overlay(load_scenario(path), CHANGE, "the test")
    assert dump_scenario(overlaid) == dump_scenario(edited)
    assert dump_scenario(load_scenario(path, [CHANGE], "the test")) == dump_scenario(edited)
    assert overlaid.source == str(path)
    # The rest of a section keeps the file's values; the overlay changed nothing it was given.
    assert overlaid.planner.bo.initial_views == edited.planner.bo.initial_views
    assert CHANGE["planner"] == {"bo": {"alpha": 2e4}, "method": "random"}


def test_overlays_apply_in_order_and_empty_ones_change_nothing(box_scenario):
    path = box_scenario()
    scenario = load_scenario(path, [{"seed": 1}, {}, {"seed": 2}])
    assert scenario.seed == 2
    assert dump_scenario(load_scenario(path, [{}])) == dump_scenario(load_scenario(path))


def test_an_overlay_is_checked_like_a_file(box_scenario):
    path = box_scenario()
    with pytest.raises(ScenarioError, match=r"box.yaml with the command line: unknown key 'planner.bo.alph'"):
        load_scenario(path, [{"planner": {"bo": {"alph": 1.0}}}], "the command line")
    with pytest.raises(ScenarioError, match=r"box.yaml with the command line: inspection.min_score: expected a score"):
        load_scenario(path, [{"inspection": {"min_score": 2.0}}], "the command line")


def test_overlay_of_nests_dotted_fields_and_leaves_out_none():
    assert overlay_of({"planner.bo.alpha": 1.0, "planner.method": "bo", "seed": None, "reconstruction.icp.enabled": None}) \
        == {"planner": {"bo": {"alpha": 1.0}, "method": "bo"}}
    assert overlay_of({}) == {}


def test_overlay_of_writes_typed_values_in_their_yaml_form(box_scenario):
    import numpy as np
    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform, RollPitchYaw

    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, np.radians(10.0)), [0.0, 0.05, 0.0])
    overlay = overlay_of({"robot.X_WB": Transform(X_WB), "view_sphere.center": np.array([0.6, 0.0, 0.15]),
                          "planner.grid_n_phi": np.int64(5)})
    scenario = load_scenario(box_scenario(), [overlay], "the test")
    assert pose(scenario.robot.X_WB).IsNearlyEqualTo(X_WB, 1e-12)
    assert scenario.view_sphere.center == [0.6, 0.0, 0.15] and scenario.planner.grid_n_phi == 5
    moved = apply_overlay(scenario, {"view_sphere": {"radius": np.float64(0.55)}}, "the test")
    assert moved.view_sphere.radius == 0.55 and moved.view_sphere.center == [0.6, 0.0, 0.15]


def test_a_tagged_rotation_is_replaced_not_merged():
    base = {"X": {"translation": [0, 0, 0], "rotation": TaggedMapping("!Rpy", {"deg": [0, 0, 30]})}}
    merged = merge_yaml(base, {"X": {"rotation": TaggedMapping("!AngleAxis", {"angle_deg": 5, "axis": [1, 0, 0]})}})
    assert merged["X"]["translation"] == [0, 0, 0]
    assert merged["X"]["rotation"].tag == "!AngleAxis" and set(merged["X"]["rotation"]) == {"angle_deg", "axis"}
    assert base["X"]["rotation"].tag == "!Rpy"  # the base is not changed
