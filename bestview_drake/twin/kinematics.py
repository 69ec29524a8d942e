"""The twin's arm: its true kinematics (a perturbed URDF) and the robot's model of itself.

The real arm's joint frames are not where the model puts them: each revolute joint's origin in
its parent link, X_PJ (the URDF `<origin>`), is really X_PJ X_JJt, with X_JJt a small offset
(`error_model.CellErrors.X_JJt`). `perturbed_arm_urdf` writes that arm as a URDF beside the
cached Panda's (same meshes, same names) for the station to build the twin with
(`make_station(..., robot_urdf=...)`). `ArmModel` is the robot's controller: forward kinematics
of the exact Panda, which gives the X_BE a real robot reports for its joints.

URDF's `rpy` is roll about x, then pitch about y, then yaw about z, in fixed axes: R = Rz Ry Rx,
Drake's RollPitchYaw.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.station.arms import arm_urdf
from bestview_drake.station.panda import ARM_JOINTS, END_EFFECTOR_LINK


def joint_origin(joint: ET.Element) -> RigidTransform:
    """X_PJ of a URDF joint element (identity without an <origin>)."""
    origin = joint.find("origin")
    xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
    rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()]
    return RigidTransform(RollPitchYaw(rpy), xyz)


def perturbed_arm_urdf(X_JJt: Sequence[RigidTransform], cache_dir: Path | None = None, model: str = "panda") -> Path:
    """A URDF of the arm (`station.arms`, the Panda by default) with joint i's origin X_PJ moved
    to X_PJ X_JJt[i] (7 offsets).

    Written once (named by its content) into the cached Panda's folder, whose meshes it uses.
    """
    source = arm_urdf(model, cache_dir)
    tree = ET.parse(source)
    joints = {j.get("name"): j for j in tree.getroot().findall("joint")}
    for name, offset in zip(ARM_JOINTS, X_JJt, strict=True):
        joint = joints[name]
        X_PJt = joint_origin(joint) @ offset
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        origin.set("xyz", " ".join(f"{v:.17g}" for v in X_PJt.translation()))
        origin.set("rpy", " ".join(f"{v:.17g}" for v in RollPitchYaw(X_PJt.rotation()).vector()))
    text = ET.tostring(tree.getroot(), encoding="unicode")
    path = source.with_name(f"panda_arm_twin_{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf")
    if not path.is_file():
        write_text_atomic(path, "<?xml version=\"1.0\"?>\n"
                          "<!-- The Panda with kinematic errors (bestview_drake/twin/kinematics.py). -->\n" + text)
    return path


class ArmModel:
    """Forward kinematics of the exact arm: what the robot reports.

    Args:
        X_WB: the robot base (panda_link0) in the world.
        cache_dir: the station's cache folder (the converted Panda).
        urdf: another arm (e.g. `perturbed_arm_urdf`'s); default the exact `model`.
        model: the scenario's robot.model ("panda" or "fr3", `station.arms`).
    """

    def __init__(self, X_WB: RigidTransform, cache_dir: Path | None = None, urdf: Path | None = None,
                 model: str = "panda"):
        self._X_WB = X_WB
        self._plant = MultibodyPlant(time_step=0.0)
        (self._panda,) = Parser(self._plant).AddModels(str(urdf or arm_urdf(model, cache_dir)))
        self._base = self._plant.GetFrameByName("panda_link0", self._panda)
        self._plant.WeldFrames(self._plant.world_frame(), self._base)
        self._plant.Finalize()
        self._ee = self._plant.GetFrameByName(END_EFFECTOR_LINK, self._panda)
        self._context = self._plant.CreateDefaultContext()

    def X_BE(self, q: np.ndarray) -> RigidTransform:
        """The end effector E (panda_link8) in the base B at joints q (7,), radians."""
        self._plant.SetPositions(self._context, self._panda, np.asarray(q, dtype=float))
        return self._plant.CalcRelativeTransform(self._context, self._base, self._ee)

    def X_WE(self, q: np.ndarray) -> RigidTransform:
        """The end effector E in the world at joints q (7,), radians."""
        return self._X_WB @ self.X_BE(q)
