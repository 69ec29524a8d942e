"""`bestview plan` on an assembly (offline/assembly_run.py, cli/plan_assembly.py): the chosen
views in route order from home and back, one row per part, the cycle and its breakdown, and the
bad input (duplicate names, a part out of reach, a budget shorter than one view) one line each.

One plan runs (a 1 x 2 grid per part of the suite's bracket, its fourth bolt moved out of the
arm's reach: about 10 s); the bad-input cases stop before any evaluation."""

import contextlib
import csv
import io
import json

import numpy as np
import pytest

from bestview_drake.cli import main
from bestview_drake.errors import ScenarioError
from bestview_drake.offline.assembly_run import NO_VIEW, cheapest_stop_s, check_cycle_budget, CycleBudgetError
from bestview_drake.offline.assembly_run import _check_budget_against_plan
from bestview_drake.paths import SCENES_DIR
from bestview_drake.planning.assembly_plan import PartFigures, plan_assembly
from bestview_drake.planning.motion_time import path_time, straight_path
from bestview_drake.scenario import load_scenario
from bestview_drake.scenario.assembly import CycleConfig
from bestview_drake.station.arms import ARMS

BRACKET = SCENES_DIR / "assembly" / "bracket_bolts.yaml"
BOLT_4 = "translation: [0.4350, 0.0350, 0.0100]"
#: bolt_4 1.3 m out along x: beyond the Panda's 0.855 m reach from its base at the origin.
FAR = "translation: [1.3000, 0.0350, 0.0100]"


def _copy(tmp_path, name: str, old: str = "", new: str = ""):
    text = BRACKET.read_text().replace("meshes/", f"{BRACKET.parent}/meshes/")
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("assembly")
    scenario = _copy(tmp, "far_bolt.yaml", BOLT_4, FAR)
    out = tmp / "plan"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(["plan", str(scenario), "--out", str(out), "--method", "grid", "--grid-phi", "1",
                       "--grid-theta", "2"])
    return {"status": status, "stderr": stderr.getvalue(), "scenario": load_scenario(scenario), "out": out,
            "stops": _read_csv(out / "assembly_plan.csv"), "parts": _read_csv(out / "parts.csv"),
            "summary": json.loads((out / "summary.json").read_text())}


def test_the_part_out_of_reach_is_named_and_the_others_planned(planned):
    assert planned["status"] == 1
    lines = [line for line in planned["stderr"].splitlines() if line.startswith("bestview:")]
    assert len(lines) == 1 and "no verdict-grade view for " in lines[0]
    assert "bolt_4 (unreachable: none of the 2 views checked around it is reachable" in lines[0]
    parts = {row["part"]: row for row in planned["parts"]}
    assert list(parts) == ["bolt_1", "bolt_2", "bolt_3", "bolt_4"]  # every part, in the scenario's order
    assert parts["bolt_4"]["status"] == NO_VIEW
    assert parts["bolt_4"]["reason"].startswith("unreachable: none of the 2 views checked around it is reachable (2 ")
    unjudged = [name for name, row in parts.items() if row["status"] == NO_VIEW]
    assert planned["summary"]["unjudged"] == unjudged and "bolt_4" in unjudged
    assert all(parts[name]["reason"] and parts[name]["reason"] in lines[0] for name in unjudged)
    assert planned["summary"]["evaluations"]["candidates"] == 8
    assert planned["summary"]["evaluations"]["renders"] == planned["summary"]["evaluations"]["reachable"] <= 6


def test_each_judged_part_is_judged_at_its_stop_within_half_its_tolerance(planned):
    stops, summary = planned["stops"], planned["summary"]
    judged = [row for row in planned["parts"] if row["status"] == "judged"]
    assert judged, "the 1 x 2 grid judges some of the three reachable bolts"
    assert summary["views_chosen"] == len(stops) - 1 >= 1
    for row in judged:
        stop = stops[int(row["stop"]) - 1]
        assert stop["view"] == row["view"] and row["part"] in stop["judges"].split(";")
        assert float(row["detectable_mm"]) < 0.5 * float(row["tolerance_mm"])
        assert float(row["detectable_deg"]) < 0.5 * float(row["tolerance_deg"])
        assert float(row["objective"]) >= 0.8 * float(row["best_objective"])
    # every judged part is matched at exactly one stop
    matched = [name for stop in stops for name in stop["judges"].split(";") if name]
    assert sorted(matched) == sorted(row["part"] for row in judged)
    cover = summary["set_cover"]
    assert cover["method"] == "milp" and cover["lower_bound"] <= summary["views_chosen"] == cover["views"]


def test_the_route_starts_and_ends_at_home_and_the_cycle_is_its_breakdown(planned):
    stops, summary, scenario = planned["stops"], planned["summary"], planned["scenario"]
    arm, speed = ARMS[scenario.robot.model], scenario.assembly.cycle.speed_factor
    q_home = np.asarray(scenario.robot.q_home)
    q = [np.array([float(row[f"q{i}"]) for i in range(7)]) for row in stops]
    assert stops[-1]["view"] == "home" and np.allclose(q[-1], q_home, atol=1e-5)
    assert summary["route"][0] == summary["route"][-1] == "home"
    assert [int(row["view"]) for row in stops[:-1]] == summary["route"][1:-1]
    # the first motion leaves home and the last returns there: their times are those legs' (straight from home)
    assert float(stops[0]["motion_s"]) == pytest.approx(path_time(straight_path(q_home, q[0]), arm, speed), rel=1e-4)
    assert float(stops[-1]["motion_s"]) == pytest.approx(path_time(straight_path(q[-2], q_home), arm, speed), rel=1e-4)
    total = sum(float(row["total_s"]) for row in stops)
    assert total == pytest.approx(summary["cycle_s"], rel=1e-4)
    assert float(stops[-1]["cumulative_s"]) == pytest.approx(summary["cycle_s"], rel=1e-4)
    assert sum(summary["cycle_breakdown_s"].values()) == pytest.approx(summary["cycle_s"], rel=1e-9)
    for row in stops[:-1]:
        parts = sum(float(row[k]) for k in ("motion_s", "settle_s", "capture_s", "match_s"))
        assert float(row["total_s"]) == pytest.approx(parts, rel=1e-4)
        assert float(row["settle_s"]) == scenario.assembly.cycle.settle_s


def _one_line(capsys, *words):
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("bestview: error: "), captured.err
    assert "Traceback" not in captured.err
    for word in words:
        assert str(word) in lines[0], lines[0]


def test_duplicate_part_names_are_one_line_and_exit_2(tmp_path, capsys):
    path = _copy(tmp_path, "duplicate.yaml", "name: bolt_2", "name: bolt_1")
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    _one_line(capsys, path, "parts[1].name", "unique among the parts", "bolt_1")
    assert not (tmp_path / "out").exists()


def test_a_budget_shorter_than_one_view_is_refused_before_any_work(tmp_path, capsys):
    assert main(["plan", str(BRACKET), "--out", str(tmp_path / "out"), "--cycle-budget-s", "0.2"]) == 2
    _one_line(capsys, "--cycle-budget-s 0.2", "shorter than one view", "0.40 s")
    assert not (tmp_path / "out").exists()


def test_a_budget_in_the_scenario_is_checked_as_the_flag_is(tmp_path):
    path = _copy(tmp_path, "budget.yaml")
    path.write_text(path.read_text() + "assembly: {cycle: {budget_s: 0.35}}\n")
    with pytest.raises(ScenarioError, match=r"assembly\.cycle\.budget_s: expected null or seconds of at least one "
                                            r"view's settle and capture \(0\.40 s\), got 0\.35"):
        load_scenario(path)
    path.write_text(path.read_text().replace("budget_s: 0.35", "budget_s: 12.5"))
    assert load_scenario(path).assembly.cycle.budget_s == 12.5


def test_one_part_options_on_an_assembly_and_back_are_one_line(tmp_path, capsys):
    assert main(["plan", str(BRACKET), "--out", str(tmp_path / "out"), "--method", "random"]) == 2
    _one_line(capsys, "--method random", "4 parts", "expected --method bo or grid")
    assert main(["plan", str(BRACKET), "--out", str(tmp_path / "out"), "--grid-phi", "3"]) == 2
    _one_line(capsys, "--grid-phi", "--method grid", "this plan's method is bo")
    assert main(["plan", str(BRACKET), "--out", str(tmp_path / "out"), "--method", "grid", "--views-per-part", "4"]) == 2
    _one_line(capsys, "--views-per-part", "--method bo", "this plan's method is grid")
    demo = SCENES_DIR / "demo.yaml"
    assert main(["plan", str(demo), "--out", str(tmp_path / "out"), "--cycle-budget-s", "30"]) == 2
    _one_line(capsys, "--cycle-budget-s", "plans an assembly", "1 part")
    assert not (tmp_path / "out").exists()


def test_a_budget_under_the_plans_cheapest_view_is_refused():
    rng = np.random.default_rng(3)
    home = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
    q = home + rng.uniform(-0.5, 0.5, (4, 7))
    objective = np.array([[0.9, np.nan], [np.nan, 0.8], [0.5, 0.5], [np.nan, np.nan]])
    small = np.full((4, 2), 0.1)
    figures = PartFigures(objective, small, small, np.full((4, 2), 0.05), small)
    plan = plan_assembly(figures, q, home, ARMS["panda"], np.full(2, 2.0), np.full(2, 1.0), objective_fraction=0.8,
                         error_fraction=0.5, min_margin=0.02, exact_max_candidates=300, exact_max_views=12,
                         speed_factor=0.5, settle_s=0.3, capture_s=0.1, match_s=0.1)
    assert len(plan.views) == 2  # views 0 and 1 (view 2 is under 0.8 of both parts' best)
    alone = [plan.times[0, k] + plan.times[k, 0] + 0.4 + 0.1 for k in (1, 2)]
    assert cheapest_stop_s(plan) == pytest.approx(min(alone))
    with pytest.raises(CycleBudgetError, match="shorter than one view"):
        _check_budget_against_plan(0.99 * min(alone), plan)
    _check_budget_against_plan(min(alone), plan)  # one view fits: the plan stands (over budget: exit 1)
    check_cycle_budget(0.4, CycleConfig())  # settle 0.3 + capture 0.1
    with pytest.raises(CycleBudgetError):
        check_cycle_budget(0.39, CycleConfig())


def test_views_the_arm_cannot_reach_from_home_are_dropped_until_every_graded_one_can():
    from bestview_drake.offline.assembly import EvaluationStats
    from bestview_drake.offline.assembly_run import NO_WAY_FROM_HOME, _without_way_from_home
    from bestview_drake.scenario.assembly import CoverConfig

    objective = np.array([[1.0], [0.7], [0.75], [0.5]])  # only view 0 within 0.8 of the best, at first
    small = np.full((4, 1), 0.1)
    figures = PartFigures(objective, small, small, np.full((4, 1), 0.05), small)
    q = np.zeros((4, 7)) + np.arange(4)[:, None]
    blocked = {0.0, 2.0}  # no clear way from home to views 0 and 2

    def path_between(a, b):
        return None if float(b[0]) in blocked else np.vstack([a, b])

    stats = EvaluationStats()
    kept_figures, kept = _without_way_from_home(figures, q, np.full(7, -1.0), stats, path_between, np.array([2.0]),
                                  np.array([1.0]), CoverConfig(), 0.02)
    # without view 0, views 1 and 2 come within 0.8 of the best (0.75); view 2 is blocked too
    assert np.isnan(kept[[0, 2]]).all() and np.isfinite(kept[[1, 3]]).all()
    assert stats.unreachable == {0: NO_WAY_FROM_HOME, 2: NO_WAY_FROM_HOME}
    assert np.isnan(kept_figures.objective[[0, 2], 0]).all() and kept_figures.objective[1, 0] == 0.7


def _scene_objects(path):
    """scene.html's SetObject commands by path (the recorded Meshcat messages, decoded)."""
    import base64
    import re

    import umsgpack

    objects = {}
    for payload in re.findall(r'atob\("([A-Za-z0-9+/=]+)"\)', path.read_text()):
        command = umsgpack.unpackb(base64.b64decode(payload))
        if command.get("type") == "set_object":
            objects[command["path"]] = command["object"]
    return objects


def _positions(obj) -> np.ndarray:
    array = obj["geometries"][0]["data"]["attributes"]["position"]["array"]
    data = array.data if hasattr(array, "data") else array
    return np.frombuffer(data, dtype=np.float32).reshape(-1, 3)


def test_the_route_is_drawn_one_frustum_per_stop_and_a_line_from_home_and_back(planned):
    from bestview_drake.offline.assembly_view import FRUSTUM_DEPTH_M

    objects = _scene_objects(planned["out"] / "scene.html")
    views = planned["summary"]["views_chosen"]
    frusta = sorted(p for p in objects if p.startswith("/route/frustum_"))
    assert frusta == [f"/route/frustum_{k}" for k in range(1, views + 1)]
    stops = planned["stops"]
    for k, path in enumerate(frusta):
        edges = _positions(objects[path])
        assert edges.shape == (16, 3)  # 8 edges: 4 from the sensor, 4 around the far rectangle
        p_WS = np.array([float(stops[k][key]) for key in "xyz"])
        assert np.allclose(edges[0], p_WS, atol=1e-5)  # frustum k sits at stop k's sensor position
        assert np.linalg.norm(edges[1] - p_WS) > FRUSTUM_DEPTH_M
    route = objects["/route/path"]
    assert route["object"]["type"] == "Line"
    vertices = _positions(route)
    assert len(vertices) == views + 2
    assert np.allclose(vertices[0], vertices[-1])  # from home and back
    p_stops = np.array([[float(row[key]) for key in "xyz"] for row in stops])
    assert np.allclose(vertices[1:-1], p_stops[:-1], atol=1e-5)  # the stops in route order
    assert np.allclose(vertices[-1], p_stops[-1], atol=1e-5)  # home: the csv's last row
    # every part is drawn: the first as the station's part, the others as extra models by name
    names = [p.name for p in planned["scenario"].parts]
    for model in ["part", *names[1:]]:
        assert any(p.startswith(f"/drake/visualizer/{model}/") for p in objects), model
    assert objects["/route/stops"]["object"]["type"] == "Points"


def test_the_timeline_has_one_bar_per_stop_and_sums_to_the_cycle(planned, tmp_path):
    from bestview_drake.offline.assembly_view import TIMELINE_PNG, write_timeline

    png = planned["out"] / TIMELINE_PNG
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert TIMELINE_PNG in (planned["out"] / "report.html").read_text()
    bars = write_timeline(tmp_path / TIMELINE_PNG, planned["stops"])  # the bars as the axes hold them
    summary = planned["summary"]
    assert sum(b.duration_s for b in bars) == pytest.approx(summary["cycle_s"], rel=1e-5)
    stops = {b.stop for b in bars}
    assert stops == {f"stop {k}" for k in range(1, summary["views_chosen"] + 1)} | {"home"}
    for phase, key in (("motion", "motion_s"), ("settle", "settle_s"), ("match", "match_s")):
        drawn = sum(b.duration_s for b in bars if b.phase == phase)
        assert drawn == pytest.approx(summary["cycle_breakdown_s"][key], rel=1e-5)
    ends = sorted(b.start_s + b.duration_s for b in bars)
    assert ends[-1] == pytest.approx(summary["cycle_s"], rel=1e-5)
    starts = sorted(b.start_s for b in bars)
    assert starts[0] == 0.0 and all(a < b for a, b in zip(starts, starts[1:]))  # end to end, no overlap
