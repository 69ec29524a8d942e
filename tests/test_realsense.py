"""The RealSense driver through librealsense itself, no camera needed (issue 25).

The twin renders the demo cell's D415 frames; they are injected into a librealsense
`software_device` (a depth sensor with the twin's intrinsics and a depth unit of 0.1 mm, a
colour sensor), come back through the driver as a Capture, and are recorded to a `.bag` that
plays back through the same driver.
"""

import gc
import threading

import numpy as np
import pytest

from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario.hardware import RealSenseConfig

rs = pytest.importorskip("pyrealsense2")

DEPTH_UNITS_M = 0.0001


def _stream(kind, fmt, bpp, intrinsics, index):
    i = rs.intrinsics()
    i.width, i.height = intrinsics.width, intrinsics.height
    i.fx, i.fy, i.ppx, i.ppy = intrinsics.K[0, 0], intrinsics.K[1, 1], intrinsics.K[0, 2], intrinsics.K[1, 2]
    i.model, i.coeffs = rs.distortion.brown_conrady, [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = kind, index, index
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt, stream.intrinsics = (
        i.width, i.height, 30, bpp, fmt, i)
    return stream


class SoftwareD415:
    """A librealsense software device that streams one depth and one colour image at 30 Hz."""

    def __init__(self, depth_m, color, intrinsics):
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, "Intel RealSense D415 (software)")
        self.device.register_info(rs.camera_info.serial_number, "000000000415")
        self.depth_sensor = self.device.add_sensor("Stereo Module")
        self.depth_profile = self.depth_sensor.add_video_stream(_stream(rs.stream.depth, rs.format.z16, 2, intrinsics, 0))
        self.depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS_M)
        self.color_sensor = self.device.add_sensor("RGB Camera")
        self.color_profile = self.color_sensor.add_video_stream(_stream(rs.stream.color, rs.format.rgb8, 3, intrinsics, 1))
        self.units = np.round(np.nan_to_num(depth_m, posinf=0.0) / DEPTH_UNITS_M).astype(np.uint16)
        self.color = np.ascontiguousarray(color)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()

    def _run(self):
        number = 0
        while not self._stop.wait(1 / 30):
            number += 1
            for sensor, profile, pixels, bpp in ((self.depth_sensor, self.depth_profile, self.units, 2),
                                                 (self.color_sensor, self.color_profile, self.color, 3)):
                frame = rs.software_video_frame()
                frame.pixels, frame.stride, frame.bpp = pixels, pixels.shape[1] * bpp, bpp
                frame.timestamp, frame.frame_number = number * 1000 / 30, number
                frame.domain, frame.profile = rs.timestamp_domain.hardware_clock, profile.as_video_stream_profile()
                sensor.on_video_frame(frame)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5)


@pytest.fixture(scope="module")
def twin():
    from bestview_drake.twin.sim import SimCell

    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    cell = SimCell(scenario, 0.02, 1.0, color=True)
    return scenario, cell, cell.camera.capture()


def _camera(device, scenario, robot, **config):
    from bestview_drake.hardware.realsense import RealSenseCamera

    values = dict(settle_s=0.0, frames=2)
    values.update(config)
    return RealSenseCamera(device, int(scenario.sensor.resolved("width")), int(scenario.sensor.resolved("height")),
                           RealSenseConfig(**values), robot, pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES))


def _same_capture(a, b):
    assert a.depth.shape == b.depth.shape == (720, 1280)
    seen = b.depth > 0
    assert seen.sum() > 100_000 and np.array_equal(a.depth > 0, seen)
    assert np.max(np.abs(a.depth[seen] - b.depth[seen])) <= DEPTH_UNITS_M / 2 + 1e-6  # the z16 unit
    np.testing.assert_allclose(a.intrinsics.K, b.intrinsics.K, atol=1e-4)
    assert (a.intrinsics.width, a.intrinsics.height) == (b.intrinsics.width, b.intrinsics.height)
    np.testing.assert_allclose(a.X_WS.GetAsMatrix4(), b.X_WS.GetAsMatrix4(), atol=1e-12)
    assert np.array_equal(a.color, b.color)


def test_frames_injected_through_librealsense_come_back_as_the_twin_s_capture(twin, tmp_path):
    scenario, cell, rendered = twin
    device = SoftwareD415(rendered.depth, rendered.color, rendered.intrinsics)
    camera = _camera(device.device, scenario, cell.robot)
    device.start()
    try:
        capture = camera.capture()
        assert camera.depth_scale_m == pytest.approx(DEPTH_UNITS_M)
        _same_capture(capture, rendered)
        np.testing.assert_allclose(capture.p_WQ.mean(axis=0), rendered.p_WQ.mean(axis=0), atol=1e-4)
    finally:
        camera.close()
    # The hole-filling filter fills pixels without a return: fewer zeros than the twin's image.
    filled = _camera(device.device, scenario, cell.robot, hole_filling=True, color=False)
    try:
        holes = filled.capture()
        assert (holes.depth == 0).sum() < (rendered.depth == 0).sum() and holes.color is None
    finally:
        filled.close()
        device.stop()


def test_a_bag_recorded_from_the_device_plays_back_the_same_capture(twin, tmp_path):
    scenario, cell, rendered = twin
    device = SoftwareD415(rendered.depth, rendered.color, rendered.intrinsics)
    bag = tmp_path / "session.db3"  # librealsense 2.59 records ROS 2 bags (sqlite3)
    recorder = rs.recorder(str(bag), device.device)
    camera = _camera(recorder, scenario, cell.robot)
    device.start()
    try:
        recorded = camera.capture()
    finally:
        camera.close()
        device.stop()
    del camera, recorder  # the recorder closes its sqlite file when the last reference goes
    gc.collect()
    _same_capture(recorded, rendered)
    playback = rs.context().load_device(str(bag))
    replayed = _camera(playback, scenario, cell.robot)
    try:
        _same_capture(replayed.capture(), rendered)
    finally:
        replayed.close()


def test_a_serial_not_found_names_the_serials_found():
    from bestview_drake.hardware.realsense import RealSenseCamera, RealSenseError, connected_serials

    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    found = ", ".join(connected_serials()) or "none"
    with pytest.raises(RealSenseError, match=rf"^--camera realsense:9999999: no RealSense with that serial is connected "
                                             rf"\(found: {found}\)$"):
        RealSenseCamera.open("9999999", scenario.sensor, RealSenseConfig(), None, pose(scenario.robot.X_WB),
                             pose(scenario.sensor.X_ES))
