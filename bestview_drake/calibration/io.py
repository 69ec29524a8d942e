"""Calibration files: the result, and recorded calibration data. A `load_*`/`save_*` pair each.

The calibration file (YAML, `CalibrationFile`) holds the end-effector-to-sensor transform X_ES
as a translation (metres) and a quaternion (x, y, z, w), the layout of equation 5.4, with the
residuals of every method. A scenario points to it with `sensor.calibration_file`; X_ES then
comes from the file (`load_calibrated_X_ES`).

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

import csv
import io
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.calibration.config import schema_transform
from bestview_drake.calibration.detection import CameraIntrinsics
from bestview_drake.calibration.errors import CalibrationError
from bestview_drake.calibration.observation import Observation
from bestview_drake.calibration.solve import REFINED, CalibrationResult, pose_error
from bestview_drake.io.atomic import atomic_path, write_text_atomic
from bestview_drake.io.typed_yaml import load_typed_yaml

POSE_COLUMNS = ("image", "x", "y", "z", "qx", "qy", "qz", "qw")
IMAGES_DIR = "images"
ROBOT_POSES = "robot_poses.csv"
INTRINSICS = "intrinsics.yaml"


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
    method: str = REFINED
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


def pose_record(X: RigidTransform) -> PoseRecord:
    """The PoseRecord of a pose (quaternion with w >= 0)."""
    q = X.rotation().ToQuaternion()
    xyzw = np.array([q.x(), q.y(), q.z(), q.w()])
    xyzw = -xyzw if xyzw[3] < 0 else xyzw
    return PoseRecord([float(v) for v in X.translation()], [float(v) for v in xyzw])


def record_pose(record: PoseRecord, where: str = "pose") -> RigidTransform:
    """The RigidTransform of a PoseRecord; raises CalibrationError for a malformed one."""
    return xyz_quat_pose(record.translation, record.quaternion_xyzw, where)


def xyz_quat_pose(translation, quaternion_xyzw, where: str = "pose") -> RigidTransform:
    """The pose of a translation (3,) in metres and a quaternion (x, y, z, w), normalised.

    Raises CalibrationError when the sizes are wrong, a value is not finite, or |q| is not 1
    within 1e-3."""
    p, q = np.asarray(translation, dtype=float), np.asarray(quaternion_xyzw, dtype=float)
    if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise CalibrationError(f"{where}: expected a translation [x, y, z] and a quaternion [qx, qy, qz, qw] of finite numbers")
    norm = np.linalg.norm(q)
    if abs(norm - 1.0) > 1e-3:
        raise CalibrationError(f"{where}: the quaternion (qx, qy, qz, qw) has norm {norm:.6f}; expected a unit quaternion")
    q = q / norm
    return RigidTransform(RotationMatrix(Quaternion(q[3], q[0], q[1], q[2])), p)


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


def save_calibration(path: str | Path, calibration: CalibrationFile) -> Path:
    """Writes a calibration file (YAML) atomically."""
    header = (
        "# Hand-eye calibration (bestview calibrate): X_ES is the pose of the sensor (depth optical)\n"
        "# frame S in the end effector E (panda_link8), translation in metres, quaternion (x, y, z, w).\n"
        "# A scenario uses it with sensor: {calibration_file: <this file>}.\n"
    )
    return write_text_atomic(path, header + yaml_dump_typed(calibration))


def load_calibration(path: str | Path) -> CalibrationFile:
    """Reads a calibration file; raises CalibrationError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: calibration file not found (write one with `bestview calibrate`)")
    calibration = load_typed_yaml(path, CalibrationFile, error=CalibrationError, reserved=())
    record_pose(calibration.X_ES, f"{path}: X_ES")
    return calibration


def load_calibrated_X_ES(path: str | Path) -> RigidTransform:
    """X_ES from a calibration file."""
    return record_pose(load_calibration(path).X_ES, f"{path}: X_ES")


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
        raise CalibrationError(f"{path}: distortion: expected OpenCV's 4, 5, 8, 12 or 14 coefficients, got {len(record.distortion)}")
    K = np.array([[record.fx, 0.0, record.cx], [0.0, record.fy, record.cy], [0.0, 0.0, 1.0]])
    camera = CameraIntrinsics(record.width, record.height, K, np.array(record.distortion, dtype=float))
    return camera, record.X_SC.GetDeterministicValue()


def save_robot_poses(path: str | Path, names: list[str], X_BE: list[RigidTransform]) -> Path:
    """Writes robot_poses.csv (image file name and X_BE per line) atomically, floats exactly."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(POSE_COLUMNS)
    for name, X in zip(names, X_BE):
        q = X.rotation().ToQuaternion()
        writer.writerow([name, *(repr(float(v)) for v in (*X.translation(), q.x(), q.y(), q.z(), q.w()))])
    return write_text_atomic(path, out.getvalue())


def load_robot_poses(path: str | Path) -> list[tuple[str, RigidTransform]]:
    """(image name, X_BE) per line of a robot poses CSV; raises CalibrationError naming the line."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"{path}: robot poses file not found")
    with open(path, newline="") as f:
        rows = list(csv.reader(line for line in f if line.strip() and not line.lstrip().startswith("#")))
    if not rows:
        raise CalibrationError(f"{path}: empty; expected a header {','.join(POSE_COLUMNS)} and one line per image")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in POSE_COLUMNS if c not in header]
    if missing:
        raise CalibrationError(
            f"{path}: line 1: missing column(s) {', '.join(missing)}; expected the header {','.join(POSE_COLUMNS)}"
        )
    index = {c: header.index(c) for c in POSE_COLUMNS}
    poses = []
    for number, row in enumerate(rows[1:], start=2):
        where = f"{path}: line {number}"
        if len(row) < len(header):
            raise CalibrationError(f"{where}: expected {len(header)} values, got {len(row)}")
        try:
            values = [float(row[index[c]]) for c in POSE_COLUMNS[1:]]
        except ValueError:
            raise CalibrationError(f"{where}: expected numbers in columns {','.join(POSE_COLUMNS[1:])}") from None
        poses.append((row[index["image"]].strip(), xyz_quat_pose(values[:3], values[3:], where)))
    return poses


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
    for number, (name, X_BE) in enumerate(load_robot_poses(robot_poses), start=2):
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
