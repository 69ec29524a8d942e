"""A part's near-symmetries: the rigid motions that map its surface (almost) onto itself.

A near-symmetric part (a cylinder with one keyway, a block with one chamfered corner) has a twin
pose that fits most of what any view sees: the backwards part. The matcher's margin
(`matcher.match_scene`) compares the chosen pose with its twins X_CP S, for each near-symmetry S
found here, so that a view which cannot see the telling feature has a small margin.

The candidates are the half, quarter, third and sixth turns about the three principal axes of the part's
samples through their centroid; S is kept when at least `min_overlap` of the samples, moved by S,
lie within `distance_m` of a sample with a normal within `normal_deg` (the matcher's score
criteria), and the `most` (5: the five turns of a six-fold pattern) with the largest overlap are
returned (each costs the matcher an ICP per match). Shapes: p_PM, n_PM (N, 3) in the part frame P; S (4, 4) in P.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation


#: The turns tried, in order: halves, quarters, thirds and sixths (a six-bolt flange's pattern).
ANGLES_DEG = (180.0, 90.0, 270.0, 120.0, 240.0, 60.0, 300.0)


def near_symmetries(p_PM: np.ndarray, n_PM: np.ndarray, distance_m: float, normal_deg: float = 45.0,
                    min_overlap: float = 0.8, most: int = 5) -> list[np.ndarray]:
    """The near-symmetries S (4, 4) of the sampled surface (identity excluded), best overlap first."""
    p_PM, n_PM = np.asarray(p_PM, float), np.asarray(n_PM, float)
    centre = p_PM.mean(axis=0)
    _, axes = np.linalg.eigh(np.cov((p_PM - centre).T))
    tree = cKDTree(p_PM)
    cos_limit = np.cos(np.radians(normal_deg))
    # About P's axes through the bounding box's centre first (a CAD part's frame; a small feature
    # tilts the principal axes: a connector's pin off the row), then about the principal axes
    # through the centroid; a candidate within 5 deg of one found is the same (`twins` refines them).
    box_centre = (p_PM.min(axis=0) + p_PM.max(axis=0)) / 2
    candidates = [(box_centre, a) for a in np.eye(3)] + [(centre, a) for a in axes.T]
    found = []
    for c, axis in candidates:
        for angle in ANGLES_DEG:
            R = Rotation.from_rotvec(np.radians(angle) * axis).as_matrix()
            S = np.eye(4)
            S[:3, :3] = R
            S[:3, 3] = c - R @ c
            agree = _agreeing(p_PM, n_PM, S, tree, distance_m, cos_limit).mean()
            if agree >= min_overlap and not any(_same(S, other) for _, _, other in found):
                found.append((agree, len(found), S))
    return [S for _, _, S in sorted(found, key=lambda f: (-f[0], f[1]))[:most]]


def _same(S_a: np.ndarray, S_b: np.ndarray) -> bool:
    """Whether two symmetries (4, 4) are one: within 5 deg (a refined candidate found twice)."""
    cos_angle = (np.trace(S_a[:3, :3].T @ S_b[:3, :3]) - 1) / 2
    return bool(cos_angle > np.cos(np.radians(5.0)))


def telling_samples(p_PM: np.ndarray, n_PM: np.ndarray, S: np.ndarray, distance_m: float,
                    normal_deg: float = 45.0) -> np.ndarray:
    """Mask (N,) of the samples that tell the part from its twin under S: those that S does not
    map onto the surface (the keyway, the chamfer, the tab), by the same criteria as above."""
    p_PM, n_PM = np.asarray(p_PM, float), np.asarray(n_PM, float)
    return ~_agreeing(p_PM, n_PM, S, cKDTree(p_PM), distance_m, np.cos(np.radians(normal_deg)))


def _agreeing(p_PM, n_PM, S, tree: cKDTree, distance_m: float, cos_limit: float) -> np.ndarray:
    """Mask (N,) of the samples that S moves onto a sample with a normal within the limit."""
    moved, turned = p_PM @ S[:3, :3].T + S[:3, 3], n_PM @ S[:3, :3].T
    distance, nearest = tree.query(moved, distance_upper_bound=distance_m)
    hit = np.isfinite(distance)
    agree = np.zeros(len(p_PM), bool)
    agree[hit] = np.einsum("ij,ij->i", turned[hit], n_PM[nearest[hit]]) > cos_limit
    return agree


#: A near-symmetry is exact for an inspection when at most this share of the part's dense samples
#: leave the surface (beyond `exact_distance_m`) under it: sampling, never a feature.
EXACT_LEAK = 0.002
#: ... and `exact_distance_m` is at most this share of the translation tolerance ("well under").
EXACT_TOLERANCE_SHARE = 0.25


@dataclass(frozen=True)
class Twin:
    """A near-symmetry S of a part as an inspection sees it.

    Fields:
        S: (4, 4) in P.
        angle_deg: its rotation angle, degrees.
        axis_P: (3,) its unit rotation axis in P.
        exact: whether S maps the whole surface onto itself within the distance (`classify`): the
            part cannot be told from its twin, which is the part at its nominal pose; otherwise the
            twin is a defect to detect.
        telling: the share of the dense samples that S moves off the surface (the feature that
            tells the part from its twin, and where the turn puts it).
        residual_m: the rms point-to-plane gap of the samples S maps onto the surface (how good
            S is: its error moves a deviation taken modulo S).
    """

    S: np.ndarray
    angle_deg: float
    axis_P: np.ndarray
    exact: bool
    telling: float
    residual_m: float

    def axis_words(self) -> str:
        """"the part's axis (0.00, 0.00, 1.00)" (the axis's sign: its largest component positive)."""
        a = self.axis_P if self.axis_P[np.argmax(np.abs(self.axis_P))] > 0 else -self.axis_P
        return f"the part's axis ({a[0]:.2f}, {a[1]:.2f}, {a[2]:.2f})"

    def words(self) -> str:
        """"180 deg about the part's axis (0.00, 0.00, 1.00)"."""
        return f"{self.angle_deg:.0f} deg about {self.axis_words()}"


def exact_distance_m(translation_tolerance_m: float, depth_sigma_m: float) -> float:
    """How near a sample moved by S must stay to the surface for S to be exact (metres): within the
    sensor's depth noise at the working range (depth_sigma_m, one sigma) and well under the
    tolerance (EXACT_TOLERANCE_SHARE of it)."""
    return float(min(EXACT_TOLERANCE_SHARE * translation_tolerance_m, depth_sigma_m))


def twins(p_PD: np.ndarray, n_PD: np.ndarray, symmetries, distance_m: float, normal_deg: float = 45.0) -> list[Twin]:
    """The `Twin` of each near-symmetry S (4, 4) for the dense samples p_PD, n_PD (D, 3): S is first
    refined (`refine`); a moved sample is on the surface when one of its 8 nearest samples, with a
    normal within normal_deg, lies within distance_m of it along that normal (and within four
    median sample spacings across: the samples lie at random, not on a grid); S is exact when at
    most EXACT_LEAK of the samples are not (any one could face some sensor)."""
    p_PD, n_PD = np.asarray(p_PD, float), np.asarray(n_PD, float)
    if not len(symmetries):
        return []
    tree = cKDTree(p_PD)
    spacing = float(np.median(tree.query(p_PD[:: max(1, len(p_PD) // 2000)], k=2)[0][:, 1]))
    cos_limit = np.cos(np.radians(normal_deg))
    return [_classify(p_PD, n_PD, np.asarray(S, float), tree, spacing, distance_m, cos_limit) for S in symmetries]


def _classify(p_PD, n_PD, S, tree, spacing, distance_m, cos_limit) -> Twin:
    from scipy.spatial.transform import Rotation

    reach = 4 * spacing + distance_m
    S = refine(p_PD, n_PD, S, tree, reach, np.degrees(np.arccos(cos_limit)))
    moved, turned = p_PD @ S[:3, :3].T + S[:3, 3], n_PD @ S[:3, :3].T
    dist, nearest = tree.query(moved, k=8, distance_upper_bound=reach)
    nearest = np.minimum(nearest, len(p_PD) - 1)
    q, n = p_PD[nearest], n_PD[nearest]
    along = np.abs(np.einsum("ikj,ikj->ik", moved[:, None, :] - q, n))
    usable = np.isfinite(dist) & (np.einsum("ij,ikj->ik", turned, n) > cos_limit)
    best = np.where(usable, along, np.inf).min(axis=1)
    on = best <= distance_m
    rotvec = Rotation.from_matrix(S[:3, :3]).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    residual = float(np.sqrt(np.mean(best[on] ** 2))) if on.any() else float("inf")
    return Twin(S, float(np.degrees(angle)), rotvec / angle if angle > 0 else np.array([0.0, 0.0, 1.0]),
                bool(1 - on.mean() <= EXACT_LEAK), float(1 - on.mean()), residual)


def refine(p_PD: np.ndarray, n_PD: np.ndarray, S: np.ndarray, tree: cKDTree, distance_m: float,
           normal_deg: float = 45.0, iterations: int = 15) -> np.ndarray:
    """S (4, 4) refined by point-to-plane ICP of the moved samples onto the surface (pairs within
    distance_m, normals within normal_deg), its angle kept (only its axis and centre move): the
    principal axes `near_symmetries` turns about are degenerate for a part whose inertia is nearly
    isotropic (a cylinder as high as it is wide), and tilted by a small feature."""
    from scipy.spatial.transform import Rotation

    S = np.array(S, dtype=float)
    cos_limit = np.cos(np.radians(normal_deg))
    for _ in range(iterations):
        moved, turned = p_PD @ S[:3, :3].T + S[:3, 3], n_PD @ S[:3, :3].T
        dist, nearest = tree.query(moved, distance_upper_bound=distance_m)
        hit = np.isfinite(dist)
        hit[hit] = np.einsum("ij,ij->i", turned[hit], n_PD[nearest[hit]]) > cos_limit
        if hit.sum() < 12:
            break
        p, q, n = moved[hit], p_PD[nearest[hit]], n_PD[nearest[hit]]
        J = np.hstack([np.cross(p, n), n])
        r = np.einsum("ij,ij->i", q - p, n)
        xi = np.linalg.lstsq(J, r, rcond=None)[0]
        # The turn about S's own axis is kept: a revolved part would slide to the identity.
        axis = Rotation.from_matrix(S[:3, :3]).as_rotvec()
        if np.linalg.norm(axis) > 1e-9:
            axis /= np.linalg.norm(axis)
            xi[:3] -= (xi[:3] @ axis) * axis
        step = np.eye(4)
        step[:3, :3] = Rotation.from_rotvec(xi[:3]).as_matrix()
        step[:3, 3] = xi[3:]
        S = step @ S
        if np.linalg.norm(xi) < 1e-9:
            break
    return S
