"""LeafSystems of the hand-eye calibration: the end-effector pose, and the Calibrator.

The Calibrator is a thin system around the calibration's two pure cores, which it is given
(`calibration.workflow.calibration_cores`: `calibration.detection.detect_tag` and
`calibration.solve.calibrate`, bound to the settings): it detects the tag in the current colour
image and, at each capture, records the detection with the current end-effector pose in its
abstract state; its `calibration` output solves AX = XB from the captures. It is the loop of
`bestview calibrate` (`calibration.workflow.calibration_diagram`), whether the images come from a
cell's Camera (the twin, a replay) or from recorded files.
"""

from __future__ import annotations

import logging
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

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
        width, height: the colour image's size, pixels.
        detect: the tag's detection in an (H, W, 3) uint8 RGB image (an object with `X_CT`, the
            tag in the colour camera, and `corners_px`), or None where the tag is not seen; the
            core `calibration.detection.detect_tag`, its pixel noise seeded by the image.
        solve: (captures, skipped) -> the calibration: captures a tuple of (name, X_BE,
            detection), skipped the names of the images without the tag; raises (a
            CalibrationError) while they are too few or too similar; the core
            `calibration.solve.calibrate`. `calibration.workflow.calibration_cores` binds both
            to a calibration's settings.
        label: what the tag is called in the warning of an image without it.

    Ports:
        inputs: `color_image` (ImageRgba8U), `X_BE` (RigidTransform, end effector in the base),
            `name` (str, optional: the capture's name, e.g. its image file's stem; default
            capture_NNN).
        outputs: `detections` (tuple of the detections in the current image; empty when the tag
            is not seen), `calibration` (solve's result from the captures; evaluating it raises
            while they are too few or too similar).

    Capture with a forced unrestricted update (`ExecuteForcedEvents` on the system or a diagram
    holding it): the current detection and X_BE are appended to the abstract state; an image
    without the tag is skipped with a warning and listed in the result's `skipped`.
    """

    def __init__(self, width: int, height: int, detect: Callable[[np.ndarray], object],
                 solve: Callable[[tuple, tuple], object], *, label: str = "the tag"):
        super().__init__()
        self._detect, self._solve, self._label = detect, solve, label
        self._image = self.DeclareAbstractInputPort("color_image", AbstractValue.Make(ImageRgba8U(width, height)))
        self._X_BE = self.DeclareAbstractInputPort("X_BE", AbstractValue.Make(RigidTransform()))
        self._name = self.DeclareAbstractInputPort("name", AbstractValue.Make(""))
        # State: (captures: (name, X_BE, detection) each, skipped names), both tuples.
        self._captures = self.DeclareAbstractState(AbstractValue.Make(((), ())))
        self._detections = self.DeclareAbstractOutputPort(
            "detections", lambda: AbstractValue.Make(()), self._calc_detections,
            prerequisites_of_calc={self._image.ticket()})
        self._calibration = self.DeclareAbstractOutputPort(
            "calibration", lambda: AbstractValue.Make(()), self._calc_calibration,
            prerequisites_of_calc={self.abstract_state_ticket(self._captures)})
        self.DeclareForcedUnrestrictedUpdateEvent(self._capture)

    def _calc_detections(self, context, output):
        found = self._detect(np.ascontiguousarray(self._image.Eval(context).data[:, :, :3]))
        output.set_value(() if found is None else (found,))

    def _capture(self, context, state) -> EventStatus:
        captures, skipped = context.get_abstract_state(self._captures).get_value()
        name = self._name.Eval(context) if self._name.HasValue(context) else ""
        name = name or f"capture_{len(captures) + len(skipped):03d}"
        detections = self._detections.Eval(context)
        if detections:
            value = (captures + ((name, self._X_BE.Eval(context), detections[0]),), skipped)
        else:
            _log.warning("%s not visible in image %s: skipped", self._label, name)
            value = (captures, skipped + (name,))
        state.get_mutable_abstract_state(self._captures).set_value(value)
        return EventStatus.Succeeded()

    def _calc_calibration(self, context, output):
        captures, skipped = context.get_abstract_state(self._captures).get_value()
        output.set_value(self._solve(captures, skipped))
