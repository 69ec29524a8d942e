"""The scene generator: a scene = part + fixture + placement + occluders, drawn from a seed.

The suite file (scenes/suite/suite.yaml, `SuiteConfig`) names the placements and the scenes; each
scene gives its part (`parts.PARTS`, or a mesh file), fixture kind (`fixtures.KINDS`) with any
fixed parameters, placement, number of occluders, whether its truth has an obstacle, and a seed.
From the seed, in this order: the part's yaw on the mounting spot, the fixture's missing
parameters, the occluders, the placement's jitter and the direction of the fixture's open side,
the truth's mounting error and obstacle. A scene writes

- meshes/part_<part>.obj: the part in P (shared by the scenes that use it);
- meshes/<scene>_assembly.obj: the fixture and occluders unioned (render), in A;
- meshes/<scene>_assembly_collision.obj: the same pieces, one convex piece each, in A;
- <scene>.yaml: the scenario (`bestview_drake.scenario`), the demo's sensor, robot and sphere;
- <scene>_truth.yaml: the real cell (`bestview_drake.twin.truth`): the part a few mm and
  degrees off, maybe an obstacle above the cell.

Numbers are written with fixed formats (poses to 0.1 mm and 0.01 degree, drawn values rounded
before use), so two runs give identical bytes. A placement puts A's origin at `position` (with
up to `jitter` m drawn in x and y) and turns the fixture's open side (-y of A) to an azimuth in
`opening_deg` (world, from +x towards +y); a fixture above the floor (z > 0) stands on a pedestal.

This module must not use `from __future__ import annotations` (its dataclasses are read by
`yaml_load_typed`).
"""

import argparse
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from bestview_drake.demo_scene import concatenate, save_obj, union
from bestview_drake.errors import BestviewError
from bestview_drake.io.typed_yaml import load_typed_yaml
from bestview_drake.paths import SCENES_DIR
from bestview_drake.suite.fixtures import KINDS, MOUNT_CLEARANCE, PartSize, make_fixture, occluder, pedestal
from bestview_drake.suite.parts import PARTS

_log = logging.getLogger(__name__)

SUITE_DIR = SCENES_DIR / "suite"
SUITE_FILE = SUITE_DIR / "suite.yaml"


#: The cell every generated scenario shares (the D415 on the flange, the Panda at the origin, the
#: reachability settings): the end of `scenario_yaml`'s and of `suite.assemblies`' YAML.
CELL_YAML = """\
sensor:
  preset: D415
  X_ES: {translation: [-0.02, 0.0, 0.05285]}
  noise: {enabled: true, sigma_disparity_px: 0.08}
robot:
  X_WB: {translation: [0.0, 0.0, 0.0]}
  q_home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
reachability:
  position_tolerance_m: 0.001
  orientation_tolerance_deg: 0.5
  min_distance_m: 0.01
  restarts: 3
seed: 0
"""


class SuiteError(BestviewError):
    """The suite file is invalid."""


@dataclass
class PlacementConfig:
    """Where a fixture stands relative to the robot (the Panda's base is the world origin).

    Fields:
        position: [x, y, z] of A's origin in W, metres.
        jitter: the largest offset drawn in x and y, metres.
        opening_deg: [min, max] azimuth in W of the fixture's open side, degrees.
    """

    position: list[float] = field(default_factory=lambda: [0.5, 0.0, 0.0])
    jitter: float = 0.02
    opening_deg: list[float] = field(default_factory=lambda: [-120.0, -60.0])


@dataclass
class SceneEntry:
    """One scene of the suite.

    Fields:
        name: the scene's file stem.
        seed: seeds everything the scene draws.
        part: a name of `bestview_drake.suite.parts.PARTS`, or a mesh file (OBJ, STL, PLY, glTF;
            relative to the suite file) of another part, in its frame P: origin at the centre of
            the face it stands on, z up.
        units: "m" or "mm", the units of the part's mesh file.
        fixture: a kind of `bestview_drake.suite.fixtures.KINDS`.
        fixture_params: fixed parameters of the fixture (the others are drawn).
        placement: a name of the suite's placements.
        occluders: how many occluders stand in front of the open side.
        obstacle: whether the truth has an obstacle the CAD does not know.
    """

    name: str = ""
    seed: int = 0
    part: str = ""
    units: str = "m"
    fixture: str = ""
    fixture_params: dict[str, float] = field(default_factory=dict)
    placement: str = ""
    occluders: int = 0
    obstacle: bool = False


@dataclass
class SuiteConfig:
    """The suite file: the placements by name and the scenes."""

    placements: dict[str, PlacementConfig] = field(default_factory=dict)
    scenes: list[SceneEntry] = field(default_factory=list)


def load_suite(path: Path = SUITE_FILE) -> SuiteConfig:
    """Reads and checks a suite file. Raises SuiteError naming the file and the field."""
    suite = load_typed_yaml(path, SuiteConfig, error=SuiteError, what="suite file", reserved=())
    names = set()
    for index, scene in enumerate(suite.scenes):
        where = f"{path}: scenes[{index}]"
        if not scene.name or scene.name in names:
            raise SuiteError(f"{where}.name: expected a unique, non-empty name, got {scene.name!r}")
        names.add(scene.name)
        if scene.part not in PARTS and not (path.parent / scene.part).is_file():
            raise SuiteError(f"{where}.part: expected one of {sorted(PARTS)} or a mesh file, got {scene.part!r}")
        if scene.units not in ("m", "mm"):
            raise SuiteError(f"{where}.units: expected 'm' or 'mm', got {scene.units!r}")
        for key, value, known in (("fixture", scene.fixture, KINDS), ("placement", scene.placement, suite.placements)):
            if value not in known:
                raise SuiteError(f"{where}.{key}: expected one of {sorted(known)}, got {value!r}")
        if scene.occluders < 0 or scene.seed < 0:
            raise SuiteError(f"{where}: expected occluders >= 0 and seed >= 0")
    for name, placement in suite.placements.items():
        if len(placement.position) != 3 or len(placement.opening_deg) != 2 or placement.jitter < 0:
            raise SuiteError(f"{path}: placements.{name}: expected position [x, y, z], opening_deg [min, max], "
                             "jitter >= 0")
    return suite


@dataclass(frozen=True)
class Scene:
    """A generated scene, before it is written.

    Fields:
        entry: its line of the suite file.
        part_name: the library's name of the part, or the stem of its mesh file.
        part_mesh: the part in P, metres.
        render, collision: the assembly in A (unioned; convex pieces concatenated).
        X_WA: (x, y, z, yaw_deg) of A in W.
        X_WP: (x, y, z, yaw_deg) of the nominal part in W.
        truth_X_WP: (x, y, z, yaw_deg) of the real part in W.
        obstacle: (sx, sy, sz, x, y, z) of the truth's box obstacle, or None.
        params: the fixture's parameters.
        n_pieces: the number of convex pieces.
    """

    entry: SceneEntry
    part_name: str
    part_mesh: trimesh.Trimesh
    render: trimesh.Trimesh
    collision: trimesh.Trimesh
    X_WA: tuple[float, float, float, float]
    X_WP: tuple[float, float, float, float]
    truth_X_WP: tuple[float, float, float, float]
    obstacle: tuple[float, ...] | None
    params: dict[str, float]
    n_pieces: int


def _wrap_deg(angle: float) -> float:
    """The angle in (-180, 180] degrees."""
    wrapped = math.fmod(angle + 180.0, 360.0)
    return (wrapped + 360.0 if wrapped <= 0.0 else wrapped) - 180.0


def _signed(rng: np.random.Generator, low: float, high: float) -> float:
    """A magnitude in [low, high] with a random sign."""
    magnitude = rng.uniform(low, high)
    return magnitude if rng.uniform() < 0.5 else -magnitude


def _part(entry: SceneEntry, suite_file: Path, field: str) -> tuple[str, trimesh.Trimesh]:
    """The scene's part: (name, mesh in P, metres), from the library or from a mesh file."""
    if entry.part in PARTS:
        return entry.part, PARTS[entry.part].build()
    from bestview_drake.io.meshes import load_mesh  # only a suite with outside parts pays for it

    path = Path(suite_file).parent / entry.part
    return path.stem, load_mesh(path, units=entry.units, field=field, source=Path(suite_file))


def make_scene(entry: SceneEntry, placement: PlacementConfig, suite_file: Path = SUITE_FILE,
               field: str = "part") -> Scene:
    """Draws a scene from its seed (see the module docstring for the order).

    Args:
        suite_file: the suite file (a part's mesh file is relative to its folder).
        field: the suite file's field that names the part, for messages.
    """
    rng = np.random.default_rng(entry.seed)
    part_name, part_mesh = _part(entry, suite_file, field)
    size = PartSize.of(part_mesh)
    part_yaw = float(round(rng.uniform(-180.0, 180.0)))
    fixture = make_fixture(entry.fixture, size, dict(entry.fixture_params), rng)
    pieces = list(fixture.pieces)
    pieces += [occluder(size, fixture, rng) for _ in range(entry.occluders)]
    x, y, z = placement.position
    x = round(x + rng.uniform(-placement.jitter, placement.jitter), 3)
    y = round(y + rng.uniform(-placement.jitter, placement.jitter), 3)
    opening = float(round(rng.uniform(*placement.opening_deg)))
    yaw_A = _wrap_deg(opening + 90.0)  # A's -y turned to the opening azimuth
    if z > 0:
        pieces.append(pedestal(z))
    # The spot is on A's z axis, so X_WP's translation is A's origin raised by the spot's height.
    X_WA = (x, y, float(z), yaw_A)
    X_WP = (x, y, round(z + fixture.spot_z + MOUNT_CLEARANCE, 4), _wrap_deg(yaw_A + part_yaw))
    dx, dy = round(_signed(rng, 0.002, 0.005), 4), round(_signed(rng, 0.002, 0.005), 4)
    dyaw = round(_signed(rng, 2.0, 4.0), 1)
    truth_X_WP = (round(X_WP[0] + dx, 4), round(X_WP[1] + dy, 4), X_WP[2], _wrap_deg(X_WP[3] + dyaw))
    obstacle = None
    if entry.obstacle:
        sides = [round(rng.uniform(0.06, 0.12), 3) for _ in range(3)]
        a = math.radians(opening + rng.uniform(-40.0, 40.0))
        reach = rng.uniform(0.10, 0.20)
        obstacle = (*sides, round(x + reach * math.cos(a), 3), round(y + reach * math.sin(a), 3),
                    round(X_WP[2] + size.height + rng.uniform(0.33, 0.42), 3))
    return Scene(entry, part_name, part_mesh, union(pieces), concatenate(pieces), X_WA, X_WP, truth_X_WP, obstacle,
                 fixture.params, len(pieces))


def _pose_yaml(pose: tuple[float, float, float, float]) -> str:
    x, y, z, yaw = (value + 0.0 for value in pose)  # + 0.0: no "-0.0"
    return f"{{translation: [{x:.4f}, {y:.4f}, {z:.4f}], rotation: !Rpy {{deg: [0.0, 0.0, {yaw:.2f}]}}}}"


def _params_text(params: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in params.items())


def scenario_text(scene: Scene) -> str:
    """The scenario YAML of a scene (the demo's sensor, robot, sphere and reachability settings)."""
    e = scene.entry
    return f"""\
# Suite scene {e.name}: {scene.part_name} in a {e.fixture}, placement {e.placement}, {e.occluders} occluder(s), \
seed {e.seed}.
# Fixture parameters: {_params_text(scene.params)}.
# Made by `python -m bestview_drake.suite scenes/suite` from suite.yaml: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/{e.name}_assembly.obj
  collision_file: meshes/{e.name}_assembly_collision.obj   # {scene.n_pieces} convex pieces
  units: m
  X_WA: {_pose_yaml(scene.X_WA)}
part:
  file: meshes/part_{scene.part_name}.obj
  units: m
  X_WP: {_pose_yaml(scene.X_WP)}
view_sphere:
  radius: 0.5
  phi_deg: [5.0, 90.0]
  theta_deg: [-150.0, 150.0]
{CELL_YAML}"""


def truth_text(scene: Scene) -> str:
    """The truth YAML of a scene: the part mis-mounted, maybe an obstacle."""
    e, nominal, actual = scene.entry, scene.X_WP, scene.truth_X_WP
    dx, dy = (actual[0] - nominal[0]) * 1000, (actual[1] - nominal[1]) * 1000
    dyaw = _wrap_deg(actual[3] - nominal[3])
    text = f"""\
# The real cell behind {e.name}.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# {dx + 0.0:.1f} mm along x, {dy + 0.0:.1f} mm along y and {dyaw + 0.0:.1f} deg about z \
(nominal: {_pose_yaml(nominal)}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {_pose_yaml(actual)}
"""
    if scene.obstacle is None:
        return text + "obstacles: []\nseed: 1\n"
    sx, sy, sz, x, y, z = scene.obstacle
    return text + f"""\
obstacles:   # a box the CAD does not know, above the cell's open side
  - name: unknown_box
    box: [{sx:.3f}, {sy:.3f}, {sz:.3f}]
    X_WO: {{translation: [{x:.3f}, {y:.3f}, {z:.3f}]}}
    color: [0.85, 0.2, 0.2, 1.0]
seed: 1
"""


def write_scene(scene: Scene, out_dir: Path) -> dict[str, Path]:
    """Writes a scene's meshes, scenario and truth into out_dir; returns the files by key."""
    e = scene.entry
    meshes = out_dir / "meshes"
    meshes.mkdir(parents=True, exist_ok=True)
    files = {
        "part": meshes / f"part_{scene.part_name}.obj",
        "render": meshes / f"{e.name}_assembly.obj",
        "collision": meshes / f"{e.name}_assembly_collision.obj",
        "scenario": out_dir / f"{e.name}.yaml",
        "truth": out_dir / f"{e.name}_truth.yaml",
    }
    description = PARTS[e.part].description if e.part in PARTS else f"from {Path(e.part).name}"
    save_obj(scene.part_mesh, files["part"],
             comment=f"bestview_drake suite part {scene.part_name}: {description}, frame P")
    save_obj(scene.render, files["render"],
             comment=f"bestview_drake suite {e.name}: {e.fixture} and occluders, frame A")
    save_obj(scene.collision, files["collision"], comment=f"bestview_drake suite {e.name}: convex pieces, frame A")
    files["scenario"].write_text(scenario_text(scene), encoding="ascii")
    files["truth"].write_text(truth_text(scene), encoding="ascii")
    return files


def generate(suite_file: Path, out_dir: Path, only: list[str] | None = None) -> list[Path]:
    """Generates the scenes of a suite file (or those named in `only`) into out_dir.

    Returns:
        The scenario files written, in the suite's order.
    """
    suite = load_suite(suite_file)
    entries = [(i, e) for i, e in enumerate(suite.scenes) if not only or e.name in only]
    missing = set(only or []) - {e.name for _, e in entries}
    if missing:
        raise SuiteError(f"{suite_file}: no scene named {sorted(missing)}")
    written = []
    for index, entry in entries:
        scene = make_scene(entry, suite.placements[entry.placement], Path(suite_file), f"scenes[{index}].part")
        files = write_scene(scene, Path(out_dir))
        _log.info("%s: %d + %d faces", entry.name, len(scene.part_mesh.faces), len(scene.render.faces))
        written.append(files["scenario"])
    return written


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m bestview_drake.suite OUT_DIR [--suite FILE] [--only NAME ...]``."""
    parser = argparse.ArgumentParser(description="Generates the scene suite (scenes/suite/).")
    parser.add_argument("out_dir", type=Path, help="output folder, e.g. scenes/suite")
    parser.add_argument("--suite", type=Path, default=SUITE_FILE, help="the suite file (default: %(default)s)")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="generate only these scenes")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        generate(args.suite, args.out_dir, args.only)
    except BestviewError as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    return 0
