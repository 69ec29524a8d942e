"""Why a view of the planner's output (`io.views_csv`) scores what it does, for the report.

`why` says in a few words why a view's objective score is what it is (the report's "why"
column): unreachable, nothing found, a wrong pose, a pose the matched surface leaves
unconstrained (the matcher zeroes its score, `perception.score`'s `min_constraint`), a low score,
a margin too small to tell the part from a flipped one. `margin` is the matcher's score margin
over the best pose far from its answer; `objective` is what the planner optimizes (`objective`).
"""

from __future__ import annotations

import math

from bestview_drake.io.views_csv import ViewRecord, objective

# A correct match scoring less than this is "low": the online inspection's default `min_score`
# (online/config.py), under which it asks for the next view.
LOW_SCORE = 0.2


def why(record: ViewRecord, low_score: float = LOW_SCORE) -> str:
    """Why the view's objective score is what it is, in a few words; "ok" for a usable match.

    In order: unreachable (the IK's reason), nothing found (the scan was empty or the matcher
    found no pose), wrong pose (ADD over the threshold: the objective is 0 whatever the score),
    unconstrained (a correct pose with score 0: the matched surface leaves a motion free, so the
    matcher zeroed the score), low score (correct but under `low_score`).
    """
    if record.reach != 1:
        return f"unreachable: {record.reason}" if record.reason else "unreachable"
    if record.found == 0:
        return "nothing found"
    if not record.correct:
        add = "" if math.isnan(record.add_mm) else f" (ADD {record.add_mm:.1f} mm)"
        return f"wrong pose{add}" + (", unconstrained" if record.score == 0 else "")
    if record.score == 0:
        return "unconstrained: score zeroed"
    if record.score < low_score:
        return f"low score (< {low_score:g})"
    if objective(record) < record.score - 1e-9:
        return f"cannot tell it from a flipped part (margin {record.margin:.3f})"
    return "ok"
