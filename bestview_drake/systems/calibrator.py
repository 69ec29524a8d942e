"""LeafSystems of the hand-eye calibration: the end-effector pose, and the Calibrator.

The Calibrator wraps `calibration.detection` and `calibration.solve`: it detects the tag in the
current colour image and, at each capture, records the detection with the current end-effector
pose in its abstract state; its `calibration` output solves AX = XB from the captures. It is the
loop of `bestview calibrate` (`calibration.workflow.calibration_diagram`), whether the images come
from a cell's Camera (the twin, a replay) or from recorded files.
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from bestview_drake.calibration.detection import CameraIntrinsics, TagDetection, detect_tag, rng_for_image
from bestview_drake.calibration.solve import HandEyeSample, calibrate

_log = logging.getLogger(__name__)


class EndEffectorPose(LeafSystem):
    """X_BE, the pose of a frame E in the robot base B, from the robot's state (forward kinematics).

    Args:
        plant: the station's finalized plant (only read).
        model_instance: the robot's instance; the input is its state [q, v].
        base_frame, end_effector_frame: names of B (e.g. "panda_link0") and E ("panda_link8").

    Ports: input `state` (vector), output `X_BE` (RigidTransform).
    """

    def __init__(self, plant: MultibodyPlant, model_instance, base_frame: str = "panda_link0",
                 end_effector_frame: str = "panda_link8"):
        super().__init__()
        self._plant, self._instance = plant, model_instance
        self._B = plant.GetFrameByName(base_frame, model_instance)
        self._E = plant.GetFrameByName(end_effector_frame, model_instance)
        n = plant.num_positions(model_instance) + plant.num_velocities(model_instance)
        self._state = self.DeclareVectorInputPort("state", n)
        self._X_BE = self.DeclareAbstractOutputPort("X_BE", lambda: AbstractValue.Make(RigidTransform()), self._calc)

    def _calc(self, context, output):
        plant_context = self._plant.CreateDefaultContext()  # a scratch context: the output depends on the input only
        q = self._state.Eval(context)[: self._plant.num_positions(self._instance)]
        self._plant.SetPositions(plant_context, self._instance, q)
        output.set_value(self._E.CalcPose(plant_context, self._B))


class Calibrator(LeafSystem):
    """Detects the AprilTag, captures (X_BE, detection) pairs, and solves the sensor mounting.

    Args:
        intrinsics: the colour camera's.
        tag_id, tag_size_m: the tag36h11 id and the side of its black square, metres.
        X_SC: the colour camera C in the sensor frame S (equation 5.3); identity in simulation.
        pixel_noise_px: simulated noise on each corner coordinate, pixels (seeded by `seed` and
            the image, as in `calibration.workflow`).
        min_poses, min_rotation_deg: see `solve.check_samples`.
        seed: the noise's seed.

    Ports:
        inputs: `color_image` (ImageRgba8U), `X_BE` (RigidTransform, end effector in the base),
            `name` (str, optional: the capture's name, e.g. its image file's stem; default
            capture_NNN).
        outputs: `detections` (tuple of TagDetection in the current image; empty when the tag is
            not seen), `calibration` (CalibrationResult from the captures; evaluating it raises
            CalibrationError while they are too few or too similar).

    Capture with a forced unrestricted update (`ExecuteForcedEvents` on the system or a diagram
    holding it): the current detection and X_BE are appended to the abstract state; an image
    without the tag is skipped with a warning and listed in the result's `skipped`.
    """

    def __init__(self, intrinsics: CameraIntrinsics, tag_id: int, tag_size_m: float,
                 X_SC: RigidTransform = RigidTransform(), *, pixel_noise_px: float = 0.0,
                 min_poses: int = 3, min_rotation_deg: float = 5.0, seed: int = 0):
        super().__init__()
        self._intrinsics, self._tag_id, self._size = intrinsics, tag_id, tag_size_m
        self._X_SC, self._noise, self._seed = X_SC, pixel_noise_px, seed
        self._min_poses, self._min_rotation_deg = min_poses, min_rotation_deg
        self._image = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(intrinsics.width, intrinsics.height)))
        self._X_BE = self.DeclareAbstractInputPort("X_BE", AbstractValue.Make(RigidTransform()))
        self._name = self.DeclareAbstractInputPort("name", AbstractValue.Make(""))
        # State: (samples, skipped names), both tuples.
        self._captures = self.DeclareAbstractState(AbstractValue.Make(((), ())))
        self._detections = self.DeclareAbstractOutputPort(
            "detections", lambda: AbstractValue.Make(()), self._calc_detections,
            prerequisites_of_calc={self._image.ticket()})
        self._calibration = self.DeclareAbstractOutputPort(
            "calibration", lambda: AbstractValue.Make(()), self._calc_calibration,
            prerequisites_of_calc={self.abstract_state_ticket(self._captures)})
        self.DeclareForcedUnrestrictedUpdateEvent(self._capture)

    def _calc_detections(self, context, output):
        rgb = np.ascontiguousarray(self._image.Eval(context).data[:, :, :3])
        found = detect_tag(rgb, self._intrinsics, self._tag_id, self._size, self._noise, rng_for_image(self._seed, rgb))
        output.set_value(() if found is None else (found,))

    def _capture(self, context, state) -> EventStatus:
        samples, skipped = context.get_abstract_state(self._captures).get_value()
        name = self._name.Eval(context) if self._name.HasValue(context) else ""
        name = name or f"capture_{len(samples) + len(skipped):03d}"
        detections: tuple[TagDetection, ...] = self._detections.Eval(context)
        if detections:
            sample = HandEyeSample(name, self._X_BE.Eval(context), detections[0].X_CT, detections[0].corners_px)
            value = (samples + (sample,), skipped)
        else:
            _log.warning("tag %d not visible in image %s: skipped", self._tag_id, name)
            value = (samples, skipped + (name,))
        state.get_mutable_abstract_state(self._captures).set_value(value)
        return EventStatus.Succeeded()

    def _calc_calibration(self, context, output):
        samples, skipped = context.get_abstract_state(self._captures).get_value()
        output.set_value(calibrate(
            list(samples), self._intrinsics, self._size, self._X_SC, min_poses=self._min_poses,
            min_rotation_deg=self._min_rotation_deg, skipped=skipped))
