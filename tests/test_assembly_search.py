"""An assembly's candidates from one BO per part (offline/assembly_search.py, `bestview plan`'s
default on an assembly): every view rendered once and judged for every part it sees, each part's
search within its budget, the evaluations the plan spent in summary.json, the same on one worker
and on two. The 3-part housing, 3 views per part: two searches and one plan (about 40 s)."""

import contextlib
import io
import json

import numpy as np
import pytest

from bestview_drake.cli import main
from bestview_drake.offline.assembly import AssemblyEvaluator
from bestview_drake.offline.assembly_search import bo_candidates
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import apply_overlay, load_scenario, overlay_of

HOUSING = SCENES_DIR / "assembly" / "housing_connectors.yaml"
BUDGET = {"assembly": {"search": {"views_per_part": 3, "initial_views": 2, "stop_after": 3}}}


@pytest.fixture(scope="module")
def searched():
    scenario = apply_overlay(load_scenario(HOUSING), BUDGET, "the test")
    evaluator = AssemblyEvaluator(scenario)
    return scenario, evaluator, bo_candidates(evaluator, scenario)


def test_each_part_s_search_keeps_its_budget_and_every_view_is_judged_for_every_part(searched):
    scenario, _, search = searched
    n = len(scenario.parts)
    m = len(search.candidates)
    assert search.figures.shape == (m, n) and search.q.shape == (m, 7)
    assert np.isfinite(search.q).all()  # BO keeps only the reachable views
    made = [row["views_made_for"] for row in search.per_part]
    assert sum(made) == m == search.stats.renders and all(1 <= k <= 3 for k in made)
    assert [c.owner for c in search.candidates].count(0) == made[0]
    # one render judges every part it sees: some part is seen from more views than were made for it
    seen = np.isfinite(search.figures.objective).sum(axis=0)
    assert np.any(seen > np.array(made)) and search.stats.matches == int(seen.sum())
    for k, row in enumerate(search.per_part):
        assert row["best_objective"] == pytest.approx(float(np.nanmax(np.append(search.figures.objective[:, k], 0))))
        assert row["ended"] in ("budget spent", "early stop")
        assert search.stats.around[k]["checked"] >= made[k]


def test_the_search_is_the_same_on_two_workers(searched):
    # a part's BO sees only its own views, so evaluating two parts' proposals at once (this process
    # and a worker process, each with its own station) changes nothing but the wall time
    from bestview_drake.offline.assembly_pool import AssemblyPool

    scenario, evaluator, first = searched
    pool = AssemblyPool(scenario, evaluator, 2)
    try:
        again = bo_candidates(evaluator, scenario, pool)
    finally:
        pool.close()
    assert [(c.owner, c.phi_deg, c.theta_deg) for c in again.candidates] == \
        [(c.owner, c.phi_deg, c.theta_deg) for c in first.candidates]
    np.testing.assert_array_equal(np.nan_to_num(again.figures.objective, nan=-1),
                                  np.nan_to_num(first.figures.objective, nan=-1))
    assert again.stats.renders == first.stats.renders and again.stats.matches == first.stats.matches


def test_bestview_plan_on_an_assembly_says_what_its_searches_spent(tmp_path):
    path = tmp_path / "housing.yaml"
    text = HOUSING.read_text().replace("meshes/", f"{HOUSING.parent}/meshes/")
    path.write_text(text)
    out = tmp_path / "plan"
    with contextlib.redirect_stdout(io.StringIO()) as stdout, contextlib.redirect_stderr(io.StringIO()):
        status = main(["plan", str(path), "--out", str(out), "--views-per-part", "3"])
    assert status in (0, 1)  # 1: a part without a verdict-grade view (named on stderr)
    summary = json.loads((out / "summary.json").read_text())
    evaluations = summary["evaluations"]
    assert evaluations["method"] == "bo" and evaluations["views_per_part"] == 3 and evaluations["grid"] is None
    assert evaluations["renders"] == evaluations["candidates"] == sum(s["views_made_for"]
                                                                        for s in evaluations["searches"])
    assert evaluations["checked"] >= evaluations["renders"]
    assert [s["part"] for s in evaluations["searches"]] == summary["parts"]
    assert f"{evaluations['renders']} renders" in stdout.getvalue()
