"""Recorded scans: a folder of sensor-frame clouds and the robot's poses. `save_scans` / `load_scans`.

    DIR/<name>.ply    one scan per file: points in the sensor (depth optical) frame S, as the
                      camera gives them, metres (or millimetres, with units="mm")
    poses.csv         image,x,y,z,qx,qy,qz,qw per scan: the pose X_BE of the end effector
                      (panda_link8) in the robot base (panda_link0) that the robot reported when
                      the scan was taken; the image column names the PLY file in DIR. The format
                      of `bestview calibrate`'s robot_poses.csv (`io.robot_poses_csv`).

Every PLY in DIR must have its row and every row its PLY: a scan without a pose (or the other way
round) is an error naming both files, not a silent skip.
"""

from __future__ import annotations

from pathlib import Path

from bestview_drake.errors import PointCloudError, ReconstructionError
from bestview_drake.io.meshes import UNIT_SCALES
from bestview_drake.io.pointclouds import load_ply, save_ply
from bestview_drake.io.robot_poses_csv import load_robot_poses, save_robot_poses
from bestview_drake.reconstruction.merging import SensorScan, check_scan

POSES_CSV = "poses.csv"


def save_scans(scans_dir: str | Path, scans: list[SensorScan], poses_csv: str | Path | None = None) -> Path:
    """Writes each scan to scans_dir/<name> (PLY, sensor frame, metres) and the poses CSV (default
    scans_dir/../poses.csv), atomically; returns the CSV's path."""
    scans_dir = Path(scans_dir)
    for scan in scans:
        save_ply(scans_dir / scan.name, scan.p_SQ)
    poses_csv = Path(poses_csv) if poses_csv is not None else scans_dir.parent / POSES_CSV
    return save_robot_poses(poses_csv, [s.name for s in scans], [s.X_BE for s in scans])


def load_scans(scans_dir: str | Path, poses_csv: str | Path, units: str = "m") -> list[SensorScan]:
    """The recorded scans, in the CSV's order.

    Args:
        scans_dir: the folder of the PLY files.
        poses_csv: the robot's poses, one row per scan.
        units: "m" or "mm", the units of the PLY files.

    Raises:
        ReconstructionError: the folder is missing, a PLY has no row or a row no PLY, a name is
            listed twice, a scan is empty or not in the given units, or the CSV is malformed
            (naming the line).
    """
    scans_dir, poses_csv = Path(scans_dir), Path(poses_csv)
    if units not in UNIT_SCALES:
        raise ReconstructionError(f"scan units: expected one of {', '.join(map(repr, UNIT_SCALES))}, got {units!r}")
    if not scans_dir.is_dir():
        raise ReconstructionError(f"{scans_dir}: scans folder not found")
    rows = load_robot_poses(poses_csv, ReconstructionError)
    names = [name for name, _ in rows]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ReconstructionError(f"{poses_csv}: scan '{duplicates[0]}' is listed more than once; "
                                  "expected one row per scan")
    unlisted = sorted(p.name for p in scans_dir.glob("*.ply") if p.name not in names)
    if unlisted:
        raise ReconstructionError(
            f"{poses_csv}: no row for scan '{unlisted[0]}' of {scans_dir}"
            + (f" (and {len(unlisted) - 1} more)" if len(unlisted) > 1 else "")
            + "; expected one row image,x,y,z,qx,qy,qz,qw per scan (the robot's pose when it was taken)"
        )
    if not rows:
        raise ReconstructionError(f"{poses_csv}: no rows; expected one row per scan of {scans_dir}")
    hint = "" if units == "mm" else "pass --scan-units mm"
    scans = []
    for line, (name, X_BE) in enumerate(rows, start=2):
        path = scans_dir / name
        if not path.is_file():
            raise ReconstructionError(f"{poses_csv}: line {line}: scan '{name}' not found in {scans_dir}")
        try:
            p_SQ, _ = load_ply(path)
        except PointCloudError:
            raise ReconstructionError(
                f"{path}: scan '{name}' (line {line} of {poses_csv}) has no points; expected a PLY point cloud "
                "of the scene in the sensor frame"
            ) from None
        p_SQ = p_SQ * UNIT_SCALES[units]
        scans.append(SensorScan(name, check_scan(p_SQ, str(path), hint), X_BE))
    return scans
