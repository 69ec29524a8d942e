"""One simulated scan from the station: set the arm's joints, evaluate the camera ports."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context, Diagram


@dataclass(frozen=True)
class Scan:
    """A simulated scan.

    Fields:
        p_WQ: (N, 3) valid points of the cloud in the world frame, metres (no NaN or inf).
        depth: (H, W) depth image with the D400 effects, metres, 0 = no data.
        X_WS: the sensor pose the scan was taken from.
    """

    p_WQ: np.ndarray
    depth: np.ndarray
    X_WS: RigidTransform


def take_scan(diagram: Diagram, context: Context, q: np.ndarray) -> Scan:
    """Puts the Panda at q (7 angles, radians) in `context` and reads the camera's outputs."""
    plant = diagram.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), plant.GetModelInstanceByName("panda"), q)
    depth = np.array(diagram.GetOutputPort("camera.depth_image").Eval(context).data[:, :, 0])
    xyzs = diagram.GetOutputPort("camera.point_cloud").Eval(context).xyzs()
    valid = np.all(np.isfinite(xyzs), axis=0)
    X_WS = diagram.GetOutputPort("camera.body_pose_in_world").Eval(context)
    return Scan(np.ascontiguousarray(xyzs[:, valid].T), depth, X_WS)
