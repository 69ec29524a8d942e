"""The declared dependencies are complete: every module of the package imports, and every third-party
module that importing it and running each mesh path loads comes from pyproject.toml's
dependencies or from what they require (so a fresh `pip install` has it).

The mesh paths: each format of the corpus read and repaired, the Drake OBJ, the convex pieces
(convex bodies, CoACD on a non-convex one, decimation of a huge one), a point-cloud scene meshed
for rendering (Poisson) and boxed for collision. They run in a fresh interpreter, so that what the
rest of the test session imported does not count.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_SCRIPT = textwrap.dedent(
    """\
    import importlib, json, pkgutil, sys, sysconfig
    from pathlib import Path

    before = set(sys.modules)
    import numpy as np
    import bestview_drake
    failed = {}
    for info in pkgutil.walk_packages(bestview_drake.__path__, "bestview_drake."):
        if info.name.endswith(".__main__"):  # an entry point: importing it would run it
            continue
        try:
            importlib.import_module(info.name)
        except Exception as exc:
            failed[info.name] = repr(exc)

    from bestview_drake.io.meshes import read_mesh
    from bestview_drake.io.pointclouds import save_ply
    from bestview_drake.station.convex_pieces import convex_pieces
    from bestview_drake.station.drake_meshes import drake_obj
    from tests.mesh_corpus import FORMATS, corpus, huge, write_corpus_mesh

    out = Path(sys.argv[1])
    for mesh in [m for m in corpus() if not m.refused_at] + [huge(5)]:
        for fmt in FORMATS:
            path = write_corpus_mesh(mesh, out / f"{mesh.name}{fmt}")
            read_mesh(path, max_faces=5000)
            obj = drake_obj(path, units="m", field="scene.file", source=None, cache_dir=out / "cache")
            convex_pieces(obj, out / "cache" / "convex")
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-0.2, 0.2, (5000, 2)), np.zeros(5000)])
    cloud = save_ply(out / "cloud.ply", p, np.tile([0.0, 0.0, 1.0], (5000, 1)))
    drake_obj(cloud, units="m", field="scene.file", source=None, cache_dir=out / "cache")
    drake_obj(cloud, units="m", field="scene.collision_file", source=None, cache_dir=out / "cache")

    # Each new module's top folder (or file) under site-packages: scipy's extension modules that
    # register as top-level names still count as scipy.
    roots = [Path(sysconfig.get_paths()[k]) for k in ("purelib", "platlib")]
    loaded = set()
    for name in set(sys.modules) - before:
        file = getattr(sys.modules[name], "__file__", None)
        for root in roots if file else []:
            if Path(file).is_relative_to(root):
                loaded.add(Path(file).relative_to(root).parts[0].split(".")[0])
    print(json.dumps({"failed": failed, "loaded": sorted(loaded)}))
    """
)


def _declared() -> set[str]:
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    return {_name(r) for r in project["dependencies"]}


def _name(requirement: str) -> str:
    import re

    return re.split(r"[\s\[<>=!~;(]", requirement.strip(), maxsplit=1)[0].lower().replace("_", "-")


def _closure(names: set[str]) -> set[str]:
    """The distributions and what they require, recursively (requirements of extras left out)."""
    from importlib import metadata

    seen, todo = set(), list(names)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = metadata.requires(name) or []
        except metadata.PackageNotFoundError:
            continue
        todo += [_name(r) for r in requires if "extra ==" not in r.replace('"', "").replace("'", "")]
    return seen


def test_every_module_imports_and_every_loaded_package_is_declared(tmp_path):
    from importlib import metadata

    env = dict(os.environ, BESTVIEW_CACHE=str(tmp_path / "cache"), PYTHONPATH=str(REPO))
    result = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(tmp_path)], capture_output=True, text=True, env=env, cwd=REPO,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["failed"] == {}
    allowed = _closure(_declared())
    distributions = metadata.packages_distributions()
    undeclared = {}
    for module in report["loaded"]:
        names = {_name(d) for d in distributions.get(module, [])}
        if not names & allowed:
            undeclared[module] = sorted(names)
    assert undeclared == {}, f"loaded but not a declared dependency (module: distributions): {undeclared}"
