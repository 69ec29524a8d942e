"""Depth-image effects of an Intel RealSense D400 active stereo camera (thesis sections 2.2-2.3).

Drake's `RgbdSensor` renders an ideal depth image. A D415/D435 computes depth from the disparity
between its left and right infrared images, with the left image as the reference, which gives:

- a random depth error that grows with the square of the depth: sigma_z = z^2 sigma_d / (f B),
  with sigma_d the subpixel disparity error (figure 2.6, "grows quadratically with the depth");
- a band without depth at the left edge, f B / z pixels wide, where the right camera does not see
  what the left one sees (figure 2.5: wider for closer scenes);
- no return where the surface is seen at a grazing angle;
- no data outside the measurement range (table 2.1: 0.3-10 m for the D415, 0.2-10 m for the D435).

Depth images are (H, W) arrays of metres, indexed [v, u] (row, column). Drake marks a pixel too close
as 0 and too far as +inf; the output of `apply_d400_effects` marks every invalid pixel 0, as
librealsense does.
"""

import dataclasses
import zlib

import numpy as np

from bestview_drake.errors import BestviewError

# Table 2.1 of the thesis.
D415_BASELINE_M = 0.055
D435_BASELINE_M = 0.050


@dataclasses.dataclass(frozen=True)
class D400Effects:
    """Parameters of the simulated D400 depth effects.

    Attributes:
        fx_px: horizontal focal length of the depth image, pixels (K[0, 0]).
        baseline_m: distance between the two infrared cameras, metres.
        depth_min_m: closest measurable depth, metres.
        depth_max_m: farthest measurable depth, metres.
        sigma_disparity_px: standard deviation of the subpixel disparity error, pixels.
        noise: add Gaussian depth noise of standard deviation `depth_sigma_m`.
        left_band: invalidate the stereo non-overlap band at the left edge.
        grazing_start_deg: incidence angle (between viewing ray and surface normal), degrees, at
            which the dropout probability starts to rise from 0.
        grazing_full_deg: incidence angle, degrees, at which the dropout probability reaches 1.
        grazing_dropout: drop pixels seen at grazing incidence.
    """

    fx_px: float
    baseline_m: float
    depth_min_m: float
    depth_max_m: float
    sigma_disparity_px: float = 0.08
    noise: bool = True
    left_band: bool = True
    grazing_start_deg: float = 75.0
    grazing_full_deg: float = 88.0
    grazing_dropout: bool = True

    def __post_init__(self):
        if not (self.fx_px > 0 and self.baseline_m > 0 and self.sigma_disparity_px >= 0):
            raise BestviewError(
                f"D400Effects: expected fx_px > 0, baseline_m > 0 and sigma_disparity_px >= 0, got "
                f"fx_px={self.fx_px}, baseline_m={self.baseline_m}, "
                f"sigma_disparity_px={self.sigma_disparity_px}")
        if not 0 < self.depth_min_m < self.depth_max_m:
            raise BestviewError(
                f"D400Effects: expected 0 < depth_min_m < depth_max_m, got "
                f"depth_min_m={self.depth_min_m}, depth_max_m={self.depth_max_m}")
        if not 0 <= self.grazing_start_deg < self.grazing_full_deg <= 90:
            raise BestviewError(
                f"D400Effects: expected 0 <= grazing_start_deg < grazing_full_deg <= 90, got "
                f"{self.grazing_start_deg} and {self.grazing_full_deg}")

    @classmethod
    def d415(cls, fx_px: float, **kwargs) -> "D400Effects":
        """A D415 (table 2.1: B = 55 mm, range 0.3-10 m) for a depth image of focal fx_px."""
        return cls(fx_px=fx_px, baseline_m=D415_BASELINE_M, depth_min_m=0.3, depth_max_m=10.0,
                   **kwargs)

    @classmethod
    def d435(cls, fx_px: float, **kwargs) -> "D400Effects":
        """A D435 (table 2.1: B = 50 mm, range 0.2-10 m) for a depth image of focal fx_px."""
        return cls(fx_px=fx_px, baseline_m=D435_BASELINE_M, depth_min_m=0.2, depth_max_m=10.0,
                   **kwargs)


def depth_sigma_m(z_m, fx_px: float, baseline_m: float, sigma_disparity_px: float):
    """Standard deviation of the stereo depth error, metres: sigma_z = z^2 sigma_d / (f B).

    Args:
        z_m: depth, metres; scalar or array of any shape.
        fx_px: focal length, pixels.
        baseline_m: stereo baseline, metres.
        sigma_disparity_px: disparity error, pixels.

    Returns:
        sigma_z, metres, the shape of z_m.
    """
    z_m = np.asarray(z_m, dtype=float)
    return z_m**2 * sigma_disparity_px / (fx_px * baseline_m)


def invalid_band_width_px(z_m, fx_px: float, baseline_m: float):
    """Width of the band without depth at the left edge, pixels: f B / z (section 2.2, fig. 2.5).

    Args:
        z_m: depth, metres; scalar or array.
        fx_px: focal length, pixels.
        baseline_m: stereo baseline, metres.
    """
    z_m = np.asarray(z_m, dtype=float)
    return fx_px * baseline_m / z_m


def _check_depth_and_K(depth_m: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    depth_m = np.asarray(depth_m)
    K = np.asarray(K, dtype=float)
    if depth_m.ndim != 2:
        raise BestviewError(
            f"depth image: expected a 2-D (H, W) array of metres, got shape {depth_m.shape}")
    if K.shape != (3, 3):
        raise BestviewError(f"intrinsics K: expected a 3x3 matrix, got shape {K.shape}")
    return depth_m, K


# Rows of the interior computed at once by `_secant2_of_incidence`: the block's temporaries
# (32 x 1278 float32, 160 kB each) stay in cache, which is ~1.5x faster than whole-image arrays.
_ROWS_PER_BLOCK = 32


def _secant2_of_incidence(z_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """1 / cos^2 of the incidence angle of the interior pixels, from their four neighbours.

    With r = K^-1 [u, v, 1] = (a, b, 1) the pixel's ray and p_CP = z r, the central differences are
    du = (z_r - z_l) r + (z_r + z_l) / fx e_x and dv = (z_d - z_u) r + (z_d + z_u) / fy e_y
    (l, r, u, d: the neighbours at u-1, u+1, v-1, v+1). Their cross product n = du x dv has
    n . r = (z_r + z_l) (z_d + z_u) / (fx fy), and the cosine of the angle between n and the ray is
    cos = |n . r| / (|n| |r|), so that

        1 / cos^2 = (g^2 + h^2 + (1 + a g + b h)^2) |r|^2,
        g = fx (z_r - z_l) / (z_r + z_l),  h = fy (z_d - z_u) / (z_d + z_u).

    The depth of the pixel itself drops out. This is the normal of `incidence_angle_rad` without
    the (H, W, 3) points, the cross product and the arccos.

    Args:
        z_m: (H, W) depth image, metres, H >= 3 and W >= 3; float32 or float64, the computation's
            dtype.
        K: (3, 3) camera intrinsics.

    Returns:
        (H, W) values >= 1 (up to rounding), NaN on the image border. They are NaN where a
        neighbour is NaN or +inf, but finite where a neighbour is 0 or negative: the caller checks
        the neighbours.
    """
    H, W = z_m.shape
    dtype = z_m.dtype
    fx, fy = dtype.type(K[0, 0]), dtype.type(K[1, 1])
    a = ((np.arange(1, W - 1) - K[0, 2]) / K[0, 0]).astype(dtype)  # (W-2,) ray x / z.
    b = ((np.arange(1, H - 1) - K[1, 2]) / K[1, 1]).astype(dtype)[:, np.newaxis]  # (H-2, 1) y / z.
    a2, b2_plus_1 = a * a, b * b + 1  # |r|^2 = a^2 + b^2 + 1.
    secant2 = np.empty((H, W), dtype)
    secant2[[0, -1], :] = np.nan
    secant2[:, [0, -1]] = np.nan
    rows = min(_ROWS_PER_BLOCK, H - 2)
    g_block, h_block, tmp_block = (np.empty((rows, W - 2), dtype) for _ in range(3))
    for i0 in range(0, H - 2, rows):
        i1 = min(i0 + rows, H - 2)  # Interior rows i0:i1 are image rows i0+1:i1+1.
        n = i1 - i0
        g, h, tmp, out = g_block[:n], h_block[:n], tmp_block[:n], secant2[i0 + 1:i1 + 1, 1:-1]
        z_l, z_r = z_m[i0 + 1:i1 + 1, :-2], z_m[i0 + 1:i1 + 1, 2:]
        z_u, z_d = z_m[i0:i1, 1:-1], z_m[i0 + 2:i1 + 2, 1:-1]
        np.subtract(z_r, z_l, out=g)
        g /= np.add(z_r, z_l, out=tmp)
        g *= fx
        np.subtract(z_d, z_u, out=h)
        h /= np.add(z_d, z_u, out=tmp)
        h *= fy
        np.multiply(g, a, out=out)
        out += np.multiply(h, b[i0:i1], out=tmp)
        out += 1
        out *= out
        out += np.multiply(g, g, out=tmp)
        out += np.multiply(h, h, out=tmp)
        out *= np.add(a2, b2_plus_1[i0:i1], out=tmp)
    return secant2


def incidence_angle_rad(depth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Angle between each pixel's viewing ray and the surface normal, estimated from the depth.

    Each pixel is back-projected to p_CP = z K^-1 [u, v, 1]; the normal is the cross product of the
    central differences p_CP[v, u+1] - p_CP[v, u-1] and p_CP[v+1, u] - p_CP[v-1, u] (computed in
    closed form by `_secant2_of_incidence`).

    Args:
        depth_m: (H, W) depth image, metres; a pixel that is not finite and positive is invalid.
        K: (3, 3) camera intrinsics.

    Returns:
        (H, W) float64 angles in [0, pi/2], radians; NaN on the image border and where the pixel or
        one of its four neighbours is invalid.
    """
    depth_m, K = _check_depth_and_K(depth_m, K)
    z = depth_m.astype(float)
    if z.shape[0] < 3 or z.shape[1] < 3:
        return np.full(z.shape, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        valid = np.isfinite(z) & (z > 0)
        z[~valid] = np.nan  # Makes the secant NaN next to an invalid pixel.
        cos = 1 / np.sqrt(_secant2_of_incidence(z, K))
    cos[~valid] = np.nan
    return np.arccos(np.clip(cos, 0.0, 1.0))  # NaN stays NaN.


def _grazing_dropout(z_m: np.ndarray, K: np.ndarray, valid: np.ndarray, effects: D400Effects,
                     rng: np.random.Generator) -> None:
    """Clears the pixels of `valid` that a D400 loses at grazing incidence, in place.

    Draws one float32 uniform per candidate: a valid interior pixel whose four neighbours are finite
    and positive and whose incidence angle exceeds effects.grazing_start_deg, in row-major order.

    Args:
        z_m: (H, W) float32 depth image, metres, H >= 3 and W >= 3.
        K: (3, 3) camera intrinsics.
        valid: (H, W) bool mask of the pixels with depth; modified.
        effects: the grazing angles.
        rng: source of the uniforms.
    """
    W = z_m.shape[1]
    secant2 = _secant2_of_incidence(z_m, K)
    # angle > start <=> cos < cos(start) <=> 1 / cos^2 > 1 / cos(start)^2; False where NaN.
    candidate = secant2 > np.float32(1 / np.cos(np.radians(effects.grazing_start_deg))**2)
    candidate &= valid
    i = np.flatnonzero(candidate)  # (N,) row-major pixel indices.
    z_flat = z_m.ravel()
    neighbours_ok = np.ones(i.size, dtype=bool)
    for offset in (-1, 1, -W, W):
        z_neighbour = z_flat[i + offset]
        neighbours_ok &= (z_neighbour > 0) & (z_neighbour < np.inf)
    i = i[neighbours_ok]

    cos = 1 / np.sqrt(secant2.ravel()[i])
    angle_deg = np.degrees(np.arccos(np.minimum(cos, 1)))
    span_deg = effects.grazing_full_deg - effects.grazing_start_deg
    p_drop = np.clip((angle_deg - effects.grazing_start_deg) / span_deg, 0, 1)
    uniform = rng.random(i.size, dtype=np.float32)
    valid.ravel()[i[uniform < p_drop]] = False


def _standard_normal_f32(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n,) float32 standard normal numbers by the Box-Muller transform.

    Draws one (2 ceil(n / 2),) float32 uniform field: its first half gives the radii, its second
    half the angles. About twice as fast as rng.standard_normal(n, dtype=np.float32) in numpy 2.x.
    The radius is at most sqrt(-2 ln 2^-24) = 5.8, so |x| <= 5.8: a truncation at 5.8 sigma.
    """
    m = (n + 1) // 2
    uniform = rng.random(2 * m, dtype=np.float32)  # In [0, 1).
    radius, angle_rad = uniform[:m], uniform[m:]
    np.subtract(1, radius, out=radius)  # In (0, 1]: finite log.
    np.log(radius, out=radius)
    radius *= -2
    np.sqrt(radius, out=radius)
    angle_rad *= np.float32(2 * np.pi)
    normal = np.empty(2 * m, dtype=np.float32)
    np.multiply(np.cos(angle_rad, out=normal[:m]), radius, out=normal[:m])
    np.multiply(np.sin(angle_rad, out=normal[m:]), radius, out=normal[m:])
    return normal[:n]


def apply_d400_effects(depth_m: np.ndarray, K: np.ndarray, effects: D400Effects,
                       rng: np.random.Generator) -> np.ndarray:
    """Turns an ideal rendered depth image into what a D400 would return.

    The effects are applied in this order, and the random numbers drawn in this order:
    1. range limits, then the left band (no random numbers);
    2. grazing dropout: one float32 uniform per candidate pixel, in row-major order; a candidate is
       a pixel still valid, not on the image border, whose four neighbours have a finite positive
       depth and whose estimated incidence angle exceeds effects.grazing_start_deg;
    3. noise: one float32 standard normal per pixel still valid, in row-major order, from
       `_standard_normal_f32`.
    So the output is a function of the image, the effects and the generator's state. The grazing
    dropout also thins the pixels along depth steps, whose estimated normals are nearly
    perpendicular to the ray, much as a D400 loses data on object edges.

    The arithmetic is float32, except the range and band tests, which compare the input depth with
    the float64 limits exactly; a 1280x720 image takes ~10-16 ms on one core.

    Args:
        depth_m: (H, W) ideal depth image, metres, in Drake's convention (0 = too close or no
            return, +inf = too far). Not modified.
        K: (3, 3) camera intrinsics of the depth image.
        effects: which effects to apply, with the sensor parameters.
        rng: source of the random numbers; see `rng_for_image`.

    Returns:
        A new (H, W) float32 depth image, metres, with every invalid pixel 0.
    """
    depth_m, K = _check_depth_and_K(depth_m, K)
    z = np.asarray(depth_m, dtype=np.float32)  # Read only: no copy for a float32 image.
    H, W = z.shape

    with np.errstate(invalid="ignore", divide="ignore"):
        # np.float64 limits: the comparison is exact for a float32 image too. NaN and inf fail it.
        valid = ((depth_m >= np.float64(effects.depth_min_m))
                 & (depth_m <= np.float64(effects.depth_max_m)))
        if effects.left_band:
            # A valid pixel has z >= depth_min_m, so only the columns u < f B / depth_min_m can be
            # in the band.
            W_band = min(W, int(np.ceil(
                invalid_band_width_px(effects.depth_min_m, effects.fx_px, effects.baseline_m))))
            u = np.arange(W_band, dtype=float)[np.newaxis, :]
            valid[:, :W_band] &= u >= invalid_band_width_px(
                depth_m[:, :W_band], effects.fx_px, effects.baseline_m)
        if effects.grazing_dropout and H >= 3 and W >= 3:
            _grazing_dropout(z, K, valid, effects, rng)

        z_valid = z[valid]  # (N,) float32 depths of the valid pixels, row-major, metres.
        if effects.noise:
            # sigma_z = z^2 sigma_d / (f B), as `depth_sigma_m`.
            noise = _standard_normal_f32(rng, z_valid.size)
            noise *= z_valid
            noise *= z_valid
            noise *= np.float32(
                effects.sigma_disparity_px / (effects.fx_px * effects.baseline_m))
            z_valid += noise
            np.maximum(z_valid, 0, out=z_valid)  # A depth pushed to <= 0 is invalid: 0.

    out = np.zeros((H, W), dtype=np.float32)
    out[valid] = z_valid
    return out


def rng_for_image(seed: int, depth_m: np.ndarray) -> np.random.Generator:
    """A generator seeded by `seed` and the image's bytes (dtype included).

    One seed gives different, reproducible noise for different views.

    Args:
        seed: non-negative integer.
        depth_m: the depth image the noise is for.
    """
    # The buffer of a C-contiguous array holds the bytes of tobytes(), without the copy.
    return np.random.default_rng(
        [check_seed(seed), zlib.crc32(np.ascontiguousarray(depth_m))])


def check_seed(seed: int) -> int:
    """Returns seed as an int; raises BestviewError unless it is a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise BestviewError(f"seed: expected a non-negative integer, got {seed!r}")
    return int(seed)
