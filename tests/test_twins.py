"""A verdict that knows its twins (issue 23): the plan says whether a view tells the part from its
twin, the inspection fails a part turned to its twin by name, and says "undetermined" where no
view tells.

The connector (`suite.parts.pin_connector`: three pins in a row, a fourth off it) on its bolted
plate; its twin is the half turn about z, where only the fourth pin differs. Views: the best of
its plan (phi 75.0, theta -108.5), which sees the pins; the inspection runs without the mapping.
"""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.io.views_csv import ViewRecord
from bestview_drake.offline.twins import twin_report, warning_line
from bestview_drake.online.manual_plan import write_manual_plan
from bestview_drake.online.planning_scene import PlanningScene
from bestview_drake.online.reader import load_plan
from bestview_drake.online.sequence import inspect
from bestview_drake.online.verdict_file import FAIL, PASS, TWIN, UNDETERMINED
from bestview_drake.paths import SCENES_DIR
from bestview_drake.perception.model import part_model
from bestview_drake.perception.twins import part_twins, tell_margin, told_apart
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.twin.cell import real_cell
from bestview_drake.twin.sim import SimCell
from bestview_drake.twin.truth import TruthConfig

VIEW = (74.9992, -108.513, 0.449)


@pytest.fixture(scope="module")
def connector(tmp_path_factory):
    scenario = load_scenario(SCENES_DIR / "suite" / "connector_plate_near.yaml")
    config = scenario.inspection
    config = dataclasses.replace(config, scan=dataclasses.replace(config.scan, waypoints=[]))
    scenario = dataclasses.replace(scenario, inspection=config)
    model = part_model(scenario)
    twins = [t for t in part_twins(scenario, model) if not t.exact]
    return dict(scenario=scenario, model=model, twins=twins, checker=reachability_checker(scenario),
                scene=PlanningScene(scenario, config.motion.margin_m), plans=tmp_path_factory.mktemp("plans"))


def _record(margin: float, correct: int = 1, reach: int = 1) -> ViewRecord:
    return ViewRecord(x=0.3, y=0.0, z=0.5, qx=0.0, qy=0.0, qz=0.0, qw=1.0, reach=reach, score=0.4, phi_deg=60.0,
                      theta_deg=-100.0, cost=-0.4, iteration=0, method="grid", reason="reachable", correct=correct,
                      margin=margin)


def test_the_connector_has_a_half_turn_twin_and_the_plan_says_whether_a_view_tells_it(connector):
    twins = connector["twins"]
    assert len(twins) == 1 and twins[0].angle_deg == pytest.approx(180.0, abs=0.5)
    assert abs(twins[0].axis_P[2]) > 0.999 and 0.01 < twins[0].telling < 0.1  # the fourth pin, and where it goes
    need = tell_margin(twins)
    assert need == pytest.approx(0.25 * twins[0].telling) and told_apart(need, twins) and not told_apart(need / 2, twins)
    scenario, model = connector["scenario"], connector["model"]
    blind = twin_report(scenario, [_record(need / 2), _record(0.5, correct=0), _record(0.5, reach=-1)], model)
    assert not blind["told_apart"] and blind["views"] == [] and blind["best_margin"] == pytest.approx(need / 2)
    assert "no reachable view tells the part from its twin (180 deg about the part's axis" in warning_line(blind)
    seeing = twin_report(scenario, [_record(need / 2), _record(2 * need)], model)
    assert seeing["told_apart"] and [v["margin"] for v in seeing["views"]] == [2 * need]
    assert warning_line(seeing) is None


def _inspect(connector, X_PnPt: np.ndarray, views, name: str):
    scenario = connector["scenario"]
    plan_dir = connector["plans"] / name
    write_manual_plan(scenario, views, plan_dir, connector["checker"])
    X_WPn = pose(scenario.part.X_WP)
    truth = TruthConfig(part_X_WP=Transform(X_WPn @ RigidTransform(X_PnPt)), seed=1)
    config = scenario.inspection
    cell = SimCell(real_cell(scenario, truth), config.motion.resolution_rad, config.motion.speed_rad_s)
    return inspect(scenario, load_plan(plan_dir), cell.robot, cell.camera, config=config, scene=connector["scene"],
                   reach_check=connector["checker"].check, model=connector["model"]).verdict


def test_a_part_turned_to_its_twin_fails_by_name_where_the_view_tells(connector):
    twin = connector["twins"][0]
    verdict = _inspect(connector, twin.S, [VIEW], "turned")
    assert verdict.status == FAIL and verdict.twin == twin.words()
    assert "turned 180 deg about the part's axis" in verdict.reason and "its twin" in verdict.summary()
    assert verdict.deviation.angle_deg == pytest.approx(180.0, abs=1.0)
    correct = _inspect(connector, np.eye(4), [VIEW], "correct")
    assert correct.status == PASS and correct.twin == ""


def test_a_view_that_cannot_tell_is_passed_over_and_none_is_undetermined(connector, monkeypatch):
    """With the margin a view needs raised above any view's, every view is passed over."""
    import bestview_drake.perception.twins as twins_module

    monkeypatch.setattr(twins_module, "TELL_SHARE", 10.0)
    verdict = _inspect(connector, np.eye(4), [VIEW], "blind")
    assert verdict.status == UNDETERMINED and verdict.attempts[0].outcome == TWIN
    assert verdict.reason.startswith("this view cannot tell the part from its 180 deg twin about the part's axis")
    assert "margin" in verdict.reason and verdict.twin.startswith("180 deg") and math.isnan(verdict.score)


def test_the_keyed_flange_has_its_sixth_turns_as_twins():
    """Six bolt holes, one keyed: the turns by 60 deg either way are near-symmetries (the key's
    hole tells them), tried beside the half and third turns (`perception.symmetry.ANGLES_DEG`)."""
    scenario = load_scenario(SCENES_DIR / "suite" / "flange_plate_center.yaml")
    twins = part_twins(scenario, part_model(scenario))
    sixths = [t for t in twins if abs(t.angle_deg - 60.0) < 2.0]
    assert len(sixths) == 2 and not any(t.exact for t in sixths), [t.words() for t in twins]
    assert {round(t.angle_deg) for t in twins} >= {60, 120, 180}
