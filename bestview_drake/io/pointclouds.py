"""Point cloud files, points in metres.

- `save_ply` (atomic) / `load_ply`: a PLY cloud as stored, points and optional normals.
- `load_cloud`: a PLY cloud named by a user (a cloud scene, a part scanned without a mesh), in
  metres, its units checked as `io.meshes.load_mesh` checks a mesh's; `is_point_cloud_file` tells
  a PLY of points from a PLY mesh.
- `save_scan_pose` / `load_scan_pose`: the sensor pose X_WS of a scan, in the JSON written beside
  its PLY (`scan.ply` -> `scan.json`, as `bestview sense` writes it), so that `bestview match`
  turns the scan's normals towards the right viewpoint without being told.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d

from bestview_drake.errors import MeshError, PointCloudError
from bestview_drake.io.atomic import atomic_path, write_text_atomic


def save_ply(path: str | Path, p_Q: np.ndarray, n_Q: np.ndarray | None = None) -> Path:
    """Writes points p_Q (N, 3) and optional normals n_Q (N, 3) to a binary PLY, atomically.

    The file is written beside its destination and renamed into place, so a crash never leaves
    a half-written PLY. Raises PointCloudError for a malformed array.
    """
    path = Path(path)
    p_Q = np.asarray(p_Q, dtype=float)
    if p_Q.ndim != 2 or p_Q.shape[1] != 3:
        raise PointCloudError(f"{path}: expected points of shape (N, 3), got {p_Q.shape}")
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_Q))
    if n_Q is not None:
        cloud.normals = o3d.utility.Vector3dVector(np.asarray(n_Q, dtype=float))
    with atomic_path(path, ".ply") as tmp:
        if not o3d.io.write_point_cloud(str(tmp), cloud, write_ascii=False):
            raise PointCloudError(f"{path}: open3d could not write the point cloud")
    return path


def load_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Reads a PLY point cloud: (p_Q (N, 3), n_Q (N, 3) or None). Empty or missing -> PointCloudError."""
    path = Path(path)
    if not path.is_file():
        raise PointCloudError(f"{path}: point cloud file not found")
    cloud = o3d.io.read_point_cloud(str(path))
    points = np.asarray(cloud.points)
    if len(points) == 0:
        raise PointCloudError(f"{path}: the point cloud is empty or not a PLY/PCD/XYZ file")
    return points, (np.asarray(cloud.normals) if cloud.has_normals() else None)


def is_point_cloud_file(path: str | Path) -> bool:
    """Whether a file is a PLY holding points but no faces (a point cloud, not a mesh)."""
    path = Path(path)
    if path.suffix.lower() != ".ply" or not path.is_file():
        return False
    with open(path, "rb") as f:
        header = f.read(4096).split(b"end_header")[0].decode("ascii", errors="replace")
    faces = 0
    for line in header.splitlines():
        words = line.split()
        if len(words) == 3 and words[0] == "element" and words[1] == "face":
            faces = int(words[2]) if words[2].isdigit() else 0
    return faces == 0


def load_cloud(path: Path, *, units: str, field: str, source: Path | None) -> tuple[np.ndarray, np.ndarray | None]:
    """A user's PLY cloud: points p (N, 3) in metres and its normals (N, 3) or None.

    Args:
        path: the PLY file.
        units: the units of its coordinates, "m" or "mm".
        field: the field or flag that named it (``"scene.file"``, ``"--model"``), for messages; its
            sibling ``units`` field is the one messages tell the user to set.
        source: the YAML file that named it, or None.

    Raises:
        MeshError: empty or unreadable, unknown units, or a bounding-box diagonal outside
            `io.meshes.PLAUSIBLE_SIZE_M` once converted (the message suggests the units that fit).
    """
    from bestview_drake.io.meshes import PLAUSIBLE_SIZE_M, UNIT_SCALES, describe_mesh_file, units_field_of

    what = describe_mesh_file(path, field=field, source=source)
    units_field = units_field_of(field)
    if units not in UNIT_SCALES:
        raise MeshError(f"{what}: {units_field} is {units!r}: expected one of {', '.join(map(repr, UNIT_SCALES))}")
    try:
        p, n = load_ply(path)
    except PointCloudError as e:
        raise MeshError(f"{what}: {e}") from None
    p = p * UNIT_SCALES[units]
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    low, high = PLAUSIBLE_SIZE_M
    if not low <= size <= high:
        fits = [u for u, s in UNIT_SCALES.items() if u != units and low <= size / UNIT_SCALES[units] * s <= high]
        advice = (f"it looks like {'millimetres' if fits[0] == 'mm' else 'metres'}; set {units_field}: {fits[0]}"
                  if fits else f"expected between {low} m and {high} m across; check the file and {units_field}")
        raise MeshError(f"{what}: the point cloud is {size:.4g} m across with units '{units}': {advice}")
    return p, n


def scan_pose_path(ply: str | Path) -> Path:
    """The JSON beside a scan's PLY that holds its sensor pose: ``scan.ply`` -> ``scan.json``."""
    return Path(ply).with_suffix(".json")


def save_scan_pose(ply: str | Path, X_WS: np.ndarray, record: dict | None = None) -> Path:
    """Writes `scan_pose_path(ply)`: `record` with ``X_WS``, the (4, 4) pose of the sensor S in the
    scan's frame W (metres, row-major lists), added. Atomic. Returns the JSON's path."""
    X_WS = np.asarray(X_WS, dtype=float)
    if X_WS.shape != (4, 4) or not np.all(np.isfinite(X_WS)):
        raise PointCloudError(f"{scan_pose_path(ply)}: X_WS: expected a finite 4 x 4 pose, got shape {X_WS.shape}")
    path = scan_pose_path(ply)
    write_text_atomic(path, json.dumps({**(record or {}), "X_WS": X_WS.tolist()}, indent=2) + "\n")
    return path


def load_scan_pose(ply: str | Path) -> np.ndarray | None:
    """The (4, 4) sensor pose X_WS (metres) in the JSON beside a scan's PLY, or None when there is
    no such JSON or it holds no ``X_WS`` (a JSON of something else).

    Raises:
        PointCloudError: the JSON cannot be read, or its X_WS is not a finite rigid 4 x 4 pose.
    """
    path = scan_pose_path(ply)
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise PointCloudError(f"{path}: cannot be read as JSON: {e}") from None
    if not isinstance(data, dict) or "X_WS" not in data:
        return None
    try:
        X_WS = np.asarray(data["X_WS"], dtype=float)
    except (TypeError, ValueError):
        X_WS = np.zeros(0)
    rigid = X_WS.shape == (4, 4) and np.all(np.isfinite(X_WS)) and np.allclose(X_WS[3], [0, 0, 0, 1]) \
        and np.allclose(X_WS[:3, :3] @ X_WS[:3, :3].T, np.eye(3), atol=1e-6)
    if not rigid:
        raise PointCloudError(f"{path}: X_WS: expected a rigid 4 x 4 pose (rows of 4 numbers), got {data['X_WS']!r}")
    return X_WS
