"""The surface model of a part: its oriented samples and PPF table, cached on disk.

The CAD mesh is sampled uniformly on its surface, normals from the mesh faces, twice: at
`sampling_rel` x d for the point pair features (thinned by normals, `sampling.sample_oriented`)
and at `dense_sampling_rel` x d for ICP and the score. d is the model diameter, the largest distance
between two vertices (as in Drost et al. 2010 and HALCON). The table is trained once per mesh
content and settings and kept as an .npz in the cache folder; the key hashes the mesh's vertices
and faces (in metres) and the settings that shape the model.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, cKDTree

from bestview_drake.errors import MeshError
from bestview_drake.io.atomic import atomic_path
from bestview_drake.paths import cache_dir as cache_root
from bestview_drake.perception.grid import PointGrid, point_grid
from bestview_drake.perception.ppf import PpfTable, train_ppf
from bestview_drake.perception.sampling import sample_oriented
from bestview_drake.perception.symmetry import near_symmetries, telling_samples
from bestview_drake.scenario.matching import MatcherConfig
from bestview_drake.sensing.hpr import sample_surface_uniform

_log = logging.getLogger(__name__)

# Bumped whenever the model or the table changes, so that old caches are not reused.
_FORMAT_VERSION = "1"
#: The cells of the model's grid (`SurfaceModel.grid_D`), x d: about the ICP's finest distance.
GRID_CELL_REL = 0.02


@dataclass(frozen=True)
class SurfaceModel:
    """A part ready to be matched, in its frame P (metres).

    Fields:
        diameter_m: d, the largest distance between two points of the part.
        p_PO: (3,) centre of the part's bounding box.
        p_PM, n_PM: (N, 3) points and unit normals sampled at `sampling_rel` x d: the pairs.
        p_PD, n_PD: (D, 3) points and unit normals sampled at `dense_sampling_rel` x d: ICP and
            the score.
        table: the PPF table of p_PM, n_PM.
        key: the cache key (mesh content and settings).
        train_time_s: seconds the sampling and training took when the model was built.
        tree_D: KD-tree of p_PD.
        symmetries: the part's near-symmetries S (4, 4) in P (perception/symmetry.py), found
            when the model is loaded (not cached: they depend on the score's criteria too).
        telling_PD: for each S of `symmetries`, the mask (D,) of the dense samples that tell the
            part from its twin under S (`symmetry.telling_samples`): what a view must see of it to
            tell the two apart.
        grid_D: p_PD and n_PD on a grid of cells of GRID_CELL_REL x d (`grid.point_grid`), made
            here when not given: the ICP's closest points (`refine.py`).
    """

    diameter_m: float
    p_PO: np.ndarray
    p_PM: np.ndarray
    n_PM: np.ndarray
    p_PD: np.ndarray
    n_PD: np.ndarray
    table: PpfTable
    key: str
    train_time_s: float
    tree_D: cKDTree = field(repr=False, compare=False)
    symmetries: tuple = field(default=(), repr=False, compare=False)
    telling_PD: tuple = field(default=(), repr=False, compare=False)
    grid_D: PointGrid | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.grid_D is None and len(self.p_PD):
            object.__setattr__(self, "grid_D", point_grid(self.p_PD, self.n_PD, GRID_CELL_REL * self.diameter_m))

    @property
    def radius_m(self) -> float:
        """The largest distance of a dense sample from the centre p_PO, metres."""
        return float(np.max(np.linalg.norm(self.p_PD - self.p_PO, axis=1)))


def model_diameter(mesh: trimesh.Trimesh) -> float:
    """The largest distance between two vertices of the mesh (those of its convex hull), metres."""
    return points_diameter(mesh.vertices)


def points_diameter(p: np.ndarray) -> float:
    """The largest distance between two of the points p (N, 3) (those of their convex hull), metres."""
    vertices = np.asarray(p, dtype=float)
    try:
        vertices = vertices[ConvexHull(vertices).vertices]
    except Exception:  # flat or degenerate: all vertices then
        pass
    best = 0.0
    for start in range(0, len(vertices), 512):
        block = vertices[start:start + 512]
        best = max(best, float(np.max(np.linalg.norm(block[:, None] - vertices[None], axis=2))))
    return best


def model_key(mesh: trimesh.Trimesh, config: MatcherConfig) -> str:
    """The cache key: a hash of the mesh (metres) and of the settings that shape the model."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return settings_key(digest, config)


def settings_key(digest, config: MatcherConfig) -> str:
    """The cache key: `digest` (a hashlib object fed with the model's source) and the settings."""
    settings = {name: getattr(config, name)
                for name in ("sampling_rel", "angle_step_deg", "dense_sampling_rel", "seed")}
    digest.update(json.dumps([_FORMAT_VERSION, settings], sort_keys=True).encode())
    return digest.hexdigest()[:20]


def build_model(mesh: trimesh.Trimesh, config: MatcherConfig) -> SurfaceModel:
    """Samples the mesh and trains the PPF table (no cache).

    Args:
        mesh: the part's mesh in metres, outward face normals.
        config: the matcher settings.

    Raises:
        MeshError: the mesh has no faces or no area.
    """
    _check_mesh(mesh)
    start = time.perf_counter()
    d = model_diameter(mesh)
    if not d > 0:
        raise MeshError("part mesh: all vertices coincide; expected a part with a size")
    p_PM, n_PM = sample_oriented(mesh, config.sampling_rel * d, config.seed)
    p_PD, n_PD = sample_surface_uniform(mesh, config.dense_sampling_rel * d, config.seed + 1)
    table = train_ppf(p_PM, n_PM, config.sampling_rel * d, math.radians(config.angle_step_deg), d)
    elapsed = time.perf_counter() - start
    _log.info("trained the surface model: %d pair points, %d pairs, %d dense points, %.2f s",
              len(p_PM), len(table.model_cell), len(p_PD), elapsed)
    return SurfaceModel(d, np.asarray(mesh.bounds, dtype=float).mean(axis=0), p_PM, n_PM, p_PD, n_PD,
                        table, model_key(mesh, config), elapsed, cKDTree(p_PD))


def load_model(mesh: trimesh.Trimesh, config: MatcherConfig, cache_dir: Path | None = None) -> SurfaceModel:
    """The model of a mesh from the cache, or built and written to it.

    Args:
        mesh: the part's mesh in metres.
        config: the matcher settings.
        cache_dir: the cache folder; default: config.cache_dir, else `default_model_cache()`.
    """
    _check_mesh(mesh)
    return cached_model(model_key(mesh, config), lambda: build_model(mesh, config), config, cache_dir)


def part_model(scenario) -> SurfaceModel:
    """The surface model of a scenario's part (`scenario.part`: file, units; `scenario.matching`),
    trained once, then read from the cache (`load_model`)."""
    from bestview_drake.io.meshes import load_mesh

    source = Path(scenario.source) if scenario.source else None
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=source)
    return load_model(mesh, scenario.matching)


def cached_model(key: str, build, config: MatcherConfig, cache_dir: Path | None = None) -> SurfaceModel:
    """The model of cache key `key` from the cache, or `build()` and written to it (any source:
    a mesh here, a point cloud in `perception.cloud_model`); its near-symmetries found."""
    folder = Path(cache_dir or config.cache_dir or default_model_cache())
    path = folder / f"model_{key}.npz"
    model = None
    if path.is_file():
        try:
            model = _read(path)
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
            _log.warning("ignoring the unreadable model cache %s (%s)", path, e)
    if model is None:
        model = build()
        _write(path, model)
    return with_symmetries(model, config)


def with_symmetries(model: SurfaceModel, config: MatcherConfig) -> SurfaceModel:
    """The model with its near-symmetries found under the score's criteria (a sample is on the
    surface within a sampling step: the samples lie that far apart)."""
    distance_m = symmetry_distance_m(model, config)
    found = near_symmetries(model.p_PM, model.n_PM, distance_m, config.score_normal_deg)
    telling = tuple(telling_samples(model.p_PD, model.n_PD, S, distance_m, config.score_normal_deg) for S in found)
    return dataclasses.replace(model, symmetries=tuple(found), telling_PD=telling)


def symmetry_distance_m(model: SurfaceModel, config: MatcherConfig) -> float:
    """How near a moved sample must come to the surface to count as on it (metres): the score's
    distance, at least a sampling step (the samples lie that far apart)."""
    return max(config.score_distance_rel, config.sampling_rel) * model.diameter_m


def default_model_cache() -> Path:
    """$BESTVIEW_CACHE/ppf, or ~/.cache/bestview_drake/ppf."""
    return cache_root() / "ppf"


def _check_mesh(mesh: trimesh.Trimesh) -> None:
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"part mesh: expected a triangle mesh with faces, got {type(mesh).__name__} "
                        f"with {len(getattr(mesh, 'faces', []))} faces")


_TABLE_FIELDS = ("distance_step_m", "angle_step_rad", "n_distance", "n_angle", "n_alpha")


def _write(path: Path, model: SurfaceModel) -> None:
    table = model.table
    arrays = {name: getattr(model, name) for name in ("p_PO", "p_PM", "n_PM", "p_PD", "n_PD")}
    arrays.update(offsets=table.offsets, model_cell=table.model_cell, alpha_bin=table.alpha_bin,
                  scalars=np.array([model.diameter_m, model.train_time_s] + [getattr(table, f) for f in _TABLE_FIELDS]),
                  key=np.array(model.key))
    with atomic_path(path, ".npz") as tmp:
        np.savez(tmp, **arrays)


def _read(path: Path) -> SurfaceModel:
    with np.load(path) as data:
        scalars = data["scalars"]
        table = PpfTable(float(scalars[2]), float(scalars[3]), int(scalars[4]), int(scalars[5]), int(scalars[6]),
                         data["offsets"], data["model_cell"], data["alpha_bin"])
        p_PD = data["p_PD"]
        return SurfaceModel(float(scalars[0]), data["p_PO"], data["p_PM"], data["n_PM"], p_PD, data["n_PD"],
                            table, str(data["key"]), float(scalars[1]), cKDTree(p_PD))
