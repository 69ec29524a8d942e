"""The digital twin of a calibration: the planning model, the twin station and its images.

Two stations are built from one scenario, both with the tag board welded at X_WT
(`scenario.extra_models`):

- the planning model: the scenario as it is, the sensor at its sensor.X_ES (the analytic
  mounting, equation 4.5, by default). Inverse kinematics plans the poses on it, as the real
  robot's planner would;
- the twin: the same cell with the camera at the true mounting, X_ES_true X_SC, the colour
  camera's pose (equation 5.4 and 5.3). The twin renders the colour images at the planned joint
  angles, and gives X_BE by forward kinematics (the robot's kinematics are exact).

The calibration then sees only what a real one would: the images, X_BE and the intrinsics.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram

from bestview_drake.calibration.config import CalibrationConfig, schema_transform
from bestview_drake.calibration.detection import CameraIntrinsics
from bestview_drake.calibration.observation import Observation
from bestview_drake.calibration.poses import PlannedPose
from bestview_drake.calibration.target import board_sdf
from bestview_drake.config import FixedModelConfig, Scenario, pose
from bestview_drake.station.builder import camera_model
from bestview_drake.station.panda import END_EFFECTOR_LINK, default_cache_dir

_log = logging.getLogger(__name__)

BOARD_NAME = "calibration_board"


def planning_scenario(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None) -> Scenario:
    """The scenario with the tag board added (and, if set, the render size); the mounting as it is."""
    board = FixedModelConfig(
        name=BOARD_NAME,
        file=str(board_sdf(config.target.spec(), cache_dir or default_cache_dir())),
        X_WM=config.target.X_WT,
    )
    sensor = scenario.sensor
    if config.render_width is not None:
        sensor = dataclasses.replace(sensor, width=config.render_width)
    if config.render_height is not None:
        sensor = dataclasses.replace(sensor, height=config.render_height)
    return dataclasses.replace(scenario, sensor=sensor, extra_models=[*scenario.extra_models, board])


def twin_scenario(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None) -> Scenario:
    """The planning scenario with the camera at the true mounting X_ES_true X_SC (the colour frame)."""
    planning = planning_scenario(scenario, config, cache_dir)
    X_EC_true = pose(config.X_ES_true) @ pose(config.X_SC)
    sensor = dataclasses.replace(planning.sensor, X_ES=schema_transform(X_EC_true))
    return dataclasses.replace(planning, sensor=sensor)


def intrinsics_of(scenario: Scenario) -> CameraIntrinsics:
    """The station's colour camera intrinsics in OpenCV's convention (no distortion).

    The colour camera has the depth camera's K (`camera_model`), which is in OpenCV's convention:
    the station shifts the render camera's principal point for Drake's renderer.
    """
    camera = camera_model(scenario)
    return CameraIntrinsics.pinhole(camera.width, camera.height, np.array(camera.K, dtype=float))


def observe(twin: Diagram, X_WB: RigidTransform, poses: list[PlannedPose]) -> list[Observation]:
    """Renders the twin's colour image and reads X_BE at each pose's joint angles.

    Args:
        twin: the twin station (`make_station(twin_scenario(...))`).
        X_WB: the robot base pose in the world.
        poses: the planned poses (their q).
    """
    plant = twin.GetSubsystemByName("plant")
    context = twin.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    panda = plant.GetModelInstanceByName("panda")
    link8 = plant.GetBodyByName(END_EFFECTOR_LINK).body_frame()
    color = twin.GetOutputPort("camera.color_image")
    X_BW = X_WB.inverse()
    observations = []
    for planned in poses:
        plant.SetPositions(plant_context, panda, planned.q)
        image = np.array(color.Eval(context).data[:, :, :3])
        observations.append(Observation(planned.name, image, X_BW @ link8.CalcPoseInWorld(plant_context)))
    _log.info("rendered %d calibration images", len(observations))
    return observations
