"""The robot poses CSV: one pose X_BE per recorded image or scan. `load_robot_poses` / `save_robot_poses`.

    image,x,y,z,qx,qy,qz,qw
    pose_000.png,0.41,0.02,0.53,0.99,0.01,-0.05,0.02

One line per image (calibration's robot_poses.csv) or scan (reconstruction's poses.csv): the file
name, and the pose X_BE of the end effector E (panda_link8) in the robot base B (panda_link0) that
the robot reported, a translation in metres and a unit quaternion (x, y, z, w), the layout of
equation 5.4. Lines that are blank or start with '#' are skipped; extra columns are ignored.
Floats are written exactly (repr), atomically.

Bad input raises `error` (the caller's BestviewError subclass) naming the file, the line and what
to change.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.geometry.transforms import xyz_quat, xyz_quat_transform
from bestview_drake.io.atomic import write_text_atomic

POSE_COLUMNS = ("image", "x", "y", "z", "qx", "qy", "qz", "qw")


def xyz_quat_pose(translation, quaternion_xyzw, where: str = "pose", error: type = BestviewError) -> RigidTransform:
    """The pose of a translation (3,) in metres and a quaternion (x, y, z, w) (4,), normalised.

    Raises `error` when the sizes are wrong, a value is not finite, or |q| is not 1 within 1e-3."""
    p, q = np.asarray(translation, dtype=float), np.asarray(quaternion_xyzw, dtype=float)
    if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise error(f"{where}: expected a translation [x, y, z] and a quaternion [qx, qy, qz, qw] of finite numbers")
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > 1e-3:
        raise error(f"{where}: the quaternion (qx, qy, qz, qw) has norm {norm:.6f}; expected a unit quaternion")
    return xyz_quat_transform(p, q)


def save_robot_poses(path: str | Path, names: list[str], X_BE: list[RigidTransform]) -> Path:
    """Writes the CSV (a file name and X_BE per line) atomically, floats exactly."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(POSE_COLUMNS)
    for name, X in zip(names, X_BE):
        writer.writerow([name, *(repr(float(v)) for v in xyz_quat(X))])
    return write_text_atomic(path, out.getvalue())


def load_robot_poses(path: str | Path, error: type = BestviewError) -> list[tuple[str, RigidTransform]]:
    """(file name, X_BE) per line of a robot poses CSV; raises `error` naming the line."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: robot poses file not found")
    with open(path, newline="") as f:
        rows = list(csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#")))
    if not rows:
        raise error(f"{path}: empty; expected a header {','.join(POSE_COLUMNS)} and one line per image")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in POSE_COLUMNS if c not in header]
    if missing:
        raise error(f"{path}: line 1: missing column(s) {', '.join(missing)}; "
                    f"expected the header {','.join(POSE_COLUMNS)}")
    index = {c: header.index(c) for c in POSE_COLUMNS}
    poses = []
    for number, row in enumerate(rows[1:], start=2):
        where = f"{path}: line {number}"
        if len(row) < len(header):
            raise error(f"{where}: expected {len(header)} values, got {len(row)}")
        try:
            values = [float(row[index[c]]) for c in POSE_COLUMNS[1:]]
        except ValueError:
            raise error(f"{where}: expected numbers in columns {','.join(POSE_COLUMNS[1:])}") from None
        poses.append((row[index["image"]].strip(), xyz_quat_pose(values[:3], values[3:], where, error)))
    return poses
