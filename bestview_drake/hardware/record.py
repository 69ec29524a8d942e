"""A recording of a cell: any Robot and Camera wrapped, what they did written into a folder.

    recording.json        the manifest (`replay.py` reads it back; format below)
    frames/NNN_depth.npy  each capture's depth image, (H, W) float32 metres (lossless)
    frames/NNN_color.png  its colour image, RGB (where the camera gave one)
    bag/                  the same session as a ROS 2 bag, when asked for (`rosbag.close_recording`)

The manifest lists the steps in the order the workflow took them:

    {"format": "bestview_drake recording", "version": 1,
     "initial": {"joints": [7 values, rad], "X_BE": pose},
     "steps": [
       {"step": "move", "command": "execute" | "move_to", "goal": [7], "q": [7], "X_BE": pose,
        "completed": true, "configurations": 12, "contacts": 0, "min_distance_m": 0.05, "reason": ""},
       {"step": "capture", "depth": "frames/000_depth.npy", "depth_scale_m": 1.0,
        "color": "frames/000_color.png" or null, "intrinsics": intrinsics,
        "color_intrinsics": intrinsics or null, "X_WS": pose,
        "realsense": {"file": "realsense.db3", "depth_frames": [41, 42], "color_frame": 42,
                      "filters": []}}, ...]}

A pose is a 4x4 row-major matrix (written exactly) or [x, y, z, qx, qy, qz, qw]; intrinsics are
{"width", "height", "fx", "fy", "cx", "cy", "distortion": [k1, k2, p1, p2, k3]}; "goal" is where
the move was commanded to (an executed path's last configuration), "q" where the robot reported
itself after it. A non-finite number is written as the string "inf" or "nan". A depth PNG
(uint16) may stand for the .npy, with "depth_scale_m" its metres per unit (0.001 for millimetres).
"realsense" (a RealSense camera recording into the folder, `RealSenseCamera(record_to=...)`): the
librealsense recording and the frame numbers the capture averaged (through those filters); the
replay takes the capture's images from that recording.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.hardware.interfaces import Camera, CameraIntrinsics, Capture, Execution, Robot
from bestview_drake.io.atomic import atomic_path, write_text_atomic

_log = logging.getLogger(__name__)

MANIFEST = "recording.json"
FRAMES_DIR = "frames"
FORMAT = "bestview_drake recording"
VERSION = 1


def number(value: float) -> float | str:
    """A float for JSON: itself when finite, else "inf", "-inf" or "nan"."""
    value = float(value)
    return value if math.isfinite(value) else str(value)


def pose_matrix(X: RigidTransform) -> list[list[float]]:
    """A pose as the manifest writes it: its 4x4 matrix, row-major."""
    return X.GetAsMatrix4().tolist()


def intrinsics_record(intrinsics: CameraIntrinsics | None) -> dict | None:
    """The manifest's form of a camera's intrinsics (None stays None)."""
    if intrinsics is None:
        return None
    K = np.asarray(intrinsics.K, dtype=float)
    return {"width": int(intrinsics.width), "height": int(intrinsics.height), "fx": float(K[0, 0]),
            "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]),
            "distortion": [float(d) for d in intrinsics.distortion]}


def save_color_png(path: Path, rgb: np.ndarray) -> Path:
    """Writes an (H, W, 3) uint8 RGB image as a PNG, atomically."""
    import cv2

    with atomic_path(path, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2BGR)):
            raise OSError(f"{path}: the colour image could not be written")
    return path


class Recording:
    """Records what a Robot and a Camera do into a folder (module docstring).

    Args:
        folder: the recording's folder (created; an earlier recording there is overwritten).
        robot, camera: the cell recorded (the twin's, or a driver's).

    Attributes: `robot` and `camera`, the wrapped interfaces to hand to the workflow. `close()`
    (or leaving a `with` block) writes the manifest.
    """

    def __init__(self, folder: str | Path, robot: Robot, camera: Camera):
        self.folder = Path(folder)
        (self.folder / FRAMES_DIR).mkdir(parents=True, exist_ok=True)
        self._steps: list[dict] = []
        self._captures = 0
        self._initial = {"joints": [float(v) for v in robot.joints()], "X_BE": pose_matrix(robot.X_BE())}
        self.robot = RecordingRobot(robot, self)
        self.camera = RecordingCamera(camera, self)

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def steps(self) -> int:
        """Steps recorded so far."""
        return len(self._steps)

    def close(self) -> Path:
        """Writes the manifest; returns its path."""
        manifest = {"format": FORMAT, "version": VERSION, "initial": self._initial, "steps": self._steps}
        path = write_text_atomic(self.folder / MANIFEST, json.dumps(manifest, indent=1) + "\n")
        _log.info("recording: %d steps (%d captures) written to %s", len(self._steps), self._captures, path)
        return path

    def _move(self, command: str, goal: np.ndarray, execution: Execution, X_BE: RigidTransform) -> None:
        self._steps.append({
            "step": "move", "command": command, "goal": [float(v) for v in goal],
            "q": [float(v) for v in execution.q], "X_BE": pose_matrix(X_BE), "completed": bool(execution.completed),
            "configurations": int(execution.configurations), "contacts": int(execution.contacts),
            "min_distance_m": number(execution.min_distance_m), "reason": execution.reason,
            "goal_error_rad": number(execution.goal_error_rad),
        })

    def _capture(self, capture: Capture, realsense: dict | None = None) -> None:
        stem = f"{self._captures:03d}"
        self._captures += 1
        depth = Path(FRAMES_DIR) / f"{stem}_depth.npy"
        with atomic_path(self.folder / depth, suffix=".npy") as tmp:
            np.save(tmp, np.asarray(capture.depth, dtype=np.float32))
        color = None
        if capture.color is not None:
            color = Path(FRAMES_DIR) / f"{stem}_color.png"
            save_color_png(self.folder / color, capture.color)
        self._steps.append({
            "step": "capture", "depth": depth.as_posix(), "depth_scale_m": 1.0,
            "color": None if color is None else color.as_posix(), "intrinsics": intrinsics_record(capture.intrinsics),
            "color_intrinsics": intrinsics_record(capture.color_intrinsics), "X_WS": pose_matrix(capture.X_WS),
        })
        if realsense is not None:
            file = Path(realsense["file"]).resolve()
            inside = file.is_relative_to(self.folder.resolve())
            self._steps[-1]["realsense"] = {**realsense, "file": (file.relative_to(self.folder.resolve()).as_posix()
                                                                  if inside else str(file))}


class RecordingRobot:
    """A Robot that records every motion of the robot it wraps (`Recording.robot`)."""

    def __init__(self, robot: Robot, recording: Recording):
        self._robot, self._recording = robot, recording

    def joints(self) -> np.ndarray:
        return self._robot.joints()

    def X_BE(self) -> RigidTransform:
        return self._robot.X_BE()

    def execute(self, path: np.ndarray) -> Execution:
        execution = self._robot.execute(path)
        self._recording._move("execute", np.asarray(path, dtype=float)[-1], execution, self._robot.X_BE())
        return execution

    def move_to(self, q: np.ndarray) -> Execution:
        execution = self._robot.move_to(q)
        self._recording._move("move_to", np.asarray(q, dtype=float), execution, self._robot.X_BE())
        return execution


class RecordingCamera:
    """A Camera that records every capture of the camera it wraps (`Recording.camera`)."""

    def __init__(self, camera: Camera, recording: Recording):
        self._camera, self._recording = camera, recording

    def capture(self) -> Capture:
        capture = self._camera.capture()
        recorded = getattr(self._camera, "recording_step", lambda: None)()
        self._recording._capture(capture, recorded)
        return capture
