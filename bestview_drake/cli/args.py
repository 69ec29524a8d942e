"""What the commands share: the parallel options of `plan` and `plan-batch`."""

from __future__ import annotations

import argparse


def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """--workers and --ray."""
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: the number of cores); with --ray: Ray workers "
                             "(default: the cluster's CPUs)")
    parser.add_argument("--ray", metavar="ADDRESS", default=None,
                        help="run on a Ray cluster: HOST:PORT, 'auto' (the running cluster) or 'local' "
                             "(start one here); needs pip install 'bestview_drake[ray]'")


def workers(args: argparse.Namespace) -> int | None:
    """--workers checked; else the number of cores (None with --ray: the cluster's CPUs)."""
    from bestview_drake.offline.workers import check_workers, default_workers

    if args.workers is not None:
        return check_workers(args.workers)
    return None if args.ray else default_workers()
