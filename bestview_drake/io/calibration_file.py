"""The calibration file (YAML): the hand-eye calibration's result. `load_calibration` / `save_calibration`.

It holds the end-effector-to-sensor transform X_ES as a translation (metres) and a quaternion (x,
y, z, w), the layout of equation 5.4, with the residuals of every method (`bestview calibrate`
writes it from a `calibration.solve.CalibrationResult`, `calibration.io.calibration_file`). A
scenario points to it with `sensor.calibration_file` and a truth file with
`errors.mounting.calibration_file`; X_ES then comes from the file (`load_calibrated_X_ES`).

Written atomically. Bad input raises `error` (the caller's BestviewError subclass) naming the file
and the field.
"""

import typing
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.geometry.transforms import xyz_quat
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.io.robot_poses_csv import xyz_quat_pose
from bestview_drake.io.typed_yaml import load_typed_yaml


@dataclass
class PoseRecord:
    """A pose as in equation 5.4: translation (x, y, z) in metres, unit quaternion (x, y, z, w)."""

    translation: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    quaternion_xyzw: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0])


@dataclass
class EstimateRecord:
    """One method's X_ES and residuals (see solve.Estimate); errors against the truth in simulation."""

    X_ES: PoseRecord = field(default_factory=PoseRecord)
    rms_translation_m: float = 0.0
    rms_rotation_deg: float = 0.0
    rms_reprojection_px: float = 0.0
    error_translation_m: typing.Optional[float] = None
    error_rotation_deg: typing.Optional[float] = None


@dataclass
class CalibrationFile:
    """A calibration result.

    Fields:
        X_ES: the sensor (depth optical) frame S in the end effector E (panda_link8): the value
            a scenario's sensor.calibration_file gives to sensor.X_ES.
        method: which estimate X_ES is ("refined").
        X_EC: the colour camera C in E, as solved; X_ES = X_EC X_SC^-1 (equation 5.3).
        X_SC: the factory transform used.
        X_BT: the tag in the robot base, as estimated.
        residuals: the chosen estimate's residuals.
        methods: every method's estimate, by name.
        used, skipped: the images used, and those where the tag was not seen.
        tag_id, tag_size_m: the tag.
        pixel_noise_px, seed: the simulated corner noise and its seed (0 for real data).
        X_ES_true: the twin's true mounting, in simulation only.
    """

    X_ES: PoseRecord = field(default_factory=PoseRecord)
    method: str = "refined"  # calibration.solve.REFINED
    X_EC: PoseRecord = field(default_factory=PoseRecord)
    X_SC: PoseRecord = field(default_factory=PoseRecord)
    X_BT: PoseRecord = field(default_factory=PoseRecord)
    residuals: EstimateRecord = field(default_factory=EstimateRecord)
    methods: dict[str, EstimateRecord] = field(default_factory=dict)
    used: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    tag_id: int = 0
    tag_size_m: float = 0.0
    pixel_noise_px: float = 0.0
    seed: int = 0
    X_ES_true: typing.Optional[PoseRecord] = None


def pose_record(X: RigidTransform) -> PoseRecord:
    """The PoseRecord of a pose (quaternion with w >= 0)."""
    xyzw = xyz_quat(X)[3:]
    xyzw = -xyzw if xyzw[3] < 0 else xyzw
    return PoseRecord([float(v) for v in X.translation()], [float(v) for v in xyzw])


def record_pose(record: PoseRecord, where: str = "pose", error: type = BestviewError) -> RigidTransform:
    """The RigidTransform of a PoseRecord; raises `error` for a malformed one."""
    return xyz_quat_pose(record.translation, record.quaternion_xyzw, where, error)


def save_calibration(path: str | Path, calibration: CalibrationFile) -> Path:
    """Writes a calibration file (YAML) atomically."""
    header = (
        "# Hand-eye calibration (bestview calibrate): X_ES is the pose of the sensor (depth optical)\n"
        "# frame S in the end effector E (panda_link8), translation in metres, quaternion (x, y, z, w).\n"
        "# A scenario uses it with sensor: {calibration_file: <this file>}.\n"
    )
    return write_text_atomic(path, header + yaml_dump_typed(calibration))


def load_calibration(path: str | Path, error: type = BestviewError) -> CalibrationFile:
    """Reads a calibration file; raises `error` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: calibration file not found (write one with `bestview calibrate`)")
    calibration = load_typed_yaml(path, CalibrationFile, error=error, reserved=())
    record_pose(calibration.X_ES, f"{path}: X_ES", error)
    return calibration


def load_calibrated_X_ES(path: str | Path, error: type = BestviewError) -> RigidTransform:
    """X_ES from a calibration file; raises `error` naming the file."""
    return record_pose(load_calibration(path, error).X_ES, f"{path}: X_ES", error)
