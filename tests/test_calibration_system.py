"""The Calibrator and EndEffectorPose LeafSystems: ports, captures, and inside a Diagram."""


import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageRgba8U

from bestview_drake.calibration.detection import detect_tag
from bestview_drake.seeds import rng_for_image
from bestview_drake.calibration.simulation import twin_cell
from bestview_drake.calibration.solve import HandEyeSample, calibrate
from bestview_drake.calibration.workflow import calibrate_observations, calibration_cores, simulate_observations
from bestview_drake.errors import CalibrationError
from bestview_drake.geometry.poses import pose_error
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario import overlay_of
from bestview_drake.scenario.calibration import calibration_settings
from bestview_drake.systems.calibrator import Calibrator, EndEffectorPose

# Small and quick: 6 poses at 640 x 360; these tests check the systems, not the accuracy.
CONFIG = calibration_settings([overlay_of({"render_width": 640, "render_height": 360, "poses.num_poses": 6})])


@pytest.fixture(scope="module")
def scenario(demo_yaml):
    return load_scenario(demo_yaml)


@pytest.fixture(scope="module")
def simulated(scenario):
    return simulate_observations(scenario, CONFIG)


def _calibrator(simulated) -> Calibrator:
    detect, solve = calibration_cores(simulated.intrinsics, CONFIG, pose(CONFIG.X_SC))
    return Calibrator(simulated.intrinsics.width, simulated.intrinsics.height, detect, solve, label="tag 0")


def _rgba(image: np.ndarray) -> ImageRgba8U:
    result = ImageRgba8U(image.shape[1], image.shape[0])
    result.mutable_data[:, :, :3] = image
    result.mutable_data[:, :, 3] = 255
    return result


def test_detections_port_equals_the_pure_function(simulated):
    calibrator = _calibrator(simulated)
    context = calibrator.CreateDefaultContext()
    image = simulated.observations[0].image
    calibrator.GetInputPort("color_image").FixValue(context, _rgba(image))
    (detection,) = calibrator.GetOutputPort("detections").Eval(context)
    expected = detect_tag(image, simulated.intrinsics, 0, CONFIG.target.size_m, CONFIG.detection.pixel_noise_px,
                          rng_for_image(CONFIG.seed, image))
    np.testing.assert_allclose(detection.corners_px, expected.corners_px)
    np.testing.assert_allclose(detection.X_CT.GetAsMatrix4(), expected.X_CT.GetAsMatrix4())
    calibrator.GetInputPort("color_image").FixValue(context, _rgba(np.full_like(image, 128)))
    assert calibrator.GetOutputPort("detections").Eval(context) == ()


def test_captures_give_the_workflows_calibration(simulated, caplog):
    calibrator = _calibrator(simulated)
    context = calibrator.CreateDefaultContext()
    image_port, pose_port = calibrator.GetInputPort("color_image"), calibrator.GetInputPort("X_BE")
    calibration = calibrator.GetOutputPort("calibration")
    for index, observation in enumerate(simulated.observations):
        if index == 2:
            with pytest.raises(CalibrationError, match="only 2 usable poses"):
                calibration.Eval(context)
        image_port.FixValue(context, _rgba(observation.image))
        pose_port.FixValue(context, observation.X_BE)
        calibrator.ExecuteForcedEvents(context)
    image_port.FixValue(context, _rgba(np.full_like(simulated.observations[0].image, 128)))  # no tag
    calibrator.ExecuteForcedEvents(context)
    assert "not visible in image capture_006: skipped" in caplog.text
    result = calibration.Eval(context)
    # The pure cores: each image's detection with its X_BE, then the solve.
    samples = []
    for observation in simulated.observations:
        found = detect_tag(observation.image, simulated.intrinsics, CONFIG.target.tag_id, CONFIG.target.size_m,
                           CONFIG.detection.pixel_noise_px, rng_for_image(CONFIG.seed, observation.image))
        samples.append(HandEyeSample(observation.name, observation.X_BE, found.X_CT, found.corners_px))
    expected = calibrate(samples, simulated.intrinsics, CONFIG.target.size_m, pose(CONFIG.X_SC),
                         min_poses=CONFIG.solve.min_poses, min_rotation_deg=CONFIG.solve.min_rotation_deg)
    assert len(result.used) == 6 and result.skipped == ("capture_006",)
    np.testing.assert_allclose(result.X_ES.GetAsMatrix4(), expected.X_ES.GetAsMatrix4(), atol=1e-12)


def test_calibrator_in_a_diagram_with_the_twin(scenario, simulated):
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", twin_cell(scenario, CONFIG).station())
    plant = station.GetSubsystemByName("plant")
    panda = plant.GetModelInstanceByName("panda")
    ee = builder.AddNamedSystem("ee_pose", EndEffectorPose(plant, panda))
    calibrator = builder.AddNamedSystem("calibrator", _calibrator(simulated))
    builder.Connect(station.GetOutputPort("panda.state"), ee.GetInputPort("state"))
    builder.Connect(station.GetOutputPort("camera.color_image"), calibrator.GetInputPort("color_image"))
    builder.Connect(ee.GetOutputPort("X_BE"), calibrator.GetInputPort("X_BE"))
    builder.ExportOutput(calibrator.GetOutputPort("calibration"), "calibrator.calibration")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for planned, observation in zip(simulated.planned, simulated.observations):
        plant.SetPositions(plant_context, panda, planned.q)
        X_BE = ee.GetOutputPort("X_BE").Eval(ee.GetMyContextFromRoot(context))
        assert pose_error(X_BE, observation.X_BE)[0] < 1e-12
        diagram.ExecuteForcedEvents(context)
    result = diagram.GetOutputPort("calibrator.calibration").Eval(context)
    expected = calibrate_observations(simulated.observations, simulated.intrinsics, CONFIG, pose(CONFIG.X_SC))
    dp, dr = pose_error(result.X_ES, expected.X_ES)
    assert dp < 1e-9 and dr < 1e-7
