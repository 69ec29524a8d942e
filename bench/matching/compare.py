"""Two runs of bench/matching/run.py, view by view: whether a change to the matcher lost recall.

    .venv/bin/python bench/matching/compare.py BEFORE/views.csv AFTER/views.csv [--out FILE.md]

Both files must hold the same views (same parts, view numbers and visible fractions: the same
command on code that renders alike); a view's row is (part, view, backend). Per backend and
visible-fraction bin: the views, how many were correct (ADD < 0.1 d) before, after and in both;
the false positives (score >= 0.3, wrong) before and after; the whole-cloud matches' recall.
Exit code 2 with one line when the files do not hold the same views.
"""

from __future__ import annotations

import argparse
import csv
import logging
import sys
from pathlib import Path

_log = logging.getLogger("bench.matching.compare")

BINS = ((0.0, 0.1), (0.1, 0.3), (0.3, 1.01))
FALSE_POSITIVE_SCORE = 0.3


def load(path: Path) -> dict[tuple[str, str, str], dict]:
    """views.csv's matched rows by (part, view, backend)."""
    with path.open(newline="") as f:
        return {(r["part"], r["view"], r["backend"]): r for r in csv.DictReader(f) if r.get("backend") and r["ok"]}


def compare(before: dict, after: dict) -> list[str]:
    """The Markdown table of the module docstring."""
    lines = ["| backend | visible | views | correct before | correct after | correct in both |",
             "|---|---|---|---|---|---|"]
    backends = sorted({k[2] for k in before})
    for backend in backends:
        for lo, hi in BINS:
            keys = [k for k in before if k[2] == backend and lo <= float(before[k]["visible"]) < hi]
            b = sum(before[k]["ok"] == "True" for k in keys)
            a = sum(after[k]["ok"] == "True" for k in keys)
            both = sum(before[k]["ok"] == "True" and after[k]["ok"] == "True" for k in keys)
            lines.append(f"| {backend} | {100 * lo:.0f}%-{min(100 * hi, 100):.0f}% | {len(keys)} | {b} | {a} | {both} |")
    lines += ["", "| backend | false positives before | after | whole-cloud correct before | after | of |",
              "|---|---|---|---|---|---|"]
    for backend in backends:
        keys = [k for k in before if k[2] == backend]
        fp = [sum(float(run[k]["score"]) >= FALSE_POSITIVE_SCORE and run[k]["ok"] != "True" for k in keys)
              for run in (before, after)]
        full = [k for k in keys if before[k].get("full_ok")]
        lines.append(f"| {backend} | {fp[0]} | {fp[1]} | {sum(before[k]['full_ok'] == 'True' for k in full)} | "
                     f"{sum(after[k]['full_ok'] == 'True' for k in full)} | {len(full)} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--out", type=Path, default=None, help="write the tables here (default: the log)")
    args = parser.parse_args(argv)
    for path in (args.before, args.after):
        if not path.is_file():
            print(f"compare: {path}: no such views.csv", file=sys.stderr)
            return 2
    before, after = load(args.before), load(args.after)
    if set(before) != set(after) or any(before[k]["visible"] != after[k]["visible"] for k in before):
        print(f"compare: {args.after}: not the views of {args.before} (parts, views or visible fractions differ)",
              file=sys.stderr)
        return 2
    lines = compare(before, after)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
        _log.info("wrote %s", args.out)
    else:
        _log.info("\n%s", "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
