"""Drake's Meshcat aborts the process when it is destroyed on a thread other than the one that
made it, and a station that draws in it lives in a reference cycle, so the cycle collector frees
both on whatever thread allocates (issue 22: `make test` aborted in a ProcessPoolExecutor's
manager thread). Each case runs in a subprocess, so an abort fails the test instead of pytest."""

import gc
import subprocess
import sys
import textwrap
import threading

from bestview_drake.lifetimes import collect_here, owned, owned_count

# An object in a reference cycle holds what `setup` made (as the GUI's page and a plan's drawing
# hold theirs); it is dropped and the garbage collected on another thread: what a pool's manager
# thread or the GUI's loop does when its allocation triggers the collector.
_IN_A_CYCLE_THEN_THREAD = """
import gc, sys, threading
{imports}

class Holder:
    pass

for _ in range(3):
    holder = Holder()
    holder.cycle = holder
{setup}
    del holder
    worker = threading.Thread(target=gc.collect)
    worker.start()
    worker.join()
print("survived")
"""

# The package's Meshcat.
_MESHCAT_THEN_THREAD = _IN_A_CYCLE_THEN_THREAD.format(imports="""\
try:
    from bestview_drake.station.meshcats import open_meshcat
except ImportError:  # the code before issue 22 made its Meshcats here
    from bestview_drake.gui.page import open_meshcat""", setup="    holder.meshcat = open_meshcat()")

# A rendered station and its context, kept as the package's objects keep theirs.
_STATION_THEN_THREAD = _IN_A_CYCLE_THEN_THREAD.format(imports="""\
from bestview_drake.lifetimes import owned
from bestview_drake.scenario import load_scenario
from bestview_drake.station.builder import make_station
from bestview_drake.station.meshcats import open_meshcat

scenario = load_scenario(sys.argv[1])""", setup="""\
    holder.station = make_station(scenario, open_meshcat(0))
    holder.context = owned(holder.station.CreateDefaultContext())
    holder.station.GetOutputPort("camera.depth_image").Eval(holder.context)""")

# The same through the command line: plans (each draws scene.html in a Meshcat), then a thread
# collects whatever they left.
_PLANS_THEN_THREAD = """
import gc, sys, threading
from bestview_drake.cli import main

for i in range(1):
    assert main(["plan", sys.argv[1], "--method", "grid", "--workers", "1",
                 "--out", f"{sys.argv[2]}/plan{i}"]) == 0
worker = threading.Thread(target=gc.collect)
worker.start()
worker.join()
print("survived")
"""


def _run(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", script, *map(str, args)], capture_output=True, text=True,
                          timeout=240)


def test_a_meshcat_collected_on_another_thread_does_not_abort():
    done = _run(_MESHCAT_THEN_THREAD)
    assert done.returncode == 0 and "survived" in done.stdout, done.stderr[-2000:]


def test_a_rendered_station_is_freed_on_its_own_thread(box_scenario):
    done = _run(_STATION_THEN_THREAD, box_scenario())
    assert done.returncode == 0 and "survived" in done.stdout, done.stderr[-2000:]
    assert "eglMakeCurrent" not in done.stderr  # VTK's EGL context released where it is current


def test_plans_collected_on_another_thread_do_not_abort(box_scenario, tmp_path):
    scenario = box_scenario("planner: {grid_n_phi: 2, grid_n_theta: 2}\n")
    done = _run(_PLANS_THEN_THREAD, scenario, tmp_path)
    assert done.returncode == 0 and "survived" in done.stdout, done.stderr[-2000:]


class _Cyclic:
    def __init__(self):
        self.cycle = self


def test_owned_objects_are_freed_only_by_their_thread():
    import weakref

    obj = owned(_Cyclic())
    ref = weakref.ref(obj)
    del obj
    other = threading.Thread(target=lambda: (gc.collect(), collect_here()))
    other.start()
    other.join()
    assert ref() is not None  # neither the other thread's collector nor its collect_here freed it
    before = owned_count()
    assert collect_here() >= 1
    assert ref() is None and owned_count() < before


def test_collect_here_keeps_what_is_still_used():
    obj = owned(_Cyclic())
    collect_here()
    assert owned_count() >= 1 and obj.cycle is obj


def _calls(name: str):
    """(module, line, wrapped in owned(...)) of every call `...name(...)` in the package."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "bestview_drake"
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text())
        owned_args = {id(arg) for node in ast.walk(tree) if isinstance(node, ast.Call)
                      and getattr(node.func, "id", getattr(node.func, "attr", None)) == "owned" for arg in node.args}
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", None)) == name:
                yield path.relative_to(root).as_posix(), node.lineno, id(node) in owned_args


def test_every_meshcat_is_made_by_open_meshcat():
    assert [(m, line) for m, line, _ in _calls("Meshcat") if m != "station/meshcats.py"] == []


def test_every_diagram_and_simulator_is_owned_by_its_thread():
    assert [(m, line) for name in ("Build", "Simulator") for m, line, kept in _calls(name) if not kept] == []
