"""Compiles the numba kernels once, at install (`make venv` runs `python -m bestview_drake.cli.warmup`).

The kernels (`sensing/d400.py`, `perception/{ppf,scene,grid,poses,nominal}.py`) are compiled with
`cache=True`: the first call in a fresh environment compiles each signature and writes it beside
the module, every later process loads it. Without this step the user's first plan paid it (39 s
against 20 s, issue 22), and a plan's workers compiled the same kernels side by side.

The warm-up runs the commands themselves, so it compiles exactly the signatures they call: a
simulated scan, a small BO plan and an inspection against a twin, on a small cell made here (a
plate and an L-shaped part, not the demo's meshes: no cache of the demo is filled).
"""

from __future__ import annotations

import contextlib
import io
import logging
import sys
import tempfile
import time
from pathlib import Path

import trimesh

_log = logging.getLogger(__name__)

_SCENARIO = """\
scene: {file: plate.stl, X_WA: {translation: [0.55, 0.0, 0.0]}}
part: {file: part.stl, X_WP: {translation: [0.55, 0.0, 0.02], rotation: !Rpy {deg: [0, 0, 20]}}}
planner:
  bo: {initial_views: 4, iterations: 2}
"""

_TRUTH = """\
part_present: true
part_X_WP: {translation: [0.553, 0.0, 0.02], rotation: !Rpy {deg: [0, 0, 21]}}
seed: 1
"""


def write_cell(folder: Path) -> Path:
    """A 0.3 x 0.3 x 0.02 m plate and a 60 x 40 x 30 mm L-shaped part on it; returns the scenario."""
    trimesh.creation.box(extents=(0.3, 0.3, 0.02), transform=_shift(0, 0, 0.01)).export(folder / "plate.stl")
    leg = trimesh.creation.box(extents=(0.06, 0.02, 0.03), transform=_shift(0, -0.01, 0.015))
    foot = trimesh.creation.box(extents=(0.02, 0.04, 0.015), transform=_shift(0.02, 0.01, 0.0075))
    trimesh.boolean.union([leg, foot], engine="manifold").export(folder / "part.stl")
    (folder / "truth.yaml").write_text(_TRUTH)
    scenario = folder / "cell.yaml"
    scenario.write_text(_SCENARIO)
    return scenario


def _shift(x: float, y: float, z: float):
    return trimesh.transformations.translation_matrix((x, y, z))


def warm_up(folder: Path) -> None:
    """Runs sense, plan and inspect on the warm-up cell inside `folder`."""
    from bestview_drake.cli import main

    scenario = write_cell(folder)
    steps = [
        ("sense", ["sense", str(scenario), "--phi", "45", "--theta", "-90", "--out", str(folder / "sense")]),
        ("plan", ["plan", str(scenario), "--method", "bo", "--workers", "1", "--out", str(folder / "plan")]),
        ("inspect", ["inspect", str(scenario), "--plan", str(folder / "plan"), "--truth",
                     str(folder / "truth.yaml"), "--no-meshcat", "--out", str(folder / "inspect")]),
    ]
    for name, argv in steps:
        tic = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):  # the commands' own reports
            status = main(argv)
        _log.info("warm-up %s: exit %d, %.1f s", name, status, time.perf_counter() - tic)
        if status == 2:
            raise RuntimeError(f"warm-up {name} failed with an input error")


if __name__ == "__main__":
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    _log.setLevel(logging.INFO)
    _log.info("compiling the numba kernels once (sense, plan and inspect on a small cell, about a minute)")
    with tempfile.TemporaryDirectory(prefix="bestview-warmup-") as tmp:
        warm_up(Path(tmp))
    sys.exit(0)
