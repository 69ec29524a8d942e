"""The nominal search: the part near a known nominal pose, or "not found" (the inspection case).

An inspection knows where the part should be (its nominal pose X_CP_nominal, from the fixture or
the plan) and asks whether it is there, and where exactly. `matcher.match_near` answers with

1. a crop: the scene within the part's bounding radius about its centre, plus the search distance,
   around the nominal centre (`near_roi`);
2. votes restricted to near-nominal poses: each scene reference point's accumulator is searched for
   its peak only among the (model point, alpha) cells whose pose is within the limits (plus one
   vote's quantization: a sampling step and an angle step) of the nominal (`vote_mask`, given to
   `ppf.vote`), so that clutter, which outvotes a partly hidden part in a free search, cannot take
   the peak of a reference point on the part;
3. the nominal itself as one more hypothesis, refined by ICP;
4. only refined poses within the limits (`Nominal.admits`): anything else is "not found".

The limits are `MatcherConfig.nominal_distance_m` (the part's centre, metres) and
`nominal_angle_deg` (the rotation). A part with near-symmetries (`SurfaceModel.symmetries`) is
also admitted at its twins X S: a pose X with X S near the nominal looks the same, so it is near
X_nominal S^-1 (the nominal's twins, `Nominal.twins`).

Shapes: poses (4, 4) of the part frame P in the cloud frame C; points (N, 3), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from bestview_drake.geometry.poses import apply, invert, rotation_angle
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.scene import Roi
from bestview_drake.scenario.matching import MatcherConfig


@dataclass(frozen=True)
class Nominal:
    """A nominal pose and how far from it the part may be.

    Fields:
        X_CP: (4, 4) the nominal pose.
        distance_m: the largest offset of the part's centre (model.p_PO), metres.
        angle_rad: the largest rotation from the nominal.
        twins: (K, 4, 4) the nominal and its twins X_CP S^-1 under the part's near-symmetries S.
    """

    X_CP: np.ndarray
    distance_m: float
    angle_rad: float
    twins: np.ndarray

    def offsets(self, X_CP: np.ndarray, model: SurfaceModel) -> tuple[float, float]:
        """(centre distance m, rotation rad) of X_CP from the closest of the nominal and its twins
        (closest: the smallest of the larger of distance / distance_m and angle / angle_rad)."""
        centre = apply(X_CP, model.p_PO[None])[0]
        distance = np.linalg.norm(apply_all(self.twins, model.p_PO) - centre, axis=1)
        angle = rotation_angle(self.twins[:, :3, :3], X_CP[:3, :3])
        k = int(np.argmin(np.maximum(distance / self.distance_m, angle / self.angle_rad)))
        return float(distance[k]), float(angle[k])

    def admits(self, X_CP: np.ndarray, model: SurfaceModel) -> bool:
        """Whether X_CP is within the limits of the nominal or of one of its twins."""
        distance, angle = self.offsets(X_CP, model)
        return distance <= self.distance_m and angle <= self.angle_rad


def nominal_of(model: SurfaceModel, X_CP_nominal: np.ndarray, config: MatcherConfig) -> Nominal:
    """The nominal search of config (nominal_distance_m, nominal_angle_deg) around X_CP_nominal (4, 4)."""
    X = np.asarray(X_CP_nominal, dtype=float)
    twins = np.stack([X] + [X @ invert(S) for S in model.symmetries])
    return Nominal(X, float(config.nominal_distance_m), math.radians(config.nominal_angle_deg), twins)


def near_roi(model: SurfaceModel, nominal: Nominal) -> Roi:
    """The crop of the nominal search: the part's bounding radius about p_PO plus the search
    distance, around the nominal centre."""
    radius = model.radius_m
    return Roi(apply(nominal.X_CP, model.p_PO[None])[0], radius + nominal.distance_m)


def vote_mask(nominal: Nominal, model: SurfaceModel, p_CS: np.ndarray, R_S: np.ndarray, R_M: np.ndarray,
              n_alpha: int, alpha_offset: float, slack_m: float, slack_rad: float) -> np.ndarray:
    """Which accumulator cells of each reference point give a pose near the nominal.

    The cell (m, a) of the reference point s gives X_CP = T_s^-1 R_x(alpha) T_m (`ppf.poses_from_votes`)
    with alpha = (a + alpha_offset) 2 pi / n_alpha; it is allowed when, for the nominal or a twin,
    the rotation differs by at most angle_rad + slack_rad and the part's centre by at most
    distance_m + slack_m.

    Args:
        nominal: the nominal search.
        model: the part (p_PM, the points of the table; p_PO).
        p_CS: (R, 3) the reference points.
        R_S: (R, 3, 3) their local frames (`ppf.local_frames` of their normals).
        R_M: (N, 3, 3) the local frames of the model points p_PM.
        n_alpha: alpha bins; alpha_offset: 0.5 when the peaks lie between two bins (spread), else 0.
        slack_m, slack_rad: one vote's quantization (a sampling step, an angle step).

    Returns:
        (R, N n_alpha) uint8, 1 = allowed, the accumulator's layout m n_alpha + a.
    """
    twins = nominal.twins
    R_twin = np.ascontiguousarray(twins[:, :3, :3])
    c_twin = np.ascontiguousarray(apply_all(twins, model.p_PO))
    t_twin = np.ascontiguousarray(twins[:, :3, 3])
    return _vote_mask(np.ascontiguousarray(p_CS, dtype=np.float64), np.ascontiguousarray(R_S, dtype=np.float64),
                      np.ascontiguousarray(model.p_PM, dtype=np.float64), np.ascontiguousarray(R_M, dtype=np.float64),
                      np.asarray(model.p_PO, dtype=np.float64), R_twin, c_twin, t_twin, int(n_alpha),
                      float(alpha_offset), nominal.distance_m + slack_m, min(math.pi, nominal.angle_rad + slack_rad))


@numba.njit(cache=True)
def _vote_mask(p_S, R_S, p_M, R_M, p_O, R_twin, c_twin, t_twin, n_alpha, alpha_offset, max_distance, max_angle):
    """`vote_mask`'s loop. A model point m is tried against a twin only where the twin puts it near
    the reference point: |s - X_twin m| <= max_distance + 2 sin(max_angle / 2) |m - p_O| (what a
    pose within the limits can move it). Then both tests are affine in (cos alpha, sin alpha):
    with R_x(alpha) = P0 + cos(alpha) P1 + sin(alpha) P2 (P0 = e_x e_x^T, P1 = I - P0, P2 the
    quarter turn about x), the rotation R_s^T R_x R_m = A0 + c A1 + s A2, so the trace against the
    twin's rotation is t0 + c t1 + s t2 and the squared distance of the centre s + R (p_O - m) from
    the twin's is g0 + c g1 + s g2 (the two circle terms have equal norms and are orthogonal). Each
    (reference, model point, twin) costs one evaluation of those six numbers, each alpha bin two
    products; the bins no alpha can allow are skipped whole (t0 + |(t1, t2)| < the least trace, or
    g0 - |(g1, g2)| > the largest distance squared)."""
    n_ref, n_model = len(p_S), len(p_M)
    mask = np.zeros((n_ref, n_model * n_alpha), np.uint8)
    min_trace = 1.0 + 2.0 * math.cos(max_angle)
    chord = 2.0 * math.sin(max_angle / 2.0)
    step = 2.0 * math.pi / n_alpha
    max_gap = max_distance * max_distance
    cosines = np.empty(n_alpha)
    sines = np.empty(n_alpha)
    for a in range(n_alpha):
        cosines[a] = math.cos((a + alpha_offset) * step)
        sines[a] = math.sin((a + alpha_offset) * step)
    A0 = np.empty((3, 3))
    A1 = np.empty((3, 3))
    A2 = np.empty((3, 3))
    v = np.empty(3)
    for r in range(n_ref):
        for m in range(n_model):
            lever = math.sqrt((p_M[m, 0] - p_O[0]) ** 2 + (p_M[m, 1] - p_O[1]) ** 2 + (p_M[m, 2] - p_O[2]) ** 2)
            ready = False
            for k in range(len(R_twin)):
                gap = 0.0
                for i in range(3):
                    x = t_twin[k, i] - p_S[r, i]
                    for j in range(3):
                        x += R_twin[k, i, j] * p_M[m, j]
                    gap += x * x
                if math.sqrt(gap) > max_distance + chord * lever:
                    continue
                if not ready:  # A0, A1, A2 of (r, m): R_s^T P R_m, the same for every twin
                    for i in range(3):
                        for j in range(3):
                            A0[i, j] = R_S[r, 0, i] * R_M[m, 0, j]
                            A1[i, j] = R_S[r, 1, i] * R_M[m, 1, j] + R_S[r, 2, i] * R_M[m, 2, j]
                            A2[i, j] = R_S[r, 2, i] * R_M[m, 1, j] - R_S[r, 1, i] * R_M[m, 2, j]
                    for j in range(3):
                        v[j] = p_O[j] - p_M[m, j]
                    ready = True
                t0 = t1 = t2 = 0.0
                w2 = u2 = wu1 = wu2 = 0.0
                for i in range(3):
                    w = p_S[r, i] - c_twin[k, i]
                    u1 = 0.0
                    u2_i = 0.0
                    for j in range(3):
                        t0 += R_twin[k, i, j] * A0[i, j]
                        t1 += R_twin[k, i, j] * A1[i, j]
                        t2 += R_twin[k, i, j] * A2[i, j]
                        w += A0[i, j] * v[j]
                        u1 += A1[i, j] * v[j]
                        u2_i += A2[i, j] * v[j]
                    w2 += w * w
                    u2 += u1 * u1
                    wu1 += w * u1
                    wu2 += w * u2_i
                g0, g1, g2 = w2 + u2, 2.0 * wu1, 2.0 * wu2
                if t0 + math.sqrt(t1 * t1 + t2 * t2) < min_trace or g0 - math.sqrt(g1 * g1 + g2 * g2) > max_gap:
                    continue
                for a in range(n_alpha):
                    c, s = cosines[a], sines[a]
                    if t0 + c * t1 + s * t2 >= min_trace and g0 + c * g1 + s * g2 <= max_gap:
                        mask[r, m * n_alpha + a] = 1
    return mask


def apply_all(X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(K, 3) the point p (3,) moved by each of the poses X (K, 4, 4)."""
    return X[:, :3, :3] @ p + X[:, :3, 3]
