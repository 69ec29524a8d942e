"""The ranked output file: one row per evaluated view (thesis table 4.4, extended).

Columns: x y z qx qy qz qw (the sensor pose X_WS), reach (1 reachable, -1 not, as in table 4.4),
score, then phi_deg theta_deg cost iteration (the number of views evaluated before this one)
method reason, the pose error of the match against
the true part pose (translation_error_mm, rotation_error_deg, add_mm), correct (1/0) and
match_time_s. Rows are sorted by score, best first; unreachable views have score 0 and empty
errors. Files are written atomically.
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


COLUMNS = [f.name for f in fields(ViewRecord)]
_TYPES = {f.name: f.type for f in fields(ViewRecord)}


def ranked(records: list[ViewRecord]) -> list[ViewRecord]:
    """Best first: correct matches by score, then the rest by score, unreachable views last."""
    return sorted(records, key=lambda r: (-r.reach, -r.correct, -r.score, r.iteration))


def save_views_csv(path: str | Path, records: list[ViewRecord]) -> Path:
    """Writes the records, ranked, to a CSV file atomically."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for record in ranked(records):
        writer.writerow({k: _format(v) for k, v in asdict(record).items()})
    return write_text_atomic(path, buffer.getvalue())


def load_views_csv(path: str | Path) -> list[ViewRecord]:
    """Reads a views CSV written by `save_views_csv`. Bad files raise BestviewError naming the row."""
    path = Path(path)
    if not path.is_file():
        raise BestviewError(f"{path}: views file not found")
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = set(COLUMNS) - set(reader.fieldnames or [])
        if missing:
            raise BestviewError(f"{path}: missing columns {sorted(missing)}; expected {COLUMNS}")
        records = []
        for line, row in enumerate(reader, start=2):
            try:
                records.append(ViewRecord(**{k: _parse(row[k], _TYPES[k]) for k in COLUMNS}))
            except ValueError as e:
                raise BestviewError(f"{path}:{line}: {e}") from None
    return records


def _format(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def _parse(text: str, kind: str):
    if kind in ("float", float):
        return math.nan if text == "" else float(text)
    if kind in ("int", int):
        return int(text)
    return text
