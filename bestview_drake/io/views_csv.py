"""views.csv, the planner's ranked output file: one row per evaluated view (thesis table 4.4, extended).

Columns: x y z qx qy qz qw (the sensor pose X_WS), reach (1 reachable, -1 not, as in table 4.4),
score, then phi_deg theta_deg cost iteration (the number of views evaluated before this one)
method reason, the pose error of the match against
the true part pose (translation_error_mm, rotation_error_deg, add_mm), correct (1/0),
match_time_s and found (1: the matcher returned a pose, 0: nothing found or not rendered, -1:
unknown, a file written before the column; a file without it still loads). Rows are sorted by
score, best first; unreachable views have score 0 and empty errors. Files are written atomically.

`margin` is the matcher's score margin over the best pose far from its answer; `objective` is
what the planner optimizes (`objective`). `telling` (the telling samples on the scan, a
near-symmetric part only) and `margin_sigma` (the margin's noise) are what the objective's scale
comes from (`offline.evaluation.Outcome.objective_score`). `objective_mean`, `objective_sd` and
`objective_draws`: the objective over the view's first draw and `objective_draws - 1` fresh noise
draws, for the top views re-scored before ranking (`offline.rescore`; 0 draws: not re-scored).
Rows are ranked by the expected objective (`expected_objective`).

`detectable_{x,y,z}_mm` and `detectable_{rx,ry,rz}_deg`: the smallest mounting error the view
can detect along and about each axis of the part frame (`offline.evaluation.detectable_errors`: 3 sigma
of the pose the part's seen points pin down, the fixture's correction included where its points
are given); empty where not computed (a file written before the columns loads them so).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from bestview_drake.errors import BestviewError
from bestview_drake.io.atomic import write_text_atomic


@dataclass(frozen=True)
class ViewRecord:
    """One evaluated view. Lengths in metres unless the name says mm, angles in degrees."""

    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float
    reach: int
    score: float
    phi_deg: float
    theta_deg: float
    cost: float
    iteration: int
    method: str
    reason: str
    translation_error_mm: float = math.nan
    rotation_error_deg: float = math.nan
    add_mm: float = math.nan
    correct: int = 0
    match_time_s: float = math.nan
    found: int = -1
    roll_deg: float = 0.0
    radius_m: float = math.nan
    margin: float = math.nan
    objective: float = math.nan
    detectable_x_mm: float = math.nan
    detectable_y_mm: float = math.nan
    detectable_z_mm: float = math.nan
    detectable_rx_deg: float = math.nan
    detectable_ry_deg: float = math.nan
    detectable_rz_deg: float = math.nan
    telling: float = math.nan
    margin_sigma: float = math.nan
    objective_mean: float = math.nan
    objective_sd: float = math.nan
    objective_draws: int = 0


#: The detectable-error columns, in the order `evaluation.detectable_errors` gives its values.
DETECTABLE_COLUMNS = ("detectable_x_mm", "detectable_y_mm", "detectable_z_mm",
                      "detectable_rx_deg", "detectable_ry_deg", "detectable_rz_deg")

COLUMNS = [f.name for f in fields(ViewRecord)]
_TYPES = {f.name: f.type for f in fields(ViewRecord)}
# Columns added after the first files were written: a file without them loads with the default.
_OPTIONAL = {"found": -1, "roll_deg": 0.0, "radius_m": math.nan, "margin": math.nan, "objective": math.nan,
             **{name: math.nan for name in DETECTABLE_COLUMNS}, "telling": math.nan, "margin_sigma": math.nan,
             "objective_mean": math.nan, "objective_sd": math.nan, "objective_draws": 0}

def objective(record: ViewRecord) -> float:
    """The score the planner optimizes: the `objective` column (the score of a correct match,
    scaled down when its margin over a flipped pose is small), or for a file written before the
    column, the score of a correct match, else 0."""
    if not math.isnan(record.objective):
        return record.objective
    return record.score if record.correct else 0.0


def expected_objective(record: ViewRecord) -> float:
    """The objective as a view gives it on average: the mean over its noise draws where it was
    re-scored (`objective_mean`, `offline.rescore`), else its one draw (`objective`)."""
    return record.objective_mean if record.objective_draws > 0 else objective(record)


def ranked(records: list[ViewRecord]) -> list[ViewRecord]:
    """Best first: correct matches, the re-scored ones first (by their mean: they are the top
    views by one draw, and a view's one draw is an estimate biased up by its selection), each
    group by expected objective; then the rest by score; unreachable views last."""
    return sorted(records, key=lambda r: (-r.reach, -r.correct, -(r.objective_draws > 0), -expected_objective(r),
                                          -r.score, r.iteration))


def save_views_csv(path: str | Path, records: list[ViewRecord]) -> Path:
    """Writes the records, ranked, to a CSV file atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for record in ranked(records):
        writer.writerow({k: _format(v, k in EXACT_COLUMNS) for k, v in asdict(record).items()})
    return write_text_atomic(path, buffer.getvalue())


def load_views_csv(path: str | Path) -> list[ViewRecord]:
    """Reads a views CSV written by `save_views_csv`. Bad files raise BestviewError naming the row."""
    path = Path(path)
    if not path.is_file():
        raise BestviewError(f"{path}: views file not found")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        present = set(reader.fieldnames or [])
        missing = set(COLUMNS) - present - set(_OPTIONAL)
        if missing:
            raise BestviewError(f"{path}: missing columns {sorted(missing)}; expected {COLUMNS}")
        records = []
        for line, row in enumerate(reader, start=2):
            if None in row or None in row.values():  # DictReader's marks of too many or too few fields
                count = sum(v is not None for k, v in row.items() if k is not None) + len(row.get(None) or [])
                raise BestviewError(f"{path}:{line}: {count} fields, expected {len(reader.fieldnames)} "
                                    "(the header's): the file is truncated or not a views.csv of `bestview plan`")
            try:
                records.append(ViewRecord(**{k: _parse(row[k], _TYPES[k]) if k in present else _OPTIONAL[k]
                                             for k in COLUMNS}))
            except ValueError as e:
                raise BestviewError(f"{path}:{line}: {e}") from None
    return records


#: Written exactly (the shortest text that reads back the same float): the sensor pose, so that
#: the inspection checks the very pose the plan checked (its IK restarts are seeded by it).
EXACT_COLUMNS = frozenset(("x", "y", "z", "qx", "qy", "qz", "qw"))


def _format(value, exact: bool = False) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(float(value)) if exact else f"{value:.6g}"
    return str(value)


def _parse(text: str, kind: str):
    if kind in ("float", float):
        return math.nan if text == "" else float(text)
    if kind in ("int", int):
        return int(text)
    return text
