"""Depth-image effects of an Intel RealSense D400 active stereo camera (thesis sections 2.2-2.3).

Drake's `RgbdSensor` renders an ideal depth image. A D415/D435 computes depth from the disparity
between its left and right infrared images, with the left image as the reference, which gives:

- a random depth error that grows with the square of the depth: sigma_z = z^2 sigma_d / (f B),
  with sigma_d the subpixel disparity error (figure 2.6, "grows quadratically with the depth");
- a band without depth at the left edge, f B / z pixels wide, where the right camera does not see
  what the left one sees (figure 2.5: wider for closer scenes);
- no return where the surface is seen at a grazing angle;
- no data outside the measurement range (table 2.1: 0.3-10 m for the D415, 0.2-10 m for the D435);
- occlusion shadows (`occlusion_shadow`): a surface point that the left imager sees and the right
  one does not, because a closer surface hides it, gets no depth. They lie just left of the left
  edge of every foreground object, fB (1/z_near - 1/z_far) pixels wide (the left band is the same
  effect at the image's edge);
- mixed pixels at depth edges (`mix_edge_disparities`): stereo matching compares windows, and a
  window that straddles a depth edge matches at a disparity between the two sides: a fraction of
  the pixels next to a disparity jump get a disparity between their own and their neighbour's,
  a point floating between foreground and background ("flying pixels");
- disparity quantisation (`quantise_disparity`): the D4 processor's disparity has a subpixel step
  of 1/32 pixel (Grunnet-Jepsen et al., "Subpixel linearity improvement for Intel RealSense depth
  cameras D400", Intel white paper rev. 1.3), so depth takes the values fB / (k / 32), steps of
  z^2 / (32 f B) (0.15 mm at 0.5 m for a 1280-wide D415).

Depth images are (H, W) arrays of metres, indexed [v, u] (row, column). Drake marks a pixel too close
as 0 and too far as +inf; the output of `apply_d400_effects` marks every invalid pixel 0, as
librealsense does.
"""

import dataclasses

import numba
import numpy as np

from bestview_drake.errors import BestviewError
from bestview_drake.seeds import check_seed, rng_for_image  # noqa: F401 (the effects' seed, for their callers)
from bestview_drake.scenario.sensor import PRESETS, RealSensePreset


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
        shadows: invalidate what the right imager cannot see (`occlusion_shadow`).
        edge_mix_prob: probability that a pixel next to a disparity jump of more than
            `edge_jump_px` takes a mixed disparity (`mix_edge_disparities`); 0 = off. An assumption
            (0.3), not a measurement: no D400 frame was at hand to measure it.
        edge_jump_px: the disparity jump between horizontal neighbours that makes an edge, pixels.
        disparity_step_px: the disparity's subpixel step (1/32 on the D400); 0 = continuous.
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
    shadows: bool = True
    edge_mix_prob: float = 0.3
    edge_jump_px: float = 1.0
    disparity_step_px: float = 1.0 / 32.0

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
        if not (0 <= self.edge_mix_prob <= 1 and self.edge_jump_px > 0 and self.disparity_step_px >= 0):
            raise BestviewError(
                f"D400Effects: expected 0 <= edge_mix_prob <= 1, edge_jump_px > 0 and disparity_step_px >= 0, "
                f"got {self.edge_mix_prob}, {self.edge_jump_px} and {self.disparity_step_px}")

    def edges_off(self) -> "D400Effects":
        """These effects without the stereo edge effects and the quantisation (the thesis's model)."""
        return dataclasses.replace(self, shadows=False, edge_mix_prob=0.0, disparity_step_px=0.0)

    @classmethod
    def of_preset(cls, preset: RealSensePreset, fx_px: float, **kwargs) -> "D400Effects":
        """A preset's baseline and depth range (`sensing.realsense`) for a depth image of focal fx_px."""
        return cls(fx_px=fx_px, baseline_m=preset.baseline_m, depth_min_m=preset.depth_min_m,
                   depth_max_m=preset.depth_max_m, **kwargs)

    @classmethod
    def d415(cls, fx_px: float, **kwargs) -> "D400Effects":
        """A D415 (table 2.1: B = 55 mm, range 0.3-10 m) for a depth image of focal fx_px."""
        return cls.of_preset(PRESETS["D415"], fx_px, **kwargs)

    @classmethod
    def d435(cls, fx_px: float, **kwargs) -> "D400Effects":
        """A D435 (table 2.1: B = 50 mm, range 0.2-10 m) for a depth image of focal fx_px."""
        return cls.of_preset(PRESETS["D435"], fx_px, **kwargs)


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


# The per-pixel passes of `apply_d400_effects`, compiled by numba on first use, once per kind of
# input (float32, float64, read-only), a few seconds each, and cached on disk (__pycache__): a later
# process loads them in ~0.5 s. error_model="numpy": a float division by zero gives inf or NaN, as
# in numpy, instead of raising. No fastmath: the float32 operations are the IEEE ones, in the order
# of the numpy expressions they stand for, so the results are bit-for-bit those of the plain numpy
# implementation (tests/test_d400.py compares them). The random numbers and the transcendental
# functions (arccos, log, cos, sin) stay in numpy, whose float32 versions differ from libm's in the
# last bit: moving them into the compiled code would move the images.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _range_band_and_candidates(depth, z, depth_min_m, depth_max_m, band_fb, band_columns,
                               grazing, a, b, r2_a, r2_b, fx, fy, secant2_start, out):
    """Writes z where the depth is valid, 0 elsewhere, into `out`; lists the grazing candidates.

    One row-major pass over the image. A pixel is valid when depth_min_m <= depth <= depth_max_m
    (float64 comparison) and, for u < band_columns, u >= band_fb / depth (the left band). A
    candidate of the grazing dropout (only if `grazing`) is a valid interior pixel whose four
    neighbours have a finite positive z and whose `_secant2_of_incidence` exceeds secant2_start; the
    secant is computed here with the same float32 operations, in the same order.

    Args:
        depth: (H, W) float32 or float64 depth, metres, C-contiguous.
        z: (H, W) float32 depth (depth itself when float32).
        depth_min_m, depth_max_m: range limits, float64.
        band_fb: f B, pixels x metres (float64); band_columns: columns that can be in the band.
        grazing: look for candidates (needs H >= 3 and W >= 3).
        a: (W,) float32 ray x / z of each column; b: (H,) float32 ray y / z of each row.
        r2_a: (W,) float32 a^2; r2_b: (H,) float32 b^2 + 1 (so |r|^2 = r2_a[u] + r2_b[v]).
        fx, fy: float32 focal lengths, pixels.
        secant2_start: float32 1 / cos^2 of grazing_start_deg.
        out: (H, W) float32 output, overwritten.

    Returns:
        (number of valid pixels, (N,) int64 row-major indices of the candidates, (N,) float32
        their secants). The candidate buffers grow by doubling: a few percent of the pixels are
        candidates, and whole-image buffers would cost their page faults on every call.
    """
    H, W = z.shape
    one = np.float32(1.0)
    zero = np.float32(0.0)
    row = np.empty(W, np.float32)
    n_valid = 0
    n_candidates = 0
    index = np.empty(4 * W, np.int64)
    secant2 = np.empty(4 * W, np.float32)
    for v in range(H):
        for u in range(W):
            d = np.float64(depth[v, u])
            ok = d >= depth_min_m and d <= depth_max_m
            if ok and u < band_columns:
                ok = np.float64(u) >= band_fb / d
            if ok:
                out[v, u] = z[v, u]
                n_valid += 1
            else:
                out[v, u] = zero
        if not grazing or v == 0 or v == H - 1:
            continue
        # g and h of `_secant2_of_incidence`, branch free, so that the loop vectorises.
        for u in range(1, W - 1):
            z_l, z_r, z_u, z_d = z[v, u - 1], z[v, u + 1], z[v - 1, u], z[v + 1, u]
            g = (z_r - z_l) / (z_r + z_l) * fx
            h = (z_d - z_u) / (z_d + z_u) * fy
            t = g * a[u] + h * b[v] + one
            row[u] = (t * t + g * g + h * h) * (r2_a[u] + r2_b[v])
        if index.size - n_candidates < W:  # Room for a full row.
            index = _grown(index, n_candidates)
            secant2 = _grown(secant2, n_candidates)
        for u in range(1, W - 1):
            if row[u] > secant2_start and out[v, u] > zero:  # False where NaN.
                z_l, z_r, z_u, z_d = z[v, u - 1], z[v, u + 1], z[v - 1, u], z[v + 1, u]
                if (zero < z_l < np.inf and zero < z_r < np.inf and zero < z_u < np.inf
                        and zero < z_d < np.inf):
                    index[n_candidates] = v * W + u
                    secant2[n_candidates] = row[u]
                    n_candidates += 1
    return n_valid, index[:n_candidates], secant2[:n_candidates]


@_jit
def _grown(buffer, n):
    """A buffer twice the size of `buffer` that starts with its first n elements."""
    new = np.empty(2 * buffer.size, buffer.dtype)
    new[:n] = buffer[:n]
    return new


@_jit
def _add_depth_noise(out, normal, scale):
    """Adds normal[k] z^2 scale to the k-th pixel z > 0 of `out` (row-major), clamped at 0.

    Args:
        out: (H, W) float32 depth, 0 where invalid; modified.
        normal: (N,) float32 standard normal numbers, N = the number of pixels > 0.
        scale: float32 sigma_d / (f B).
    """
    H, W = out.shape
    zero = np.float32(0.0)
    k = 0
    for v in range(H):
        for u in range(W):
            z = out[v, u]
            if z > zero:
                z = z + normal[k] * z * z * scale
                out[v, u] = z if z > zero else zero  # np.maximum(z, 0); -0.0 gives 0.
                k += 1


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
                       rng: np.random.Generator, out: np.ndarray | None = None) -> np.ndarray:
    """Turns an ideal rendered depth image into what a D400 would return.

    The effects are applied in this order, and the random numbers drawn in this order:
    0. occlusion shadows (`occlusion_shadow`, no random numbers), on the ideal depth;
    1. range limits, then the left band (no random numbers);
    2. grazing dropout: one float32 uniform per candidate pixel, in row-major order; a candidate is
       a pixel still valid, not on the image border, whose four neighbours have a finite positive
       depth and whose estimated incidence angle (`_secant2_of_incidence`) exceeds
       effects.grazing_start_deg; it is dropped with a probability that rises linearly from 0 at
       grazing_start_deg to 1 at grazing_full_deg;
    3. noise: one float32 standard normal per pixel still valid, in row-major order, from
       `_standard_normal_f32`;
    4. mixed pixels at the disparity jumps of the depth after step 0 (`mix_edge_disparities`: two
       float32 uniforms per candidate), which replace what steps 2-3 left there;
    5. disparity quantisation (`quantise_disparity`, no random numbers).
    So the output is a function of the image, the effects and the generator's state. The
    arithmetic is float32, except the range and band tests (the input depth against the float64
    limits, exactly).

    Args:
        depth_m: (H, W) ideal depth image, metres, in Drake's convention (0 = too close or no
            return, +inf = too far). Not modified.
        K: (3, 3) camera intrinsics of the depth image.
        effects: which effects to apply, with the sensor parameters.
        rng: source of the random numbers; see `rng_for_image`.
        out: optional (H, W) C-contiguous float32 array to write the result into (an output
            image's buffer, say); must not overlap depth_m.

    Returns:
        The (H, W) float32 depth image, metres, with every invalid pixel 0: `out` if given.
    """
    depth_m, K = _check_depth_and_K(depth_m, K)
    H, W = depth_m.shape
    if depth_m.dtype != np.float32:
        depth_m = depth_m.astype(np.float64)  # No copy for float64; exact for integers < 2^53.
    depth_m = np.ascontiguousarray(depth_m)
    if effects.shadows:
        depth_m = np.where(occlusion_shadow(depth_m, effects.fx_px, effects.baseline_m), depth_m.dtype.type(0), depth_m)
    z = np.ascontiguousarray(depth_m, dtype=np.float32)  # depth_m itself when float32.
    if out is None:
        out = np.empty((H, W), dtype=np.float32)
    elif out.shape != (H, W) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise BestviewError(f"apply_d400_effects: out must be a C-contiguous ({H}, {W}) float32 "
                            f"array, got {out.dtype} {out.shape}")

    if effects.left_band:
        band_fb = float(effects.fx_px * effects.baseline_m)  # As `invalid_band_width_px`.
        # A valid pixel has z >= depth_min_m, so only the columns u < f B / depth_min_m can be in
        # the band.
        band_columns = min(W, int(np.ceil(
            invalid_band_width_px(effects.depth_min_m, effects.fx_px, effects.baseline_m))))
    else:
        band_fb, band_columns = 0.0, 0
    grazing = effects.grazing_dropout and H >= 3 and W >= 3
    # The rays of `_secant2_of_incidence`, indexed by image column and row.
    a = ((np.arange(W) - K[0, 2]) / K[0, 0]).astype(np.float32)
    b = ((np.arange(H) - K[1, 2]) / K[1, 1]).astype(np.float32)
    secant2_start = np.float32(1 / np.cos(np.radians(effects.grazing_start_deg))**2)
    n_valid, index, secant2 = _range_band_and_candidates(
        depth_m, z, float(effects.depth_min_m), float(effects.depth_max_m), band_fb, band_columns,
        grazing, a, b, a * a, b * b + np.float32(1), np.float32(K[0, 0]), np.float32(K[1, 1]),
        secant2_start, out)

    if grazing:
        # angle > start <=> 1 / cos^2 > 1 / cos(start)^2, the candidates' test.
        cos = 1 / np.sqrt(secant2)
        angle_deg = np.degrees(np.arccos(np.minimum(cos, 1)))
        span_deg = effects.grazing_full_deg - effects.grazing_start_deg
        p_drop = np.clip((angle_deg - effects.grazing_start_deg) / span_deg, 0, 1)
        uniform = rng.random(index.size, dtype=np.float32)
        dropped = index[uniform < p_drop]
        out.ravel()[dropped] = 0  # A view: out is C-contiguous.
        n_valid -= dropped.size
    if effects.noise:
        # sigma_z = z^2 sigma_d / (f B), as `depth_sigma_m`.
        _add_depth_noise(out, _standard_normal_f32(rng, n_valid), np.float32(
            effects.sigma_disparity_px / (effects.fx_px * effects.baseline_m)))
    if effects.edge_mix_prob > 0:
        mix_edge_disparities(out, depth_m, effects, rng)
    if effects.disparity_step_px > 0:
        quantise_disparity(out, effects.fx_px, effects.baseline_m, effects.disparity_step_px)
    return out


def second_imager_p_SR(effects: D400Effects) -> np.ndarray | None:
    """p_SR (3,), metres: the right imager R in the frame S of the left (reference) imager, the
    depth image's optical frame: B along +x, the geometry `occlusion_shadow` and the left band
    assume (a point at left pixel u appears at u - f B / z in the right image). None when the
    shadows are off: what the right imager cannot see then still gets depth. The view forecast
    (sensing/view_proxy.py) casts its rays to this point too."""
    return np.array([effects.baseline_m, 0.0, 0.0]) if effects.shadows else None


def occlusion_shadow(depth_m: np.ndarray, fx_px: float, baseline_m: float) -> np.ndarray:
    """(H, W) bool: the pixels of the left (reference) imager that the right imager cannot see.

    The right imager sits at +B along x (`second_imager_p_SR`), so a point at left pixel u with disparity d = f B / z
    appears at x_r = u - d in the right image. A closer surface to its right hides it when it
    reaches over that column: min over u' > u of (u' - d(u')) < u - d(u) (a right-to-left running
    minimum along each row, compiled). Pixels without depth (0, NaN, +inf) hide nothing and are not
    marked.

    Args:
        depth_m: (H, W) depth, metres.
        fx_px: focal length, pixels; baseline_m: B, metres.
    """
    z = np.ascontiguousarray(depth_m)
    if z.dtype not in (np.float32, np.float64):
        z = z.astype(np.float64)
    shadow = np.zeros(z.shape, dtype=np.bool_)
    _shadow_rows(z, float(fx_px * baseline_m), shadow)
    return shadow


@_jit
def _shadow_rows(z, fb, shadow):
    H, W = z.shape
    for v in range(H):
        right_min = np.inf  # min of u' - d(u') over u' > u
        for u in range(W - 1, -1, -1):
            zu = np.float64(z[v, u])
            if zu > 0 and zu < np.inf:  # False for NaN
                x_r = u - fb / zu
                if right_min < x_r:
                    shadow[v, u] = True
                right_min = min(right_min, x_r)


def mix_edge_disparities(out: np.ndarray, reference: np.ndarray, effects: D400Effects,
                         rng: np.random.Generator) -> int:
    """Gives a fraction of the pixels at disparity jumps a disparity between theirs and a neighbour's.

    The edges are those of `reference`, the depth before the dropout and the noise: a candidate is
    a pixel measurable there (finite, in range, right of the left band) whose left or right
    neighbour is too, with a disparity that differs by more than effects.edge_jump_px and by more
    than twice the steps on either side of that pair (a discontinuity, not a steep surface at
    grazing incidence, whose steps are all alike); the larger jump is its partner. Two float32
    uniforms are drawn per candidate, in row-major order, all of the first (kept where <
    effects.edge_mix_prob) and then all of the second (w): the kept pixel gets the depth of the
    disparity d + w (d_partner - d), even where the grazing dropout had removed it (the window
    that straddles the edge matches, at a disparity in between).

    Args:
        out: (H, W) float32 depth, metres, 0 = invalid; changed in place.
        reference: (H, W) depth, metres (0, NaN or inf = no return), the shadows applied.
        effects: the sensor parameters.
        rng: the generator (see `apply_d400_effects` for the order of the draws).

    Returns:
        The number of pixels mixed.
    """
    z = np.ascontiguousarray(reference)
    if z.dtype not in (np.float32, np.float64):
        z = z.astype(np.float64)
    fb = float(effects.fx_px * effects.baseline_m)
    band_fb = fb if effects.left_band else 0.0
    index, d, jump = _edge_candidates(z, fb, band_fb, float(effects.depth_min_m), float(effects.depth_max_m),
                                      float(effects.edge_jump_px))
    draws = rng.random(2 * index.size, dtype=np.float32)
    kept = draws[:index.size] < effects.edge_mix_prob
    w = draws[index.size:][kept].astype(np.float64)
    out.ravel()[index[kept]] = (fb / (d[kept] + w * jump[kept])).astype(np.float32)
    return int(kept.sum())


@_jit
def _edge_candidates(z, fb, band_fb, depth_min_m, depth_max_m, jump_px):
    """(row-major indices (N,), their disparities (N,), the jumps to their partners (N,)) of the
    candidates of `mix_edge_disparities`."""
    H, W = z.shape
    d = np.empty(W)  # NaN where not measurable
    step = np.zeros(W + 1)  # step[u + 1] = d[u + 1] - d[u]; 0 beside a hole
    index = np.empty(4 * W, np.int64)
    d_out = np.empty(4 * W)
    jump_out = np.empty(4 * W)
    n = 0
    for v in range(H):
        for u in range(W):
            zu = np.float64(z[v, u])
            ok = zu >= depth_min_m and zu <= depth_max_m and np.float64(u) >= band_fb / zu
            d[u] = fb / zu if ok else np.nan
        for u in range(W - 1):
            s = d[u + 1] - d[u]
            step[u + 1] = s if s == s else 0.0
        if index.size - n < W:
            index, d_out, jump_out = _grown(index, n), _grown(d_out, n), _grown(jump_out, n)
        for u in range(W):
            if d[u] != d[u]:
                continue
            best = 0.0
            for j, sign in ((u + 1, 1.0), (u, -1.0)):  # the pair (u, u + 1), then (u - 1, u)
                s = step[j]
                side = max(abs(step[j - 1]) if j >= 1 else 0.0, abs(step[j + 1]) if j + 1 <= W else 0.0)
                if abs(s) > jump_px and abs(s) > 2 * side and abs(s) > abs(best):
                    best = sign * s
            if best != 0.0:
                index[n], d_out[n], jump_out[n] = v * W + u, d[u], best
                n += 1
    return index[:n], d_out[:n], jump_out[:n]


def quantise_disparity(out: np.ndarray, fx_px: float, baseline_m: float, step_px: float) -> None:
    """Rounds the disparity f B / z of every pixel with depth to a multiple of step_px, in place.

    z becomes f B / (k step_px), k = round(f B / (z step_px)); a pixel rounded to k = 0 (farther than
    2 f B / step_px) becomes 0. `out`: (H, W) float32 metres, 0 = invalid.
    """
    if not out.flags.c_contiguous:
        raise BestviewError("quantise_disparity: expected a C-contiguous depth image")
    _quantise(out.reshape(-1), float(fx_px * baseline_m), float(step_px))


@_jit
def _quantise(out, fb, step_px):
    for i in range(out.size):
        z = np.float64(out[i])
        if z > 0:
            k = np.round(fb / (z * step_px))
            out[i] = fb / (k * step_px) if k > 0 else 0.0
