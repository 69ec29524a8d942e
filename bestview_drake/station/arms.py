"""The arms a scenario may name (`robot.model`): the Franka Emika Panda and the Franka Research 3.

Both share Franka's kinematics (Craig's modified Denavit-Hartenberg parameters `DH`, the flange
E = link8 0.107 m along link7's z); they differ in their joint limits. Limits from Franka's
datasheets (FCI "Robot and interface specifications"), radians and seconds:

    ARMS[model].lower, .upper      (7,) position limits
    ARMS[model].velocity           (7,) rad/s       .acceleration (7,) rad/s^2     .jerk (7,) rad/s^3
    ARMS[model].envelope           the FCI's position-based velocity limits (`VelocityEnvelope`,
                                   the FR3's; None for the Panda, whose FCI has none)
    ARMS[model].planning_lower, .planning_upper   the limits the planner and the IK use (the
                                   station's URDF): the position limits, for the FR3 tightened to
                                   where the envelope still allows PLANNING_VELOCITY_SHARE of the
                                   joint's velocity towards the limit (closer, the FCI lets the
                                   joint only creep: a goal there is one the arm cannot reach)

The Panda's URDF and meshes come from example-robot-data (`panda.panda_urdf`). The FR3's URDF
(`arm_urdf("fr3")`) is that model with the FR3's limits: its links keep the Panda's names
(panda_link0..8, so the station, the IK and the twin are one for both arms) and its collision
geometry is the Panda's link meshes (the FR3's links have the same outline; Franka's own FR3
meshes are not on PyPI). tests/test_arms.py checks both models' forward kinematics against their
references: the DH table for the Panda, franka-sim's MuJoCo model (`FR3_MJCF`) for the FR3.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.station.panda import ARM_JOINTS, panda_urdf

#: Franka's modified DH parameters (a_{i-1} m, d_i m, alpha_{i-1} rad) of joints 1..7 and the
#: flange (theta 0): X_{i-1,i} = RotX(alpha) TransX(a) RotZ(theta) TransZ(d).
DH = np.array([
    [0.0, 0.333, 0.0], [0.0, 0.0, -np.pi / 2], [0.0, 0.316, np.pi / 2], [0.0825, 0.0, np.pi / 2],
    [-0.0825, 0.384, -np.pi / 2], [0.0, 0.0, np.pi / 2], [0.088, 0.0, np.pi / 2], [0.0, 0.107, 0.0],
])


#: The share of a joint's velocity limit the FR3's envelope must still allow towards a position
#: limit at the planning limits (`ArmSpec.planning_lower`).
PLANNING_VELOCITY_SHARE = 0.1


@dataclass(frozen=True)
class VelocityEnvelope:
    """The FCI's position-based joint velocity limits (libfranka's `JointVelocityLimitsConfig`,
    its parameters in the FR3's URDF): at q the velocity allowed is

        upper(q) = min(v_max, max(0, -offset + sqrt(2 deceleration (q_max - q))))
        lower(q) = max(-v_max, min(0, offset - sqrt(2 deceleration (q - q_min))))

    with q_min, q_max the FCI's position limits (a little wider than the datasheet's). Within
    offset^2 / (2 deceleration) of a limit the joint may not move towards it at all; a command or
    a measured velocity outside the envelope is a reflex. Each field (7,): rad, rad/s, rad/s^2.
    """

    lower: np.ndarray
    upper: np.ndarray
    offset: np.ndarray
    deceleration: np.ndarray

    def bounds(self, q: np.ndarray, velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The velocities allowed at configurations q (..., 7): (lower, upper), rad/s, each
        (..., 7); velocity (7,) the joints' own limits."""
        q = np.asarray(q, dtype=float)
        up = np.sqrt(np.maximum(0.0, 2.0 * self.deceleration * (self.upper - q)))
        down = np.sqrt(np.maximum(0.0, 2.0 * self.deceleration * (q - self.lower)))
        return (np.maximum(-velocity, np.minimum(0.0, self.offset - down)),
                np.minimum(velocity, np.maximum(0.0, up - self.offset)))

    def margin(self, share: float, velocity: np.ndarray) -> np.ndarray:
        """How far inside each FCI limit the envelope allows share of the joint's velocity towards
        it, (7,) rad."""
        return (self.offset + share * np.asarray(velocity, dtype=float)) ** 2 / (2.0 * self.deceleration)


@dataclass(frozen=True)
class ArmSpec:
    """One arm's limits, each (7,): radians, rad/s, rad/s^2, rad/s^3; effort N m."""

    name: str
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray
    envelope: VelocityEnvelope | None = None

    @property
    def planning_lower(self) -> np.ndarray:
        """(7,) the lower limits the planner uses (module docstring)."""
        if self.envelope is None:
            return self.lower
        return np.maximum(self.lower,
                          self.envelope.lower + self.envelope.margin(PLANNING_VELOCITY_SHARE, self.velocity))

    @property
    def planning_upper(self) -> np.ndarray:
        """(7,) the upper limits the planner uses (module docstring)."""
        if self.envelope is None:
            return self.upper
        return np.minimum(self.upper,
                          self.envelope.upper - self.envelope.margin(PLANNING_VELOCITY_SHARE, self.velocity))


def _a(*values: float) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


ARMS = {
    "panda": ArmSpec(
        "panda",
        _a(-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
        _a(2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
        _a(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),
        _a(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        _a(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),
        _a(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)),
    "fr3": ArmSpec(
        "fr3",
        _a(-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159),
        _a(2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159),
        _a(2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26),
        _a(10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0),
        _a(5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0),
        _a(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
        # The FCI's position limits and position-based velocity limits (franka_description's
        # fr3.urdf: position_based_velocity_limits velocity_offset, deceleration_limit).
        VelocityEnvelope(_a(-2.7501, -1.7918, -2.9065, -3.0481, -2.8101, 0.54092, -3.0196),
                         _a(2.7501, 1.7918, 2.9065, -0.1458, 2.8101, 4.5205, 3.0196),
                         _a(0.30, 0.20, 0.20, 0.30, 0.35, 0.35, 0.35),
                         _a(6.0, 2.585, 3.5, 4.0, 17.0, 5.5, 17.0))),
}

MODELS = tuple(ARMS)


def dh_X_BE(q: np.ndarray) -> np.ndarray:
    """The flange E (link8) in the base B (link0) by the DH table, (4, 4), at joints q (7,) rad."""
    X = np.eye(4)
    for (a, d, alpha), theta in zip(DH, [*np.asarray(q, dtype=float), 0.0], strict=True):
        ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
        X = X @ np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca],
                          [0, 0, 0, 1.0]])
    return X


def arm_urdf(model: str = "panda", cache_dir: Path | None = None) -> Path:
    """A Drake-readable URDF of the arm (`ARMS`' names), written once beside the converted Panda."""
    source = panda_urdf(cache_dir)
    if model == "panda":
        return source
    spec = ARMS[model]
    tree = ET.parse(source)
    joints = {j.get("name"): j for j in tree.getroot().findall("joint")}
    for index, name in enumerate(ARM_JOINTS):
        limit = joints[name].find("limit")
        limit.set("lower", f"{spec.planning_lower[index]:.6g}")
        limit.set("upper", f"{spec.planning_upper[index]:.6g}")
        limit.set("velocity", f"{spec.velocity[index]:.6g}")
        limit.set("effort", f"{spec.effort[index]:.6g}")
    text = ET.tostring(tree.getroot(), encoding="unicode")
    path = source.with_name(f"{model}_arm_{hashlib.sha256(text.encode()).hexdigest()[:16]}.urdf")
    if not path.is_file():
        write_text_atomic(path, f"<?xml version=\"1.0\"?>\n<!-- The {model} arm (bestview_drake/station/arms.py). -->\n"
                          + text)
    return path
