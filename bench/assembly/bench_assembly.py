"""The assembly benchmark (issue 27): the fewest views that judge every part, their route, the
cycle time against the naive plan, and per-part verdicts on the correct and the wrong mounting.

    PYTHONPATH=. python bench/assembly/bench_assembly.py scenes/assembly/bracket_bolts.yaml \
        scenes/assembly/housing_connectors.yaml --phi 3 --theta 5 --seeds 0 1 2

For each assembly:

1. candidates: a phi x theta grid on each part's view sphere (`offline.assembly.part_candidates`);
2. each reachable candidate rendered once and judged for every part it sees
   (`offline.assembly.AssemblyEvaluator`);
3. the plan (`planning.assembly_plan.plan_assembly`): set cover of the verdict-grade views, the
   route from home, its cycle; the naive plan (each part's best view in the listed order, straight
   joint lines, the same limits);
4. the route executed on the rendered truth (`<name>_truth.yaml`, `<name>_wrong_truth.yaml`): at
   each stop every part is matched; a part's verdict comes from its first verdict-grade stop that
   finds it (its deviation from the nominal pose against its tolerance: pass or fail), "missing"
   after `inspection.absent_views` stops that should see it find nothing, else "undetermined".
   This is the benchmark's own
   verdict, not `bestview inspect`'s (no fixture referencing, no interval; issue 27 point 5 is
   not integrated yet), and the truth's cell errors are not applied.

Writes results.md (a summary table, then a section per assembly and seed) and <name>_seed<seed>.json.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from bestview_drake.offline.assembly import AssemblyEvaluator, EvaluationStats, evaluate_candidates, part_candidates
from bestview_drake.planning.assembly_plan import naive_plan, plan_assembly
from bestview_drake.scenario import apply_overlay, load_scenario, overlay_of
from bestview_drake.station.arms import ARMS
from bestview_drake.twin.truth import load_truth, part_poses

_log = logging.getLogger("bench_assembly")


def _verdicts(scenario, truth_path: Path, plan, candidates, seen: np.ndarray) -> list[dict]:
    """Each part's verdict from the route on the rendered truth (module docstring, step 4)."""
    truth = load_truth(truth_path)
    poses = part_poses(scenario, truth)
    evaluator = AssemblyEvaluator(scenario, poses)
    tol_mm, tol_deg = evaluator.tolerances()
    stats = EvaluationStats()
    rows, results = [], {}
    for view in plan.views:
        reach = evaluator.checker.check(candidates[view])
        results[view] = evaluator.evaluate(reach.q, stats) if reach.reachable else None
    for k, part in enumerate(scenario.parts):
        expected = "missing" if poses[part.name] is None else (
            "pass" if poses[part.name].IsNearlyEqualTo(_nominal(part), 1e-9) else "fail")
        verdict, error_mm, error_deg, at = "undetermined", np.nan, np.nan, None
        # its judging stops first (the next ones are its rescans), then the route's other stops
        # that see it at its nominal pose; "missing" after inspection.absent_views stops find nothing
        stops = [*plan.judged_by[k], *(v for v in plan.views if v not in plan.judged_by[k] and seen[v, k])]
        empty = 0
        for view in stops:
            result = results[view]
            if result is None or not result["found"][k] or result["score"][k] < scenario.inspection.min_score:
                empty += 1
                if empty >= scenario.inspection.absent_views:
                    verdict, at = "missing", view
                    break
                continue
            if not plan.covers[view, k]:
                continue  # seen, but not verdict-grade: no verdict from here
            error_mm, error_deg, at = result["error_mm"][k], result["error_deg"][k], view
            verdict = "pass" if error_mm <= tol_mm[k] and error_deg <= tol_deg[k] else "fail"
            break
        rows.append({"part": part.name, "expected": expected, "verdict": verdict, "view": at,
                     "deviation_mm": error_mm, "deviation_deg": error_deg})
    return rows


def _nominal(part):
    return part.X_WP.GetDeterministicValue()


def run(path: Path, phi: int, theta: int, seed: int) -> dict:
    scenario = apply_overlay(load_scenario(path), overlay_of({"seed": seed}), "the bench's --seeds")
    cycle = scenario.assembly.cycle
    cover = scenario.assembly.cover
    start = time.perf_counter()
    evaluator = AssemblyEvaluator(scenario)
    poses, owners = part_candidates(scenario, phi, theta)
    figures, q, correct, stats = evaluate_candidates(evaluator, poses)
    evaluation_s = time.perf_counter() - start
    arm = ARMS[scenario.robot.model]
    q_home = np.asarray(scenario.robot.q_home)
    tol_mm, tol_deg = evaluator.tolerances()
    path_between = evaluator.clear_path()
    settings = dict(speed_factor=cycle.speed_factor, settle_s=cycle.settle_s, capture_s=cycle.capture_s,
                    match_s=cycle.match_s, path_between=path_between)
    start = time.perf_counter()
    plan = plan_assembly(figures, q, q_home, arm, tol_mm, tol_deg, objective_fraction=cover.objective_fraction,
                         error_fraction=cover.error_fraction, min_margin=scenario.planner.min_margin,
                         exact_max_candidates=cover.exact_max_candidates, exact_max_views=cycle.exact_max_views,
                         **settings)
    plan_s = time.perf_counter() - start
    naive_views, naive_cycle = naive_plan(figures, q, q_home, arm, **settings)
    verdicts = {"correct": _verdicts(scenario, path.with_name(path.stem + "_truth.yaml"), plan, poses, np.isfinite(figures.objective)),
                "wrong": _verdicts(scenario, path.with_name(path.stem + "_wrong_truth.yaml"), plan, poses, np.isfinite(figures.objective))}
    names = [p.name for p in scenario.parts]
    return {
        "assembly": path.stem, "seed": seed, "parts": names, "grid": [phi, theta], "candidates": len(poses),
        "reachable": stats.reachable, "renders": stats.renders, "matches": stats.matches,
        "evaluation_s": evaluation_s, "stage_s": stats.time_s, "plan_s": plan_s,
        "cover_method": plan.cover.method, "route_method": plan.route.method,
        "views": list(plan.views), "unjudged": [names[k] for k in plan.unjudged],
        "verdict_grade_views_per_part": {names[k]: int(plan.covers[:, k].sum()) for k in range(len(names))},
        "judged_by": {names[k]: list(plan.judged_by[k]) for k in range(len(names))},
        "cycle": plan.cycle.as_rows(), "cycle_s": plan.cycle.total_s, "motion_s": plan.cycle.motion_s,
        "naive_views": list(naive_views), "naive_cycle_s": naive_cycle.total_s, "naive_motion_s": naive_cycle.motion_s,
        "verdicts": verdicts,
    }


def _markdown(result: dict, command: str = "") -> str:
    r = result
    lines = [f"## {r['assembly']} ({len(r['parts'])} parts), seed {r['seed']}", "",
             f"- candidates: {r['candidates']} ({r['grid'][0]} x {r['grid'][1]} per part), reachable "
             f"{r['reachable']}, renders {r['renders']}, matches {r['matches']} "
             f"({r['matches'] / max(r['renders'], 1):.2f} per render); evaluation {r['evaluation_s']:.1f} s "
             f"(check {r['stage_s']['check']:.1f}, render {r['stage_s']['render']:.1f}, "
             f"match {r['stage_s']['match']:.1f}, detectable {r['stage_s']['detectable']:.1f}); "
             f"cover + route + cycle {r['plan_s']:.2f} s",
             f"- verdict-grade views per part: {r['verdict_grade_views_per_part']}; not judged by any: "
             f"{r['unjudged'] or 'none'}",
             f"- views chosen: {len(r['views'])} ({r['cover_method']}, the optimum over these candidates) "
             f"{r['views']}; route ({r['route_method']}) cycle {r['cycle_s']:.2f} s (motion {r['motion_s']:.2f} s)",
             f"- naive plan: {len(r['naive_views'])} views {r['naive_views']}, cycle {r['naive_cycle_s']:.2f} s "
             f"(motion {r['naive_motion_s']:.2f} s): plan / naive = {r['cycle_s'] / r['naive_cycle_s']:.2f}",
             "", "| stop | view | start s | motion s | settle s | capture s | match s | total s |",
             "|---|---|---|---|---|---|---|---|"]
    views = [*r["views"], "home"]
    for row, view in zip(r["cycle"], views):
        lines.append(f"| {row['stop']} | {view} | {row['start_s']:.2f} | {row['motion_s']:.2f} | "
                     f"{row['settle_s']:.2f} | {row['capture_s']:.2f} | {row['match_s']:.2f} | {row['total_s']:.2f} |")
    lines += ["", "| mounting | part | expected | verdict | view | deviation mm | deviation deg |",
              "|---|---|---|---|---|---|---|"]
    for mounting, rows in r["verdicts"].items():
        for v in rows:
            lines.append(f"| {mounting} | {v['part']} | {v['expected']} | {v['verdict']} | {v['view']} | "
                         f"{v['deviation_mm']:.2f} | {v['deviation_deg']:.2f} |")
    return "\n".join(lines) + "\n"


def _summary(results: list[dict], command: str) -> str:
    lines = ["# The assembly benchmark (issue 27)", "", f"`{command}`", "",
             "Candidates: a phi x theta grid on each part's view sphere; every reachable one rendered once and "
             "matched for each part it sees. Views: the exact set cover of the verdict-grade views (the optimum "
             "over these candidates); cycle: the route's motion (ruckig, speed factor 0.5) + settle 0.3 s + "
             "capture 0.1 s + the measured match times per stop; naive: each part's best view in the listed order. "
             "Verdicts: the bench's own, on the rendered truth (module docstring of bench_assembly.py).", "",
             "| assembly | seed | parts | judged | candidates | renders | matches | views | cycle s | naive s | "
             "plan / naive | correct mounting: as expected | wrong mounting: as expected |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        expected = {m: sum(v["verdict"] == v["expected"] for v in rows) for m, rows in r["verdicts"].items()}
        n = len(r["parts"])
        lines.append(f"| {r['assembly']} | {r['seed']} | {n} | {n - len(r['unjudged'])} | {r['candidates']} | "
                     f"{r['renders']} | {r['matches']} | {len(r['views'])} | {r['cycle_s']:.2f} | "
                     f"{r['naive_cycle_s']:.2f} | {r['cycle_s'] / r['naive_cycle_s']:.2f} | "
                     f"{expected['correct']} / {n} | {expected['wrong']} / {n} |")
    return "\n".join(lines) + "\n\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="+", type=Path)
    parser.add_argument("--phi", type=int, default=3)
    parser.add_argument("--theta", type=int, default=6)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="the scenario's seed (the sensor noise)")
    parser.add_argument("--out", type=Path, default=Path("bench/assembly"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    command = (f"PYTHONPATH=. python bench/assembly/bench_assembly.py {' '.join(map(str, args.scenarios))} "
               f"--phi {args.phi} --theta {args.theta} --seeds {' '.join(map(str, args.seeds))}")
    results = []
    for path in args.scenarios:
        for seed in args.seeds:
            result = run(path, args.phi, args.theta, seed)
            results.append(result)
            (args.out / f"{path.stem}_seed{seed}.json").write_text(json.dumps(result, indent=1, default=float))
            _log.info("%s seed %d: %d views, cycle %.2f s (naive %.2f s)", path.stem, seed, len(result["views"]),
                      result["cycle_s"], result["naive_cycle_s"])
            (args.out / "results.md").write_text(_summary(results, command)
                                                 + "\n".join(_markdown(r, command) for r in results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
