"""The assembly benchmark (issue 27): the fewest views that judge every part, their route and cycle
against the naive plan and a dense grid's optimum, the cycle the twin measures, and the verdicts
per part on the twin of a real cell.

    .venv/bin/python bench/assembly/bench_assembly.py --seeds 0 1 2 3 4 --trials 3 --workers 2 \
        --out bench/assembly/results.md

Assemblies (`ASSEMBLIES`): connectors on a housing (3 and 6 parts), parts in a tote (12), and the
bracket with four bolts (4). For each assembly and seed (the scenario's seed: BO's seeds and the
sensor noise):

1. the plan: `bestview plan` on the assembly (`offline.assembly_run.plan_assembly_run`, its
   defaults: one BO per part, `assembly.search`), its views, cycle, naive plan (each part's best
   view in the listed order, same paths and limits), the evaluations it spent and its wall time;
2. the dense reference (once per assembly, seed 0; `--dense-phi` x `--dense-theta` on each part's
   view sphere, every reachable view rendered and judged for every part): the parts that have a
   verdict-grade view there (`planning.assembly_plan.grade_matrix` with the scenario's rule) and
   the set cover's optimum over its candidates (`optimization.set_cover`, exact);
3. the twin: `--trials` real cells per seed, each with the realistic level of errors
   (`twin.error_model`: hand-eye, joints, kinematics, depth, D400 effects, the part's shape) drawn
   from the trial's seed; trial 0 has every part correct, the others mount each part wrong with
   probability `--wrong-share`: shifted (2-4 x its translation tolerance along a random direction
   in the mounting plane), turned (2-4 x its rotation tolerance about its mounting axis, at most
   45 deg), backwards (the half turn of `bench/inspection`'s `flip_of`) or missing. The plan's
   route is executed (`online.assembly_inspect.run_assembly_inspection`, `bestview inspect`'s):
   each part's verdict, the cycle measured against the plan's.

Rates per part: a wrong mounting is caught when its verdict is fail (missing for a missing part);
a false alarm is a correctly mounted part that fails (or reads missing); undetermined counts
apart (the inspection says it cannot tell). The cycle's agreement is taken on the trials where
the inspection made no rescan (a rescan adds stops the plan did not time).

Planning time: the 6-part housing's plan (`bestview plan`, 2 workers) against a one-part BO plan
(`bestview plan --method bo`, 2 workers) of its first part in the same cell (the other parts as
extra models), both alone on the machine (`--timing-seeds` seeds each, before the parallel part
of the run, where each plan runs on one worker, two at a time).

Writes results.md (the command, the tables) and runs/<assembly>_seed<seed>.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
import multiprocessing
import os
import platform
import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench" / "inspection"))

_log = logging.getLogger("bench.assembly")

ASSEMBLIES = ("housing_connectors", "housing_six_connectors", "tote_parts", "bracket_bolts")
SCENES = ROOT / "scenes" / "assembly"
#: The faults of a wrong part and their shares.
FAULTS = (("shifted", 0.35), ("turned", 0.25), ("backwards", 0.2), ("missing", 0.2))
TIMED = "housing_six_connectors"


def seeded(name: str, seed: int):
    from bestview_drake.scenario import apply_overlay, load_scenario, overlay_of

    return apply_overlay(load_scenario(SCENES / f"{name}.yaml"), overlay_of({"seed": seed}), "the bench's --seeds")


# --- 1. the plan ------------------------------------------------------------------------------------

def plan_job(name: str, seed: int, out: Path, reuse: bool = False, workers: int = 1) -> dict:
    from bestview_drake.offline.assembly_run import plan_assembly_run

    record = Path(out) / "bench_plan.json"
    if reuse and record.is_file():
        return json.loads(record.read_text())
    scenario = seeded(name, seed)
    start = time.perf_counter()
    result = plan_assembly_run(scenario, out, workers)
    wall = time.perf_counter() - start
    s = result.summary
    result = {"assembly": name, "seed": seed, "parts": s["parts"], "views": s["views"], "unjudged": s["unjudged"],
              "cycle_s": s["cycle_s"], "naive_cycle_s": s["naive"]["cycle_s"], "naive_views": s["naive"]["views"],
              "renders": s["evaluations"]["renders"], "matches": s["evaluations"]["matches"],
              "checked": s["evaluations"]["checked"], "searches": s["evaluations"]["searches"],
              "wall_s": wall, "plan_dir": str(out), "set_cover": s["set_cover"]}
    record.write_text(json.dumps(result, indent=1, default=float))
    return result


def one_part_job(name: str, seed: int, out: Path) -> dict:
    """`bestview plan --method bo` (2 workers) on the assembly's first part alone in its cell."""
    import dataclasses as dc

    from bestview_drake.offline.assembly import part_scenario
    from bestview_drake.offline.run import plan
    from bestview_drake.scenario import with_parts

    one = with_parts(dc.replace(part_scenario(seeded(name, seed), 0), parts=[]))  # the others: extra models
    start = time.perf_counter()
    result = plan(one, "bo", out, progress=False, workers=2)
    return {"assembly": name, "seed": seed, "wall_s": time.perf_counter() - start,
            "evaluations": result.summary.get("evaluations")}


# --- 2. the dense reference -----------------------------------------------------------------------

def dense_job(name: str, phi: int, theta: int, runs: Path | None = None, reuse: bool = False) -> dict:
    record = Path(runs) / f"dense_{name}_{phi}x{theta}.json" if runs else None
    if reuse and record is not None and record.is_file():
        return json.loads(record.read_text())
    result = _dense(name, phi, theta)
    if record is not None:
        record.write_text(json.dumps(result, indent=1, default=float))
    return result


def _dense(name: str, phi: int, theta: int) -> dict:
    from bestview_drake.offline.assembly import AssemblyEvaluator, candidate_grid, evaluate_candidates
    from bestview_drake.optimization.set_cover import solve_set_cover
    from bestview_drake.planning.assembly_plan import grade_matrix

    scenario = seeded(name, 0)
    start = time.perf_counter()
    evaluator = AssemblyEvaluator(scenario)
    grid = candidate_grid(scenario, phi, theta)
    figures, q, _, stats = evaluate_candidates(evaluator, [c.X_WS for c in grid])
    tol_mm, tol_deg = evaluator.tolerances()
    cover = scenario.assembly.cover
    reachable = np.all(np.isfinite(q), axis=1)
    # a view the arm cannot reach from home by a clear path cannot be on a route (as the plan drops it)
    path_between = evaluator.clear_path()
    q_home = np.asarray(scenario.robot.q_home, dtype=float)
    while True:
        covers = grade_matrix(figures, reachable, tol_mm, tol_deg, cover.objective_fraction, cover.error_fraction,
                              scenario.planner.min_margin)
        blocked = [i for i in np.flatnonzero(covers.any(axis=1)) if path_between(q_home, q[i]) is None]
        if not blocked:
            break
        reachable[blocked] = False
        figures = dataclasses.replace(figures, **{f.name: _nan_rows(getattr(figures, f.name), blocked)
                                                  for f in dataclasses.fields(figures)})
    judgeable = covers.any(axis=0)
    optimum = solve_set_cover(covers[:, judgeable], exact_max=10 ** 6)
    names = [p.name for p in scenario.parts]
    return {"assembly": name, "grid": [phi, theta], "candidates": len(grid), "reachable": int(reachable.sum()),
            "renders": stats.renders, "matches": stats.matches, "wall_s": time.perf_counter() - start,
            "judgeable": [names[k] for k in np.flatnonzero(judgeable)], "optimum_views": len(optimum.chosen),
            "optimum_method": optimum.method}


def _nan_rows(values: np.ndarray, rows) -> np.ndarray:
    values = np.array(values, dtype=float)
    values[rows] = np.nan
    return values


# --- 3. the twin ------------------------------------------------------------------------------------

def trial_truth(scenario, trial_seed: int, wrong_share: float, all_correct: bool):
    """A real cell: the realistic errors from `trial_seed`, each part correct or wrong (module docstring)."""
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.common.schema import Transform
    from pydrake.math import RigidTransform, RotationMatrix

    from bench_inspection import flip_of
    from bestview_drake.offline.assembly import part_scenario
    from bestview_drake.perception.model import part_model
    from bestview_drake.scenario import part_tolerance, pose
    from bestview_drake.twin.truth import ErrorsConfig, PartTruthConfig, TruthConfig

    rng = np.random.default_rng(trial_seed)
    parts, truths = [], {}
    names, shares = zip(*FAULTS)
    for index, part in enumerate(scenario.parts):
        fault = "correct"
        if not all_correct and rng.uniform() < wrong_share:
            fault = str(rng.choice(names, p=np.asarray(shares) / sum(shares)))
        tol = part_tolerance(part, scenario.inspection.tolerance)
        X_WPn = pose(part.X_WP)
        if fault == "missing":
            parts.append(PartTruthConfig(name=part.name, present=False))
        elif fault == "shifted":
            angle = rng.uniform(0, 2 * np.pi)
            distance = rng.uniform(2, 4) * tol.translation_mm / 1000.0
            offset = distance * np.array([np.cos(angle), np.sin(angle), 0.0])
            X_WP = RigidTransform(X_WPn.rotation(), X_WPn.translation() + offset)
            parts.append(PartTruthConfig(name=part.name, X_WP=Transform(X_WP)))
        elif fault == "turned":
            angle = np.radians(min(45.0, rng.uniform(2, 4) * tol.rotation_deg)) * rng.choice([-1.0, 1.0])
            X_WP = X_WPn @ RigidTransform(RotationMatrix(AngleAxis(angle, [0.0, 0.0, 1.0])), np.zeros(3))
            parts.append(PartTruthConfig(name=part.name, X_WP=Transform(X_WP)))
        elif fault == "backwards":
            S = flip_of(part_model(part_scenario(scenario, index)))
            parts.append(PartTruthConfig(name=part.name, X_WP=Transform(X_WPn @ RigidTransform(S))))
        truths[part.name] = fault
    return TruthConfig(parts=parts, errors=ErrorsConfig(level="realistic"), seed=int(trial_seed)), truths


EXPECTED = {"correct": "pass", "shifted": "fail", "turned": "fail", "backwards": "fail", "missing": "missing"}


def twin_job(name: str, seed: int, trial: int, plan_dir: str, wrong_share: float) -> dict:
    from bestview_drake.online.assembly_inspect import run_assembly_inspection

    scenario = seeded(name, seed)
    trial_seed = 100_000 * (ASSEMBLIES.index(name) + 1) + 100 * seed + trial
    truth, faults = trial_truth(scenario, trial_seed, wrong_share, trial == 0)
    with tempfile.TemporaryDirectory(prefix="bench_assembly_") as cache:
        result = run_assembly_inspection(scenario, plan_dir, truth, cache_dir=Path(cache))
    parts = []
    for part, verdict in result.verdicts.items():
        d = verdict.deviation
        parts.append({"part": part, "fault": faults[part], "expected": EXPECTED[faults[part]],
                      "status": verdict.status, "stop": result.judged_stop[part],
                      "distance_mm": d.distance_mm if d is not None else math.nan,
                      "angle_deg": d.angle_deg if d is not None else math.nan, "reason": verdict.reason})
    return {"assembly": name, "seed": seed, "trial": trial, "parts": parts, "measured_s": result.cycle_s,
            "planned_s": result.planned_cycle_s, "rescans": result.rescans,
            "breakdown_s": {k: sum(getattr(s, k) for s in result.stops)
                            for k in ("motion_s", "settle_s", "capture_s", "match_s")},
            "wall_s": result.wall_time_s}


# --- the run ------------------------------------------------------------------------------------------

def _call(job):
    function, args = job
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    return globals()[function](*args)


def _pool_map(jobs: list, workers: int) -> list:
    if workers <= 1:
        return [_call(job) for job in jobs]
    context = multiprocessing.get_context("spawn")
    with context.Pool(workers, maxtasksperchild=1) as pool:
        results = []
        for k, result in enumerate(pool.imap(_call, jobs)):
            _log.info("job %d of %d done: %s", k + 1, len(jobs), jobs[k][0] + str(jobs[k][1][:3]))
            results.append(result)
        return results


def _median(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.median(values)) if values else math.nan


def report(plans, dense, twins, timing, args, command: str, wall_s: float) -> str:
    dense_of = {d["assembly"]: d for d in dense}
    lines = ["# The assembly benchmark (issue 27)", "",
             f"Command: `{command}` ({wall_s / 60:.0f} min; x86_64, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; load average at the end {os.getloadavg()[0]:.1f}).", "",
             "Method: bench_assembly.py's docstring. Plans: `bestview plan`'s defaults (one BO per part, at most "
             "`assembly.search.views_per_part` views each). Dense reference: a "
             f"{args.dense_phi} x {args.dense_theta} grid on each part's view sphere, seed 0.", "",
             "## Coverage, views and cycle", "",
             "Judged: the parts the plan judges, of those with a verdict-grade view in the dense grid (and of all). "
             "Views: the plan's against the set cover's optimum over the dense grid's candidates. Cycle: the plan's "
             "route (motion under the arm's limits at the speed factor, settle, capture, the measured matches) "
             "against the naive plan's. Medians over the seeds, (min - max).", "",
             "| assembly | parts | seeds | judged / judgeable in dense | judged / all | views (min - max) | dense optimum "
             "| views / optimum (max) | cycle s | naive s | plan / naive (max) | renders | matches | plan wall s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    totals = {"judged": 0, "judgeable": 0, "ratio_ok": 0, "cycle_ok": 0, "runs": 0}
    for name in args.assemblies:
        rows = [p for p in plans if p["assembly"] == name]
        if not rows:
            continue
        ref = dense_of.get(name)
        n = len(rows[0]["parts"])
        judgeable = set(ref["judgeable"]) if ref else set()
        judged_of = [len(judgeable - set(r["unjudged"])) for r in rows]
        judged_all = [n - len(r["unjudged"]) for r in rows]
        views = [len(r["views"]) for r in rows]
        ratio = [v / ref["optimum_views"] if ref and ref["optimum_views"] else math.nan for v in views]
        cycle_ratio = [r["cycle_s"] / r["naive_cycle_s"] if r["naive_cycle_s"] else math.nan for r in rows]
        totals["judged"] += sum(judged_of)
        totals["judgeable"] += len(judgeable) * len(rows)
        totals["ratio_ok"] += sum(x <= 1.2 for x in ratio)
        totals["cycle_ok"] += sum(x <= 0.7 for x in cycle_ratio)
        totals["runs"] += len(rows)
        lines.append(
            f"| {name} | {n} | {len(rows)} | {sum(judged_of)} / {len(judgeable) * len(rows)} | "
            f"{sum(judged_all)} / {n * len(rows)} | {np.median(views):.0f} ({min(views)} - {max(views)}) | "
            f"{ref['optimum_views'] if ref else '-'} | {_median(ratio):.2f} ({max(ratio):.2f}) | "
            f"{_median([r['cycle_s'] for r in rows]):.2f} | {_median([r['naive_cycle_s'] for r in rows]):.2f} | "
            f"{_median(cycle_ratio):.2f} ({max(cycle_ratio):.2f}) | {_median([r['renders'] for r in rows]):.0f} | "
            f"{_median([r['matches'] for r in rows]):.0f} | {_median([r['wall_s'] for r in rows]):.1f} |")
    lines += ["", f"Over all runs: judged {totals['judged']} of {totals['judgeable']} part-runs judgeable in the dense "
              f"grid; views <= 1.2 x the dense optimum in {totals['ratio_ok']} / {totals['runs']} runs; cycle <= 0.7 x "
              f"naive in {totals['cycle_ok']} / {totals['runs']}.", ""]
    lines += ["Dense references:", ""]
    for d in dense:
        lines.append(f"- {d['assembly']}: {d['candidates']} candidates, {d['reachable']} reachable, {d['matches']} "
                     f"matches, {d['wall_s']:.0f} s; judgeable {len(d['judgeable'])}: {', '.join(d['judgeable'])}; "
                     f"optimum {d['optimum_views']} views ({d['optimum_method']})")
    lines += ["", "## Planning time", ""]
    if timing:
        one = [t["wall_s"] for t in timing if t["kind"] == "one part"]
        six = [t["wall_s"] for t in timing if t["kind"] == "assembly"]
        lines += [f"Alone on the machine, {TIMED} ({len(six)} seeds) against a one-part BO plan of its first part in "
                  f"the same cell ({len(one)} seeds; `bestview plan --method bo`); both on 2 workers:", "",
                  "| plan | wall s, median (min - max) |", "|---|---|",
                  f"| one part, BO | {_median(one):.1f} ({min(one):.1f} - {max(one):.1f}) |",
                  f"| {TIMED}, {len(seeded(TIMED, 0).parts)} parts | {_median(six):.1f} ({min(six):.1f} - {max(six):.1f}) |",
                  "", f"Ratio of the medians: {_median(six) / _median(one):.2f} (target <= 3).", ""]
    lines += ["## The twin: cycle measured and verdicts", "",
              "Realistic errors, the plan's route executed (`bestview inspect`'s). Cycle: measured / planned on the "
              "trials without a rescan.", "",
              "| assembly | trials | cycle measured / planned, median (min - max) | within 10 % | rescans | "
              "wrong caught | false alarms | undetermined (correct / wrong) |",
              "|---|---|---|---|---|---|---|---|"]
    all_wrong = all_caught = all_correct = all_alarm = 0
    for name in args.assemblies:
        rows = [t for t in twins if t["assembly"] == name]
        if not rows:
            continue
        ratios = [t["measured_s"] / t["planned_s"] for t in rows if t["rescans"] == 0 and t["planned_s"]]
        within = sum(abs(r - 1) <= 0.1 for r in ratios)
        parts = [p for t in rows for p in t["parts"]]
        wrong = [p for p in parts if p["fault"] != "correct"]
        correct = [p for p in parts if p["fault"] == "correct"]
        caught = sum(p["status"] == p["expected"] for p in wrong)
        alarm = sum(p["status"] in ("fail", "missing") for p in correct)
        und_c = sum(p["status"] == "undetermined" for p in correct)
        und_w = sum(p["status"] == "undetermined" for p in wrong)
        all_wrong += len(wrong)
        all_caught += caught
        all_correct += len(correct)
        all_alarm += alarm
        ratio_text = (f"{_median(ratios):.3f} ({min(ratios):.3f} - {max(ratios):.3f})" if ratios else "-")
        lines.append(f"| {name} | {len(rows)} | {ratio_text} | {within} / {len(ratios)} | "
                     f"{sum(t['rescans'] for t in rows)} | {caught} / {len(wrong)} | {alarm} / {len(correct)} | "
                     f"{und_c} / {und_w} |")
    lines += ["", f"Over all: wrong mountings caught {all_caught} / {all_wrong}; false alarms {all_alarm} / "
              f"{all_correct}.", "", "Per fault (all assemblies):", "", "| fault | parts | as expected | fail | missing "
              "| pass | undetermined |", "|---|---|---|---|---|---|---|"]
    for fault in EXPECTED:
        group = [p for t in twins for p in t["parts"] if p["fault"] == fault]
        if group:
            count = {s: sum(p["status"] == s for p in group) for s in ("fail", "missing", "pass", "undetermined")}
            lines.append(f"| {fault} | {len(group)} | {sum(p['status'] == p['expected'] for p in group)} | "
                         f"{count['fail']} | {count['missing']} | {count['pass']} | {count['undetermined']} |")
    misses = [(t, p) for t in twins for p in t["parts"] if p["status"] != p["expected"]]
    if misses:
        lines += ["", "Parts not as expected:", "", "| assembly | seed | trial | part | fault | verdict | distance mm "
                  "| angle deg | reason |", "|---|---|---|---|---|---|---|---|---|"]
        for t, p in misses:
            reason = p["reason"].replace("|", "/")[:160]
            lines.append(f"| {t['assembly']} | {t['seed']} | {t['trial']} | {p['part']} | {p['fault']} | {p['status']} "
                         f"| {p['distance_mm']:.2f} | {p['angle_deg']:.2f} | {reason} |")
    lines += ["", "## Per plan", "", "| assembly | seed | views | unjudged | cycle s | naive s | renders | matches | "
              "checked | wall s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in plans:
        lines.append(f"| {r['assembly']} | {r['seed']} | {len(r['views'])} | {', '.join(r['unjudged']) or '-'} | "
                     f"{r['cycle_s']:.2f} | {r['naive_cycle_s']:.2f} | {r['renders']} | {r['matches']} | "
                     f"{r['checked']} | {r['wall_s']:.1f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--assemblies", nargs="+", default=list(ASSEMBLIES), choices=ASSEMBLIES)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--trials", type=int, default=3, help="twin cells per assembly and seed (trial 0: all correct)")
    parser.add_argument("--wrong-share", type=float, default=0.4, help="each part's chance to be mounted wrong")
    parser.add_argument("--dense-phi", type=int, default=4)
    parser.add_argument("--dense-theta", type=int, default=8)
    parser.add_argument("--timing-seeds", type=int, default=3, help="seeds of the planning-time comparison (0: none)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--reuse", action="store_true", help="reuse the plans and dense references found in --runs")
    parser.add_argument("--timing-only", type=Path, default=None, metavar="MD",
                        help="only the planning-time comparison, its table written to MD")
    parser.add_argument("--runs", type=Path, default=ROOT / "out" / "bench_assembly")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "assembly" / "results.md")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    command = "python bench/assembly/bench_assembly.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    start = time.perf_counter()
    args.runs.mkdir(parents=True, exist_ok=True)
    timing = []
    for seed in range(args.timing_seeds):
        _log.info("timing, seed %d: the one-part plan, then %s", seed, TIMED)
        one = _call(("one_part_job", (TIMED, seed, args.runs / f"one_part_seed{seed}")))
        timing.append({"kind": "one part", **one})
        six = _call(("plan_job", (TIMED, seed, args.runs / f"timed_{TIMED}_seed{seed}", False, 2)))
        timing.append({"kind": "assembly", "seed": seed, "wall_s": six["wall_s"]})
    if args.timing_only is not None:
        text = "\n".join(report([], [], [], timing, args, command, time.perf_counter() - start).split("\n## ")[0:1]
                         + ["## " + part for part in report([], [], [], timing, args, command,
                                                             time.perf_counter() - start).split("\n## ")
                            if part.startswith("Planning time")])
        args.timing_only.write_text(text)
        _log.info("wrote %s", args.timing_only)
        return 0
    jobs = [("dense_job", (name, args.dense_phi, args.dense_theta, args.runs, args.reuse)) for name in args.assemblies]
    jobs += [("plan_job", (name, seed, args.runs / f"{name}_seed{seed}", args.reuse)) for name in args.assemblies
             for seed in args.seeds]
    done = _pool_map(jobs, args.workers)
    dense = done[:len(args.assemblies)]
    plans = done[len(args.assemblies):]
    twin_jobs = [("twin_job", (p["assembly"], p["seed"], trial, p["plan_dir"], args.wrong_share))
                 for p in plans for trial in range(args.trials)]
    twins = _pool_map(twin_jobs, args.workers)
    for p in plans:
        record = {**p, "twins": [t for t in twins if t["assembly"] == p["assembly"] and t["seed"] == p["seed"]]}
        (args.runs / f"{p['assembly']}_seed{p['seed']}.json").write_text(json.dumps(record, indent=1, default=float))
    (args.runs / "dense.json").write_text(json.dumps(dense, indent=1, default=float))
    text = report(plans, dense, twins, timing, args, command, time.perf_counter() - start)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    _log.info("wrote %s", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
