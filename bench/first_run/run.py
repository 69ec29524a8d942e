"""The first run against the second (issue 22): a fresh clone, `make demo` timed step by step, then
the demo plan again.

    python3 bench/first_run/run.py --out bench/first_run/results.md [--repeats 3] [--clone-from .]

The clone is of HEAD (`git clone`), in a temporary folder, with a fresh `.venv` (Makefile: pip
install, then the numba warm-up) and an empty `$BESTVIEW_CACHE` (no converted meshes, PPF models or
reachability answers of an earlier run), as on a fresh machine; pip's own download cache is the
machine's. Rows: install (`make venv`), `bestview sense`, the first `bestview plan --method bo`
(make demo's two steps), then the same plan a second and third time. Target: first plan <= 1.3 x
the second.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_log = logging.getLogger("bench.first_run")
ROOT = Path(__file__).resolve().parents[2]


def _timed(name: str, argv: list[str], cwd: Path, env: dict) -> float:
    tic = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - tic
    if done.returncode != 0:
        raise SystemExit(f"{name} failed ({done.returncode}): {done.stderr[-2000:]}")
    _log.info("%s: %.1f s", name, seconds)
    return seconds


def one_run(clone_from: Path, keep: bool) -> tuple[str, list[tuple[str, float]], dict]:
    """A fresh clone, its `make venv`, sense and three plans: (commit, [(step, seconds)], first plan's summary)."""
    scratch = Path(tempfile.mkdtemp(prefix="bestview-first-run-"))
    clone, cache = scratch / "clone", scratch / "cache"
    subprocess.run(["git", "clone", "-q", str(clone_from.resolve()), str(clone)], check=True)
    if (clone_from / "../shared").exists():  # the clone's ../shared, as CI lays it
        (scratch / "shared").symlink_to((clone_from / "../shared").resolve())
    commit = subprocess.run(["git", "-C", str(clone), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    env = dict(os.environ, BESTVIEW_CACHE=str(cache))
    env.pop("PYTHONPATH", None)
    bestview = str(clone / ".venv" / "bin" / "bestview")
    plan = [bestview, "plan", "scenes/demo.yaml", "--method", "bo"]
    rows = [("install: `make venv` (pip, then the numba warm-up)", _timed("make venv", ["make", "venv"], clone, env)),
            ("`bestview sense scenes/demo.yaml --phi 55 --theta 244`",
             _timed("sense", [bestview, "sense", "scenes/demo.yaml", "--phi", "55", "--theta", "244", "--out",
                              "out/demo/sense"], clone, env))]
    rows += [(f"`bestview plan scenes/demo.yaml --method bo`, run {k}",
              _timed(f"plan {k}", plan + ["--out", f"out/demo/plan{k}"], clone, env)) for k in (1, 2, 3)]
    summary = json.loads((clone / "out/demo/plan1/summary.json").read_text())
    if keep:
        _log.info("clone kept at %s", clone)
    else:
        shutil.rmtree(scratch, ignore_errors=True)
    return commit, rows, summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--clone-from", type=Path, default=ROOT)
    parser.add_argument("--repeats", type=int, default=3, help="fresh clones, one after another")
    parser.add_argument("--keep", action="store_true", help="keep the clones (their paths are logged)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    runs = []
    for k in range(args.repeats):
        _log.info("fresh clone %d/%d", k + 1, args.repeats)
        runs.append(one_run(args.clone_from, args.keep))
    commit = runs[0][0]
    ratios = [rows[2][1] / rows[3][1] for _, rows, _ in runs]
    demo = [rows[1][1] + rows[2][1] for _, rows, _ in runs]
    lines = ["# The first run against the second (issue 22)", "",
             f"Command: `python3 bench/first_run/run.py {' '.join(sys.argv[1:])}`", "",
             f"{args.repeats} fresh clones of {commit}, one after another, each with a fresh `.venv` and an empty "
             f"`$BESTVIEW_CACHE`; {platform.node()}, {os.cpu_count()} cores, load average "
             f"{os.getloadavg()[0]:.1f} at the end.", "",
             "| step | " + " | ".join(f"clone {k + 1} (s)" for k in range(len(runs))) + " |",
             "|---|" + "---|" * len(runs)]
    for i, (name, _) in enumerate(runs[0][1]):
        lines.append(f"| {name} | " + " | ".join(f"{rows[i][1]:.1f}" for _, rows, _ in runs) + " |")
    lines += ["", f"First plan / second plan: **{min(ratios):.2f}-{max(ratios):.2f}** "
              f"({', '.join(f'{r:.2f}' for r in ratios)}; target <= 1.3). `make demo` after the install (sense + "
              f"first plan): {min(demo):.0f}-{max(demo):.0f} s.", "",
              "The first clone's first plan, stage times (summary.json `stage_time_s`, summed over its workers): "
              + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(runs[0][2].get("stage_time_s", {}).items()))]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    _log.info("wrote %s (first / second %s)", args.out, ", ".join(f"{r:.2f}" for r in ratios))
    return 0


if __name__ == "__main__":
    sys.exit(main())
