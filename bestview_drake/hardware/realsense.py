"""A RealSense D415 or D435 on the flange as a `Camera`, with pyrealsense2 (librealsense).

    RealSenseCamera.open(serial, sensor, config, robot, X_WB, X_ES)   the device of that serial
                                      (the only one connected if ""); `RealSenseError` names the
                                      serials found when it is not there
    RealSenseCamera(device, ...)      any librealsense device: a camera, a `software_device` whose
                                      frames are injected, a recording played back
    record_to=PATH.db3                the device wrapped in librealsense's recorder (a ROS 2 .db3,
                                      what librealsense 2.59 writes), recording only while a
                                      capture takes its frames; `recording_step()` names the frames
                                      the last capture used, for `record.Recording`'s manifest
    RealSenseRecording(path, ...)     such a recording played back through
                                      `rs.config.enable_device_from_file` and a pipeline: the frames
                                      a capture used, averaged as the capture did (`average_depth`)

The depth stream is z16 at the scenario's sensor size (the D415's 1280 x 720) and
`hardware.realsense.fps`; colour rgb8 at the same size where the device has it and `color` is
set. The intrinsics and the depth scale (metres per unit) are the device's own; the visual preset
is set where the sensor has the option. A capture waits `settle_s` (the robot still), drops the
frames that came before, takes `frames` frames, applies the filters asked for (librealsense's
spatial, temporal and hole-filling, in that order; new filters each capture, so the temporal
filter's history is that capture's frames alone, as a replay has them) and averages them pixel by
pixel over the frames with a return. X_WS = X_WB X_BE X_ES with the robot's reported X_BE at the capture.
Depth and colour are two cameras: the colour image is not aligned to the depth (the calibration
uses the colour camera's own intrinsics; the depth-to-colour extrinsics are the device's).
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.hardware.interfaces import CameraIntrinsics, Capture, Robot
from bestview_drake.scenario.hardware import RealSenseConfig

_log = logging.getLogger(__name__)


class RealSenseError(BestviewError):
    """No such device, no such stream, or no frame in time (exit status 2)."""


def connected_serials(context=None) -> list[str]:
    """The serial numbers of the RealSense devices connected."""
    import pyrealsense2 as rs

    context = context or rs.context()
    return sorted(d.get_info(rs.camera_info.serial_number) for d in context.query_devices())


def intrinsics_of(profile) -> CameraIntrinsics:
    """A librealsense video stream profile's intrinsics (Brown-Conrady coefficients as OpenCV's)."""
    i = profile.as_video_stream_profile().get_intrinsics()
    K = np.array([[i.fx, 0.0, i.ppx], [0.0, i.fy, i.ppy], [0.0, 0.0, 1.0]])
    return CameraIntrinsics(int(i.width), int(i.height), K, np.asarray(list(i.coeffs)[:5], dtype=float))


#: The file a recorded folder keeps a RealSense's own frames in (`--record DIR` with `--camera realsense`).
REALSENSE_RECORDING = "realsense.db3"

#: The librealsense depth filters a capture may apply, in the order it applies them.
FILTERS = ("spatial", "temporal", "hole_filling")


def make_filters(names) -> list:
    """Fresh librealsense filters of those names (`FILTERS`), in FILTERS' order."""
    import pyrealsense2 as rs

    make = {"spatial": rs.spatial_filter, "temporal": rs.temporal_filter, "hole_filling": rs.hole_filling_filter}
    return [make[name]() for name in FILTERS if name in names]


def average_depth(frames: list, filters: list, height: int, width: int) -> tuple[np.ndarray, float]:
    """The depth frames, each through the filters, averaged pixel by pixel over the frames with a
    return: (H, W) float32 metres and the last frame's metres per unit."""
    total = np.zeros((height, width))
    count = np.zeros_like(total)
    units_m = math.nan
    for frame in frames:
        for f in filters:
            frame = f.process(frame)
        frame = frame.as_depth_frame()
        units = np.asanyarray(frame.get_data()).astype(float)
        units_m = float(frame.get_units())
        total += units
        count += units > 0
    return np.where(count > 0, total / np.maximum(count, 1) * units_m, 0.0).astype(np.float32), units_m


def _profile(sensor, stream, fmt, width: int, height: int, fps: int, what: str):
    found = []
    for profile in sensor.get_stream_profiles():
        if profile.stream_type() != stream or profile.format() != fmt:
            continue
        video = profile.as_video_stream_profile()
        found.append(f"{video.width()}x{video.height()}@{profile.fps()}")
        if (video.width(), video.height(), profile.fps()) == (width, height, fps):
            return profile
    raise RealSenseError(f"the RealSense has no {what} stream {width}x{height} at {fps} fps (it has "
                         f"{', '.join(sorted(set(found))) or 'none'}); see sensor.width/height and "
                         "hardware.realsense.fps")


class RealSenseCamera:
    """A RealSense as the flange's Camera (module docstring).

    Args:
        device: a pyrealsense2 device (camera, software device, playback).
        width, height: the depth (and colour) size, pixels (the scenario's sensor).
        config: the scenario's `hardware.realsense`.
        robot: the Robot whose reported X_BE places each capture.
        X_WB: the robot base in the world; X_ES: the sensor (depth optical frame) on the flange.
        record_to: a .db3 file to record the frames each capture takes into (librealsense's
            recorder), or None.
    """

    def __init__(self, device, width: int, height: int, config: RealSenseConfig, robot: Robot,
                 X_WB: RigidTransform, X_ES: RigidTransform, record_to: str | Path | None = None):
        import pyrealsense2 as rs

        self._rs, self._config, self._robot, self._X_WB, self._X_ES = rs, config, robot, X_WB, X_ES
        self.record_to, self._recorder, self._last = None, None, None
        if record_to is not None:
            self.record_to = Path(record_to)
            if self.record_to.suffix != ".db3":
                raise RealSenseError(f"{self.record_to}: librealsense records ROS 2 bags: expected a .db3 file")
            self.record_to.parent.mkdir(parents=True, exist_ok=True)
            self._recorder = device = rs.recorder(str(self.record_to), device)
        sensors = list(device.query_sensors())
        depth = next((s for s in sensors if any(p.stream_type() == rs.stream.depth for p in s.get_stream_profiles())),
                     None)
        if depth is None:
            raise RealSenseError("the RealSense has no depth sensor")
        self._depth_sensor = depth
        self._depth_profile = _profile(depth, rs.stream.depth, rs.format.z16, width, height, config.fps, "depth")
        self.intrinsics = intrinsics_of(self._depth_profile)
        # The device's metres per unit (each frame carries its own too, which the capture uses).
        self.depth_scale_m = (float(depth.get_option(rs.option.depth_units)) if depth.supports(rs.option.depth_units)
                              else math.nan)
        if depth.supports(rs.option.visual_preset) and not depth.is_option_read_only(rs.option.visual_preset):
            preset = getattr(rs.rs400_visual_preset, config.visual_preset)
            depth.set_option(rs.option.visual_preset, float(preset))
        self.filters = [name for name in FILTERS if getattr(config, name)]
        self._color_sensor = self._color_profile = None
        self.color_intrinsics = None
        if config.color:
            color = next((s for s in sensors
                          if any(p.stream_type() == rs.stream.color for p in s.get_stream_profiles())), None)
            if color is not None:
                self._color_sensor = color
                self._color_profile = _profile(color, rs.stream.color, rs.format.rgb8, width, height, config.fps,
                                               "colour")
                self.color_intrinsics = intrinsics_of(self._color_profile)
        self._playback = device.is_playback()  # recorded frames: none is stale
        if self._playback:
            device.as_playback().set_real_time(False)
        size = max(2, config.frames + 1) if not self._playback else 1024
        self._depth_queue = rs.frame_queue(size, keep_frames=True)
        depth.open(self._depth_profile)
        depth.start(self._depth_queue)
        self._color_queue = None
        if self._color_sensor is not None:
            self._color_queue = rs.frame_queue(size, keep_frames=True)
            self._color_sensor.open(self._color_profile)
            self._color_sensor.start(self._color_queue)
        if self._recorder is not None:
            self._recorder.pause()  # recording only while a capture takes its frames
        _log.info("RealSense %s: depth %dx%d at %d fps, %.6g m per unit, preset %s%s", self.name(device), width, height,
                  config.fps, self.depth_scale_m, config.visual_preset, ", colour" if self._color_queue else "")

    @staticmethod
    def name(device) -> str:
        import pyrealsense2 as rs

        info = [device.get_info(i) if device.supports(i) else ""
                for i in (rs.camera_info.name, rs.camera_info.serial_number)]
        return " ".join(part for part in info if part)

    @classmethod
    def open(cls, serial: str, sensor, config: RealSenseConfig, robot: Robot, X_WB: RigidTransform,
             X_ES: RigidTransform, context=None, record_to: str | Path | None = None) -> "RealSenseCamera":
        """The connected device of that serial ("" : the only one), recording into record_to if given.

        Raises:
            RealSenseError: no device of that serial (naming those found), none, or several and no serial.
        """
        import pyrealsense2 as rs

        context = context or rs.context()
        devices = {d.get_info(rs.camera_info.serial_number): d for d in context.query_devices()}
        found = ", ".join(sorted(devices)) or "none"
        if serial and serial not in devices:
            raise RealSenseError(f"--camera realsense:{serial}: no RealSense with that serial is connected "
                                 f"(found: {found})")
        if not serial and len(devices) != 1:
            raise RealSenseError("--camera realsense: "
                                 f"{'no RealSense is connected' if not devices else 'several are connected'}"
                                 f" (found: {found}); name one with realsense:SERIAL")
        device = devices[serial or next(iter(devices))]
        return cls(device, int(sensor.resolved("width")), int(sensor.resolved("height")), config, robot, X_WB, X_ES,
                   record_to)

    def close(self) -> None:
        """Stops and closes the streams (and the recording: its file is complete once the last
        reference to this camera is gone)."""
        for sensor in (self._depth_sensor, self._color_sensor):
            if sensor is not None:
                try:
                    sensor.stop()
                    sensor.close()
                except RuntimeError:
                    pass
        self._depth_sensor = self._color_sensor = self._recorder = None
        self._depth_queue = self._color_queue = None

    def recording_step(self) -> dict | None:
        """What the last capture took from the recording (None without one): {"file": the .db3,
        "depth_frames": [frame numbers], "color_frame": a frame number or None, "filters": [names]}."""
        if self.record_to is None or self._last is None:
            return None
        return {"file": str(self.record_to), **self._last}

    def _fresh(self, queue, count: int) -> list:
        """Drops what the queue holds (not from a playback), then the next `count` frames
        (RealSenseError after timeout_s)."""
        while not self._playback and queue.poll_for_frame():
            pass
        frames = []
        for _ in range(count):
            try:
                frames.append(queue.wait_for_frame(int(self._config.timeout_s * 1000)))
            except RuntimeError:
                raise RealSenseError(f"the RealSense sent no frame within {self._config.timeout_s:g} s "
                                     "(hardware.realsense.timeout_s)") from None
        return frames

    def capture(self) -> Capture:
        if not self._playback:
            time.sleep(self._config.settle_s)  # the robot still before the first frame taken
        X_WS = self._X_WB @ self._robot.X_BE() @ self._X_ES
        if self._recorder is not None:
            self._recorder.resume()
        try:
            frames = self._fresh(self._depth_queue, self._config.frames)
            color_frame = self._fresh(self._color_queue, 1)[0] if self._color_queue is not None else None
        finally:
            if self._recorder is not None:
                self._recorder.pause()
        depth, self.depth_scale_m = average_depth(frames, make_filters(self.filters), self.intrinsics.height,
                                                  self.intrinsics.width)
        color = None
        if color_frame is not None:
            color = np.array(np.asanyarray(color_frame.as_video_frame().get_data()), dtype=np.uint8)
        self._last = {"depth_frames": [int(f.get_frame_number()) for f in frames],
                      "color_frame": None if color_frame is None else int(color_frame.get_frame_number()),
                      "filters": list(self.filters)}
        return Capture(depth, self.intrinsics, X_WS, color, self.color_intrinsics if color is not None else None)


class RealSenseRecording:
    """A librealsense recording (.db3, or a .bag librealsense reads) played back through
    `rs.config.enable_device_from_file` and a pipeline, not in real time (no frame dropped), once:
    the depth and colour frames of the frame numbers asked for are kept.

    Args:
        path: the recording.
        depth_frames, color_frames: the frame numbers wanted.
        timeout_s: the longest wait for the next frame before the playback is taken as ended.

    Attributes: `intrinsics` and `color_intrinsics` (None without colour) of the recorded streams;
    `depth(numbers, filters)` and `color(number)` the frames.

    Raises:
        RealSenseError: librealsense cannot play the file, it has no depth stream, or a frame
            asked for is not in it.
    """

    def __init__(self, path: str | Path, depth_frames, color_frames, timeout_s: float = 2.0):
        import pyrealsense2 as rs

        self.path = Path(path)
        config, pipeline = rs.config(), rs.pipeline()
        try:
            config.enable_device_from_file(str(self.path), repeat_playback=False)
            profile = pipeline.start(config)
        except RuntimeError as error:
            raise RealSenseError(f"{self.path}: librealsense cannot play it back ({error})") from None
        try:
            profile.get_device().as_playback().set_real_time(False)
            streams = {s.stream_type(): s for s in profile.get_streams()}
            if rs.stream.depth not in streams:
                raise RealSenseError(f"{self.path}: no depth stream (it has {sorted(str(s) for s in streams)})")
            self.intrinsics = intrinsics_of(streams[rs.stream.depth])
            self.color_intrinsics = intrinsics_of(streams[rs.stream.color]) if rs.stream.color in streams else None
            wanted = {rs.stream.depth: set(depth_frames), rs.stream.color: set(color_frames)}
            self._frames: dict = {rs.stream.depth: {}, rs.stream.color: {}}
            while any(wanted[k] - self._frames[k].keys() for k in wanted):
                ok, frameset = pipeline.try_wait_for_frames(int(timeout_s * 1000))
                if not ok:
                    break
                for frame in frameset:
                    kind, number = frame.get_profile().stream_type(), int(frame.get_frame_number())
                    if number in wanted.get(kind, ()) and number not in self._frames[kind]:
                        frame.keep()
                        self._frames[kind][number] = frame
        finally:
            pipeline.stop()
        for kind, what in ((rs.stream.depth, "depth"), (rs.stream.color, "colour")):
            missing = sorted(wanted[kind] - self._frames[kind].keys())
            if missing:
                raise RealSenseError(f"{self.path}: {what} frames {missing[:5]} are not in the recording")
        self._rs = rs

    def depth(self, numbers, filters) -> np.ndarray:
        """The depth frames of those numbers through the filters named, averaged (`average_depth`),
        (H, W) float32 metres."""
        frames = [self._frames[self._rs.stream.depth][int(n)] for n in numbers]
        return average_depth(frames, make_filters(filters), self.intrinsics.height, self.intrinsics.width)[0]

    def color(self, number) -> np.ndarray:
        """The colour frame of that number, (H, W, 3) uint8 RGB."""
        frame = self._frames[self._rs.stream.color][int(number)]
        return np.array(np.asanyarray(frame.as_video_frame().get_data()), dtype=np.uint8)
