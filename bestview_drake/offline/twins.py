"""Whether the plan has a view that tells the part from its twins (issue 23).

A twin is a near-symmetry of the part that is not exact (`perception.twins.part_twins`): the part
turned to it is a defect. A view tells it apart when its correct match's margin reaches
`perception.twins.tell_margin`, the rule the inspection's verdict applies too (`online.sequence`).
"""

from __future__ import annotations

import logging
import math

from bestview_drake.io.views_csv import ViewRecord
from bestview_drake.perception.model import part_model
from bestview_drake.perception.twins import part_twins, tell_margin, told_apart

_log = logging.getLogger(__name__)

#: The telling views listed in the summary (best margin first).
LISTED = 5


def twin_report(scenario, records: list[ViewRecord], model=None) -> dict:
    """The summary's "twin" section: the part's twins in words, the margin a view needs, whether a
    reachable view with a correct match reaches it, those views (best margin first, at most
    LISTED: phi, theta, roll, radius, margin) and the best margin of any correct view."""
    twins = [t for t in part_twins(scenario, model or part_model(scenario)) if not t.exact]
    correct = [r for r in records if r.reach == 1 and r.correct and math.isfinite(r.margin)]
    telling = sorted((r for r in correct if told_apart(r.margin, twins)), key=lambda r: -r.margin)
    report = {
        "twins": [t.words() for t in twins],
        "tell_margin": round(tell_margin(twins), 5),
        "told_apart": bool(telling) or not twins,
        "views": [{"phi_deg": r.phi_deg, "theta_deg": r.theta_deg, "roll_deg": r.roll_deg, "radius_m": r.radius_m,
                   "margin": r.margin} for r in telling[:LISTED]],
        "best_margin": max((r.margin for r in correct), default=None),
    }
    if not report["told_apart"]:
        _log.warning("no reachable view tells the part from its twin (%s): best margin %s < %.4f",
                     "; ".join(report["twins"]), report["best_margin"], report["tell_margin"])
    return report


def warning_line(report: dict) -> str | None:
    """The `bestview plan` warning when no view tells the part from its twins, else None."""
    if report.get("told_apart", True):
        return None
    best = report.get("best_margin")
    best = "no correct view" if best is None else f"the best margin of a correct view is {best:.4f}"
    return (f"warning: no reachable view tells the part from its twin ({'; '.join(report['twins'])}): {best}, "
            f"{report['tell_margin']:.4f} needed; an inspection from this plan says 'undetermined' for it")
