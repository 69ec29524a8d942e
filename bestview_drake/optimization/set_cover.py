"""The fewest views that judge every part: which views are verdict-grade for which part, and the
set cover of the parts by the views (issue 27).

View planning as a set cover (Scott, Roth and Rivest 2003: NP-complete in general): the
candidates are the sets, the parts the elements, and a candidate covers a part when it is
verdict-grade for it (`verdict_grade`):

- its objective for the part (a correct match's score scaled by its margin,
  `offline.evaluation`) is at least `objective_fraction` of that part's best over the candidates,
  and positive;
- its largest detectable error (`offline.evaluation.detectable_errors`, 3 sigma along and about
  the part's axes) is under `error_fraction` of the part's tolerance, in translation and in rotation;
- it tells the part from its twin: the match's margin is at least `min_margin` (the planner's).

`solve_set_cover` chooses the fewest (or the lightest, with weights) candidates that cover every
part some candidate covers, and names the parts none covers:

- exact: a 0-1 integer program, min w.x subject to A^T x >= 1, solved by HiGHS
  (`scipy.optimize.milp`) when there are at most `exact_max` candidates and parts; HiGHS is
  deterministic, and a few hundred candidates solve in milliseconds;
- greedy beyond that (Chvatal 1979): the candidate covering the most uncovered parts per unit
  weight (ties: the lower index), then every chosen candidate the others make redundant dropped
  (last chosen first). Greedy is within H(n) = 1 + 1/2 + ... + 1/n of the optimum for n parts.

Shapes: M candidates, N parts. Lengths mm, angles degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The solvers `solve_set_cover` reports.
METHODS = ("milp", "greedy")


def verdict_grade(objective: np.ndarray, detectable_mm: np.ndarray, detectable_deg: np.ndarray, margin: np.ndarray,
                  tolerance_mm: np.ndarray, tolerance_deg: np.ndarray, *, objective_fraction: float,
                  error_fraction: float, min_margin: float) -> np.ndarray:
    """Which candidate views are verdict-grade for which part (module docstring).

    Args:
        objective: (M, N) each candidate's objective for each part; NaN or <= 0: not judged
            (unreachable, not seen, a wrong match).
        detectable_mm: (M, N) the largest detectable translation error (the max over x, y, z), mm;
            NaN: not computed, which judges nothing.
        detectable_deg: (M, N) the largest detectable rotation error, degrees.
        margin: (M, N) the match's margin over its best rival (its twin under a near-symmetry).
        tolerance_mm, tolerance_deg: (N,) each part's tolerances.
        objective_fraction: in (0, 1], of the part's best objective.
        error_fraction: in (0, 1], of the part's tolerance.
        min_margin: the margin that tells a part from its twin.

    Returns:
        (M, N) bool.
    """
    objective = np.asarray(objective, dtype=float)
    if objective.ndim != 2:
        raise ValueError(f"expected objective of shape (M, N), got {objective.shape}")
    shape = objective.shape
    arrays = [np.asarray(a, dtype=float) for a in (detectable_mm, detectable_deg, margin)]
    if any(a.shape != shape for a in arrays):
        raise ValueError(f"expected detectable_mm, detectable_deg and margin of shape {shape}, got "
                         f"{[a.shape for a in arrays]}")
    detectable_mm, detectable_deg, margin = arrays
    tolerance_mm = np.broadcast_to(np.asarray(tolerance_mm, dtype=float), shape[1:])
    tolerance_deg = np.broadcast_to(np.asarray(tolerance_deg, dtype=float), shape[1:])
    with np.errstate(invalid="ignore"):
        positive = np.nan_to_num(objective, nan=-np.inf) > 0
        best = np.max(np.where(positive, objective, -np.inf), axis=0, initial=-np.inf)  # (N,)
        good = positive & (objective >= objective_fraction * best[None, :])
        good &= detectable_mm < error_fraction * tolerance_mm[None, :]
        good &= detectable_deg < error_fraction * tolerance_deg[None, :]
        good &= margin >= min_margin
    return good


@dataclass(frozen=True)
class SetCover:
    """The chosen candidates.

    Fields:
        chosen: the candidates' indices, ascending.
        uncovered: the parts no candidate covers (the plan names them and covers the others).
        method: "milp" (exact) or "greedy".
        weight: the chosen candidates' total weight (their count with unit weights).
    """

    chosen: tuple[int, ...]
    uncovered: tuple[int, ...]
    method: str
    weight: float

    def covering(self, covers: np.ndarray, part: int) -> tuple[int, ...]:
        """The chosen candidates that cover `part`, in the order of `chosen`."""
        return tuple(m for m in self.chosen if covers[m, part])


def solve_set_cover(covers: np.ndarray, weights: np.ndarray | None = None, exact_max: int = 300) -> SetCover:
    """The lightest set of candidates that covers every coverable part (module docstring).

    Args:
        covers: (M, N) bool, candidate m covers part n.
        weights: (M,) each candidate's weight (> 0); None: 1 each (the fewest candidates).
        exact_max: solve exactly when M <= exact_max and N <= exact_max; greedily beyond.
    """
    covers = np.asarray(covers, dtype=bool)
    if covers.ndim != 2:
        raise ValueError(f"expected covers of shape (M, N), got {covers.shape}")
    m, n = covers.shape
    w = np.ones(m) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (m,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ValueError(f"expected {m} finite weights > 0, got {w.shape} {w[:5]}...")
    coverable = covers.any(axis=0)
    uncovered = tuple(int(j) for j in np.flatnonzero(~coverable))
    useful = covers[:, coverable]
    if useful.shape[1] == 0:
        return SetCover((), uncovered, "milp" if m <= exact_max and n <= exact_max else "greedy", 0.0)
    if m <= exact_max and n <= exact_max:
        chosen, method = _milp(useful, w), "milp"
    else:
        chosen, method = _greedy(useful, w), "greedy"
    chosen = tuple(sorted(int(i) for i in chosen))
    return SetCover(chosen, uncovered, method, float(w[list(chosen)].sum()))


def _milp(covers: np.ndarray, w: np.ndarray) -> list[int]:
    from scipy.optimize import Bounds, LinearConstraint, milp

    m, n = covers.shape
    rows = np.flatnonzero(covers.any(axis=1))  # a candidate that covers nothing is never chosen
    A = covers[rows].T.astype(float)  # (N, M') : each part covered at least once
    result = milp(c=w[rows], constraints=LinearConstraint(A, lb=np.ones(n), ub=np.inf),
                  integrality=np.ones(len(rows)), bounds=Bounds(0, 1))
    if result.status != 0 or result.x is None:  # cannot happen for a coverable instance; say so if it does
        raise RuntimeError(f"HiGHS found no set cover: {result.message}")
    return [int(rows[i]) for i in np.flatnonzero(result.x > 0.5)]


def _greedy(covers: np.ndarray, w: np.ndarray) -> list[int]:
    left = np.ones(covers.shape[1], dtype=bool)
    chosen: list[int] = []
    while left.any():
        gain = covers[:, left].sum(axis=1) / w
        best = int(np.argmax(gain))  # the first of the ties
        chosen.append(best)
        left &= ~covers[best]
    for index in reversed(list(chosen)):  # drop what the others cover
        others = [c for c in chosen if c != index]
        if others and covers[others].any(axis=0).all():
            chosen = others
    return chosen
