"""The digital twin of a calibration: the planning model, the twin cell and its images.

Two cells are built from one scenario, both with the tag board welded at X_WT
(`scenario.extra_models`):

- the planning model: the scenario as it is, the sensor at its sensor.X_ES (the analytic
  mounting, equation 4.5, by default). Inverse kinematics plans the poses on it, as the real
  robot's planner would;
- the twin (`twin_cell`, a `twin.cell.RealCell`): the same cell with the camera at the true
  mounting, X_ES_true X_SC, the colour camera's pose (equation 5.4 and 5.3), and the errors of
  an optional truth (joint offsets, the arm's kinematic errors; the truth's mounting offset is
  applied to config.X_ES_true). As a Robot and a Camera (`twin`, a `twin.sim.SimCell`), its arm
  is placed at each pose's planned joint angles (its links at those plus the joint offsets), the
  camera renders the colour image, and the robot reports X_BE by forward kinematics of its model.

`observe` takes the images through the Robot and Camera interfaces (`hardware.interfaces`): the
twin's, a replay of a recorded folder, or a driver's. The calibration then sees only what a real
one would: the images, X_BE and the intrinsics.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from bestview_drake.calibration.detection import CameraIntrinsics
from bestview_drake.calibration.observation import Observation
from bestview_drake.calibration.tag_views import PlannedPose
from bestview_drake.calibration.target import TagSpec, board_sdf
from bestview_drake.errors import CalibrationError
from bestview_drake.hardware.interfaces import Camera, Robot
from bestview_drake.scenario import FixedModelConfig, Scenario, pose
from bestview_drake.scenario.calibration import CalibrationConfig
from bestview_drake.station.builder import camera_model
from bestview_drake.station.panda import default_cache_dir
from bestview_drake.twin.cell import RealCell, real_cell
from bestview_drake.twin.sim import SimCell

_log = logging.getLogger(__name__)

BOARD_NAME = "calibration_board"
#: The twin's path resolution and speed: `move_to` places the arm at each pose (no motion is
#: planned between them), so they only set the simulated time step.
PLACE_RESOLUTION_RAD = 0.02
PLACE_SPEED_RAD_S = 1.0


def planning_scenario(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None) -> Scenario:
    """The scenario with the tag board added (and, if set, the render size); the mounting as it is."""
    board = FixedModelConfig(
        name=BOARD_NAME,
        file=str(board_sdf(TagSpec(tag_id=config.target.tag_id, size_m=config.target.size_m),
                           cache_dir or default_cache_dir())),
        X_WM=config.target.X_WT,
    )
    sensor = scenario.sensor
    if config.render_width is not None:
        sensor = dataclasses.replace(sensor, width=config.render_width)
    if config.render_height is not None:
        sensor = dataclasses.replace(sensor, height=config.render_height)
    return dataclasses.replace(scenario, sensor=sensor, extra_models=[*scenario.extra_models, board])


def twin_cell(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None, truth=None) -> RealCell:
    """The real cell of the calibration: the planning scenario with the colour camera at the true
    mounting X_ES_true X_SC, and the truth's errors (`twin.truth.TruthConfig`, optional)."""
    planning = planning_scenario(scenario, config, cache_dir)
    return real_cell(planning, truth, cache_dir, X_ES_base=pose(config.X_ES_true), X_SC=pose(config.X_SC))


def intrinsics_of(scenario: Scenario) -> CameraIntrinsics:
    """The station's colour camera intrinsics in OpenCV's convention (no distortion).

    The colour camera has the depth camera's K (`camera_model`), which is in OpenCV's convention:
    the station shifts the render camera's principal point for Drake's renderer.
    """
    camera = camera_model(scenario)
    return CameraIntrinsics.pinhole(camera.width, camera.height, np.array(camera.K, dtype=float))


def twin(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None, truth=None) -> SimCell:
    """The twin of the calibration as a Robot and a Camera (`twin.sim.SimCell`, colour on): its
    station is `twin_cell`'s, built once."""
    return SimCell(twin_cell(scenario, config, cache_dir, truth), PLACE_RESOLUTION_RAD, PLACE_SPEED_RAD_S, color=True)


def observe(robot: Robot, camera: Camera,
            poses: list[PlannedPose]) -> tuple[list[Observation], CameraIntrinsics | None]:
    """Moves to each pose's joint angles, captures the colour image and reads the X_BE the robot
    reports: (the observations, the colour camera's intrinsics, None without any).

    A pose where the robot stops (a protective stop) is left out with a warning.

    Args:
        robot, camera: the cell (`twin`, a replay, a driver).
        poses: the planned poses (their q: the joints commanded).

    Raises:
        CalibrationError: the camera gives no colour image.
    """
    observations, intrinsics = [], None
    for planned in poses:
        execution = robot.move_to(planned.q)
        if not execution.completed:
            _log.warning("%s: the robot stopped (%s); left out", planned.name, execution.reason)
            continue
        capture = camera.capture()
        if capture.color is None:
            raise CalibrationError(f"{planned.name}: the camera gave no colour image; the calibration needs one "
                                   "(the AprilTag is detected in colour)")
        intrinsics = intrinsics or capture.color_intrinsics
        observations.append(Observation(planned.name, capture.color, robot.X_BE()))
    _log.info("captured %d calibration images", len(observations))
    return observations, intrinsics
