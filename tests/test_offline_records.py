"""The ranked output file (table 4.4) and the comparison of runs."""

import math

import pytest

from bestview_drake.errors import BestviewError
from bestview_drake.offline.compare import best_correct, evaluations_to_reach
from bestview_drake.offline.records import COLUMNS, ViewRecord, load_views_csv, ranked, save_views_csv


def _record(iteration, score, reach=1, correct=1, method="bo"):
    return ViewRecord(0.3, -0.35, 0.33, 0.1, 0.2, 0.3, math.sqrt(1 - 0.14), reach, score, 55.0, -116.0,
                      -2000.0 + score, iteration, method, "reachable" if reach == 1 else "joint limits",
                      0.4 if reach == 1 else math.nan, 0.2 if reach == 1 else math.nan,
                      0.5 if reach == 1 else math.nan, correct if reach == 1 else 0, 0.3 if reach == 1 else math.nan)


def test_csv_round_trips_and_is_ranked(tmp_path):
    records = [_record(0, 0.4), _record(1, 0.0, reach=-1), _record(2, 0.7, correct=0), _record(3, 0.55)]
    path = save_views_csv(tmp_path / "views.csv", records)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:9] == ["x", "y", "z", "qx", "qy", "qz", "qw", "reach", "score"]  # table 4.4
    assert header == COLUMNS
    loaded = load_views_csv(path)
    assert [r.iteration for r in loaded] == [3, 0, 2, 1]  # correct by score, wrong match, unreachable
    for a, b in zip(loaded, ranked(records)):
        for name in COLUMNS:
            va, vb = getattr(a, name), getattr(b, name)
            if isinstance(vb, float) and math.isnan(vb):
                assert math.isnan(va)
            elif isinstance(vb, float):
                assert va == pytest.approx(vb, rel=1e-5)
            else:
                assert va == vb


def test_bad_views_file(tmp_path):
    with pytest.raises(BestviewError, match="not found"):
        load_views_csv(tmp_path / "none.csv")
    (tmp_path / "bad.csv").write_text("x,y\n1,2\n")
    with pytest.raises(BestviewError, match="missing columns"):
        load_views_csv(tmp_path / "bad.csv")


def test_best_and_evaluations_to_reach():
    records = [_record(0, 0.3), _record(1, 0.0, reach=-1), _record(2, 0.9, correct=0), _record(3, 0.52), _record(4, 0.6)]
    assert best_correct(records).iteration == 4
    # Evaluations are the rendered views 0, 2, 3, 4 (the unreachable one was skipped).
    assert evaluations_to_reach(records, 0.5) == 3
    assert evaluations_to_reach(records, 0.59) == 4
    assert evaluations_to_reach(records, 0.59, thesis_mode=True) == 5
    assert evaluations_to_reach(records, 0.95) is None
