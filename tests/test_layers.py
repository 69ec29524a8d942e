"""The package's layers: an import goes down, never up, and workflows do not import each other.

The layers, bottom to top (`LAYERS`), are written once here; every module of `bestview_drake` is
parsed (no import is executed) and each of its imports, those inside functions included, is
checked against them. A module's layer is its package's: the first component after
`bestview_drake` (`bestview_drake.online.run` is `online`).
"""

import ast
from pathlib import Path

import pytest

PACKAGE = "bestview_drake"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

#: Bottom to top. A module may import its own layer's and lower layers' modules.
#: - io/ (file formats) and geometry/ (poses, viewpoints) know nothing of the rest; demo_scene
#:   makes meshes from numpy and trimesh alone.
#: - scenario/: every setting, typed, with its check; it imports none of what it configures.
#: - The pure cores it configures (sensing/, perception/, optimization/), with views.py (the
#:   scenario's view sphere).
#: - systems/: the LeafSystems around those cores. station/ builds its Diagram from them (the D400
#:   effects), so it sits above; planning/ (IK, reachability) queries the station; hardware/ is
#:   the robot and camera seam every workflow drives.
#: - The workflows, with suite/ (the scene suite's generator and checks).
#: - gui/: `bestview gui`, which runs the workflows' own functions.
#: - cli/: one module per command.
LAYERS: list[tuple[str, ...]] = [
    ("errors", "paths", "lifetimes", "seeds"),
    ("io", "geometry", "demo_scene"),
    ("scenario",),
    ("views", "sensing", "perception", "optimization"),
    ("systems",),
    ("station", "planning", "hardware"),
    ("offline", "online", "calibration", "reconstruction", "twin", "suite"),
    ("gui",),
    ("cli",),
]

#: The workflows: packages of one layer that must not import each other, except by `SIDEWAYS`.
WORKFLOWS = {"offline", "online", "calibration", "reconstruction", "twin", "suite"}

#: (importer, imported) workflow pairs allowed. The twin is the simulated cell (robot, camera,
#: truth) that the inspection, the reconstruction and the calibration all run against.
SIDEWAYS = {
    ("online", "twin"),
    ("reconstruction", "twin"),
    ("calibration", "twin"),
}

LEVEL = {name: i for i, names in enumerate(LAYERS) for name in names}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import of the package in a file, function-level ones
    included; `from a import b` gives `a.b` when `a.b` is a module of the package, else `a`."""
    name = module_name(path)
    package = name if is_package(path) else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                found.append((node.lineno, sub if sub in MODULES else module))
    return sorted({(line, m) for line, m in found if m == PACKAGE or m.startswith(PACKAGE + ".")})


FILES = sorted(ROOT.rglob("*.py"))
MODULES = {module_name(f): f for f in FILES}


def layer_of(module: str) -> str:
    return module.split(".")[1] if "." in module else ""


def violations(rule) -> list[str]:
    found = []
    for path in FILES:
        importer = module_name(path)
        for line, imported in imports_of(path):
            if imported == PACKAGE:
                continue
            message = rule(importer, imported)
            if message:
                found.append(f"{path.relative_to(ROOT.parent)}:{line}: {importer} imports {imported}: {message}")
    return found


def upward(importer: str, imported: str) -> str:
    a, b = layer_of(importer), layer_of(imported)
    if a in LEVEL and b in LEVEL and LEVEL[b] > LEVEL[a]:  # an unknown layer fails its own test
        return f"layer {b!r} ({LEVEL[b]}) is above {a!r} ({LEVEL[a]})"
    return ""


def sideways(importer: str, imported: str) -> str:
    a, b = layer_of(importer), layer_of(imported)
    if a in WORKFLOWS and b in WORKFLOWS and a != b and (a, b) not in SIDEWAYS:
        return f"workflow {a!r} imports workflow {b!r}"
    return ""


def test_every_module_has_a_layer():
    unknown = sorted({layer_of(m) for m in MODULES if m != PACKAGE} - set(LEVEL))
    assert not unknown, f"add these to LAYERS: {unknown}"


def test_table_is_consistent():
    assert WORKFLOWS <= set(LEVEL)
    assert len({LEVEL[w] for w in WORKFLOWS}) == 1, "the workflows share one layer"
    assert all(a in WORKFLOWS and b in WORKFLOWS for a, b in SIDEWAYS)


def test_no_import_goes_up():
    found = violations(upward)
    assert not found, "imports up a layer:\n" + "\n".join(found)


def test_workflows_do_not_import_each_other():
    found = violations(sideways)
    assert not found, "imports between workflows:\n" + "\n".join(found)


def test_no_import_cycle_between_modules():
    """No module imports itself back through others (function-level imports count: they only
    hide the cycle)."""
    graph = {m: {i for _, i in imports_of(MODULES[m]) if i in MODULES} for m in MODULES}
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("importer, imported, rule", [
    (f"{PACKAGE}.station.builder", f"{PACKAGE}.online.occupancy", upward),
    (f"{PACKAGE}.online.reader", f"{PACKAGE}.offline.records", sideways),
])
def test_the_rules_catch_a_bad_import(importer, imported, rule):
    assert rule(importer, imported)


def test_the_rules_let_a_good_import_pass():
    assert not upward(f"{PACKAGE}.online.run", f"{PACKAGE}.geometry.poses")
    assert not sideways(f"{PACKAGE}.online.run", f"{PACKAGE}.twin.cell")
