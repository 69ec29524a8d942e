"""The offline planner end to end on the demo cell, with a small budget."""

import dataclasses
import re
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

from bestview_drake.io.views_csv import DETECTABLE_COLUMNS, load_views_csv, objective
from bestview_drake.offline import run as offline_run
from bestview_drake.offline.report import FIGURES
from bestview_drake.perception import matcher as matcher_module
from bestview_drake.scenario import load_scenario
from bestview_drake.scenario.planner import BoConfig
from bestview_drake.systems import surface_matcher


def _small(scenario, **bo):
    config = BoConfig(initial_views=4, iterations=3, candidates=1500, gp_restarts=0, **bo)
    return dataclasses.replace(scenario, planner=dataclasses.replace(scenario.planner, bo=config, random_views=5))


@pytest.fixture
def count_matches(monkeypatch):
    """Counts the matcher's calls (one per rendered scan) and the viewpoints they came from."""
    viewpoints = []
    original = matcher_module.match_surface

    def counting(model, p_CQ, n_CQ=None, p_CV=None, *args, **kwargs):
        viewpoints.append(np.array(p_CV))
        return original(model, p_CQ, n_CQ, p_CV, *args, **kwargs)

    monkeypatch.setattr(surface_matcher, "match_surface", counting)
    return viewpoints


def test_bo_run_renders_only_reachable_views(demo_yaml, tmp_path, count_matches):
    scenario = _small(load_scenario(demo_yaml))
    result = offline_run.plan(scenario, "bo", tmp_path / "bo", progress=False)
    records = load_views_csv(result.csv)
    reachable = [r for r in records if r.reach == 1]
    assert result.summary["evaluations"] == 7 == len(reachable)
    # One scan per reachable view, none for the unreachable ones, and the re-scored top views'
    # fresh draws (planner.rescore_views x rescore_draws, offline/rescore.py).
    planner = scenario.planner
    rescored = [r for r in records if r.objective_draws > 0]
    assert len(rescored) == min(planner.rescore_views, sum(r.correct and r.objective > 0 for r in reachable)) > 0
    assert all(r.objective_draws == planner.rescore_draws + 1 for r in rescored)
    assert result.summary["rescore_evaluations"] == len(rescored) * planner.rescore_draws
    assert len(count_matches) == 7 + result.summary["rescore_evaluations"]
    # Each scan came from a reachable view's pose (the IK meets it within its 1 mm tolerance).
    targets = np.array([[r.x, r.y, r.z] for r in reachable])
    for p_WS in count_matches:
        assert np.min(np.linalg.norm(targets - p_WS, axis=1)) < 1.5e-3
    assert all(np.isnan(r.match_time_s) and r.score == 0 for r in records if r.reach == -1)
    assert result.summary["reachability_checks"] == len(records)
    # Costs follow J2 of the objective score (0 for a wrong match, scaled down by a small margin).
    for r in records:
        s = objective(r)
        expected = 3000 * (0 if r.reach == 1 else -1) + 5000 * (s - 1) - (1000 * min(0, s - 0.2)) ** 2 + 2500 * max(0, s - 0.4)
        assert r.cost == pytest.approx(expected, rel=1e-5)
    # The best view sees the part: a correct match within a few millimetres.
    best = result.summary["best_view"]
    assert best is not None and best["translation_error_mm"] < 5
    # Each rendered view's detectable errors (point 5 of issue 13), from its scan; the best view
    # pins every axis to less than the tolerances (2 mm, 1 deg); none for the unreachable ones.
    top = next(r for r in records if r.reach == 1 and r.correct)  # ranked: the best first
    assert all(0 < getattr(top, c) < (2.0 if c.endswith("_mm") else 1.0) for c in DETECTABLE_COLUMNS)
    assert all(np.isnan(r.detectable_x_mm) for r in records if r.reach == -1)
    assert result.summary["stage_time_s"]["detectable"] < 0.5 * result.summary["stage_time_s"]["match"]


def test_runs_are_deterministic(demo_yaml, tmp_path):
    scenario = _small(load_scenario(demo_yaml))
    a = offline_run.plan(scenario, "random", tmp_path / "a", progress=False)
    b = offline_run.plan(scenario, "random", tmp_path / "b", progress=False)
    same = lambda records: [dataclasses.replace(r, match_time_s=0.0) for r in records]  # noqa: E731
    assert same(load_views_csv(a.csv)) == same(load_views_csv(b.csv))
    assert a.summary["evaluations"] == b.summary["evaluations"] > 0


def test_nothing_reachable_gives_an_empty_but_valid_output(demo_yaml, tmp_path):
    scenario = _small(load_scenario(demo_yaml))
    far = dataclasses.replace(scenario.view_sphere, center=[3.0, 0.0, 0.5])
    scenario = dataclasses.replace(scenario, view_sphere=far)
    result = offline_run.plan(scenario, "bo", tmp_path / "far", progress=False)
    records = load_views_csv(result.csv)
    assert records and all(r.reach == -1 and r.reason == "out of workspace" for r in records)
    assert result.summary["evaluations"] == 0 and result.summary["best_view"] is None
    assert result.report.is_file()


@pytest.mark.browser
def test_report_opens_in_chromium_with_every_figure(demo_yaml, tmp_path):
    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("Debian's chromium is not installed")
    scenario = _small(load_scenario(demo_yaml))
    result = offline_run.plan(scenario, "random", tmp_path / "run", progress=False)
    with tempfile.TemporaryDirectory() as profile:
        dom = subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--allow-file-access-from-files", "--virtual-time-budget=5000",
             "--dump-dom", result.report.resolve().as_uri()],
            capture_output=True, text=True, timeout=60,
        ).stdout
    assert dom.count('data-state="loaded"') == len(FIGURES) == 4
    assert 'data-state="missing"' not in dom
    # The summary and the best view are tables of numbers, not a Python dict's repr (issue 16).
    assert '<table id="summary">' in dom and '<table id="best-view">' in dom and '<table id="best-views">' in dom
    assert "<th>why</th>" in dom
    assert "float64" not in dom and "np." not in dom
    # A caption in words under every figure, naming the thesis figure it mirrors.
    captions = re.findall(r"<figcaption>(.*?)</figcaption>", dom, re.S)
    assert len(captions) == len(FIGURES)
    for caption, thesis in zip(captions, ("6.12", "6.13", "6.17 to 6.19", "6.22")):
        assert thesis in caption and len(caption) > 80


def test_a_part_out_of_reach_from_every_view_is_one_line_and_exit_1(tmp_path, capsys):
    from bestview_drake.cli import main
    from bestview_drake.paths import SCENES_DIR

    text = (SCENES_DIR / "demo.yaml").read_text().replace("meshes/", f"{SCENES_DIR}/meshes/")
    text = text.replace("translation: [0.50, 0.02, 0.0205]", "translation: [1.60, 0.02, 0.0205]")  # 1.6 m out
    scenario = tmp_path / "far.yaml"
    scenario.write_text(text + "planner: {grid_n_phi: 3, grid_n_theta: 2}\n")
    assert main(["plan", str(scenario), "--method", "grid", "--out", str(tmp_path / "out"), "--workers", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(scenario) in err[0] and "unreachable from every view" in err[0]
    assert "6 views: 6 out of workspace" in err[0]
