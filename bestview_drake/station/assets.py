"""The station's mesh files, prepared once per command, before any station is built.

`prepare_assets(scenario)` resolves every mesh a station of the scenario loads: the scene, the part
and the extra models given as mesh files, each as an OBJ in metres to render (`drake_obj`: read,
checked, repaired, converted, cached by content) and its convex pieces to collide with (the
scene's `collision_file` split into its bodies, else a CoACD decomposition: `convex_pieces`,
cached; the part's convex hull; an extra model's pieces, or none). A broken file is one
MeshError naming its field here, in the calling process.

What it returns is files only (`StationAssets`: paths, picklable, no pose): `make_station`, the
offline workers (each worker process gets the paths, not a Diagram), the online planning scene,
the reachability checker and the view forecast load them as they are, and the poses come from
the scenario. It is tied to the files and units it was prepared from (`StationAssets.check`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

from bestview_drake.io.meshes import describe_mesh_file
from bestview_drake.scenario import Scenario
from bestview_drake.station.convex_pieces import convex_pieces
from bestview_drake.station.drake_meshes import drake_obj
from bestview_drake.station.panda import default_cache_dir

_log = logging.getLogger(__name__)

#: Extra models with these suffixes are robot-description files, parsed by Drake as they are.
MODEL_SUFFIXES = (".sdf", ".urdf", ".xml")


@dataclass(frozen=True)
class BodyAssets:
    """One fixed body's files: an OBJ in metres to render (`visual`), the convex pieces (OBJ, in
    metres) to collide with (`collision`: empty for none)."""

    visual: Path
    collision: tuple[Path, ...]


@dataclass(frozen=True)
class StationAssets:
    """The prepared files of a scenario's station (module docstring).

    Fields:
        scene, part: their bodies' files.
        extras: one per `extra_models` entry: its body's files, None for an SDF/URDF model.
        cache_dir: the cache folder they were written to (the arm's converted meshes go there too).
        sources: (field, file, units) of each mesh they were prepared from (`check`).
    """

    scene: BodyAssets
    part: BodyAssets
    extras: tuple[BodyAssets | None, ...]
    cache_dir: Path
    sources: tuple[tuple[str, str, str], ...]

    def check(self, scenario: Scenario) -> "StationAssets":
        """These assets, when they were prepared from the scenario's mesh files and units; else ValueError."""
        if _sources(scenario) != self.sources:
            raise ValueError(f"{scenario.source}: the station's assets were prepared from other mesh files or units")
        return self


def is_model_file(file: str | Path) -> bool:
    """Whether an extra model's file is an SDF/URDF description (else a mesh file)."""
    return Path(file).suffix.lower() in MODEL_SUFFIXES


def prepare_assets(scenario: Scenario, cache_dir: Path | None = None) -> StationAssets:
    """The station's files of `scenario` (module docstring), cached in `cache_dir` (default: the
    station's, `panda.default_cache_dir`).

    Raises:
        MeshError: a mesh that is missing, not a mesh, refused (`io.meshes`), flat where a solid
            is needed (the part) or with no convex piece; the message names the scenario field.
    """
    cache_dir = Path(cache_dir or default_cache_dir())
    source = Path(scenario.source) if scenario.source else None

    def body(file: str, units: str, field: str, collision: str, collision_file: str = "") -> BodyAssets:
        obj = drake_obj(file, units=units, field=field, source=source, cache_dir=cache_dir, solid=collision == "hull")
        if collision == "hull":
            pieces = [obj]
        elif collision == "pieces" and collision_file:
            collision_field = field.replace(".file", ".collision_file")
            collision_obj = drake_obj(collision_file, units=units, field=collision_field, source=source,
                                      cache_dir=cache_dir)
            what = describe_mesh_file(Path(collision_file), field=collision_field, source=source)
            pieces = convex_pieces(collision_obj, cache_dir / "convex", decompose=False, name=what)
        elif collision == "pieces":
            _log.info("Decomposing %s into convex pieces for collision (cached)", file)
            what = describe_mesh_file(Path(file), field=field, source=source)
            pieces = convex_pieces(obj, cache_dir / "convex", name=what)
        else:
            pieces = []
        return BodyAssets(Path(obj), tuple(Path(p) for p in pieces))

    scene = body(scenario.scene.file, scenario.scene.units, "scene.file", "pieces", scenario.scene.collision_file)
    part = body(scenario.part.file, scenario.part.units, "part.file", "hull")
    extras = tuple(
        None if is_model_file(extra.file) else
        body(extra.file, extra.units, f"extra_models[{i}].file", "pieces" if extra.collision else "none")
        for i, extra in enumerate(scenario.extra_models))
    return StationAssets(scene, part, extras, cache_dir, _sources(scenario))


def _sources(scenario: Scenario) -> tuple[tuple[str, str, str], ...]:
    """(field, file, units) of every mesh file a station of the scenario loads."""
    found = [("scene.file", scenario.scene.file, scenario.scene.units),
             ("scene.collision_file", scenario.scene.collision_file, scenario.scene.units),
             ("part.file", scenario.part.file, scenario.part.units)]
    found += [(f"extra_models[{i}]", f"{extra.file}|collision={bool(extra.collision)}", extra.units)
              for i, extra in enumerate(scenario.extra_models)]
    return tuple((field, str(file), str(units)) for field, file, units in found)
