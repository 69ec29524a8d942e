"""The cycle time of a route: for each view its motion, settle, capture and match, and the total
(issue 27).

A view's time is the motion from the previous stop (home for the first view), the settling of
the arm, the capture, and the matching of every part judged from it (a part's measured match time
from the plan, `assembly.cycle.match_s` where none was measured); the cycle ends with the motion
home. Matching runs while the arm waits at the view: the verdict of a part decides whether it is
looked at again (`bestview inspect`), so the match is in the cycle, not beside it.

    cycle = cycle_time(route.order, times, match_s, settle_s, capture_s)
    cycle.total_s, cycle.views[k].motion_s, cycle.return_s

Seconds throughout. `times` is the route's (V + 1, V + 1) matrix (node 0 home,
`planning.motion_time.motion_times`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ViewTime:
    """One stop of the route.

    Fields:
        node: the view's node in the route's matrix (1..V).
        motion_s: from the previous stop; settle_s, capture_s; match_s: every part matched there.
    """

    node: int
    motion_s: float
    settle_s: float
    capture_s: float
    match_s: float

    @property
    def total_s(self) -> float:
        return self.motion_s + self.settle_s + self.capture_s + self.match_s


@dataclass(frozen=True)
class CycleTime:
    """A route's time: its views in order, the motion home after the last, the total."""

    views: tuple[ViewTime, ...]
    return_s: float

    @property
    def total_s(self) -> float:
        return sum(view.total_s for view in self.views) + self.return_s

    @property
    def motion_s(self) -> float:
        return sum(view.motion_s for view in self.views) + self.return_s

    def as_rows(self) -> list[dict]:
        """One mapping per view (and a last one for the way home), for a table or a JSON file."""
        rows, start = [], 0.0
        for stop, view in enumerate(self.views, start=1):
            rows.append({"stop": stop, "node": view.node, "start_s": start, "motion_s": view.motion_s,
                         "settle_s": view.settle_s, "capture_s": view.capture_s, "match_s": view.match_s,
                         "total_s": view.total_s})
            start += view.total_s
        rows.append({"stop": len(self.views) + 1, "node": 0, "start_s": start, "motion_s": self.return_s,
                     "settle_s": 0.0, "capture_s": 0.0, "match_s": 0.0, "total_s": self.return_s})
        return rows


def cycle_time(order, times: np.ndarray, match_s, settle_s: float, capture_s: float) -> CycleTime:
    """The cycle of visiting `order` from home and back.

    Args:
        order: the views' nodes (1..V) in visiting order.
        times: (V + 1, V + 1) motion times, seconds (node 0 home).
        match_s: the match time at each node of `order` (a sequence in the same order, seconds:
            the sum over the parts matched there).
        settle_s, capture_s: per stop, seconds.
    """
    order = [int(node) for node in order]
    match_s = [float(m) for m in match_s]
    if len(match_s) != len(order):
        raise ValueError(f"expected one match time per stop ({len(order)}), got {len(match_s)}")
    times = np.asarray(times, dtype=float)
    views, previous = [], 0
    for node, match in zip(order, match_s):
        views.append(ViewTime(node, float(times[previous, node]), float(settle_s), float(capture_s), match))
        previous = node
    return CycleTime(tuple(views), float(times[previous, 0]))
