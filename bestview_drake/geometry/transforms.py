"""Drake poses in the files' layouts: RigidTransform <-> [x, y, z, qx, qy, qz, qw], and the
schema Transform (YAML) of a RigidTransform or of a translation and roll-pitch-yaw.

The arrays' counterparts are in `geometry.poses`. The quaternion here is Drake's own
(`RotationMatrix.ToQuaternion`, qw >= 0 already), so a pose written and read back through these
is Drake's to the last bit.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.schema import Rotation, Transform
from pydrake.math import RigidTransform, RotationMatrix


def xyz_quat(X: RigidTransform) -> np.ndarray:
    """(x, y, z, qx, qy, qz, qw) (7,) of a pose: metres and Drake's unit quaternion, qw >= 0
    (the thesis's message layout, table 4.1)."""
    q = X.rotation().ToQuaternion()
    return np.array([*X.translation(), q.x(), q.y(), q.z(), q.w()])


def xyz_quat_transform(translation, quaternion_xyzw) -> RigidTransform:
    """The pose of a translation (3,) in metres and a quaternion (qx, qy, qz, qw) (4,), normalised
    here. The caller checks the values (finite, a norm that is not 0)."""
    p, q = np.asarray(translation, dtype=float), np.asarray(quaternion_xyzw, dtype=float)
    q = q / np.linalg.norm(q)
    return RigidTransform(RotationMatrix(Quaternion(q[3], q[0], q[1], q[2])), p)


def schema_transform(X: RigidTransform) -> Transform:
    """A schema Transform (for YAML) of a RigidTransform, its rotation written as roll-pitch-yaw."""
    result = Transform()
    result.translation = X.translation()
    result.rotation = Rotation(X.rotation())
    return result


def rpy_transform(xyz=(0.0, 0.0, 0.0), rpy_deg=(0.0, 0.0, 0.0)) -> Transform:
    """A schema Transform of a translation xyz (3,) in metres and roll-pitch-yaw rpy_deg (3,) in
    degrees (a scenario's default pose)."""
    result = Transform()
    result.translation = np.array(xyz, dtype=float)
    result.rotation = Rotation(RotationMatrix.MakeXRotation(0.0))
    result.rotation.set_rpy_deg(np.array(rpy_deg, dtype=float))
    return result
