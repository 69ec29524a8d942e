"""`bestview plan-batch`: many offline plans on a local process pool or a Ray cluster; OUT/batch.csv.

Exit status: 0 every plan ran, 1 some failed (batch.csv names each one's error; the others are
kept), 2 for an input error (every scenario and mesh is checked before any plan starts).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bestview_drake.cli.args import add_parallel_options, nonnegative_int, output_dir, workers
from bestview_drake.scenario.planner import METHODS


def add_plan_batch_parser(commands) -> argparse.ArgumentParser:
    """Adds `plan-batch` to the CLI's subparsers; returns its parser."""
    batch = commands.add_parser("plan-batch", help="many offline plans: a local process pool or a Ray cluster")
    batch.add_argument("scenarios", type=Path, nargs="+", help="scenario YAML files")
    batch.add_argument("--out", type=Path, required=True, help="output folder (one sub-folder per scenario, batch.csv)")
    batch.add_argument("--method", choices=METHODS, default=None,
                       help="search method (default: each scenario's planner.method)")
    batch.add_argument("--seed", type=nonnegative_int, default=None, help="seed (default: each scenario's)")
    add_parallel_options(batch)
    batch.set_defaults(run=run_plan_batch)
    return batch


def run_plan_batch(args: argparse.Namespace) -> int:
    from bestview_drake.offline.batch import jobs_for, plan_batch
    from bestview_drake.offline.workers import connect_ray

    count = workers(args)
    with output_dir(args.out) as out:  # the plans' folders and batch.csv, renamed into place at the end
        jobs = jobs_for(args.scenarios, out, args.method, args.seed)
        ray = connect_ray(args.ray) if args.ray else None
        rows = plan_batch(jobs, out, workers=count or 1, ray=ray)
    found = sum(1 for row in rows if row["best_score"] != "")
    failed = [row["name"] for row in rows if row["error"]]
    print(f"{len(rows)} plans, {found} with a correct match: {args.out / 'batch.csv'}")
    if failed:
        print(f"bestview: {len(failed)} of {len(rows)} plans failed ({', '.join(failed)}): their errors are in "
              f"{args.out / 'batch.csv'}, the other plans are kept", file=sys.stderr)
        return 1
    return 0
