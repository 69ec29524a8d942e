"""An assembly's evaluation (offline/assembly.py): every part rendered, a view rendered once and
each part it sees matched and judged on its own."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from bestview_drake.offline.assembly import (
    ABSENT_DEPTH_M,
    AssemblyEvaluator,
    EvaluationStats,
    part_candidates,
    part_scenario,
)
from bestview_drake.errors import ScenarioError
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario, pose

HOUSING = SCENES_DIR / "assembly" / "housing_connectors.yaml"


def test_part_scenario_puts_the_others_in_as_colliding_extra_models():
    scenario = load_scenario(HOUSING)
    second = part_scenario(scenario, 1)
    assert second.part.file == scenario.parts[1].file
    assert pose(second.part.X_WP).IsExactlyEqualTo(pose(scenario.parts[1].X_WP))
    assert [m.name for m in second.extra_models] == ["conn_top_a", "conn_front"]
    assert all(m.collision for m in second.extra_models)
    poses = {p.name: pose(p.X_WP) for p in scenario.parts}
    poses["conn_top_a"] = None
    poses["conn_front"] = RigidTransform([0.5, -0.05, 0.031])
    real = part_scenario(scenario, 0, poses)
    assert real.part.X_WP.translation[2] == pytest.approx(-ABSENT_DEPTH_M)  # the station's part, absent
    assert [m.name for m in real.extra_models] == ["conn_top_b", "conn_front"]
    assert real.extra_models[1].X_WM.translation[2] == pytest.approx(0.031)
    moved = part_scenario(scenario, 1, poses)
    assert [m.name for m in moved.extra_models] == ["conn_front"]  # an absent other part is left out


def test_one_render_judges_every_part_it_sees():
    scenario = load_scenario(HOUSING)
    evaluator = AssemblyEvaluator(scenario)
    poses, owners = part_candidates(scenario, 1, 1)  # (phi 5 deg, theta -150 deg) above each part
    assert len(poses) == 3 and owners == [0, 1, 2]
    reach = evaluator.checker.check(poses[0])
    assert reach.reachable
    stats = EvaluationStats()
    result = evaluator.evaluate(reach.q, stats)
    # the front connector stands 28 mm out of the front face: seen from above too
    assert np.all(np.isfinite(result["score"]))
    assert stats.renders == 1 and stats.matches == 3  # one render, one match per part seen
    # each matcher found its own part (searched in its own region), not a neighbour 90 mm away
    assert np.all(result["error_mm"] < 30.0), result["error_mm"]
    assert np.nansum(result["correct"]) >= 1
    assert result["correct"][1] == 1.0 and result["error_mm"][1] < 2.0  # conn_top_b, face-on


def test_parts_that_overlap_in_the_cad_are_refused_with_one_line(tmp_path):
    text = HOUSING.read_text().replace("meshes/", f"{HOUSING.parent}/meshes/")
    # conn_top_b put 10 mm into conn_top_a's place: they share volume
    text = text.replace("translation: [0.5450, 0.0100, 0.0600]", "translation: [0.4650, 0.0000, 0.0600]")
    path = tmp_path / "overlap.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as caught:
        AssemblyEvaluator(load_scenario(path))
    line = str(caught.value)
    assert line.startswith(f"{path}: parts[1].X_WP: expected parts that do not overlap in the CAD, got conn_top_b ")
    assert "mm deep in conn_top_a" in line and "\n" not in line
