"""The top views re-scored with fresh depth noise: a plan ranks expected objectives (issue 26).

A view's objective is one draw of a noisy figure: the D400's depth noise moves the match's fit,
and more so a margin, which is a difference of two fits. Ranked by its largest draw, a plan
favours the method with the most draws (the grid's 400 against BO's 50) and the luckiest view,
not the best one. `rescore` evaluates the top `count` correct views again, each with `draws`
fresh noise draws (`ViewTask.draw`), and gives each its mean and standard deviation over all
its draws (its first included); `views_csv.ranked` then ranks by the mean where there is one.
Every method is re-scored alike, so their bests compare.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Callable, Sequence

import numpy as np

from bestview_drake.io.views_csv import ViewRecord, objective


def top_correct(records: Sequence[ViewRecord], count: int) -> list[int]:
    """Indices into `records` of the `count` reachable, correct views of the highest objective
    (their one draw), best first (ties: the earlier view)."""
    correct = [i for i, r in enumerate(records) if r.reach == 1 and r.correct and objective(r) > 0]
    return sorted(correct, key=lambda i: (-objective(records[i]), records[i].iteration))[:count]


def rescore(records: Sequence[ViewRecord], views: Sequence, evaluate: Callable, objective_of: Callable,
            count: int, draws: int) -> tuple[list[ViewRecord], int]:
    """The records with their top views re-scored (module docstring), and the evaluations spent.

    Args:
        records: the run's rows; views: the policy's `View` of each row (same order).
        evaluate: `evaluate(views, draws) -> matches`: each view's match (None: not rendered)
            under noise draw k (> 0) of `draws` (one per view).
        objective_of: the objective (`Outcome.objective_score`) of a match.
        count: how many views to re-score (`PlannerConfig.rescore_views`); draws: the fresh
            draws of each (`rescore_draws`).
    """
    records = list(records)
    chosen = top_correct(records, count) if draws > 0 else []
    if not chosen:
        return records, 0
    batch = [(i, k) for i in chosen for k in range(1, draws + 1)]
    matches = evaluate([views[i] for i, _ in batch], [k for _, k in batch])
    values = {i: [objective(records[i])] for i in chosen}
    for (i, _), match in zip(batch, matches, strict=True):
        values[i].append(objective_of(match) if match is not None else 0.0)
    for i, drawn in values.items():
        drawn = np.asarray(drawn, dtype=float)
        records[i] = replace(records[i], objective_mean=float(drawn.mean()),
                             objective_sd=float(drawn.std(ddof=1)) if len(drawn) > 1 else math.nan,
                             objective_draws=len(drawn))
    return records, len(batch)
