"""The replay of a recorded folder as a Robot and a Camera (`ReplayCell`).

The folder is `record.py`'s (its docstring gives the manifest's format): the steps, moves and
captures, in the order the workflow took them. The replay serves them in that order:

    Robot.execute(path) / move_to(q)  the next step must be a move, commanded to where the
                                      workflow asks now (path[-1], or q) within tolerance_rad;
                                      the robot then reports the recorded joints, X_BE and
                                      Execution (a recorded protective stop stops it again)
    Camera.capture()                  the next step must be a capture: the recorded depth and
                                      colour images, intrinsics and X_WS (a step that names a
                                      librealsense recording: its frames, played back through
                                      `realsense.RealSenseRecording`, and its intrinsics)
    Robot.joints(), X_BE()            the last move's (before any: the recording's initial ones)

A workflow that asks for something else than the recording holds (another goal, a capture where
a move was recorded, more steps than there are) gets a `ReplayError` that names the manifest,
the step and what differs: the replay is that recording's workflow, run again.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.errors import BestviewError
from bestview_drake.hardware.interfaces import CameraIntrinsics, Capture, Execution
from bestview_drake.hardware.record import FORMAT, MANIFEST

_log = logging.getLogger(__name__)

#: How far a commanded goal may be from the recorded one, radians per joint.
DEFAULT_TOLERANCE_RAD = 1e-4


class ReplayError(BestviewError):
    """A recorded folder that does not parse, or a workflow that does not follow its recording."""


class ReplayCell:
    """A recorded cell: `robot` and `camera` replay a recording folder (module docstring).

    Args:
        folder: the recording (`record.Recording`'s folder, with recording.json).
        tolerance_rad: how far a commanded goal may be from the recorded one, per joint.

    Raises:
        ReplayError: no manifest, or a field missing or malformed (named).
    """

    def __init__(self, folder: str | Path, tolerance_rad: float = DEFAULT_TOLERANCE_RAD):
        self.folder = Path(folder)
        self._file = self.folder / MANIFEST
        if not self._file.is_file():
            raise ReplayError(f"{self._file}: no such file; expected a recorded folder (`--record DIR` writes one)")
        try:
            manifest = json.loads(self._file.read_text())
        except (OSError, ValueError) as error:
            raise ReplayError(f"{self._file}: not JSON ({error})") from None
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise ReplayError(f"{self._file}: format: expected {FORMAT!r}")
        self._tolerance = float(tolerance_rad)
        initial = self._field(manifest, "initial", dict, "initial")
        self._q = self._joints(initial, "joints", "initial.joints")
        self._X_BE = self._pose(initial, "X_BE", "initial.X_BE")
        self._steps = self._field(manifest, "steps", list, "steps")
        for index, step in enumerate(self._steps):
            kind = self._field(step, "step", str, f"steps[{index}].step")
            if kind not in ("move", "capture"):
                raise ReplayError(f"{self._file}: steps[{index}].step: {kind!r}; expected 'move' or 'capture'")
        self._next = 0
        self._realsense: dict = {}  # file -> RealSenseRecording, opened at the first capture that needs it
        self.robot = ReplayRobot(self)
        self.camera = ReplayCamera(self)
        _log.info("replay of %s: %d steps", self.folder, len(self._steps))

    @property
    def remaining(self) -> int:
        """Steps not yet replayed."""
        return len(self._steps) - self._next

    def finish(self) -> None:
        """Logs a warning if the workflow ended before the recording did."""
        if self.remaining:
            _log.warning("replay of %s: the workflow ended with %d recorded steps left", self.folder, self.remaining)

    # The back end of ReplayRobot and ReplayCamera.

    def _take(self, kind: str, what: str) -> tuple[int, dict]:
        index = self._next
        if index >= len(self._steps):
            raise ReplayError(f"{self._file}: steps: the recording ends after {len(self._steps)} steps; the workflow "
                              f"asked for a {what} more")
        step = self._steps[index]
        if step["step"] != kind:
            raise ReplayError(f"{self._file}: steps[{index}].step: the recording holds a {step['step']} where the "
                              f"workflow asked for a {what}: not the recorded workflow")
        self._next += 1
        return index, step

    def _move(self, command: str, goal: np.ndarray) -> Execution:
        index, step = self._take("move", f"{command} motion")
        where = f"steps[{index}]"
        recorded = self._joints(step, "goal", f"{where}.goal")
        goal = np.asarray(goal, dtype=float)
        difference = float(np.max(np.abs(goal - recorded))) if goal.shape == recorded.shape else np.inf
        if not difference <= self._tolerance:
            raise ReplayError(
                f"{self._file}: {where}.goal: the workflow commanded {np.round(goal, 5).tolist()}, the recording "
                f"moved to {np.round(recorded, 5).tolist()} ({difference:.3g} rad apart, tolerance "
                f"{self._tolerance:g}): not the recorded workflow")
        q = self._joints(step, "q", f"{where}.q")
        self._X_BE = self._pose(step, "X_BE", f"{where}.X_BE")
        self._q = q
        try:
            return Execution(bool(step["completed"]), int(step["configurations"]), int(step["contacts"]),
                             float(step["min_distance_m"]), q.copy(), str(step.get("reason", "")),
                             float(step.get("goal_error_rad", "nan")))
        except (KeyError, TypeError, ValueError) as error:
            raise ReplayError(f"{self._file}: {where}: {error}; expected completed, configurations, contacts, "
                              "min_distance_m") from None

    def _capture(self) -> Capture:
        index, step = self._take("capture", "capture")
        where = f"steps[{index}]"
        if step.get("realsense") is not None:
            return self._realsense_capture(step, where)
        intrinsics = self._intrinsics(step.get("intrinsics"), f"{where}.intrinsics")
        depth = self._depth(step, where, intrinsics)
        color, color_intrinsics = None, None
        if step.get("color"):
            color = self._color(step["color"], f"{where}.color")
            color_intrinsics = self._intrinsics(step.get("color_intrinsics") or step.get("intrinsics"),
                                                f"{where}.color_intrinsics")
            if color.shape[:2] != (color_intrinsics.height, color_intrinsics.width):
                raise ReplayError(f"{self._file}: {where}.color: {color.shape[1]} x {color.shape[0]} pixels; the "
                                  f"intrinsics say {color_intrinsics.width} x {color_intrinsics.height}")
        return Capture(depth, intrinsics, self._pose(step, "X_WS", f"{where}.X_WS"), color, color_intrinsics)

    def _realsense_capture(self, step: dict, where: str) -> Capture:
        """The capture's images from the librealsense recording the step names."""
        from bestview_drake.hardware.realsense import FILTERS, RealSenseError, RealSenseRecording

        record = step["realsense"]
        try:
            name, depth_frames = str(record["file"]), [int(n) for n in record["depth_frames"]]
            color_frame = None if record.get("color_frame") is None else int(record["color_frame"])
            filters = [str(f) for f in record.get("filters", [])]
        except (KeyError, TypeError, ValueError):
            raise ReplayError(f"{self._file}: {where}.realsense: expected file, depth_frames (frame numbers), "
                              "color_frame (a number or null) and filters") from None
        if not depth_frames or any(f not in FILTERS for f in filters):
            raise ReplayError(f"{self._file}: {where}.realsense: expected at least one depth frame and filters "
                              f"among {', '.join(FILTERS)}")
        path = self._path(name, f"{where}.realsense.file")
        if path not in self._realsense:
            records = [s["realsense"] for s in self._steps if s.get("step") == "capture" and s.get("realsense")]
            try:
                self._realsense[path] = RealSenseRecording(
                    path, {int(n) for r in records if self.folder / str(r.get("file")) == path
                           for n in r["depth_frames"]},
                    {int(r["color_frame"]) for r in records
                     if self.folder / str(r.get("file")) == path and r.get("color_frame") is not None})
            except (RealSenseError, KeyError, TypeError, ValueError) as error:
                raise ReplayError(f"{self._file}: {where}.realsense: {error}") from None
        recording = self._realsense[path]
        color = recording.color(color_frame) if color_frame is not None else None
        return Capture(recording.depth(depth_frames, filters), recording.intrinsics,
                       self._pose(step, "X_WS", f"{where}.X_WS"), color,
                       recording.color_intrinsics if color is not None else None)

    # Parsing, each error naming the manifest and the field.

    def _field(self, record, key: str, kind: type, where: str):
        if not isinstance(record, dict) or key not in record:
            raise ReplayError(f"{self._file}: {where}: missing")
        value = record[key]
        if not isinstance(value, kind):
            raise ReplayError(f"{self._file}: {where}: {value!r}; expected a {kind.__name__}")
        return value

    def _joints(self, record, key: str, where: str) -> np.ndarray:
        q = np.asarray(self._field(record, key, list, where), dtype=object)
        try:
            q = q.astype(float)
        except (TypeError, ValueError):
            raise ReplayError(f"{self._file}: {where}: expected 7 joint angles in radians") from None
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ReplayError(f"{self._file}: {where}: {q.shape[0] if q.ndim == 1 else q.shape} values; "
                              "expected 7 finite joint angles in radians")
        return q

    def _pose(self, record, key: str, where: str) -> RigidTransform:
        value = self._field(record, key, list, where)
        try:
            array = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            array = np.zeros(0)
        if array.shape == (4, 4) and np.all(np.isfinite(array)):
            R = array[:3, :3]
            if np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0:
                return RigidTransform(RotationMatrix(R), array[:3, 3])
        elif array.shape == (7,) and np.all(np.isfinite(array)) and np.linalg.norm(array[3:]) > 0:
            x, y, z, w = array[3:] / np.linalg.norm(array[3:])
            return RigidTransform(Quaternion(w, x, y, z), array[:3])
        raise ReplayError(f"{self._file}: {where}: expected a 4x4 rigid transform (row-major) or "
                          "[x, y, z, qx, qy, qz, qw], metres")

    def _intrinsics(self, record, where: str) -> CameraIntrinsics:
        try:
            width, height = int(record["width"]), int(record["height"])
            fx, fy, cx, cy = (float(record[k]) for k in ("fx", "fy", "cx", "cy"))
            distortion = np.asarray(record.get("distortion", [0.0] * 5), dtype=float)
        except (KeyError, TypeError, ValueError):
            raise ReplayError(f"{self._file}: {where}: expected width, height, fx, fy, cx, cy (pixels) and "
                              "optionally distortion (5 values)") from None
        if width <= 0 or height <= 0 or fx <= 0 or fy <= 0 or distortion.shape != (5,):
            raise ReplayError(f"{self._file}: {where}: expected a positive size and focal lengths and 5 distortion "
                              "coefficients")
        return CameraIntrinsics(width, height, np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), distortion)

    def _path(self, name, where: str) -> Path:
        if not isinstance(name, str) or not name:
            raise ReplayError(f"{self._file}: {where}: expected a file name relative to {self.folder}")
        path = self.folder / name
        if not path.is_file():
            raise ReplayError(f"{self._file}: {where}: {path}: no such file")
        return path

    def _depth(self, step: dict, where: str, intrinsics: CameraIntrinsics) -> np.ndarray:
        path = self._path(step.get("depth"), f"{where}.depth")
        try:
            scale = float(step.get("depth_scale_m", 1.0 if path.suffix == ".npy" else 0.001))
        except (TypeError, ValueError):
            scale = -1.0
        if not scale > 0:
            raise ReplayError(f"{self._file}: {where}.depth_scale_m: "
                              "expected the metres per unit of the depth image (> 0)")
        if path.suffix == ".npy":
            depth = np.load(path, allow_pickle=False)
        elif path.suffix == ".png":
            import cv2

            depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
                raise ReplayError(f"{self._file}: {where}.depth: {path} is not a 16-bit grey PNG")
        else:
            raise ReplayError(f"{self._file}: {where}.depth: {path.name}; expected a .npy (metres) or a 16-bit .png")
        if depth.shape != (intrinsics.height, intrinsics.width):
            raise ReplayError(f"{self._file}: {where}.depth: {depth.shape[-1]} x {depth.shape[0]} pixels; the "
                              f"intrinsics say {intrinsics.width} x {intrinsics.height}")
        depth = depth.astype(np.float32)
        return depth if scale == 1.0 else (depth * np.float32(scale)).astype(np.float32)

    def _color(self, name, where: str) -> np.ndarray:
        import cv2

        path = self._path(name, where)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ReplayError(f"{self._file}: {where}: {path} is not an image")
        return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def open_replay(path: str | Path, X_WB: RigidTransform, X_ES: RigidTransform,
                tolerance_rad: float = DEFAULT_TOLERANCE_RAD) -> ReplayCell:
    """The replay of a recorded folder, or of a ROS 1 / ROS 2 bag (`rosbag.bag_to_folder`: read
    into a temporary recorded folder, removed with the cell; X_WB and X_ES place a foreign bag's
    captures, X_WS = X_WB X_BE X_ES)."""
    from bestview_drake.hardware.rosbag import bag_to_folder, is_bag

    path = Path(path)
    if (path / MANIFEST).is_file() or not is_bag(path):
        return ReplayCell(path, tolerance_rad)
    import shutil
    import tempfile
    import weakref

    folder = Path(tempfile.mkdtemp(prefix="bestview-bag-"))
    try:
        cell = ReplayCell(bag_to_folder(path, folder, X_WB, X_ES), tolerance_rad)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    weakref.finalize(cell, shutil.rmtree, folder, True)
    return cell


class ReplayRobot:
    """The recorded arm (`hardware.interfaces.Robot`)."""

    def __init__(self, cell: ReplayCell):
        self._cell = cell

    def joints(self) -> np.ndarray:
        return self._cell._q.copy()

    def X_BE(self) -> RigidTransform:
        return self._cell._X_BE

    def execute(self, path: np.ndarray) -> Execution:
        return self._cell._move("execute", np.asarray(path, dtype=float)[-1])

    def move_to(self, q: np.ndarray) -> Execution:
        return self._cell._move("move_to", q)


class ReplayCamera:
    """The recorded camera (`hardware.interfaces.Camera`)."""

    def __init__(self, cell: ReplayCell):
        self._cell = cell

    def capture(self) -> Capture:
        return self._cell._capture()
