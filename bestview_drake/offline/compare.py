"""Comparison of offline runs (thesis table 6.3): best view, score, evaluations, wall time.

The first run is the reference (usually the grid). For every other run the table also gives its
best score as a fraction of the reference's, its wall time as a fraction, and how many evaluated
views it needed to reach 95% and 99% of the reference's best score.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from pathlib import Path

from bestview_drake.errors import BestviewError
from bestview_drake.io.views_csv import ViewRecord, expected_objective, load_views_csv, objective

_log = logging.getLogger(__name__)


def cell_key(scenario) -> str:
    """The SHA-256 (hex) of the problem a plan solves: the cell (scene, part, extra models: their
    settings, poses and files' contents, not their paths), the robot, the sensor and the view
    sphere; not the planner, its cost or seed. Plans with one key have comparable scores."""
    from pydrake.common.yaml import yaml_dump_typed

    digest = hashlib.sha256(b"cell v1\n")
    files = []
    for section in (scenario.scene, scenario.part, *scenario.extra_models, scenario.robot, scenario.sensor,
                    scenario.view_sphere):
        names = {f.name: getattr(section, f.name) for f in dataclasses.fields(section) if f.name.endswith("file")}
        files += [names[k] for k in sorted(names)]
        digest.update(yaml_dump_typed(dataclasses.replace(section, **{k: "" for k in names})).encode())
    for name in files:
        digest.update(hashlib.sha256(Path(name).read_bytes()).digest() if name and Path(name).is_file() else b"-")
    return digest.hexdigest()


def best_correct(records: list[ViewRecord]) -> ViewRecord | None:
    """The best correct view as `views_csv.ranked` ranks them: of the re-scored views the best
    mean (`views_csv.expected_objective`), else the best single draw."""
    correct = [r for r in records if r.reach == 1 and r.correct]
    return max(correct, key=lambda r: (r.objective_draws > 0, expected_objective(r))) if correct else None


def evaluations_to_reach(records: list[ViewRecord], target: float, thesis_mode: bool = False) -> int | None:
    """How many evaluations a run needed before a correct score >= target.

    The evaluations are the rendered (reachable) views; in thesis mode the unreachable views fed
    to the GP count too (there are no skipped views then).
    """
    evaluated = sorted((r for r in records if thesis_mode or r.reach == 1), key=lambda r: r.iteration)
    for count, r in enumerate(evaluated, start=1):
        if r.correct and objective(r) >= target:
            return count
    return None


#: The keys of summary.json the table reads, and their types.
SUMMARY_KEYS = {"method": str, "evaluations": int, "wall_time_s": (int, float)}


def load_summary(run: Path) -> dict:
    """The summary.json of a `bestview plan` output folder. Raises BestviewError naming the file
    when it is missing, not JSON (a truncated file) or lacks a key the table reads."""
    path = Path(run) / "summary.json"
    if not path.is_file():
        raise BestviewError(f"{run}: not a `bestview plan` output folder (no summary.json)")
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as e:
        where = f" (line {e.lineno}, column {e.colno})" if isinstance(e, json.JSONDecodeError) else ""
        raise BestviewError(f"{path}: not valid JSON{where}: the file is truncated or not written by "
                            "`bestview plan`") from None
    if not isinstance(summary, dict):
        raise BestviewError(f"{path}: expected a JSON object (the summary of `bestview plan`), "
                            f"got {type(summary).__name__}")
    for key, kind in SUMMARY_KEYS.items():
        if not isinstance(summary.get(key), kind) or isinstance(summary.get(key), bool):
            raise BestviewError(f"{path}: {key}: expected {'a string' if kind is str else 'a number'}, "
                                f"got {summary.get(key)!r}: the file is not a summary of `bestview plan`")
    return summary


def different_cells(run_a: Path, summary_a: dict, run_b: Path, summary_b: dict) -> str | None:
    """A warning naming both scenarios when two plans' cells differ (their summaries' `cell` keys;
    for plans written before the key, their scenario files), else None."""
    a, b = summary_a.get("cell"), summary_b.get("cell")
    if a is not None and b is not None:
        if a == b:
            return None
        why = "their cells, robot, sensor or view sphere differ"
    elif summary_a.get("scenario") == summary_b.get("scenario"):
        return None
    else:
        why = "their scenario files differ (the plans predate the cell key: the cells could not be compared)"
    return (f"{run_b} plans scenario {summary_b.get('scenario', '?')} and the reference {run_a} plans "
            f"{summary_a.get('scenario', '?')}: {why}, so the score and time ratios compare different problems")


def compare_runs(runs: list[Path]) -> str:
    """A Markdown table comparing runs; the first is the reference."""
    rows = [(run, load_summary(run), load_views_csv(run / "views.csv")) for run in runs]
    for run, summary, _ in rows[1:]:
        warning = different_cells(runs[0], rows[0][1], run, summary)
        if warning:
            _log.warning("%s", warning)
    reference = best_correct(rows[0][2])
    ref_score = reference.score if reference else 0.0
    ref_time = rows[0][1]["wall_time_s"]
    lines = [
        "| run | method | optimal phi | optimal theta | score | evaluations | wall time s | score / ref | time / ref "
        "| evals to 95% | evals to 99% |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run, summary, records in rows:
        best = best_correct(records)
        cells = [str(run), summary["method"] + (" (thesis)" if summary.get("thesis_mode") else "")]
        if best is None:
            cells += ["-", "-", "0"]
        else:
            cells += [f"{best.phi_deg:.1f}", f"{best.theta_deg:.1f}", f"{expected_objective(best):.3f}"]
        cells += [str(summary["evaluations"]), f"{summary['wall_time_s']:.1f}"]
        score = expected_objective(best) if best else 0.0
        cells += [f"{score / ref_score:.3f}" if ref_score else "-",
                  f"{summary['wall_time_s'] / ref_time:.3f}" if ref_time else "-"]
        for fraction in (0.95, 0.99):
            needed = (evaluations_to_reach(records, fraction * ref_score, summary.get("thesis_mode", False))
                      if ref_score else None)
            cells.append("-" if needed is None else str(needed))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
