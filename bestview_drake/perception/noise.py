"""The depth noise of a scan, and the inlier tolerances that follow it.

A depth sensor that triangulates (active stereo as the RealSense D400, structured light as the
Kinect v1, Primesense and Asus Xtion) measures a disparity with a roughly constant error sigma_d
(pixels), so the depth error grows with the square of the range:

    sigma(r) = sigma_1m (r / 1 m)^2,        sigma_1m = sigma_d / (f B)   (f: focal, px; B: baseline, m)

(the D400's in `sensing/d400.py`). `DepthNoise` holds sigma_1m: given (a sensor preset,
`MatcherConfig.depth_sigma_1m_m`; a D400's is `sensing.d400.depth_sigma_m(1.0, ...)`) or measured
on the scan itself (`measure_noise`): the residual of a plane fitted along the rays to each sampled
point's neighbours in direction from the viewpoint (about the pixels around a pixel; the raw
points, before any voxel averaging), divided by the square of its range, the median over the
samples (curved surfaces and depth edges raise a sample's residual, so the median errs on the
safe side where it errs).

The match score and the final ICP stage count a model point as on the scene surface within

    tolerance(r) = sqrt((score_distance_rel d)^2 + (noise_sigmas sigma(r))^2)      (`inlier_distance_m`)

at the model point's range r from the viewpoint, so the same fit scores alike on a noisy and a
clean sensor. The normals' radius grows with the noise too (`normal_radius_m`): a plane fitted to
points of scatter sigma within a radius R tilts by about 2 sigma s / (sqrt(pi) R^2) (s: the point
spacing), so R is widened until that tilt is below `MatcherConfig.normal_tilt_deg`.

Shapes: points (N, 3) in the cloud frame C, metres; the viewpoint p_CV (3,).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.spatial import cKDTree

from bestview_drake.geometry.small_solve import solve_in_place

#: Plane fits of this many nearest neighbours (the point itself included) measure the noise: about
#: a 6 x 6 pixel patch, wide enough to span a quantized sensor's depth steps, small against a part.
NOISE_NEIGHBOURS = 32
#: Samples (points) whose plane fits are taken; seeded, so a scan always gives the same estimate.
NOISE_SAMPLES = 2000
#: Fewer points than this give no estimate (sigma 0: the part-relative tolerance alone).
MIN_NOISE_POINTS = 200


@dataclass(frozen=True)
class DepthNoise:
    """The depth noise of a scan, sigma(r) = sigma_1m_m (r / 1 m)^2.

    Fields:
        sigma_1m_m: the standard deviation of the depth error at 1 m range, metres (0: noise free).
        source: "preset" (the sensor's model), "measured" (on the scan) or "none".
        spacing_1m_m: the median distance between neighbouring points at 1 m range, metres (the
            sensor's angular resolution; 0 when not measured).
    """

    sigma_1m_m: float = 0.0
    source: str = "none"
    spacing_1m_m: float = 0.0

    def sigma_m(self, range_m):
        """sigma at range_m (scalar or array, metres), metres, of its shape."""
        return self.sigma_1m_m * np.square(np.asarray(range_m, dtype=float))


def measure_noise(p_CQ: np.ndarray, p_CV: np.ndarray, neighbours: int = NOISE_NEIGHBOURS,
                  samples: int = NOISE_SAMPLES, seed: int = 0) -> DepthNoise:
    """The scan's depth noise from local plane fits (see the module docstring).

    Args:
        p_CQ: (N, 3) finite raw scan points (not voxel averages), metres.
        p_CV: (3,) the viewpoint.
        neighbours: points in each plane fit.
        samples: how many points are fitted (a seeded random choice).
        seed: the choice's seed.

    Returns:
        The measured noise; sigma 0 (source "none") for fewer than MIN_NOISE_POINTS points.
    """
    p_CQ = np.asarray(p_CQ, dtype=float)
    ray = p_CQ - np.asarray(p_CV, dtype=float).reshape(3)
    range_m = np.linalg.norm(ray, axis=1)
    ok = range_m > 1e-6
    p_CQ, ray, range_m = p_CQ[ok], ray[ok], range_m[ok]
    if len(p_CQ) < max(MIN_NOISE_POINTS, neighbours + 1):
        return DepthNoise()
    # Neighbours by direction from the viewpoint (the pixels around a pixel), not in 3-D: where the
    # noise is as large as the spacing, the nearest points in 3-D are those the noise moved alike.
    tree = cKDTree(ray / range_m[:, None])
    chosen = np.random.default_rng(seed).choice(len(p_CQ), min(samples, len(p_CQ)), replace=False)
    gap, nearest = tree.query(ray[chosen] / range_m[chosen, None], neighbours)
    rms = _ray_fit_rms(ray[nearest] / range_m[nearest, None], range_m[nearest])
    sigma_1m = float(np.median(rms / range_m[chosen] ** 2))
    spacing_1m = float(np.median(gap[:, 1]))  # radians: metres at 1 m
    return DepthNoise(sigma_1m, "measured", spacing_1m)


def _ray_fit_rms(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(n,) the rms residual of the range r (n, k) fitted as a linear function of the direction q
    (n, k, 3; unit vectors) in each patch: the plane's fit along the rays, where the sensor errs (a
    principal-axes fit tilts towards the noise once it is as large as the patch is wide)."""
    return _ray_fit_kernel(np.ascontiguousarray(q, dtype=np.float64), np.ascontiguousarray(r, dtype=np.float64))


@numba.njit(cache=True, nogil=True)
def _ray_fit_kernel(q, r):
    """`_ray_fit_rms`, compiled: per patch, the directions' mean c (normalized), two axes e_1, e_2
    across it, the least-squares fit r = a + b (q - c) . e_1 + g (q - c) . e_2 (normal equations,
    + 1e-18 I), and sqrt(sum residual^2 / (k - 3))."""
    n, k = r.shape
    out = np.empty(n)
    A = np.empty((k, 3))
    M = np.empty((3, 3))
    v = np.empty(3)
    x = np.empty(3)
    for i in range(n):
        c0 = c1 = c2 = 0.0
        for j in range(k):
            c0 += q[i, j, 0]
            c1 += q[i, j, 1]
            c2 += q[i, j, 2]
        norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
        c0, c1, c2 = c0 / norm, c1 / norm, c2 / norm
        h0, h1, h2 = (0.0, 0.0, 1.0) if abs(c2) < 0.9 else (1.0, 0.0, 0.0)
        a0, a1, a2 = h1 * c2 - h2 * c1, h2 * c0 - h0 * c2, h0 * c1 - h1 * c0
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 / norm, a1 / norm, a2 / norm
        b0, b1, b2 = c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0
        M[:] = 0.0
        v[:] = 0.0
        for j in range(k):
            d0, d1, d2 = q[i, j, 0] - c0, q[i, j, 1] - c1, q[i, j, 2] - c2
            A[j, 0], A[j, 1], A[j, 2] = 1.0, d0 * a0 + d1 * a1 + d2 * a2, d0 * b0 + d1 * b1 + d2 * b2
            for u in range(3):
                v[u] += A[j, u] * r[i, j]
                for w in range(3):
                    M[u, w] += A[j, u] * A[j, w]
        for u in range(3):
            M[u, u] += 1e-18
        x[:] = v
        if solve_in_place(M, x) == 0.0:  # a degenerate neighbourhood: no fit, an outlier to the median
            out[i] = np.inf
            continue
        total = 0.0
        for j in range(k):
            e = r[i, j] - (A[j, 0] * x[0] + A[j, 1] * x[1] + A[j, 2] * x[2])
            total += e * e
        out[i] = math.sqrt(total / (k - 3))
    return out


def inlier_distance_m(range_m, noise: DepthNoise, base_m: float, sigmas: float):
    """sqrt(base_m^2 + (sigmas sigma(range_m))^2), metres, of range_m's shape (see the module docstring)."""
    return np.sqrt(base_m**2 + (sigmas * noise.sigma_m(range_m)) ** 2)


def normal_radius_m(noise: DepthNoise, range_m: float, spacing_m: float, base_m: float, max_tilt_deg: float) -> float:
    """The normal estimation radius at range_m: base_m, or wider where the noise needs it.

    A plane fitted to the points of a disc of radius R, spacing s and depth scatter sigma tilts by
    about 2 sigma s / (sqrt(pi) R^2) rad (the slope's standard error: sigma / sqrt(n <x^2>) with
    n = pi R^2 / s^2 points and <x^2> = R^2 / 4). R is the smallest radius (at least base_m) that
    keeps that under max_tilt_deg.

    Args:
        noise: the scan's noise.
        range_m: the range the radius is for (the scene's median), metres.
        spacing_m: the spacing of the cloud the normals are estimated on, metres.
        base_m: the smallest radius (normal_radius_rel x d).
        max_tilt_deg: the tilt allowed; <= 0 turns the widening off.
    """
    sigma = float(noise.sigma_m(range_m))
    if sigma <= 0 or spacing_m <= 0 or max_tilt_deg <= 0:
        return base_m
    return max(base_m, math.sqrt(2 * sigma * spacing_m / (math.sqrt(math.pi) * math.tan(math.radians(max_tilt_deg)))))
