"""A point-cloud scene made renderable and collidable: a mesh to render, boxes to collide with.

Drake's RgbdSensor renders meshes, so a cloud scene (a reconstruction's scene.ply) becomes:

- for rendering, a triangle mesh by screened Poisson surface reconstruction (Kazhdan and Hoppe,
  "Screened Poisson Surface Reconstruction", ACM ToG 2013; Open3D's implementation) from the
  oriented normals, cut back to what the scans saw: Poisson closes the surface, and its faces
  farther than `trim_distance` from every cloud point (over what no scan saw) are removed, with the
  small islands left over. The octree depth follows the cloud's point spacing;
- for collision, the occupied voxels of side `COLLISION_VOXEL_M` merged into axis-aligned boxes
  (`geometry.voxels.merge_voxels`), each box its own connected component, so that the station's
  convex-pieces path (`station/convex_pieces.py`, without decomposition) takes each as one convex
  piece. A box covers its points' voxels, so the geometry is up to one voxel bigger than the
  surface: conservative for clearance.

`cloud_obj` writes either as an OBJ in the cache, keyed by the cloud file's content, the units,
the role and this module's version; the station calls it through `station.drake_meshes.drake_obj`.
Deterministic: Poisson runs on one thread.
"""

from __future__ import annotations

import hashlib
import logging
import math
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from bestview_drake.errors import PointCloudError
from bestview_drake.geometry.normals import estimate_normals, orient_normals
from bestview_drake.geometry.voxels import merge_voxels
from bestview_drake.io.atomic import atomic_path
from bestview_drake.io.pointclouds import load_cloud

_log = logging.getLogger(__name__)

#: Bump when the meshing changes: old cache entries are then ignored.
_VERSION = 1
#: The Poisson octree depth is chosen so that a cell is about the point spacing, within these.
POISSON_DEPTH_RANGE = (7, 9)
#: Faces farther than max(TRIM_SPACINGS x the point spacing, TRIM_MIN_M) from every point are cut.
TRIM_SPACINGS = 2.0
TRIM_MIN_M = 0.003
#: Connected pieces of the trimmed mesh with fewer faces than this are dropped.
MIN_ISLAND_FACES = 50
#: The mesh is decimated (quadric error) to at most this many triangles.
MAX_FACES = 200000
#: Side of the occupancy voxels of the collision boxes, metres.
COLLISION_VOXEL_M = 0.01
#: Gap left between neighbouring collision boxes, so that they stay separate components.
BOX_GAP_M = 1e-5

RENDER, COLLISION = "render", "collision"


def point_spacing(p: np.ndarray) -> float:
    """The median distance of a point to its nearest neighbour, metres."""
    distances, _ = cKDTree(p).query(p, k=2)
    return float(np.median(distances[:, 1]))


def poisson_mesh(p: np.ndarray, n: np.ndarray, max_faces: int = MAX_FACES) -> trimesh.Trimesh:
    """The render mesh of an oriented cloud (see the module docstring).

    Args:
        p: (N, 3) points, metres.
        n: (N, 3) unit normals, facing out of the surface (towards the sensors).
        max_faces: the most triangles of the result.

    Returns:
        A mesh in the cloud's frame, with vertex normals.
    """
    import open3d as o3d

    spacing = max(point_spacing(p), 1e-4)
    extent = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    low, high = POISSON_DEPTH_RANGE
    depth = int(np.clip(math.ceil(math.log2(max(1.1 * extent / max(spacing, 0.001), 2.0))), low, high))
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    cloud.normals = o3d.utility.Vector3dVector(n)
    mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(cloud, depth=depth, n_threads=1)
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    trim = max(TRIM_SPACINGS * spacing, TRIM_MIN_M)
    near = cKDTree(p).query(vertices, k=1, distance_upper_bound=trim)[0] < np.inf
    faces = faces[near[faces].all(axis=1)]
    result = trimesh.Trimesh(vertices, faces, process=True)
    islands = _face_components(result)
    keep = np.concatenate([c for c in islands if len(c) >= MIN_ISLAND_FACES] or [np.zeros(0, dtype=np.int64)])
    if len(keep) == 0:
        raise PointCloudError("the cloud gives no surface: expected a scanned scene with normals")
    result = trimesh.Trimesh(result.vertices, result.faces[np.sort(keep)], process=True)
    if len(result.faces) > max_faces:
        simple = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(result.vertices),
                                           o3d.utility.Vector3iVector(result.faces))
        simple = simple.simplify_quadric_decimation(int(max_faces))
        result = trimesh.Trimesh(np.asarray(simple.vertices), np.asarray(simple.triangles), process=True)
    _log.info("Poisson (depth %d) of %d points, trimmed at %.1f mm: %d faces", depth, len(p), 1000 * trim,
              len(result.faces))
    return result


def _face_components(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    """The face indices of each edge-connected piece of a mesh (scipy's connected components)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = mesh.face_adjacency
    n = len(mesh.faces)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    order = np.argsort(labels, kind="stable")
    return np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)


def collision_boxes(p: np.ndarray, voxel_m: float = COLLISION_VOXEL_M) -> trimesh.Trimesh:
    """The collision geometry of a cloud: its occupied voxels merged into boxes, one component each."""
    index = np.unique(np.floor(p / voxel_m).astype(np.int64), axis=0)
    lower, upper = merge_voxels(index)
    boxes = []
    for lo, hi in zip(lower * voxel_m, upper * voxel_m):
        box = trimesh.creation.box(extents=hi - lo - 2 * BOX_GAP_M)
        box.apply_translation((lo + hi) / 2)
        boxes.append(box)
    _log.info("collision: %d voxels of %.0f mm in %d boxes", len(index), 1000 * voxel_m, len(boxes))
    return trimesh.util.concatenate(boxes)


def cloud_obj(path: str | Path, *, units: str, field: str, source: Path | None,
              cache_dir: Path) -> tuple[Path, trimesh.Trimesh]:
    """(an OBJ file in metres, its mesh) for a cloud scene file, cached by content.

    Args:
        path: a PLY point cloud (with normals facing the sensors, as `bestview reconstruct`
            writes; without normals they are estimated and turned up, +z).
        units: "m" or "mm".
        field: the scenario field: one ending in "collision_file" gets the collision boxes, any
            other the render mesh.
        source: the scenario file, for messages.
        cache_dir: the cache folder (the files go to cache_dir/meshes).
    """
    path = Path(path)
    role = COLLISION if field.endswith("collision_file") else RENDER
    content = path.read_bytes()
    key = hashlib.sha256(content + f"{units}|{role}|{_VERSION}".encode()).hexdigest()[:16]
    out = Path(cache_dir) / "meshes" / f"{path.stem}_{role}_{key}.obj"
    if out.is_file():
        return out, trimesh.load(out, force="mesh", process=False)
    p, n = load_cloud(path, units=units, field=field, source=source)
    if role == COLLISION:
        mesh = collision_boxes(p)
    else:
        if n is None:
            _log.warning("%s has no normals: estimating them, turned up (+z)", path)
            n = orient_normals(estimate_normals(p, 20), np.tile([0.0, 0.0, 1.0], (len(p), 1)))
        mesh = poisson_mesh(p, n)
    with atomic_path(out) as tmp:
        mesh.export(tmp, file_type="obj", include_normals=role == RENDER, include_texture=False)
    return out, mesh
