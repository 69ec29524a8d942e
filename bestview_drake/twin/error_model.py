"""The errors of a real cell, drawn from a seed: the pure numpy core of the twin's error model.

A real cell differs from its model (the scenario) in ways the inspection cannot see directly:

    the sensor mounting   X_ES_true = X_ES X_SSt: the true sensor frame St in the believed S
                          (hand-eye calibration: about 1 mm / 0.2 deg at best);
    the joints            the robot reports q, its links are at q + offsets (encoder offsets);
    the arm's kinematics  each joint's frame (the URDF joint origin, X_PJ) is really at
                          X_PJ X_JJt (link lengths and twists off by tenths of a mm / mrad);
    the depth             z_measured = (1 + scale) z + bias, along each pixel's ray;
    the D400 effects      at their worst realistic values (`WORST_NOISE` in twin.cell);
    the part              its mesh scaled per axis about its bounding-box centre, every vertex
                          within the tolerance of its CAD position.

`Magnitudes` holds the size of each error; `LEVELS` names three sets (none, realistic, severe;
issue 13). `draw_cell_errors` draws one cell's errors from a seed: every drawn error has exactly
its magnitude, and the seed picks its direction (a pose offset: a uniformly random direction for
the translation and axis for the rotation; a joint offset or the depth scale and bias: its sign).
Each kind of error has its own random stream (`STREAMS`), so that changing one magnitude leaves
the others' draws alone. Lengths in metres, angles in radians unless a name says `_deg`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

#: The Panda's revolute joints, whose origins the kinematic errors move.
NUM_JOINTS = 7
#: One random stream per kind of error: np.random.default_rng([seed, STREAMS[kind]]).
STREAMS = {"mounting": 1, "joints": 2, "kinematics": 3, "depth": 4, "part": 5}


@dataclass(frozen=True)
class Magnitudes:
    """The size of each error of a real cell (all >= 0; 0 = exact).

    Fields:
        mounting_translation_m, mounting_rotation_deg: the true sensor frame's offset from the
            believed mounting: its origin this far away, turned by this angle.
        joint_offset_rad: each joint's offset (reported q vs where the link is).
        kinematic_translation_m, kinematic_rotation_rad: each joint frame's offset.
        depth_scale: the relative scale error of the depth (0.003 = 0.3 %).
        depth_bias_m: the depth's constant offset.
        d400_worst: the D400 effects at their worst realistic values instead of the scenario's.
        part_tolerance_m: the part's largest deviation from its CAD (a per-axis scale).
    """

    mounting_translation_m: float = 0.0
    mounting_rotation_deg: float = 0.0
    joint_offset_rad: float = 0.0
    kinematic_translation_m: float = 0.0
    kinematic_rotation_rad: float = 0.0
    depth_scale: float = 0.0
    depth_bias_m: float = 0.0
    d400_worst: bool = False
    part_tolerance_m: float = 0.0


#: The error levels of issue 13. Realistic: a good hand-eye calibration (1 mm / 0.2 deg), joint
#: offsets of 0.5 mrad, a depth scale of 0.3 %, joint frames off by 0.2 mm / 0.2 mrad. Severe:
#: 3 mm / 0.5 deg, 1 mrad, 1 %, 0.5 mm / 0.5 mrad and the D400 effects at their worst.
LEVELS: dict[str, Magnitudes] = {
    "none": Magnitudes(),
    "realistic": Magnitudes(mounting_translation_m=0.001, mounting_rotation_deg=0.2, joint_offset_rad=0.0005,
                            kinematic_translation_m=0.0002, kinematic_rotation_rad=0.0002, depth_scale=0.003),
    "severe": Magnitudes(mounting_translation_m=0.003, mounting_rotation_deg=0.5, joint_offset_rad=0.001,
                         kinematic_translation_m=0.0005, kinematic_rotation_rad=0.0005, depth_scale=0.01,
                         d400_worst=True),
}


def _identity_offsets() -> tuple[RigidTransform, ...]:
    return tuple(RigidTransform() for _ in range(NUM_JOINTS))


@dataclass(frozen=True)
class CellErrors:
    """The errors of one real cell, drawn (`draw_cell_errors`).

    Fields:
        X_SSt: the true sensor frame St in the believed one S: X_ES_true = X_ES X_SSt.
        joint_offsets_rad: (7,) the links are at q + these when the robot reports q.
        X_JJt: per joint (7), its true frame Jt in its nominal frame J (the URDF origin X_PJ
            becomes X_PJ X_JJt).
        depth_scale, depth_bias_m: z_measured = (1 + depth_scale) z + depth_bias_m.
        d400_worst: the D400 effects at their worst realistic values.
        part_tolerance_m: the part's largest deviation from its CAD.
        part_direction: (3,) the per-axis scale direction of the part (see `part_scale`).
    """

    X_SSt: RigidTransform = field(default_factory=RigidTransform)
    joint_offsets_rad: np.ndarray = field(default_factory=lambda: np.zeros(NUM_JOINTS))
    X_JJt: tuple[RigidTransform, ...] = field(default_factory=_identity_offsets)
    depth_scale: float = 0.0
    depth_bias_m: float = 0.0
    d400_worst: bool = False
    part_tolerance_m: float = 0.0
    part_direction: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def kinematics_exact(self) -> bool:
        """Whether the arm's joint frames are its model's."""
        return all(X.IsExactlyIdentity() for X in self.X_JJt)

    def exact(self) -> bool:
        """Whether the cell has no error at all (the twin is its model)."""
        return (self.X_SSt.IsExactlyIdentity() and not np.any(self.joint_offsets_rad) and self.kinematics_exact()
                and self.depth_scale == 0.0 and self.depth_bias_m == 0.0 and not self.d400_worst
                and self.part_tolerance_m == 0.0)

    def describe(self) -> str:
        """One line for the log: the size of each error."""
        t, angle = pose_offset_size(self.X_SSt)
        kin = [pose_offset_size(X) for X in self.X_JJt]
        return (f"X_ES off by {1000 * t:.3g} mm / {math.degrees(angle):.3g} deg; joint offsets up to "
                f"{1000 * np.max(np.abs(self.joint_offsets_rad)):.3g} mrad; joint frames up to "
                f"{1000 * max(k[0] for k in kin):.3g} mm / {1000 * max(k[1] for k in kin):.3g} mrad; depth scale "
                f"{100 * self.depth_scale:+.3g} %, bias {1000 * self.depth_bias_m:+.3g} mm; D400 "
                f"{'worst' if self.d400_worst else 'as the scenario'}; "
                f"part within {1000 * self.part_tolerance_m:.3g} mm")


def random_pose_offset(rng: np.random.Generator, translation_m: float, rotation_rad: float) -> RigidTransform:
    """A pose offset of exactly translation_m (a uniformly random direction) and rotation_rad
    (about a uniformly random axis)."""
    direction = _unit(rng.normal(size=3))
    axis = _unit(rng.normal(size=3))
    return RigidTransform(RotationMatrix(AngleAxis(float(rotation_rad), axis)), float(translation_m) * direction)


def pose_offset_size(X: RigidTransform) -> tuple[float, float]:
    """(translation, metres; rotation angle, radians) of a pose offset."""
    return float(np.linalg.norm(X.translation())), float(X.rotation().ToAngleAxis().angle())


def draw_cell_errors(magnitudes: Magnitudes, seed: int, joint_offsets_rad=None) -> CellErrors:
    """One real cell's errors, drawn from a seed (see the module docstring).

    Args:
        magnitudes: the size of each error.
        seed: an integer >= 0.
        joint_offsets_rad: optional (7,) fixed joint offsets, added to the drawn ones.
    """
    def rng(kind: str) -> np.random.Generator:
        return np.random.default_rng([int(seed), STREAMS[kind]])

    m = magnitudes
    X_SSt = random_pose_offset(rng("mounting"), m.mounting_translation_m, math.radians(m.mounting_rotation_deg))
    joints = m.joint_offset_rad * _signs(rng("joints"), NUM_JOINTS)
    if joint_offsets_rad is not None and len(joint_offsets_rad):
        joints = joints + np.asarray(joint_offsets_rad, dtype=float)
    kinematics = rng("kinematics")
    X_JJt = tuple(random_pose_offset(kinematics, m.kinematic_translation_m, m.kinematic_rotation_rad)
                  for _ in range(NUM_JOINTS))
    depth = _signs(rng("depth"), 2)
    part = rng("part").uniform(-1.0, 1.0, 3)
    return CellErrors(X_SSt, joints, X_JJt, float(m.depth_scale * depth[0]), float(m.depth_bias_m * depth[1]),
                      bool(m.d400_worst), float(m.part_tolerance_m), part)


def draw_level(level: str, seed: int) -> CellErrors:
    """The errors of a level of `LEVELS` ("none", "realistic", "severe"), drawn from a seed."""
    if level not in LEVELS:
        raise ValueError(f"error level {level!r}: expected one of {', '.join(LEVELS)}")
    return draw_cell_errors(LEVELS[level], seed)


def measured_depth(p_SQ: np.ndarray, scale: float, bias_m: float) -> np.ndarray:
    """Points of a depth cloud as a sensor with a depth scale and bias measures them.

    Each point moves along its pixel's ray (the line through the sensor origin), so that its
    depth becomes z' = (1 + scale) z + bias_m: p' = p z' / z. Points with z <= 0 are returned as
    they are.

    Args:
        p_SQ: (N, 3) points in the sensor frame S (z along the optical axis), metres.
        scale: the relative scale error (0.01 = +1 %).
        bias_m: the depth offset, metres.

    Returns:
        (N, 3) the measured points, metres (a new array).
    """
    p_SQ = np.asarray(p_SQ, dtype=float)
    if scale == 0.0 and bias_m == 0.0:
        return p_SQ.copy()
    z = p_SQ[:, 2]
    factor = np.ones_like(z)
    ahead = z > 0
    factor[ahead] = ((1.0 + scale) * z[ahead] + bias_m) / z[ahead]
    return p_SQ * factor[:, None]


def part_scale(direction: np.ndarray, extents_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """The per-axis scale factors (3,) of a part that deviates from its CAD by at most tolerance_m.

    The part is scaled about its bounding-box centre by 1 + k direction_i along axis i, with k
    such that the bounding box's corners move by exactly tolerance_m: every vertex of the mesh,
    inside the box, moves by at most that.

    Args:
        direction: (3,) the seeded direction of the scale (`CellErrors.part_direction`).
        extents_m: (3,) the sides of the part's bounding box, metres.
        tolerance_m: the largest deviation, metres.
    """
    direction = np.asarray(direction, dtype=float)
    corner = np.linalg.norm(direction * np.asarray(extents_m, dtype=float) / 2.0)
    if tolerance_m <= 0 or corner == 0:
        return np.ones(3)
    return 1.0 + direction * (tolerance_m / corner)


def _signs(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.where(rng.random(n) < 0.5, -1.0, 1.0)


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else np.array([1.0, 0.0, 0.0])
