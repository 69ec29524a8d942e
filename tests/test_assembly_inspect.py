"""`bestview inspect` on an assembly (online/assembly_inspect.py): the plan's route on the twin, one
verdict per part by the one-part rules, rescans within the cycle budget, verdict.json and verdicts.csv.

One plan (the suite's bracket on a 1 x 2 grid per part: its stops judge bolt_1 and bolt_3 at the
first, bolt_2 at the second, which rescans bolt_3; bolt_4 has no verdict-grade view) and three
inspections of it on the twin, about 10 s each:
- a calibrated cell (the reported sensor pose good to 0.2 mm, 0.04 deg) mounted wrong: bolt_1
  4 mm off along x (fail), bolt_2 absent (missing), bolt_3 untouched (pass);
- the scenario's own cell (sensor pose sigma 1 mm, 0.2 deg, base-referenced: the fixture's flat
  plate seen from above does not constrain the correction) mounted right: bolt_3's interval
  straddles its 2 mm tolerance at its first stop, so it is scanned again at the second; and with
  a 3 s budget (under the route's own 5.7 s) it is not.
The bad-input cases stop before any work."""

import contextlib
import csv
import io
import json

import pytest

from bestview_drake.cli import main
from bestview_drake.paths import SCENES_DIR

BRACKET = SCENES_DIR / "assembly" / "bracket_bolts.yaml"
CALIBRATED = """
inspection:   # a calibrated cell: the reported sensor pose good to 0.2 mm and 0.04 deg
  fixture: {sensor_pose_sigma_mm: 0.2, sensor_pose_sigma_deg: 0.04}
"""
#: bolt_1 4 mm along x (tolerance 2 mm), bolt_2 absent, bolt_3 and bolt_4 where they should be.
WRONG = """
parts:
  - {name: bolt_1, X_WP: {translation: [0.4390, -0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, 20.00]}}}
  - {name: bolt_2, present: false}
seed: 1
"""


def _run(*argv):
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(list(map(str, argv)))
    return status, stdout.getvalue(), stderr.getvalue()


def _read(out):
    with open(out / "verdicts.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return {row["part"]: row for row in rows}, json.loads((out / "verdict.json").read_text())


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("assembly_inspect")
    text = BRACKET.read_text().replace("meshes/", f"{BRACKET.parent}/meshes/")
    (tmp / "bracket.yaml").write_text(text)
    (tmp / "calibrated.yaml").write_text(text + CALIBRATED)
    (tmp / "wrong.yaml").write_text(WRONG)
    status, _, stderr = _run("plan", tmp / "bracket.yaml", "--out", tmp / "plan", "--method", "grid",
                             "--grid-phi", "1", "--grid-theta", "2")
    assert status == 1 and "bolt_4" in stderr  # bolt_4 has no verdict-grade view on this grid
    with open(tmp / "plan" / "assembly_plan.csv", newline="") as f:
        stops = list(csv.DictReader(f))
    return tmp, stops


def test_the_wrong_mounting_fails_the_moved_part_misses_the_absent_one_and_passes_the_untouched(cell):
    tmp, stops = cell
    out = tmp / "wrong_out"
    status, stdout, _ = _run("inspect", tmp / "calibrated.yaml", "--plan", tmp / "plan", "--truth", tmp / "wrong.yaml",
                             "--out", out)
    rows, record = _read(out)
    assert list(rows) == ["bolt_1", "bolt_2", "bolt_3", "bolt_4"]  # one row per part, the scenario's order
    assert [p["name"] for p in record["parts"]] == list(rows)
    judged_first = {name: int(s["stop"]) for s in stops[:-1] for name in s["judges"].split(";") if name}
    assert {"bolt_1", "bolt_2", "bolt_3"} <= set(judged_first) and "bolt_4" not in judged_first
    assert rows["bolt_1"]["status"] == "fail"
    assert float(rows["bolt_1"]["distance_mm"]) == pytest.approx(4.0, abs=0.5)  # the truth's 4 mm
    low, high = map(float, rows["bolt_1"]["distance_interval_mm"].split(".."))
    assert 2.0 < low < 4.0 < high  # wholly beyond the 2 mm tolerance
    assert rows["bolt_2"]["status"] == "missing" and rows["bolt_2"]["distance_mm"] == ""
    assert rows["bolt_3"]["status"] == "pass"
    low, high = map(float, rows["bolt_3"]["distance_interval_mm"].split(".."))
    assert float(rows["bolt_3"]["distance_mm"]) < 0.5 and high <= 2.0
    assert rows["bolt_4"]["status"] == "undetermined" and "no verdict-grade view" in rows["bolt_4"]["reason"]
    for name in ("bolt_1", "bolt_3"):
        assert int(rows[name]["stop"]) == judged_first[name]
        assert rows[name]["view"] == stops[judged_first[name] - 1]["view"]
    assert record["status"] == "fail" and status == 1  # the worst part's exit status
    cycle = record["cycle"]
    assert [s["kind"] for s in cycle["stops"]] == ["route"] * (len(stops) - 1) + ["home"]
    assert cycle["measured_s"] == pytest.approx(sum(cycle["breakdown_s"].values()), rel=1e-9)
    # the same route as planned: each motion's time is the plan's (ruckig on the same path)
    for made, planned in zip(cycle["stops"], stops):
        assert made["motion_s"] == pytest.approx(float(planned["motion_s"]), rel=1e-3)
    assert cycle["breakdown_s"]["match_s"] > 0 and cycle["rescans"] == 0
    assert "cycle" in stdout and "measured" in stdout


def test_an_undetermined_part_is_scanned_again_at_its_next_view_within_the_budget(cell):
    tmp, stops = cell
    rescanned = [name for s in stops[1:-1] for name in s["rescans"].split(";") if name]
    assert "bolt_3" in rescanned  # the plan's second stop could judge bolt_3 too
    free, _ = _read(_inspected(tmp, "free"))
    tight, record = _read(_inspected(tmp, "tight", "--cycle-budget-s", "3"))
    # at its first stop bolt_3's base-referenced interval straddles its tolerance
    assert free["bolt_3"]["views_scanned"] == f"{stops[0]['view']};{stops[1]['view']}"
    assert tight["bolt_3"]["views_scanned"] == stops[0]["view"]
    assert tight["bolt_3"]["status"] == "undetermined"
    assert record["cycle"]["rescans"] == 0 and record["cycle"]["within_budget"] is False
    assert record["cycle"]["budget_s"] == 3.0


def _inspected(tmp, name, *options):
    out = tmp / name
    _run("inspect", tmp / "bracket.yaml", "--plan", tmp / "plan", "--out", out, *options)
    return out


def test_bad_input_is_one_line(tmp_path, capsys):
    text = BRACKET.read_text().replace("meshes/", f"{BRACKET.parent}/meshes/")
    scenario = tmp_path / "bracket.yaml"
    scenario.write_text(text)
    (tmp_path / "empty").mkdir()
    for argv, words in (((scenario, "--plan", tmp_path / "empty", "--out", tmp_path / "o1"), ("assembly_plan.csv",)),
                        ((scenario, "--plan", tmp_path / "empty", "--out", tmp_path / "o2", "--cycle-budget-s", "0.1"),
                         ("--cycle-budget-s 0.1", "shorter than one view"))):
        assert main(["inspect", *map(str, argv)]) == 2
        err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
        assert len(err) == 1 and err[0].startswith("bestview: error: ") and all(w in err[0] for w in words), err
