"""A RealSense D415 or D435 on the flange as a `Camera`, with pyrealsense2 (librealsense).

    RealSenseCamera.open(serial, sensor, config, robot, X_WB, X_ES)   the device of that serial
                                      (the only one connected if ""); `RealSenseError` names the
                                      serials found when it is not there
    RealSenseCamera(device, ...)      any librealsense device: a camera, a `software_device` whose
                                      frames are injected, a `.bag` played back (`open_bag`)

The depth stream is z16 at the scenario's sensor size (the D415's 1280 x 720) and
`hardware.realsense.fps`; colour rgb8 at the same size where the device has it and `color` is
set. The intrinsics and the depth scale (metres per unit) are the device's own; the visual preset
is set where the sensor has the option. A capture waits `settle_s` (the robot still), drops the
frames that came before, takes `frames` frames, applies the filters asked for (librealsense's
spatial, temporal and hole-filling, in that order) and averages them pixel by pixel over the
frames with a return. X_WS = X_WB X_BE X_ES with the robot's reported X_BE at the capture.
Depth and colour are two cameras: the colour image is not aligned to the depth (the calibration
uses the colour camera's own intrinsics; the depth-to-colour extrinsics are the device's).
"""

from __future__ import annotations

import logging
import math
import time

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
                         f"{', '.join(sorted(set(found))) or 'none'}); see sensor.width/height and hardware.realsense.fps")


class RealSenseCamera:
    """A RealSense as the flange's Camera (module docstring).

    Args:
        device: a pyrealsense2 device (camera, software device, playback).
        width, height: the depth (and colour) size, pixels (the scenario's sensor).
        config: the scenario's `hardware.realsense`.
        robot: the Robot whose reported X_BE places each capture.
        X_WB: the robot base in the world; X_ES: the sensor (depth optical frame) on the flange.
    """

    def __init__(self, device, width: int, height: int, config: RealSenseConfig, robot: Robot,
                 X_WB: RigidTransform, X_ES: RigidTransform):
        import pyrealsense2 as rs

        self._rs, self._config, self._robot, self._X_WB, self._X_ES = rs, config, robot, X_WB, X_ES
        sensors = list(device.query_sensors())
        depth = next((s for s in sensors if any(p.stream_type() == rs.stream.depth for p in s.get_stream_profiles())),
                     None)
        if depth is None:
            raise RealSenseError("the RealSense has no depth sensor")
        self._depth_sensor = depth
        self._depth_profile = _profile(depth, rs.stream.depth, rs.format.z16, width, height, config.fps, "depth")
        self.intrinsics = intrinsics_of(self._depth_profile)
        # The device's metres per unit (each frame carries its own too, which the capture uses).
        self.depth_scale_m = float(depth.get_option(rs.option.depth_units)) if depth.supports(rs.option.depth_units) else math.nan
        if depth.supports(rs.option.visual_preset) and not depth.is_option_read_only(rs.option.visual_preset):
            preset = getattr(rs.rs400_visual_preset, config.visual_preset)
            depth.set_option(rs.option.visual_preset, float(preset))
        self._filters = [f for f, on in ((rs.spatial_filter(), config.spatial), (rs.temporal_filter(), config.temporal),
                                         (rs.hole_filling_filter(), config.hole_filling)) if on]
        self._color_sensor = self._color_profile = None
        self.color_intrinsics = None
        if config.color:
            color = next((s for s in sensors if any(p.stream_type() == rs.stream.color for p in s.get_stream_profiles())),
                         None)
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
        _log.info("RealSense %s: depth %dx%d at %d fps, %.6g m per unit, preset %s%s", self.name(device), width, height,
                  config.fps, self.depth_scale_m, config.visual_preset, ", colour" if self._color_queue else "")

    @staticmethod
    def name(device) -> str:
        import pyrealsense2 as rs

        info = [device.get_info(i) if device.supports(i) else "" for i in (rs.camera_info.name, rs.camera_info.serial_number)]
        return " ".join(part for part in info if part)

    @classmethod
    def open(cls, serial: str, sensor, config: RealSenseConfig, robot: Robot, X_WB: RigidTransform,
             X_ES: RigidTransform, context=None) -> "RealSenseCamera":
        """The connected device of that serial ("" : the only one).

        Raises:
            RealSenseError: no device of that serial (naming those found), none, or several and no serial.
        """
        import pyrealsense2 as rs

        context = context or rs.context()
        devices = {d.get_info(rs.camera_info.serial_number): d for d in context.query_devices()}
        found = ", ".join(sorted(devices)) or "none"
        if serial and serial not in devices:
            raise RealSenseError(f"--camera realsense:{serial}: no RealSense with that serial is connected (found: {found})")
        if not serial and len(devices) != 1:
            raise RealSenseError(f"--camera realsense: {'no RealSense is connected' if not devices else 'several are connected'}"
                                 f" (found: {found}); name one with realsense:SERIAL")
        device = devices[serial or next(iter(devices))]
        return cls(device, int(sensor.resolved("width")), int(sensor.resolved("height")), config, robot, X_WB, X_ES)

    def close(self) -> None:
        """Stops and closes the streams."""
        for sensor in (self._depth_sensor, self._color_sensor):
            if sensor is not None:
                try:
                    sensor.stop()
                    sensor.close()
                except RuntimeError:
                    pass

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
        frames = self._fresh(self._depth_queue, self._config.frames)
        total = np.zeros((self.intrinsics.height, self.intrinsics.width))
        count = np.zeros_like(total)
        for frame in frames:
            for f in self._filters:
                frame = f.process(frame)
            frame = frame.as_depth_frame()
            units = np.asanyarray(frame.get_data()).astype(float)
            self.depth_scale_m = float(frame.get_units())
            total += units
            count += units > 0
        depth = np.where(count > 0, total / np.maximum(count, 1) * self.depth_scale_m, 0.0).astype(np.float32)
        color = None
        if self._color_queue is not None:
            (frame,) = self._fresh(self._color_queue, 1)
            color = np.array(np.asanyarray(frame.as_video_frame().get_data()), dtype=np.uint8)
        return Capture(depth, self.intrinsics, X_WS, color, self.color_intrinsics if color is not None else None)
