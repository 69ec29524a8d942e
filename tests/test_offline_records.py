"""The ranked output file (table 4.4) and the comparison of runs."""

import dataclasses
import math

import numpy as np
import pytest

from bestview_drake.errors import BestviewError
from bestview_drake.io.views_csv import COLUMNS, DETECTABLE_COLUMNS, ViewRecord, load_views_csv, ranked, save_views_csv
from bestview_drake.offline.compare import best_correct, evaluations_to_reach
from bestview_drake.offline.evaluation import judge
from bestview_drake.offline.records import LOW_SCORE, why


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


def _judged(score, correct, found=1, reach=1, add_mm=0.05):
    return dataclasses.replace(_record(0, score, reach=reach, correct=correct), found=found, add_mm=add_mm)


def test_why_says_what_zeroed_the_score():
    assert why(_judged(0.0, 0, reach=-1)) == "unreachable: joint limits"
    assert why(_judged(0.0, 0, found=0, add_mm=501.4)) == "nothing found"
    assert why(_judged(0.31, 0, add_mm=61.1)) == "wrong pose (ADD 61.1 mm)"
    assert why(_judged(0.0, 0, add_mm=47.2)) == "wrong pose (ADD 47.2 mm), unconstrained"
    # A correct pose (0.05 mm) with score 0: min_constraint zeroed it (issue 16's contradiction).
    assert why(_judged(0.0, 1)) == "unconstrained: score zeroed"
    assert why(_judged(0.12, 1)) == f"low score (< {LOW_SCORE:g})"
    assert why(_judged(0.4, 1)) == "ok"
    # A file from before the `found` column (found -1): the identity pose of "nothing found" is a wrong pose.
    assert why(_judged(0.0, 0, found=-1, add_mm=501.4)) == "wrong pose (ADD 501.4 mm), unconstrained"


def test_views_file_without_the_found_column_still_loads(tmp_path):
    records = [_judged(0.4, 1), _judged(0.0, 0, found=0)]
    path = save_views_csv(tmp_path / "views.csv", records)
    assert [r.found for r in load_views_csv(path)] == [1, 0]
    # A file written before the optional columns (found and the later ones) ends at match_time_s.
    header = path.read_text().splitlines()[0].split(",")
    keep = header.index("match_time_s") + 1
    lines = [",".join(line.split(",")[:keep]) for line in path.read_text().splitlines()]
    (tmp_path / "old.csv").write_text("\n".join(lines) + "\n")
    old = load_views_csv(tmp_path / "old.csv")
    assert [r.found for r in old] == [-1, -1]
    optional = header[keep:]
    assert set(optional) == {"found", "roll_deg", "radius_m", "margin", "objective", *DETECTABLE_COLUMNS, "telling",
                             "margin_sigma", "objective_mean", "objective_sd", "objective_draws"}
    same = lambda rs: [dataclasses.replace(r, **{k: 0 for k in optional}) for r in rs]  # noqa: E731
    assert same(old) == same(load_views_csv(path))


def test_judge_tells_a_found_pose_from_nothing_found():
    p_PM = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.04, 0.03]])
    X_WP = np.eye(4)
    X_WP[:3, 3] = [0.5, -0.2, 0.1]
    close = X_WP.copy()
    close[0, 3] += 1e-4
    assert judge(close, 0.0, 0.1, X_WP, p_PM, 0.11, 0.1).found  # inferred: a pose was returned
    assert judge(close, 0.0, 0.1, X_WP, p_PM, 0.11, 0.1).correct
    nothing = judge(np.eye(4), 0.0, 0.1, X_WP, p_PM, 0.11, 0.1)  # the matcher's "nothing found" pose
    assert not nothing.found and not nothing.correct
    assert not judge(close, 0.0, 0.1, X_WP, p_PM, 0.11, 0.1, found=False).found  # Match.found given
