"""Parallel evaluation: worker pools, batch BO, plan-batch, the reachability cache, Ray."""

from __future__ import annotations

import csv
import dataclasses
import os
import shutil
import signal
import tempfile
import time

import numpy as np
import pytest

from bestview_drake.cli import main
from bestview_drake.errors import BestviewError
from bestview_drake.io.views_csv import load_views_csv
from bestview_drake.offline.batch import jobs_for, plan_batch
from bestview_drake.offline.run import plan
from bestview_drake.offline.workers import LocalPool, WorkerLost, check_workers, connect_ray
from bestview_drake.scenario import load_scenario

SMALL = """\
planner:
  grid_n_phi: 3
  grid_n_theta: 4
  random_views: 6
  bo: {initial_views: 3, iterations: 3, candidates: 800, gp_restarts: 0}
"""


def _rows(path):
    """views.csv without the timing column (the only one allowed to differ between runs)."""
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        row.pop("match_time_s")
    return rows


@pytest.fixture
def small(box_scenario):
    return load_scenario(box_scenario(SMALL))


def test_grid_on_two_workers_equals_the_grid_in_process(small, tmp_path):
    one = plan(small, "grid", tmp_path / "one", progress=False, workers=1)
    two = plan(small, "grid", tmp_path / "two", progress=False, workers=2)
    assert _rows(one.csv) == _rows(two.csv)  # the detectable errors too, from the workers' scans
    assert len(one.records) == 12
    seen = [r for r in one.records if r.reach == 1 and r.found]
    assert seen and not any(np.isnan(r.detectable_z_mm) for r in seen)  # computed (inf: left free)
    assert all(np.isnan(r.detectable_x_mm) for r in one.records if r.reach != 1)
    assert one.summary["reachable_views"] == two.summary["reachable_views"] > 0
    # Every stage is timed, on either path.
    for summary in (one.summary, two.summary):
        assert {"render", "effects", "cloud", "match", "detectable", "reachability", "report"} <= set(summary["stage_time_s"])
        assert summary["stage_time_s"]["render"] > 0 and summary["views_per_s"] > 0
    assert two.summary["workers"] == 2 and 0 < two.summary["worker_peak_rss_mb"] < 1500


def test_batch_bo_is_deterministic_for_a_seed_and_worker_count(small, tmp_path):
    a = plan(small, "bo", tmp_path / "a", progress=False, workers=2)
    b = plan(small, "bo", tmp_path / "b", progress=False, workers=2)
    assert _rows(a.csv) == _rows(b.csv)
    assert a.summary["evaluations"] == 6
    evaluated = [r for r in load_views_csv(a.csv) if r.reach == 1]
    assert len({(r.phi_deg, r.theta_deg) for r in evaluated}) == 6  # a batch never repeats a view


def test_reachability_cache_answers_a_second_run(small, tmp_path):
    cache = tmp_path / "cache"
    first = plan(small, "grid", tmp_path / "first", progress=False, reachability_cache=cache)
    second = plan(small, "grid", tmp_path / "second", progress=False, reachability_cache=cache)
    assert first.summary["reachability_computed"] == 12 and first.summary["reachability_cached"] == 0
    assert second.summary["reachability_computed"] == 0 and second.summary["reachability_cached"] == 12
    assert _rows(first.csv) == _rows(second.csv)
    # Another cell (the part moved) is another cache file: nothing is reused.
    from pydrake.common.schema import Transform

    part = dataclasses.replace(small.part, X_WP=Transform(translation=[0.6, 0.05, 0.1]))
    moved = plan(dataclasses.replace(small, part=part), "grid", tmp_path / "moved", progress=False,
                 reachability_cache=cache)
    assert moved.summary["reachability_cached"] == 0


def test_a_worker_that_dies_names_the_lost_views(small):
    from bestview_drake.offline.policies import grid_policy
    from bestview_drake.views import view_sphere

    pool = LocalPool(small, 3)  # this process and two worker processes
    try:
        space = grid_policy(view_sphere(small), None, 3, 4).space
        views = [space.known(i) for i in range(4)]
        assert [r.index for r in pool.evaluate(views)] == [0, 1, 2, 3]  # the workers are up
        for pid in list(pool._executor._processes):
            os.kill(pid, signal.SIGKILL)
        # Views 0 and 3 are this process's share; 1 and 2 were on the dead workers.
        with pytest.raises(WorkerLost, match=r"results of 2 view\(s\) were lost \(candidate indices 1, 2\)"):
            pool.evaluate(views)
    finally:
        pool.close()


@pytest.mark.parametrize("count", [0, -2])
def test_workers_must_be_positive(count, box_scenario, tmp_path, capsys):
    assert main(["plan", str(box_scenario(SMALL)), "--out", str(tmp_path / "o"), "--workers", str(count)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers" in err[0] and "positive" in err[0]
    with pytest.raises(BestviewError):
        check_workers(count)


def test_a_ray_address_that_does_not_answer_fails_fast(box_scenario, tmp_path, capsys):
    start = time.perf_counter()
    code = main(["plan", str(box_scenario(SMALL)), "--out", str(tmp_path / "o"), "--ray", "127.0.0.1:9"])
    assert code == 2 and time.perf_counter() - start < 10
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "127.0.0.1:9" in err[0] and "does not answer" in err[0]
    assert not (tmp_path / "o").exists()


def test_plan_batch_locally(box_scenario, tmp_path):
    paths = [box_scenario(SMALL, name="a.yaml"), box_scenario(SMALL + "seed: 3\n", name="b.yaml")]
    rows = plan_batch(jobs_for(paths, tmp_path / "batch", "grid", None), tmp_path / "batch", workers=2)
    assert [r["name"] for r in rows] == ["a", "b"] and [r["seed"] for r in rows] == [0, 3]
    single = plan(load_scenario(paths[0]), "grid", tmp_path / "single", progress=False)
    assert _rows(tmp_path / "batch" / "a" / "views.csv") == _rows(single.csv)
    with open(tmp_path / "batch" / "batch.csv") as f:
        assert [r["name"] for r in csv.DictReader(f)] == ["a", "b"]


def test_plan_batch_checks_every_scenario_before_it_starts(box_scenario, tmp_path, capsys):
    good = box_scenario(SMALL, name="good.yaml")
    bad = box_scenario(SMALL + "view_sphere: {radius: -1}\n", name="bad.yaml")
    assert main(["plan-batch", str(good), str(bad), "--out", str(tmp_path / "batch")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.yaml" in err[0] and "radius" in err[0]
    assert not (tmp_path / "batch").exists()


def test_plan_batch_and_grid_views_on_a_local_ray_cluster(box_scenario, tmp_path):
    ray = pytest.importorskip("ray")
    from bestview_drake.offline.workers import RayPool

    paths = [box_scenario(SMALL, name="a.yaml"), box_scenario(SMALL + "seed: 3\n", name="b.yaml")]
    temp = tempfile.mkdtemp(prefix="bvray")  # Ray's socket paths must stay under 108 bytes
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temp, log_to_driver=False,
             runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    try:
        assert connect_ray("auto") is ray  # an initialized Ray is used as it is
        rows = plan_batch(jobs_for(paths, tmp_path / "ray_batch", "grid", None), tmp_path / "ray_batch", ray=ray)
        pool = RayPool(load_scenario(paths[0]), 2, ray)
        try:
            on_ray = plan(load_scenario(paths[0]), "grid", tmp_path / "ray_grid", progress=False, pool=pool)
        finally:
            pool.close()
    finally:
        ray.shutdown()
        shutil.rmtree(temp, ignore_errors=True)
    local = plan_batch(jobs_for(paths, tmp_path / "local", "grid", None), tmp_path / "local", workers=1)
    assert [r["best_score"] for r in rows] == [r["best_score"] for r in local]
    for name in ("a", "b"):
        assert _rows(tmp_path / "ray_batch" / name / "views.csv") == _rows(tmp_path / "local" / name / "views.csv")
    assert _rows(on_ray.csv) == _rows(tmp_path / "local" / "a" / "views.csv")


def test_the_plan_pool_gives_each_plan_a_fresh_process_and_does_not_hang():
    """A plan leaves memory behind in its process (offline/batch.PLANS_PER_PROCESS): each task gets
    a fresh one. The tasks are queued at once, as plan_batch queues its plans: the backlog under
    which CPython's replacement of workers hung with more tasks per process."""
    from bestview_drake.offline.batch import PLANS_PER_PROCESS, plan_pool

    with plan_pool(2) as executor:
        futures = [executor.submit(os.getpid) for _ in range(6)]
        pids = [future.result(timeout=120) for future in futures]
    assert PLANS_PER_PROCESS == 1 and len(set(pids)) == 6
