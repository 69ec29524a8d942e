"""The truth file: the real cell that the digital twin stands in for.

A truth file says what the CAD of the scenario does not: where the part actually sits (it may be
mis-mounted, or missing) and which obstacles stand in the cell. The twin is the scenario with the
part at that pose and the obstacles added as `extra_models`:

    part_present: true
    part_X_WP: {translation: [0.503, 0.024, 0.0205], rotation: !Rpy {deg: [0, 0, 33]}}
    obstacles:
      - {name: cable_tray, box: [0.10, 0.08, 0.08], X_WO: {translation: [0.38, -0.2, 0.47]}}
      - {name: lamp, file: meshes/lamp.obj, units: mm, X_WO: {translation: [0.1, 0.4, 0.3]}}
    seed: 7

Lengths in metres, angles in degrees. A box obstacle is written as an SDFormat model into the
cache folder (exact box geometry for rendering and collision); a mesh or model file is added as
the scenario's `extra_models` are. This module must not use `from __future__ import annotations`
(its dataclasses are read by `yaml_load_typed`).
"""

import dataclasses
import hashlib
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform

from bestview_drake.config import FixedModelConfig, Scenario, _transform
from bestview_drake.errors import BestviewError
from bestview_drake.io.typed_yaml import load_typed_yaml
from bestview_drake.io.atomic import write_text_atomic

#: Where the twin puts a part that `part_present: false` leaves out: the station always holds the
#: part, so it is moved this far below the cell, beyond every camera's far clipping plane (at
#: most depth_max_m + 1 = 11 m) and every reach.
ABSENT_PART_DEPTH_M = 100.0


class TruthError(BestviewError):
    """A truth file is invalid."""


@dataclass
class ObstacleConfig:
    """An obstacle of the real cell that the CAD does not contain.

    Fields:
        name: a model instance name, unique in the twin.
        box: [x, y, z] sides of a box, metres, centred on its frame O; or empty, then:
        file: a mesh (OBJ, STL, PLY) or an SDFormat/URDF model, relative to the truth file.
        units: "m" or "mm", for a mesh.
        X_WO: pose of the obstacle frame O (box centre, mesh or model frame) in the world.
        color: RGBA in [0, 1].
    """

    name: str = ""
    box: list[float] = field(default_factory=list)
    file: str = ""
    units: str = "m"
    X_WO: Transform = field(default_factory=_transform)
    color: list[float] = field(default_factory=lambda: [0.85, 0.2, 0.2, 1.0])


@dataclass
class TruthConfig:
    """The real cell.

    Fields:
        part_present: whether the part is mounted at all.
        part_X_WP: the actual pose of the part frame P in the world; null = the nominal pose.
        obstacles: what stands in the cell beside the scenario's scene and extra models.
        seed: seeds the twin's sensor noise; null = the scenario's seed.
    """

    part_present: bool = True
    part_X_WP: typing.Optional[Transform] = None
    obstacles: list[ObstacleConfig] = field(default_factory=list)
    seed: typing.Optional[int] = None
    # The file this truth was read from, set by load_truth (not a YAML key).
    source: str = ""


def load_truth(path: str | Path) -> TruthConfig:
    """Reads and checks a truth file; relative obstacle files are made absolute.

    Raises:
        TruthError: missing file, bad YAML, unknown key, wrong type or bad value (the message
            names the file and the dotted field).
    """
    path = Path(path)
    truth = load_typed_yaml(path, TruthConfig, error=TruthError, what="truth file")
    truth = dataclasses.replace(truth, source=str(path))
    check_truth(truth)
    base = path.resolve().parent
    obstacles = []
    for index, obstacle in enumerate(truth.obstacles):
        if obstacle.file:
            resolved = (base / obstacle.file).resolve()
            if not resolved.is_file():
                raise TruthError(f"{path}: obstacles[{index}].file: file '{obstacle.file}' not found (looked at {resolved})")
            obstacle = dataclasses.replace(obstacle, file=str(resolved))
        obstacles.append(obstacle)
    return dataclasses.replace(truth, obstacles=obstacles)


def check_truth(truth: TruthConfig) -> None:
    """Checks the values types cannot express. Raises TruthError naming the field."""
    prefix = f"{truth.source}: " if truth.source else ""

    def fail(name: str, message: str) -> None:
        raise TruthError(f"{prefix}{name}: {message}")

    if truth.part_X_WP is not None and not _deterministic(truth.part_X_WP):
        fail("part_X_WP", "expected a fixed pose, not a random one")
    if truth.seed is not None and truth.seed < 0:
        fail("seed", f"expected an integer >= 0, got {truth.seed}")
    names = set()
    for index, obstacle in enumerate(truth.obstacles):
        field_name = f"obstacles[{index}]"
        if not obstacle.name or obstacle.name in names:
            fail(f"{field_name}.name", f"expected a unique, non-empty name, got {obstacle.name!r}")
        names.add(obstacle.name)
        if bool(obstacle.box) == bool(obstacle.file):
            fail(field_name, "expected exactly one of box: [x, y, z] (metres) and file:")
        if obstacle.box and (len(obstacle.box) != 3 or not all(math.isfinite(s) and s > 0 for s in obstacle.box)):
            fail(f"{field_name}.box", f"expected three sides > 0 in metres, got {obstacle.box}")
        if obstacle.units not in ("m", "mm"):
            fail(f"{field_name}.units", f"expected 'm' or 'mm', got {obstacle.units!r}")
        if len(obstacle.color) != 4 or not all(0 <= c <= 1 for c in obstacle.color):
            fail(f"{field_name}.color", f"expected [r, g, b, a] in [0, 1], got {obstacle.color}")
        if not _deterministic(obstacle.X_WO):
            fail(f"{field_name}.X_WO", "expected a fixed pose, not a random one")


def actual_part_pose(scenario: Scenario, truth: TruthConfig) -> RigidTransform | None:
    """X_WP of the real part: the truth's pose, the nominal one if it gives none, None if absent."""
    if not truth.part_present:
        return None
    transform = truth.part_X_WP if truth.part_X_WP is not None else scenario.part.X_WP
    return transform.GetDeterministicValue()


def twin_scenario(scenario: Scenario, truth: TruthConfig, cache_dir: Path | None = None) -> Scenario:
    """The scenario of the real cell: the part at its actual pose (or far away), the obstacles added.

    Args:
        scenario: the loaded (nominal) scenario; not changed.
        truth: the loaded truth.
        cache_dir: where the box models are written (default: the station's cache folder).
    """
    from bestview_drake.station.panda import default_cache_dir

    folder = Path(cache_dir or default_cache_dir()) / "obstacles"
    taken = {"scene", "part", "panda", "flange"} | {extra.name for extra in scenario.extra_models}
    extras = list(scenario.extra_models)
    for index, obstacle in enumerate(truth.obstacles):
        if obstacle.name in taken:
            raise TruthError(
                f"{truth.source or 'truth'}: obstacles[{index}].name: {obstacle.name!r} is taken by the scenario; "
                f"expected a name other than {sorted(taken)}"
            )
        file = str(box_model(folder, obstacle.box, obstacle.color)) if obstacle.box else obstacle.file
        extras.append(FixedModelConfig(name=obstacle.name, file=file, units=obstacle.units,
                                       X_WM=obstacle.X_WO, color=list(obstacle.color), collision=True))
    X_WP = actual_part_pose(scenario, truth)
    if X_WP is None:
        X_WP = RigidTransform([0.0, 0.0, -ABSENT_PART_DEPTH_M])
    part = dataclasses.replace(scenario.part, X_WP=Transform(X_WP))
    seed = scenario.seed if truth.seed is None else truth.seed
    return dataclasses.replace(scenario, part=part, extra_models=extras, seed=seed)


def box_model(folder: Path, size: list[float], color: list[float]) -> Path:
    """An SDFormat model of a box (sides in metres, centred on its frame), written once into folder."""
    sx, sy, sz = (float(s) for s in size)
    r, g, b, a = (float(c) for c in color)
    mass = 1.0
    inertia = [mass / 12.0 * (y * y + z * z) for y, z in ((sy, sz), (sx, sz), (sx, sy))]
    geometry = f"<geometry><box><size>{sx:.9g} {sy:.9g} {sz:.9g}</size></box></geometry>"
    text = (
        '<?xml version="1.0"?>\n<!-- An obstacle of a truth file (bestview_drake/online/truth.py). -->\n'
        '<sdf version="1.9">\n  <model name="obstacle">\n    <link name="body">\n'
        f"      <inertial><mass>{mass}</mass><inertia><ixx>{inertia[0]:.9g}</ixx><iyy>{inertia[1]:.9g}</iyy>"
        f"<izz>{inertia[2]:.9g}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>\n"
        f'      <visual name="visual">{geometry}<material><diffuse>{r:.4g} {g:.4g} {b:.4g} {a:.4g}</diffuse></material></visual>\n'
        f'      <collision name="collision">{geometry}</collision>\n'
        "    </link>\n  </model>\n</sdf>\n"
    )
    path = folder / f"box_{hashlib.sha256(text.encode()).hexdigest()[:16]}.sdf"
    if not path.is_file():
        write_text_atomic(path, text)
    return path


def _deterministic(transform: Transform) -> bool:
    try:
        transform.GetDeterministicValue()
    except (RuntimeError, ValueError):
        return False
    return bool(np.all(np.isfinite(transform.translation)))
