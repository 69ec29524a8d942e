"""The procedural assemblies (suite/assemblies.py) and the overlap check of parts in the CAD
(geometry/overlap.py)."""

import numpy as np
import pytest
import trimesh

from bestview_drake.geometry.overlap import overlapping_parts
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.suite.assemblies import ASSEMBLIES, write_assembly
from bestview_drake.twin.truth import load_truth, part_poses

COMMITTED = SCENES_DIR / "assembly"


def _posed(scenario):
    meshes = []
    for part in scenario.parts:
        mesh = trimesh.load(part.file, force="mesh")
        mesh.apply_transform(pose(part.X_WP).GetAsMatrix4())
        meshes.append(mesh)
    return meshes


@pytest.mark.parametrize("assembly", ASSEMBLIES, ids=lambda a: a.name)
def test_the_committed_assembly_is_what_the_generator_writes(tmp_path, assembly):
    files = write_assembly(assembly, tmp_path)
    for key, path in files.items():
        committed = COMMITTED / path.relative_to(tmp_path)
        assert committed.read_bytes() == path.read_bytes(), f"{committed}: regenerate scenes/assembly"
    scenario = load_scenario(COMMITTED / f"{assembly.name}.yaml")
    assert [p.name for p in scenario.parts] == [p.name for p in assembly.parts]
    assert overlapping_parts(_posed(scenario), [p.name for p in scenario.parts]) == []  # they touch the fixture only
    correct = part_poses(scenario, load_truth(COMMITTED / f"{assembly.name}_truth.yaml"))
    wrong = part_poses(scenario, load_truth(COMMITTED / f"{assembly.name}_wrong_truth.yaml"))
    first, second, third = (p.name for p in scenario.parts[:3])
    assert all(correct[p.name].IsExactlyEqualTo(pose(p.X_WP)) for p in scenario.parts)
    assert np.linalg.norm(wrong[first].translation() - correct[first].translation()) == pytest.approx(0.004)
    assert wrong[second] is None
    turn = correct[third].rotation().inverse() @ wrong[third].rotation()
    axis_angle = turn.ToAngleAxis()
    assert np.degrees(axis_angle.angle()) == pytest.approx(20.0, abs=0.02)
    assert abs(axis_angle.axis()[2]) == pytest.approx(1.0, abs=1e-3)  # about the part's own z


def test_overlapping_parts_are_found_and_touching_ones_are_not():
    plate = trimesh.creation.box(extents=(0.1, 0.1, 0.01))  # z in [-0.005, 0.005]
    on_top = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    on_top.apply_translation((0, 0, 0.015))  # touches the plate's top
    sunk = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    sunk.apply_translation((0.03, 0, 0.012))  # 3 mm into the plate
    inside = trimesh.creation.box(extents=(0.004, 0.004, 0.004))  # wholly inside: its sides at z = 0 lie 5 mm deep
    found = overlapping_parts([plate, on_top, sunk, inside], ["plate", "on_top", "sunk", "inside"])
    names = [(a, b) for a, b, _ in found]
    assert names == [("plate", "sunk"), ("plate", "inside")]
    depth = dict(((a, b), d) for a, b, d in found)
    assert depth[("plate", "sunk")] == pytest.approx(0.003, abs=0.0005)
    assert depth[("plate", "inside")] == pytest.approx(0.005, abs=0.0005)
