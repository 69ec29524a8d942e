"""Calibration files: the result, and recorded calibration data. A `load_*`/`save_*` pair each.

The calibration file's format (YAML, `CalibrationFile`: X_ES and the residuals of every method)
is `io.calibration_file` (its loaders take the error to raise: CalibrationError here), the robot
poses CSV's `io.robot_poses_csv`; here are the calibration's side of them (`calibration_file` of a
result) and the intrinsics file.

Recorded data, one folder per run (what `save_recorded` writes and `load_recorded` reads):

    images/<name>.png      the colour images (RGB, 8 bit; grey is accepted)
    robot_poses.csv        one line per image: image,x,y,z,qx,qy,qz,qw, the pose X_BE of the end
                           effector (panda_link8) in the robot base (panda_link0), metres and a
                           unit quaternion; the image column names a file in images/
    intrinsics.yaml        the colour camera (`IntrinsicsFile`): width, height, fx, fy, cx, cy
                           (pixels), distortion (OpenCV k1, k2, p1, p2, k3) and X_SC, the colour
                           camera in the depth frame (equation 5.3's factory transform)

All outputs are written atomically. Bad input raises CalibrationError naming the file, the line
or field, and what to change.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform

from bestview_drake.calibration.detection import CameraIntrinsics
from bestview_drake.calibration.observation import Observation
from bestview_drake.calibration.solve import CalibrationResult
from bestview_drake.errors import CalibrationError
from bestview_drake.geometry.poses import pose_error
from bestview_drake.geometry.transforms import schema_transform
from bestview_drake.io import robot_poses_csv
from bestview_drake.io.atomic import atomic_path, write_text_atomic
from bestview_drake.io.calibration_file import (  # noqa: F401 (the calibration's names for the file's parts)
    CalibrationFile,
    EstimateRecord,
    PoseRecord,
    pose_record,
    save_calibration,
)
from bestview_drake.io.robot_poses_csv import POSE_COLUMNS, save_robot_poses  # noqa: F401
from bestview_drake.io.typed_yaml import load_typed_yaml

IMAGES_DIR = "images"
ROBOT_POSES = "robot_poses.csv"
INTRINSICS = "intrinsics.yaml"


@dataclass
class IntrinsicsFile:
    """The colour camera of recorded data.

    Fields:
        width, height: image size, pixels.
        fx, fy, cx, cy: focal lengths and principal point, pixels (OpenCV: the centre of the
            top-left pixel is (0, 0)).
        distortion: OpenCV's (k1, k2, p1, p2, k3); zeros for none.
        X_SC: the colour camera C in the depth frame S (the factory transform of equation 5.3;
            identity when the colour image is the depth camera's, as in simulation).
    """

    width: int = 0
    height: int = 0
    fx: float = 0.0
    fy: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    distortion: list[float] = field(default_factory=lambda: [0.0] * 5)
    X_SC: Transform = field(default_factory=lambda: schema_transform(RigidTransform()))


def calibration_file(
    result: CalibrationResult, *, tag_id: int, tag_size_m: float, pixel_noise_px: float, seed: int,
    X_ES_true: RigidTransform | None = None,
) -> CalibrationFile:
    """The CalibrationFile of a result (with the errors against X_ES_true when given)."""

    def estimate_record(estimate) -> EstimateRecord:
        record = EstimateRecord(
            pose_record(estimate.X_ES), estimate.rms_translation_m, estimate.rms_rotation_deg,
            estimate.rms_reprojection_px,
        )
        if X_ES_true is not None:
            record.error_translation_m, record.error_rotation_deg = pose_error(estimate.X_ES, X_ES_true)
        return record

    refined = result.refined
    return CalibrationFile(
        X_ES=pose_record(result.X_ES),
        X_EC=pose_record(refined.X_EC),
        X_SC=pose_record(result.X_SC),
        X_BT=pose_record(refined.X_BT),
        residuals=estimate_record(refined),
        methods={name: estimate_record(e) for name, e in result.estimates.items()},
        used=list(result.used),
        skipped=list(result.skipped),
        tag_id=tag_id,
        tag_size_m=tag_size_m,
        pixel_noise_px=pixel_noise_px,
        seed=seed,
        X_ES_true=None if X_ES_true is None else pose_record(X_ES_true),
    )


def save_intrinsics(path: str | Path, intrinsics: CameraIntrinsics, X_SC: RigidTransform) -> Path:
    """Writes the intrinsics file of a camera atomically."""
    K = intrinsics.K
    record = IntrinsicsFile(
        intrinsics.width, intrinsics.height, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
        [float(v) for v in intrinsics.distortion], schema_transform(X_SC),
    )
    return write_text_atomic(path, yaml_dump_typed(record))


def load_intrinsics(path: str | Path) -> tuple[CameraIntrinsics, RigidTransform]:
    """(the camera, X_SC) from an intrinsics file; raises CalibrationError naming the file and field."""
    record = load_typed_yaml(path, IntrinsicsFile, error=CalibrationError, what="intrinsics file", reserved=())
    for name in ("width", "height", "fx", "fy"):
        if not getattr(record, name) > 0:
            raise CalibrationError(f"{path}: {name}: expected a value > 0, got {getattr(record, name)}")
    if len(record.distortion) not in (4, 5, 8, 12, 14):
        raise CalibrationError(f"{path}: distortion: expected OpenCV's 4, 5, 8, 12 or 14 coefficients, "
                               f"got {len(record.distortion)}")
    K = np.array([[record.fx, 0.0, record.cx], [0.0, record.fy, record.cy], [0.0, 0.0, 1.0]])
    camera = CameraIntrinsics(record.width, record.height, K, np.array(record.distortion, dtype=float))
    return camera, record.X_SC.GetDeterministicValue()


def save_recorded(directory: str | Path, observations: list[Observation], intrinsics: CameraIntrinsics,
                  X_SC: RigidTransform) -> Path:
    """Writes a recorded-data folder (images/, robot_poses.csv, intrinsics.yaml); returns it."""
    import cv2

    directory = Path(directory)
    (directory / IMAGES_DIR).mkdir(parents=True, exist_ok=True)
    names = []
    for observation in observations:
        name = f"{observation.name}.png"
        with atomic_path(directory / IMAGES_DIR / name) as tmp:
            if not cv2.imwrite(str(tmp), cv2.cvtColor(observation.image, cv2.COLOR_RGB2BGR)):
                raise OSError(f"could not write {directory / IMAGES_DIR / name}")
        names.append(name)
    save_intrinsics(directory / INTRINSICS, intrinsics, X_SC)
    save_robot_poses(directory / ROBOT_POSES, names, [o.X_BE for o in observations])
    return directory


def load_recorded(images_dir: str | Path, robot_poses: str | Path, intrinsics_file: str | Path
                  ) -> tuple[list[Observation], CameraIntrinsics, RigidTransform]:
    """(observations, camera, X_SC) from recorded files; the images in the CSV's order.

    Raises CalibrationError when a listed image is missing or unreadable, or its size is not the
    intrinsics' size.
    """
    import cv2

    images_dir = Path(images_dir)
    if not images_dir.is_dir():
        raise CalibrationError(f"{images_dir}: images folder not found")
    intrinsics, X_SC = load_intrinsics(intrinsics_file)
    observations = []
    for number, (name, X_BE) in enumerate(robot_poses_csv.load_robot_poses(robot_poses, CalibrationError), start=2):
        image_path = images_dir / name
        if not image_path.is_file():
            raise CalibrationError(f"{robot_poses}: line {number}: image '{name}' not found in {images_dir}")
        bgr = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
        if bgr is None or bgr.dtype != np.uint8:
            raise CalibrationError(f"{image_path}: not an 8-bit image OpenCV can read")
        if bgr.ndim == 2:
            image = bgr
        else:
            image = np.ascontiguousarray(cv2.cvtColor(bgr[:, :, :3], cv2.COLOR_BGR2RGB))
        if image.shape[:2] != (intrinsics.height, intrinsics.width):
            raise CalibrationError(
                f"{image_path}: image is {image.shape[1]}x{image.shape[0]} but {intrinsics_file} says "
                f"{intrinsics.width}x{intrinsics.height}; use the intrinsics of the camera mode that took the images"
            )
        observations.append(Observation(Path(name).stem, image, X_BE))
    if not observations:
        raise CalibrationError(f"{robot_poses}: no poses listed; expected one line per image")
    return observations, intrinsics, X_SC
