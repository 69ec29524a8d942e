"""The RealSense driver through librealsense itself, no camera needed (issue 25).

The twin renders the demo cell's D415 frames; they are injected into a librealsense
`software_device` (a depth sensor with the twin's intrinsics and a depth unit of 0.1 mm, a
colour sensor), come back through the driver as a Capture, and are recorded by librealsense's
recorder (a ROS 2 .db3 in 2.59) that plays back through `rs.config.enable_device_from_file`.
A whole inspection's captures go the same way and its replay from the recording gives the twin's
verdict.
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
    """A librealsense software device that streams one depth and one colour image at 30 Hz
    (depth alone with_color=False)."""

    def __init__(self, depth_m, color, intrinsics, with_color=True):
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, "Intel RealSense D415 (software)")
        self.device.register_info(rs.camera_info.serial_number, "000000000415")
        self.depth_sensor = self.device.add_sensor("Stereo Module")
        self.depth_profile = self.depth_sensor.add_video_stream(_stream(rs.stream.depth, rs.format.z16, 2, intrinsics, 0))
        self.depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS_M)
        self.color_sensor = self.color_profile = None
        if with_color:
            self.color_sensor = self.device.add_sensor("RGB Camera")
            self.color_profile = self.color_sensor.add_video_stream(_stream(rs.stream.color, rs.format.rgb8, 3, intrinsics, 1))
        self._images = self._pixels(depth_m, color)
        self._shown = threading.Condition()
        self._generation = self._sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    @staticmethod
    def _pixels(depth_m, color):
        units = np.round(np.nan_to_num(depth_m, posinf=0.0) / DEPTH_UNITS_M).astype(np.uint16)
        return units, None if color is None else np.ascontiguousarray(color)

    def show(self, depth_m, color):
        """From now on the device streams these images: returns once a frame of them was sent
        (every frame sent after that is of them)."""
        with self._shown:
            self._images = self._pixels(depth_m, color)
            self._generation += 1
            self._shown.wait_for(lambda: self._sent >= self._generation, timeout=5)

    def start(self):
        self._thread.start()

    def _run(self):
        number = 0
        while not self._stop.wait(1 / 30):
            number += 1
            with self._shown:
                (units, color), generation = self._images, self._generation
            for sensor, profile, pixels, bpp in ((self.depth_sensor, self.depth_profile, units, 2),
                                                 (self.color_sensor, self.color_profile, color, 3)):
                if sensor is None:
                    continue
                frame = rs.software_video_frame()
                frame.pixels, frame.stride, frame.bpp = pixels, pixels.shape[1] * bpp, bpp
                frame.timestamp, frame.frame_number = number * 1000 / 30, number
                frame.domain, frame.profile = rs.timestamp_domain.hardware_clock, profile.as_video_stream_profile()
                sensor.on_video_frame(frame)
            with self._shown:
                self._sent = generation
                self._shown.notify_all()

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=5)


@pytest.fixture(scope="module")
def twin():
    from bestview_drake.twin.sim import SimCell

    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    cell = SimCell(scenario, 0.02, 1.0, color=True)
    return scenario, cell, cell.camera.capture()


def _camera(device, scenario, robot, record_to=None, **config):
    from bestview_drake.hardware.realsense import RealSenseCamera

    values = dict(settle_s=0.0, frames=2)
    values.update(config)
    return RealSenseCamera(device, int(scenario.sensor.resolved("width")), int(scenario.sensor.resolved("height")),
                           RealSenseConfig(**values), robot, pose(scenario.robot.X_WB), pose(scenario.sensor.X_ES),
                           record_to)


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


def test_a_recording_of_the_device_plays_back_through_enable_device_from_file(twin, tmp_path):
    from bestview_drake.hardware.realsense import RealSenseError, RealSenseRecording

    scenario, cell, rendered = twin
    device = SoftwareD415(rendered.depth, rendered.color, rendered.intrinsics)
    bag = tmp_path / "session.db3"  # librealsense 2.59 records ROS 2 bags (sqlite3)
    camera = _camera(device.device, scenario, cell.robot, record_to=bag, spatial=True)
    device.start()
    try:
        recorded = camera.capture()
        step = camera.recording_step()
    finally:
        camera.close()
        device.stop()
    del camera  # the recorder closes its sqlite file when the last reference goes
    gc.collect()
    assert step["file"] == str(bag) and len(step["depth_frames"]) == 2 and step["filters"] == ["spatial"]
    # The frames the capture took, and only around them (the recorder paused between captures).
    playback = RealSenseRecording(bag, step["depth_frames"], [step["color_frame"]])
    depth = playback.depth(step["depth_frames"], step["filters"])
    assert np.array_equal(depth, recorded.depth)  # the spatial filter again on the same frames: the same image
    unfiltered = playback.depth(step["depth_frames"], [])
    assert not np.array_equal(unfiltered, recorded.depth)
    seen = rendered.depth > 0
    assert np.max(np.abs(unfiltered[seen] - rendered.depth[seen])) <= DEPTH_UNITS_M / 2 + 1e-6
    assert np.array_equal(playback.color(step["color_frame"]), rendered.color)
    np.testing.assert_allclose(playback.intrinsics.K, rendered.intrinsics.K, atol=1e-4)
    with pytest.raises(RealSenseError, match=r"session.db3: depth frames \[100000\] are not in the recording"):
        RealSenseRecording(bag, [100000], [])
    # librealsense's own playback of the same file (rs.context().load_device) through the driver.
    replayed = _camera(rs.context().load_device(str(bag)), scenario, cell.robot, spatial=True)
    try:
        _same_capture(replayed.capture(), recorded)
    finally:
        replayed.close()


class TwinFedCamera:
    """A Camera: the twin renders at its robot's joints, the images go through the software
    device, the RealSense driver captures them (recording into its .db3)."""

    def __init__(self, twin_camera, device, camera):
        self._twin, self._device, self.realsense = twin_camera, device, camera

    def capture(self):
        rendered = self._twin.capture()
        self._device.show(rendered.depth, None)
        return self.realsense.capture()

    def recording_step(self):
        return self.realsense.recording_step()


def test_an_inspection_replayed_from_a_realsense_recording_gives_the_twin_s_verdict(tmp_path):
    import shutil

    from bestview_drake.cli import main
    from bestview_drake.hardware.realsense import REALSENSE_RECORDING
    from bestview_drake.hardware.record import MANIFEST, Recording
    from bestview_drake.online.manual_plan import write_manual_plan
    from bestview_drake.online.run import inspect_cell, inspection_config
    from bestview_drake.online.verdict_file import load_verdict_json
    from bestview_drake.scenario import dump_scenario
    from bestview_drake.twin.cell import real_cell
    from bestview_drake.twin.sim import SimCell
    from bestview_drake.twin.truth import load_truth
    import json

    scenario = load_scenario(SCENES_DIR / "demo.yaml", [{"inspection": {"scan": {"waypoints": []},
                                                                         "motion": {"time_limit_s": 3.0}}}])
    scenario_file = tmp_path / "demo.yaml"
    scenario_file.write_text(dump_scenario(scenario))
    scenario = load_scenario(scenario_file)
    plan = write_manual_plan(scenario, [(55, 244, 0.30), (55, 264, 0.29)], tmp_path / "plan").parent
    truth = tmp_path / "truth.yaml"  # the demo part 5 mm and 3 deg off: a fail
    truth.write_text("part_X_WP:\n  translation: [0.503, 0.016, 0.0205]\n  rotation: !Rpy {deg: [0.0, 0.0, 33.0]}\n")
    assert main(["inspect", str(scenario_file), "--plan", str(plan), "--truth", str(truth), "--no-meshcat",
                 "--out", str(tmp_path / "twin")]) == 1
    twin = load_verdict_json(tmp_path / "twin" / "verdict.json")
    # The same cell, its captures through librealsense (the software device, the driver, its recorder).
    motion = inspection_config(scenario).motion
    cell = SimCell(real_cell(scenario, load_truth(truth)), motion.resolution_rad, motion.speed_rad_s)
    first = cell.camera.capture()
    device = SoftwareD415(first.depth, None, first.intrinsics, with_color=False)
    folder = tmp_path / "rec"
    camera = _camera(device.device, scenario, cell.robot, record_to=folder / REALSENSE_RECORDING, color=False)
    device.start()
    try:
        with Recording(folder, cell.robot, TwinFedCamera(cell.camera, device, camera)) as recording:
            live = inspect_cell(scenario, plan, recording.robot, recording.camera)
    finally:
        camera.close()
        device.stop()
    del camera, recording
    gc.collect()
    assert live.inspection.verdict.status == "fail"
    captures = [s for s in json.loads((folder / MANIFEST).read_text())["steps"] if s["step"] == "capture"]
    assert captures and all(s["realsense"]["file"] == REALSENSE_RECORDING for s in captures)
    shutil.rmtree(folder / "frames")  # the replay takes the images from the librealsense recording alone
    assert main(["inspect", str(scenario_file), "--plan", str(plan), "--replay", str(folder), "--no-meshcat",
                 "--out", str(tmp_path / "replay")]) == 1
    replay = load_verdict_json(tmp_path / "replay" / "verdict.json")
    assert replay.status == twin.status == "fail"
    # The depth's 0.1 mm unit is all that differs.
    assert replay.deviation.distance_mm == pytest.approx(twin.deviation.distance_mm, abs=0.1)
    assert replay.deviation.angle_deg == pytest.approx(twin.deviation.angle_deg, abs=0.05)


def test_a_serial_not_found_names_the_serials_found():
    from bestview_drake.hardware.realsense import RealSenseCamera, RealSenseError, connected_serials

    scenario = load_scenario(SCENES_DIR / "demo.yaml")
    found = ", ".join(connected_serials()) or "none"
    with pytest.raises(RealSenseError, match=rf"^--camera realsense:9999999: no RealSense with that serial is connected "
                                             rf"\(found: {found}\)$"):
        RealSenseCamera.open("9999999", scenario.sensor, RealSenseConfig(), None, pose(scenario.robot.X_WB),
                             pose(scenario.sensor.X_ES))
