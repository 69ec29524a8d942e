"""Stress (issue 22): the thread- and process-related tests many times in a row, and the GUI's
server loop started and stopped many times in one process; counts the aborts.

    .venv/bin/python bench/stress/run.py --runs 20 --out bench/stress/results.md [--tree DIR]

Each test run is a fresh `pytest` process (an abort kills that process, not this script): its
exit status tells passed (0), failed (1) or aborted (a signal: SIGABRT is -6). The GUI loop runs
in one child process: `--runs` times a GuiServer on a fresh Meshcat, a few ticks of its loop (the
candidates checked, a view drawn), closed, a thread pool started and a collection forced between
two servers; that process's exit status and the cycles it completed are reported. `--tree DIR`
runs the same against another checkout (e.g. `git worktree add DIR a6d5a14`, the code before the
fix) for the before column.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_log = logging.getLogger("bench.stress")
ROOT = Path(__file__).resolve().parents[2]

#: The tests that start threads or processes while stations, Meshcats and render engines wait for
#: collection: the process pool where `make test` aborted, the regression tests of the abort.
TESTS = [
    "tests/test_decompose_once.py::test_processes_that_miss_the_cache_together_decompose_once",
    "tests/test_lifetimes.py::test_a_meshcat_collected_on_another_thread_does_not_abort",
    "tests/test_lifetimes.py::test_a_rendered_station_is_freed_on_its_own_thread",
    "tests/test_lifetimes.py::test_plans_collected_on_another_thread_do_not_abort",
]

_GUI_LOOP = """
import gc, sys
from concurrent.futures import ThreadPoolExecutor
from bestview_drake.gui.server import GuiServer, ServerOptions
from bestview_drake.scenario import load_scenario
try:
    from bestview_drake.station.meshcats import open_meshcat
    from bestview_drake.lifetimes import collect_here
except ImportError:  # the code before issue 22
    from bestview_drake.gui.page import open_meshcat
    collect_here = lambda: None

scenario = load_scenario(sys.argv[1])
for i in range(int(sys.argv[2])):
    server = GuiServer(scenario, open_meshcat(), ServerOptions(out_dir=sys.argv[3], reach_cache=False))
    server.serve(max_seconds=1.0)
    del server
    with ThreadPoolExecutor(2) as pool:  # threads that allocate (and so collect) while the last server waits
        list(pool.map(lambda _: [gc.collect() for _ in range(3)], range(2)))
    collect_here()
    print("cycle", i + 1, flush=True)
"""


def _outcome(returncode: int) -> str:
    if returncode == 0:
        return "passed"
    if returncode < 0:
        return f"killed by {signal.Signals(-returncode).name}"
    if returncode in (134,):  # a shell's 128 + SIGABRT
        return "aborted"
    return "failed"


def run_tests(tree: Path, runs: int, python: str) -> list[dict]:
    rows = []
    env = dict(os.environ, PYTHONPATH=str(tree))
    for test in TESTS:
        outcomes, seconds = [], []
        for k in range(runs):
            tic = time.perf_counter()
            done = subprocess.run([python, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", test], cwd=tree,
                                  env=env, capture_output=True, text=True)
            seconds.append(time.perf_counter() - tic)
            outcomes.append(_outcome(done.returncode))
            _log.info("%s run %d/%d: %s (%.0f s)", test, k + 1, runs, outcomes[-1], seconds[-1])
        rows.append({"what": test, "runs": runs, "passed": outcomes.count("passed"),
                     "aborted": sum(o.startswith("killed") or o == "aborted" for o in outcomes),
                     "failed": outcomes.count("failed"), "median_s": sorted(seconds)[len(seconds) // 2]})
    return rows


def run_gui_loop(tree: Path, runs: int, python: str, scratch: Path) -> dict:
    scratch.mkdir(parents=True, exist_ok=True)
    tic = time.perf_counter()
    done = subprocess.run([python, "-c", _GUI_LOOP, str(tree / "scenes" / "demo.yaml"), str(runs), str(scratch)],
                          cwd=tree, env=dict(os.environ, PYTHONPATH=str(tree)), capture_output=True, text=True)
    cycles = sum(line.startswith("cycle") for line in done.stdout.splitlines())
    _log.info("GUI loop: %s, %d of %d cycles (%.0f s)", _outcome(done.returncode), cycles, runs,
              time.perf_counter() - tic)
    return {"what": "GUI server loop: start, 1 s of ticks, stop (one process)", "runs": runs, "passed": cycles,
            "aborted": int(done.returncode < 0), "failed": int(done.returncode > 0),
            "median_s": (time.perf_counter() - tic) / max(cycles, 1)}


def table(rows: list[dict], tree: Path, command: str) -> str:
    lines = [
        "# Stress: threads, processes and the GUI loop, run after run (issue 22)",
        "",
        f"Command: `{command}`",
        f"Code: `{tree}` at {_commit(tree)}; {platform.node()}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.1f} at the end.",
        "",
        "| what | runs | passed | aborted | failed | median time a run (s) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [f"| `{r['what']}` | {r['runs']} | {r['passed']} | {r['aborted']} | {r['failed']} | {r['median_s']:.0f} |"
              for r in rows]
    lines += ["", "An abort is a run killed by a signal (SIGABRT: Drake's Meshcat freed off its thread, before the "
              "fix); a failure is a test that ran and failed."]
    return "\n".join(lines) + "\n"


def _commit(tree: Path) -> str:
    done = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() or "?"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tree", type=Path, default=ROOT, help="the checkout to run (default: this one)")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    tree = args.tree.resolve()
    rows = run_tests(tree, args.runs, sys.executable)
    with tempfile.TemporaryDirectory(prefix="bestview-stress-") as scratch:
        rows.append(run_gui_loop(tree, args.runs, sys.executable, Path(scratch)))
    command = "python bench/stress/run.py " + " ".join(sys.argv[1:])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table(rows, tree, command))
    _log.info("wrote %s", args.out)
    return 0 if all(r["aborted"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
