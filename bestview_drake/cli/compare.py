"""`bestview compare`: table 6.3 of offline runs (the folders `bestview plan` wrote)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_compare_parser(commands) -> argparse.ArgumentParser:
    """Adds `compare` to the CLI's subparsers; returns its parser."""
    compare = commands.add_parser("compare", help="compare offline runs (table 6.3)")
    compare.add_argument("runs", type=Path, nargs="+", help="output folders of `bestview plan`")
    compare.set_defaults(run=run_compare)
    return compare


def run_compare(args: argparse.Namespace) -> int:
    from bestview_drake.offline.compare import compare_runs

    print(compare_runs(args.runs))
    return 0
