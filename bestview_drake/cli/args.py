"""What the commands share: typed flags, the output folder, the parallel options.

Numbers are checked where they are parsed (`finite_float`, `positive_int`, ...): a NaN, an
infinity or a count below 1 is an input error naming the flag (exit 2) before any work. Every
command that writes takes its output folder through `output_dir`: checked first, written beside
itself and renamed into place at the end (`io.atomic.atomic_dir`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
from pathlib import Path
from typing import Iterator

from bestview_drake.io.atomic import atomic_dir, check_output_dir, output_lock


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``bestview: error: COMMAND: ...`` and where to
    find the usage, then exit 2 (each command's parser is one too: argparse makes the subparsers of
    the parser's class)."""

    def error(self, message: str):
        command = self.prog.removeprefix("bestview").strip()
        self.exit(2, f"bestview: error: {command + ': ' if command else ''}{message} (see {self.prog} --help)\n")


def finite_float(text: str) -> float:
    """A float that is neither NaN nor infinite."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite float > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite float >= 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def polar_angle(text: str) -> float:
    """A polar angle in degrees, 0 (above the centre) to 180 (below it)."""
    value = finite_float(text)
    if not 0.0 <= value <= 180.0:
        raise argparse.ArgumentTypeError(f"expected a polar angle 0 to 180 degrees from the world z axis, got {text!r}")
    return value


def duration(text: str) -> float:
    """Seconds >= 0, or inf (until Ctrl-C); not NaN."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if math.isnan(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected seconds >= 0 (or inf), got {text!r}")
    return value


def integer(text: str) -> int:
    """An integer."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer (>= 1), got {text!r}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (a seed, an id)."""
    value = integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def port(text: str) -> int:
    """A TCP port, 1 to 65535."""
    value = integer(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port 1 to 65535, got {text!r}")
    return value


@contextlib.contextmanager
def output_dir(path: Path, flag: str = "--out") -> Iterator[Path]:
    """The folder to write a command's outputs into: `path` checked (`io.atomic.check_output_dir`),
    then its lock (`io.atomic.output_lock`: a second run into it is refused), then a temporary
    folder beside it that replaces it when the block ends without an exception."""
    check_output_dir(path, flag)
    with output_lock(path, flag), atomic_dir(path) as tmp:
        yield tmp


def in_place(path: Path, tmp: Path, out: Path) -> Path:
    """`path` (written under the temporary folder `tmp`) where it will be once `tmp` is `out`."""
    path = Path(path)
    try:
        return Path(out) / path.relative_to(tmp)
    except ValueError:
        return path


def add_parallel_options(parser: argparse.ArgumentParser) -> None:
    """--workers and --ray."""
    parser.add_argument("--workers", type=positive_int, default=None,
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
