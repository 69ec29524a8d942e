"""The pose toolbox (`geometry.poses`, `geometry.transforms`) and the pose files (`io.robot_poses_csv`)."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from scipy.spatial.transform import Rotation

from bestview_drake.errors import BestviewError, PointCloudError
from bestview_drake.geometry.poses import (
    apply,
    invert,
    pose_error,
    pose_list,
    pose_matrix,
    rotation_angle,
    rotation_angle_axis,
    rotation_error_deg,
)
from bestview_drake.geometry.transforms import rpy_transform, schema_transform, xyz_quat, xyz_quat_transform
from bestview_drake.io.robot_poses_csv import load_robot_poses, save_robot_poses


def _pose(seed: int) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    X[:3, 3] = np.random.default_rng(seed).uniform(-1, 1, 3)
    return X


def test_inverse_and_apply():
    X_AB = _pose(1)
    p_BQ = np.random.default_rng(2).normal(size=(5, 3))
    np.testing.assert_allclose(invert(X_AB) @ X_AB, np.eye(4), atol=1e-15)
    np.testing.assert_allclose(apply(invert(X_AB), apply(X_AB, p_BQ)), p_BQ, atol=1e-14)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-5, 0.3, 2.0, math.pi - 1e-9, math.pi])
def test_rotation_angle_is_exact_near_zero_and_pi(angle):
    R_a = Rotation.random(random_state=3).as_matrix()
    R_ab = Rotation.from_rotvec(angle * np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])).as_matrix()
    assert float(rotation_angle(R_a, R_a @ R_ab)) == pytest.approx(angle, rel=1e-6, abs=1e-15)
    assert rotation_error_deg(R_a, R_a @ R_ab) == pytest.approx(math.degrees(angle), rel=1e-6, abs=1e-13)
    # Drake's angle-axis agrees.
    assert float(rotation_angle(R_a, R_a @ R_ab)) == pytest.approx(RotationMatrix(R_ab).ToAngleAxis().angle(), abs=1e-12)


def test_rotation_angle_broadcasts():
    R = np.stack([Rotation.random(random_state=s).as_matrix() for s in range(4)])
    angles = rotation_angle(np.eye(3), R)
    assert angles.shape == (4,)
    assert angles[2] == pytest.approx(float(rotation_angle(np.eye(3), R[2])))


def test_pose_error_of_arrays_and_rigid_transforms():
    X_a = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.1, 0.2, 0.3])
    X_b = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3 + math.radians(2.0)), [0.1, 0.2, 0.303])
    distance_m, angle_deg = pose_error(X_a, X_b)
    assert distance_m == pytest.approx(0.003) and angle_deg == pytest.approx(2.0)
    assert pose_error(X_a.GetAsMatrix4(), X_b.GetAsMatrix4()) == (distance_m, angle_deg)
    assert pose_error(X_a, X_a) == (0.0, 0.0)


def test_rotation_angle_axis():
    R = Rotation.from_rotvec([0.0, 0.0, -0.5]).as_matrix()
    angle, axis = rotation_angle_axis(R)
    assert angle == pytest.approx(0.5) and np.allclose(axis, [0, 0, -1])
    assert rotation_angle_axis(np.eye(3)) == (0.0, pytest.approx(np.array([0.0, 0.0, 1.0])))


def test_pose_list_round_trip_and_layout():
    X = _pose(4)
    values = pose_list(X)
    assert len(values) == 7 and values[6] >= 0 and np.allclose(values[:3], X[:3, 3])
    np.testing.assert_allclose(pose_matrix(values), X, atol=1e-15)
    # The same layout as Drake's quaternion (qw >= 0 both).
    np.testing.assert_allclose(values, xyz_quat(RigidTransform(X)), atol=1e-15)


def test_drake_transforms_round_trip():
    X = RigidTransform(RollPitchYaw(2.5, -0.4, 1.2), [0.4, -0.1, 0.6])
    values = xyz_quat(X)
    assert values[6] >= 0 and values.shape == (7,)
    Y = xyz_quat_transform(values[:3], 2.0 * values[3:])  # normalised
    np.testing.assert_allclose(Y.GetAsMatrix4(), X.GetAsMatrix4(), atol=1e-15)
    np.testing.assert_allclose(schema_transform(X).GetDeterministicValue().GetAsMatrix4(), X.GetAsMatrix4(), atol=1e-15)
    np.testing.assert_allclose(rpy_transform((1, 2, 3), (0, 0, 90)).GetDeterministicValue().GetAsMatrix4(),
                               RigidTransform(RollPitchYaw(0, 0, math.pi / 2), [1, 2, 3]).GetAsMatrix4(), atol=1e-15)


def test_robot_poses_raise_the_callers_error(tmp_path):
    X = [RigidTransform(RollPitchYaw(0.1 * i, -0.2, 0.3), [0.1 * i, 0.2, 0.3]) for i in range(2)]
    path = save_robot_poses(tmp_path / "poses.csv", ["a.ply", "b.ply"], X)
    loaded = load_robot_poses(path)
    assert [name for name, _ in loaded] == ["a.ply", "b.ply"]
    np.testing.assert_array_equal(loaded[1][1].GetAsMatrix4(), xyz_quat_transform(*np.split(xyz_quat(X[1]), [3])).GetAsMatrix4())
    path.write_text("image,x,y,z,qx,qy,qz,qw\na.ply,0,0,0,0,0,0,2\n")
    with pytest.raises(BestviewError, match=r"line 2: the quaternion .* norm 2.0"):
        load_robot_poses(path)
    with pytest.raises(PointCloudError, match=r"line 2: the quaternion"):
        load_robot_poses(path, PointCloudError)
