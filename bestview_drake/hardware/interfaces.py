"""The robot and the camera behind two small interfaces: the one way the workflows reach a cell.

    Robot:  joints() -> q (7,)      X_BE() -> the flange pose it reports
            execute(path (K, 7)) -> Execution      move_to(q (7,)) -> Execution
    Camera: capture() -> Capture (depth image, optional colour image, intrinsics, the reported
            sensor pose X_WS, and the cloud in the world frame)

Frames: W the world (the scenario's; the robot base B sits at the scenario's robot.X_WB), B the
robot base (panda_link0), E the flange (panda_link8), S the depth camera (Drake's convention: z
forward, x right, y down), C the colour camera. Units: metres, radians; images are row-major,
pixel (u, v) at column u, row v, its centre at (u, v) (OpenCV's convention).

Implementations: the digital twin (`twin.sim.SimCell`: `robot`, `camera`), the replay of a
recorded folder (`hardware.replay.ReplayCell`) and a real driver (franka_ros joint trajectories,
librealsense frames with the robot's X_WS), which implements these two protocols; the workflows
take a Robot and a Camera and never know which.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.geometry.pinhole import backproject


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera with OpenCV's distortion model.

    Fields:
        width, height: image size, pixels.
        K: (3, 3) camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], pixels.
        distortion: (5,) OpenCV coefficients (k1, k2, p1, p2, k3); zeros for none.
    """

    width: int
    height: int
    K: np.ndarray
    distortion: np.ndarray

    @staticmethod
    def pinhole(width: int, height: int, K: np.ndarray) -> "CameraIntrinsics":
        """An undistorted camera."""
        return CameraIntrinsics(int(width), int(height), np.asarray(K, dtype=float), np.zeros(5))


def depth_points(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """The points of a depth image in the camera frame: p_SQ (N, 3), metres
    (`geometry.pinhole.backproject` with the camera's K; the image's size must be the camera's)."""
    depth = np.asarray(depth)
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise ValueError(f"depth image {depth.shape} does not match the intrinsics' "
                         f"{intrinsics.height} x {intrinsics.width}")
    return backproject(depth, intrinsics.K)


@dataclass(frozen=True)
class Capture:
    """One frame of the camera.

    Fields:
        depth: (H, W) float32 depth along z_S, metres; 0 (or NaN, inf) where there is no return.
        intrinsics: the depth camera's (undistorted: a depth image is rectified).
        X_WS: the sensor pose the cell reports: X_WB X_BE(reported joints) X_ES (the mounting
            the back end believes), not where the sensor truly is.
        color: (H, W, 3) uint8 RGB image of the colour camera C, or None (not asked for).
        color_intrinsics: the colour camera's, or None without a colour image.

    `p_WQ` (N, 3) is the depth image's cloud put into the world with X_WS (computed once).
    """

    depth: np.ndarray
    intrinsics: CameraIntrinsics
    X_WS: RigidTransform
    color: np.ndarray | None = None
    color_intrinsics: CameraIntrinsics | None = None

    @functools.cached_property
    def p_SQ(self) -> np.ndarray:
        """The depth image's points in the sensor frame S, (N, 3) metres (`depth_points`)."""
        return depth_points(self.depth, self.intrinsics)

    @functools.cached_property
    def p_WQ(self) -> np.ndarray:
        """The depth image's points in the world frame, (N, 3) metres, with the reported X_WS."""
        X = self.X_WS.GetAsMatrix4()
        return np.ascontiguousarray(self.p_SQ @ X[:3, :3].T + X[:3, 3])


@dataclass(frozen=True)
class Execution:
    """What a motion did.

    Fields:
        completed: the robot reached the end of the path.
        configurations: configurations executed (each checked against the cell by the back end).
        contacts: how many of them touched the cell (0 unless the robot stopped).
        min_distance_m: the smallest clearance between the robot and the cell seen during the
            motion (inf if nothing came within the back end's report distance; NaN if the back
            end cannot tell).
        q: the configuration the robot reports now, (7,) radians.
        reason: "" when completed, else why the robot stopped.
        goal_error_rad: max over the joints of |q - the path's last configuration| when the
            motion ended, radians (NaN where the back end does not measure it or nothing moved).
    """

    completed: bool
    configurations: int
    contacts: int
    min_distance_m: float
    q: np.ndarray
    reason: str = ""
    goal_error_rad: float = float("nan")


def interpolate_path(path: np.ndarray, resolution_rad: float) -> np.ndarray:
    """The configurations along a (K, 7) path, no two consecutive farther apart than resolution_rad.

    Waypoints are kept; each segment is cut into ceil(length / resolution) equal steps (the line
    in joint space that `Robot.execute` follows).
    """
    path = np.asarray(path, dtype=float)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        steps = max(int(np.ceil(np.linalg.norm(b - a) / resolution_rad - 1e-9)), 1)
        out.extend(a + (b - a) * (k / steps) for k in range(1, steps + 1))
    return np.array(out)


class Robot(Protocol):
    """The arm: its joints, its flange pose, and motions."""

    def joints(self) -> np.ndarray:
        """The configuration the robot reports, (7,) radians."""

    def X_BE(self) -> RigidTransform:
        """The flange pose E in the base B that the robot reports (its own forward kinematics of
        `joints()`), metres."""

    def execute(self, path: np.ndarray) -> Execution:
        """Moves through the configurations of path (K, 7) radians, linear in joint space between
        them (the first is where the robot is); blocks until done or stopped (a contact: a
        protective stop)."""

    def move_to(self, q: np.ndarray) -> Execution:
        """Moves to configuration q (7,) radians with the back end's own point-to-point motion;
        blocks until there or stopped. For poses planned on the known cell where no motion is
        planned (calibration, reconstruction); the inspection plans its motions (`execute`)."""


class Camera(Protocol):
    """The depth camera on the flange (and its colour camera)."""

    def capture(self) -> Capture:
        """One frame at the robot's current pose."""
