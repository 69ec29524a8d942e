"""The calibration workflows: images and robot poses in, the mounting out.

    planned poses (IK on the planning model) ─► Robot.move_to, Camera.capture (twin, replay, driver)
                                                 │ colour image, X_BE per pose
    recorded files (`io.load_recorded`) ─────────┤
                                                 ▼
        calibration diagram:  camera.color_image, robot.X_BE, capture.name ─► Calibrator ─► calibrator.calibration

The loop lives once, in the Calibrator LeafSystem (`systems.calibrator`): each observation is fed
to the diagram's inputs and captured by a forced update (the detection with its X_BE, or a
skipped image, kept in the Context); the output solves AX = XB from the captures. Whether the
observations come from a cell (the twin's or a replay's Robot and Camera, `calibrate_cell`) or
from recorded files, on the same images, poses and settings they give the same result, because
the pixel noise is drawn from the seed and each image's content (`seeds.rng_for_image`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.sensors import ImageRgba8U

from bestview_drake.calibration.detection import CameraIntrinsics, detect_tag
from bestview_drake.calibration.observation import Observation
from bestview_drake.calibration.solve import CalibrationResult, HandEyeSample, calibrate
from bestview_drake.calibration.tag_views import PlannedPose, plan_poses
from bestview_drake.errors import CalibrationError
from bestview_drake.hardware.interfaces import Camera, Robot
from bestview_drake.lifetimes import owned
from bestview_drake.scenario import Scenario, pose
from bestview_drake.scenario.calibration import CalibrationConfig
from bestview_drake.seeds import rng_for_image
from bestview_drake.systems.calibrator import Calibrator

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Acquired:
    """A calibration's data from a cell.

    Fields:
        observations: the images and X_BE at each pose.
        intrinsics: the colour camera's.
        planned: the planned poses (camera pose on the planning model, joint angles).
        X_ES_true: the twin's true mounting; None for a replayed (or real) cell.
    """

    observations: list[Observation]
    intrinsics: CameraIntrinsics
    planned: list[PlannedPose]
    X_ES_true: RigidTransform | None = None


def calibration_cores(intrinsics: CameraIntrinsics, config: CalibrationConfig, X_SC: RigidTransform
                      ) -> tuple[Callable, Callable]:
    """The Calibrator's two cores bound to a calibration's settings: (detect, solve).

    detect(rgb) is `detection.detect_tag` (config.target, config.detection.pixel_noise_px, the
    noise drawn from config.seed and the image, `seeds.rng_for_image`); solve(captures,
    skipped) is `solve.calibrate` (config.solve) of the captures' (name, X_BE, detection).
    """
    target = config.target

    def detect(rgb: np.ndarray):
        return detect_tag(rgb, intrinsics, target.tag_id, target.size_m, config.detection.pixel_noise_px,
                          rng_for_image(config.seed, rgb))

    def solve(captures: tuple, skipped: tuple) -> CalibrationResult:
        samples = [HandEyeSample(name, X_BE, found.X_CT, found.corners_px) for name, X_BE, found in captures]
        return calibrate(samples, intrinsics, target.size_m, X_SC, min_poses=config.solve.min_poses,
                         min_rotation_deg=config.solve.min_rotation_deg, skipped=tuple(skipped))

    return detect, solve


def calibration_diagram(intrinsics: CameraIntrinsics, config: CalibrationConfig, X_SC: RigidTransform) -> Diagram:
    """The calibration's diagram: the Calibrator around `calibration_cores`, its inputs exported as
    `camera.color_image`, `robot.X_BE` and `capture.name`, its outputs as
    `calibrator.detections` and `calibrator.calibration`."""
    builder = DiagramBuilder()
    detect, solve = calibration_cores(intrinsics, config, X_SC)
    calibrator = builder.AddNamedSystem("calibrator", Calibrator(
        intrinsics.width, intrinsics.height, detect, solve, label=f"tag {config.target.tag_id}"))
    builder.ExportInput(calibrator.GetInputPort("color_image"), "camera.color_image")
    builder.ExportInput(calibrator.GetInputPort("X_BE"), "robot.X_BE")
    builder.ExportInput(calibrator.GetInputPort("name"), "capture.name")
    builder.ExportOutput(calibrator.GetOutputPort("detections"), "calibrator.detections")
    builder.ExportOutput(calibrator.GetOutputPort("calibration"), "calibrator.calibration")
    return owned(builder.Build())


def rgba_image(image: np.ndarray) -> ImageRgba8U:
    """An ImageRgba8U of an (H, W, 3) RGB or (H, W) grey uint8 image (alpha 255)."""
    image = np.asarray(image, dtype=np.uint8)
    rgb = np.repeat(image[:, :, None], 3, axis=2) if image.ndim == 2 else image[:, :, :3]
    result = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    result.mutable_data[:, :, :3] = rgb
    result.mutable_data[:, :, 3] = 255
    return result


def calibrate_observations(
    observations: list[Observation], intrinsics: CameraIntrinsics, config: CalibrationConfig,
    X_SC: RigidTransform,
) -> CalibrationResult:
    """Feeds the observations through the calibration diagram, then solves (its output).

    Raises:
        CalibrationError: fewer than config.solve.min_poses usable images, or too little rotation.
    """
    diagram = calibration_diagram(intrinsics, config, X_SC)
    context = diagram.CreateDefaultContext()
    image, X_BE, name = (diagram.GetInputPort(n) for n in ("camera.color_image", "robot.X_BE", "capture.name"))
    for observation in observations:
        image.FixValue(context, rgba_image(observation.image))
        X_BE.FixValue(context, observation.X_BE)
        name.FixValue(context, observation.name)
        diagram.ExecuteForcedEvents(context)
    return diagram.GetOutputPort("calibrator.calibration").Eval(context)


def plan_calibration(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None
                     ) -> tuple[list[PlannedPose], CameraIntrinsics]:
    """config.poses.num_poses poses around the tag, planned on the planning model (IK), and the
    colour camera's intrinsics there."""
    from bestview_drake.calibration.simulation import intrinsics_of, planning_scenario
    from bestview_drake.planning.reachability import reachability_checker

    planning = planning_scenario(scenario, config, cache_dir)
    checker = reachability_checker(planning, cache_dir)
    intrinsics = intrinsics_of(planning)
    planned = plan_poses(
        checker, pose(config.target.X_WT), config.target.size_m, intrinsics, pose(config.X_SC),
        config.poses, config.seed,
    )
    return planned, intrinsics


def acquire(scenario: Scenario, config: CalibrationConfig, robot: Robot, camera: Camera,
            cache_dir: Path | None = None) -> Acquired:
    """Plans the poses on the planning model and takes them on a cell (its Robot and Camera).

    Raises:
        CalibrationError: the camera's colour image is not the size the poses were planned for.
    """
    from bestview_drake.calibration.simulation import observe

    planned, planned_intrinsics = plan_calibration(scenario, config, cache_dir)
    observations, intrinsics = observe(robot, camera, planned)
    intrinsics = intrinsics or planned_intrinsics
    if (intrinsics.width, intrinsics.height) != (planned_intrinsics.width, planned_intrinsics.height):
        raise CalibrationError(
            f"the camera's colour images are {intrinsics.width} x {intrinsics.height} pixels; the poses were planned "
            f"for {planned_intrinsics.width} x {planned_intrinsics.height} "
            "(sensor.width, sensor.height or --render-size)")
    return Acquired(observations, intrinsics, planned)


def simulate_observations(scenario: Scenario, config: CalibrationConfig, cache_dir: Path | None = None,
                          truth=None, through: Callable | None = None) -> Acquired:
    """Plans config.poses.num_poses poses on the planning model and takes them on the twin.

    Args:
        truth: optional errors of the real cell (`twin.truth.TruthConfig`); its mounting offset
            applies to config.X_ES_true.
        through: optional (robot, camera) -> (robot, camera), the twin's interfaces as the poses
            are taken through them (`calibrate --record` wraps them in a recording).
    """
    from bestview_drake.calibration.simulation import twin

    cell = twin(scenario, config, cache_dir, truth)
    robot, camera = through(cell.robot, cell.camera) if through else (cell.robot, cell.camera)
    acquired = acquire(scenario, config, robot, camera, cache_dir)
    return Acquired(acquired.observations, acquired.intrinsics, acquired.planned, cell.cell.X_ES_true)
