"""The candidate views drawn on the page: the planner's grid on the sphere, each unknown,
reachable, unreachable or scored, and their colours. Pure numpy (the page draws them).

A candidate is scored once a view at it was rendered and matched (by the view sliders, or by a
plan); its colour is then viridis of its objective (the correct match's score, 0 otherwise)
over the best one drawn, as in the plan's scene.html.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from matplotlib import colormaps

UNKNOWN, REACHABLE, UNREACHABLE, SCORED = 0, 1, 2, 3

#: RGB in [0, 1] of the unscored states (reachable green and unreachable red as `bestview view`).
COLORS = {UNKNOWN: (0.6, 0.6, 0.6), REACHABLE: (0.1, 0.8, 0.2), UNREACHABLE: (0.9, 0.1, 0.1)}


@dataclass
class Candidates:
    """The grid's candidates and what is known of them.

    Fields:
        phi_theta: (N, 2) the grid's (phi, theta), radians (`geometry.viewpoints.sphere_grid`).
        p_WV: (N, 3) the sensor positions, metres.
        status: (N,) UNKNOWN, REACHABLE, UNREACHABLE or SCORED.
        objective: (N,) the scored candidates' objective, NaN elsewhere.
        reasons: why each unreachable one is ("" elsewhere).
    """

    phi_theta: np.ndarray
    p_WV: np.ndarray
    status: np.ndarray = field(default=None)
    objective: np.ndarray = field(default=None)
    reasons: list[str] = field(default=None)

    def __post_init__(self):
        n = len(self.phi_theta)
        if self.status is None:
            self.status = np.full(n, UNKNOWN, dtype=int)
        if self.objective is None:
            self.objective = np.full(n, np.nan)
        if self.reasons is None:
            self.reasons = [""] * n

    def __len__(self) -> int:
        return len(self.phi_theta)

    def next_unknown(self) -> int | None:
        """The index of the first candidate not yet checked, or None."""
        unknown = np.flatnonzero(self.status == UNKNOWN)
        return int(unknown[0]) if len(unknown) else None

    def set_reach(self, index: int, reachable: bool, reason: str = "") -> None:
        """Records a reachability answer (a scored candidate stays scored)."""
        if self.status[index] != SCORED:
            self.status[index] = REACHABLE if reachable else UNREACHABLE
        self.reasons[index] = "" if reachable else reason

    def set_score(self, index: int, objective: float) -> None:
        """Records a rendered and matched view's objective."""
        self.status[index] = SCORED
        self.objective[index] = objective

    def nearest(self, phi: float, theta: float, tolerance_rad: float = 1e-6) -> int | None:
        """The candidate at (phi, theta) radians within `tolerance_rad` (theta wrapped), or None."""
        if not len(self):
            return None
        d_theta = np.angle(np.exp(1j * (self.phi_theta[:, 1] - theta)))
        d = np.hypot(self.phi_theta[:, 0] - phi, d_theta)
        index = int(np.argmin(d))
        return index if d[index] <= tolerance_rad else None

    def counts(self) -> dict[str, int]:
        """How many candidates are in each state."""
        names = {UNKNOWN: "unchecked", REACHABLE: "reachable", UNREACHABLE: "unreachable", SCORED: "scored"}
        return {name: int(np.count_nonzero(self.status == state)) for state, name in names.items()}


def candidate_colors(status: np.ndarray, objective: np.ndarray) -> np.ndarray:
    """(N, 3) RGB in [0, 1]: grey unknown, green reachable, red unreachable, viridis of the
    objective over the largest scored one (0 where none is above 0) for the scored ones."""
    status = np.asarray(status)
    colors = np.zeros((len(status), 3))
    for state, rgb in COLORS.items():
        colors[status == state] = rgb
    scored = status == SCORED
    if np.any(scored):
        values = np.nan_to_num(np.asarray(objective, dtype=float)[scored], nan=0.0)
        top = values.max()
        colors[scored] = colormaps["viridis"](values / top if top > 0 else values)[:, :3]
    return colors
