"""Point pair features: the model's hash table and the voting (Drost et al. 2010, Vidal et al. 2018).

Drost, Ulrich, Navab and Ilic, "Model globally, match locally: efficient and robust 3D object
recognition" (CVPR 2010): a pair of oriented points (p_r, n_r), (p_s, n_s) with d = p_s - p_r has
the feature

    F = (|d|, angle(n_r, d), angle(n_s, d), angle(n_r, n_s)),

quantized with the distance step and the angle step. Training stores every model pair under its
quantized feature (a dense table of offsets into pairs sorted by feature). A model point and the
rotation alpha about its normal, once the normal is aligned with the scene point's, give a pose
(the local coordinates); each scene pair (s_r, s_i) votes, in the accumulator of its reference point
s_r, for (m_r, alpha) of every model pair with its feature. alpha = alpha_s - alpha_m is split
into a scene part and a model part computed once per pair (Drost section 3.4).

From Vidal, Lin, Lladó and Martí (Sensors 2018): scene pairs limited to the model diameter, votes
spread to the neighbouring feature and alpha bins, and a reference point's votes for one (feature,
alpha_s) cast once (a flag bit per alpha bin). Ours: a scene pair votes for at most `cap` model
pairs of a bin (a window at its own phase in a fixed pseudo-random order), which weights ambiguous
features down as the inverse bin frequency of Hinterstoisser et al. (ECCV 2016) does. The voting
is compiled with numba (`_vote_block`), angle bins read from cosine thresholds (`_angle_lookup`).

Shapes: model points p_PM (N, 3) and normals n_PM (N, 3) in the part frame P, metres; scene points
p_CS (S, 3), normals n_CS (S, 3) in the cloud frame C.
"""

from __future__ import annotations

import logging
import math
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field

import numba
import numpy as np

from bestview_drake.perception.grid import cell_grid, column_runs, kernel_threads

_log = logging.getLogger(__name__)

#: A voting that visits more candidate pairs than this logs its progress (INFO, every 10 %): a
#: whole camera frame of a small part visits about 9e7 (a 640 x 480 BOP frame), a cloud that
#: fills a volume (noise) many more.
LOUD_PAIRS = 1e8
#: The most candidate pairs a whole-scan voting visits (about a minute on one core): a scene with
#: more (a cloud that fills a volume rather than lines a surface; a real frame of a small part
#: stays below a third of it, its samples are spaced relative to the part) takes every k-th
#: reference point of those it was given, k as small as fits, with a warning.
MAX_PAIRS = 3e8


def reference_stride(p_CS: np.ndarray, max_distance_m: float, stride: int, max_pairs: float = MAX_PAIRS) -> int:
    """The stride (>= `stride`) of the reference points among the scene samples p_CS (S, 3) that keeps
    the voting's candidate pairs (`candidate_pairs`) within max_pairs."""
    pairs = candidate_pairs(p_CS, max_distance_m) / stride
    if pairs <= max_pairs:
        return stride
    wider = int(math.ceil(stride * pairs / max_pairs))
    _log.warning("the scan's %d samples make %.2g candidate pairs, more than %.2g (a cloud filling a volume, not a "
                 "surface?): voting from every %d-th sample instead of every %d-th", len(p_CS), pairs, max_pairs,
                 wider, stride)
    return wider


@dataclass(frozen=True)
class PpfTable:
    """The model's point pair features, grouped by quantized feature.

    Fields:
        distance_step_m, angle_step_rad: quantization steps.
        n_distance, n_angle, n_alpha: bins of |d|, of each feature angle (over [0, pi]) and of
            alpha (over [0, 2 pi)).
        offsets: (K + 1,) int64; the pairs with feature key k are entries offsets[k]:offsets[k+1],
            in a fixed pseudo-random order within the bin.
        model_cell: (P,) int32 m_r * n_alpha of each entry, its row in the accumulator.
        alpha_bin: (P,) int16 quantized alpha_m of each entry.
        vote_cell: (P,) int32 2 m_r n_alpha + n_alpha - alpha_m, derived from the two above: a
            scene pair with alpha_s votes at vote_cell + alpha_s in the doubled accumulator of
            `_vote_block` (no wrap-around to test per vote).
    """

    distance_step_m: float
    angle_step_rad: float
    n_distance: int
    n_angle: int
    n_alpha: int
    offsets: np.ndarray
    model_cell: np.ndarray
    alpha_bin: np.ndarray
    vote_cell: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        cell = 2 * self.model_cell.astype(np.int32) + (self.n_alpha - self.alpha_bin.astype(np.int32))
        object.__setattr__(self, "vote_cell", cell)


@dataclass(frozen=True)
class Votes:
    """The accumulator peak of each scene reference point.

    Fields:
        reference: (H,) index of the scene reference point s_r.
        model_index: (H,) index of the model point m_r of the peak.
        alpha_rad: (H,) rotation about the aligned normals.
        votes: (H,) the peak's (spread) vote count.
    """

    reference: np.ndarray
    model_index: np.ndarray
    alpha_rad: np.ndarray
    votes: np.ndarray


def local_frames(n: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations R whose rows are (n, e_y, e_z): R n = e_x, a right-handed frame.

    The pose that aligns a model point with a scene point is T_s^-1 R_x(alpha) T_m with
    T = [R, -R p] (Drost eq. 2); any e_y orthogonal to n works if used consistently.
    """
    n = np.asarray(n, dtype=float)
    helper = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e_y = np.cross(helper, n)
    e_y /= np.linalg.norm(e_y, axis=1, keepdims=True)
    e_z = np.cross(n, e_y)
    return np.stack([n, e_y, e_z], axis=1)


def pair_features(d: np.ndarray, n_r: np.ndarray, n_s: np.ndarray) -> np.ndarray:
    """The features of pairs: (P, 4) rows (|d| m, angle(n_r, d), angle(n_s, d), angle(n_r, n_s)) rad.

    Args:
        d: (P, 3) p_s - p_r, metres.
        n_r, n_s: (P, 3) unit normals of the reference and the second point.
    """
    dist = np.linalg.norm(d, axis=1)
    d_hat = d / np.maximum(dist, 1e-12)[:, None]
    cosines = np.stack([np.einsum("ij,ij->i", n_r, d_hat), np.einsum("ij,ij->i", n_s, d_hat),
                        np.einsum("ij,ij->i", n_r, n_s)], axis=1)
    return np.concatenate([dist[:, None], np.arccos(np.clip(cosines, -1.0, 1.0))], axis=1)


def pair_alpha(frames_r: np.ndarray, d: np.ndarray) -> np.ndarray:
    """alpha of pairs (Drost's alpha_m or alpha_s): the angle of R_r d about x, in (-pi, pi].

    Args:
        frames_r: (P, 3, 3) local frames of the reference points (`local_frames`).
        d: (P, 3) p_s - p_r.
    """
    return np.arctan2(np.einsum("ij,ij->i", frames_r[:, 2], d), np.einsum("ij,ij->i", frames_r[:, 1], d))


def _alpha_bin(alpha: np.ndarray, n_alpha: int) -> np.ndarray:
    return np.floor((alpha + math.pi) * (n_alpha / (2 * math.pi))).astype(np.int64) % n_alpha


def _scaled(table: PpfTable, features: np.ndarray) -> np.ndarray:
    """Features in bin units: (P, 4) floats whose floors are the bins."""
    steps = np.array([table.distance_step_m] + [table.angle_step_rad] * 3)
    return features / steps


def _keys(table: PpfTable, bins: np.ndarray) -> np.ndarray:
    limits = np.array([table.n_distance, table.n_angle, table.n_angle, table.n_angle]) - 1
    q = np.clip(bins, 0, limits)
    a = table.n_angle
    return ((q[:, 0] * a + q[:, 1]) * a + q[:, 2]) * a + q[:, 3]


def train_ppf(p_PM: np.ndarray, n_PM: np.ndarray, distance_step_m: float, angle_step_rad: float,
              max_distance_m: float) -> PpfTable:
    """Builds the table of all ordered model pairs (Drost section 3.2).

    Args:
        p_PM, n_PM: (N, 3) model points and unit normals, part frame.
        distance_step_m: quantization of |d|.
        angle_step_rad: quantization of the angles and of alpha.
        max_distance_m: the model diameter; sets the number of distance bins.
    """
    n_points = len(p_PM)
    n_distance = int(math.ceil(max_distance_m / distance_step_m)) + 1
    n_angle = int(math.ceil(math.pi / angle_step_rad))
    n_alpha = int(round(2 * math.pi / angle_step_rad))
    table = PpfTable(distance_step_m, angle_step_rad, n_distance, n_angle, n_alpha,
                     np.zeros(1, np.int64), np.zeros(0, np.int32), np.zeros(0, np.int16))
    frames = local_frames(n_PM)
    keys, references, alphas = [], [], []
    for start in range(0, n_points, 256):  # rows of the pair matrix, to bound memory
        r = np.repeat(np.arange(start, min(start + 256, n_points)), n_points)
        s = np.tile(np.arange(n_points), len(r) // n_points)
        r, s = r[r != s], s[r != s]
        d = p_PM[s] - p_PM[r]
        keys.append(_keys(table, np.floor(_scaled(table, pair_features(d, n_PM[r], n_PM[s]))).astype(np.int64)))
        references.append(r)
        alphas.append(_alpha_bin(pair_alpha(frames[r], d), n_alpha))
    key = np.concatenate(keys)
    shuffle = np.random.default_rng(0).permutation(len(key))
    order = np.lexsort((shuffle, key))
    counts = np.bincount(key, minlength=n_distance * n_angle**3)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return PpfTable(distance_step_m, angle_step_rad, n_distance, n_angle, n_alpha, offsets,
                    (np.concatenate(references)[order] * n_alpha).astype(np.int32),
                    np.concatenate(alphas)[order].astype(np.int16))


def candidate_pairs(p_CS: np.ndarray, max_distance_m: float) -> int:
    """How many (reference, second point) pairs the voting visits when every point of p_CS (S, 3),
    metres, is a reference: for each point, the points in the 3 x 3 x 3 cells of edge
    max_distance_m around its own (what `_vote_block` walks, before the distance test)."""
    if len(p_CS) == 0:
        return 0
    cells = cell_grid(np.asarray(p_CS, dtype=np.float64), max_distance_m)
    counts = np.diff(cells.cell_start)
    extent = cells.extent
    ijk = np.stack(np.unravel_index(cells.cell_keys, tuple(extent)), axis=1)
    around = np.zeros(len(counts), np.int64)
    for offset in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1])).reshape(3, -1).T:
        q = ijk + offset
        inside = np.all((q >= 0) & (q < extent), axis=1)
        key = (q[:, 0] * extent[1] + q[:, 1]) * extent[2] + q[:, 2]
        at = np.searchsorted(cells.cell_keys, key)
        hit = inside & (at < len(counts))
        hit[hit] = cells.cell_keys[at[hit]] == key[hit]
        around[hit] += counts[at[hit]]
    return int(np.dot(counts, around))


def vote(table: PpfTable, n_model: int, p_CS: np.ndarray, n_CS: np.ndarray, references: np.ndarray,
         max_distance_m: float, cap: int, spread_margin: float, allowed: np.ndarray | None = None) -> Votes:
    """Votes in the (model point, alpha) accumulator of each reference point; returns its peaks.

    The scene pairs are found on a grid of cells of edge max_distance_m (`grid.cell_grid`); the voting
    is `_vote_block`, compiled by numba (cached on disk: the first call in a fresh environment
    compiles it, a few seconds), run on blocks of reference points in threads.

    Args:
        table: the model's table (`train_ppf`).
        n_model: N, the number of model points the table was trained on.
        p_CS, n_CS: (S, 3) sampled scene points and unit normals.
        references: (R,) indices of the reference points.
        max_distance_m: scene pairs farther apart than this (the model diameter) are skipped.
        cap: the most model pairs a scene pair votes for (0 = all).
        spread_margin: fraction of a bin in [0, 0.5); values this close to an edge also vote
            across it, and alpha votes spread to the neighbouring bins (0 = neither).
        allowed: optional (R, N n_alpha) uint8, per reference point the accumulator cells
            (m n_alpha + a) its peak may be taken from (`nominal.vote_mask`); a reference point
            with no allowed cell that got votes gets the peak votes 0. None = all cells.
    """
    references = np.asarray(references, dtype=np.int64)
    if len(references) == 0 or len(p_CS) == 0:
        empty = np.zeros(0, np.int64)
        return Votes(empty, empty, np.zeros(0), np.zeros(0))
    p_CS = np.asarray(p_CS, dtype=np.float64)
    cells = cell_grid(p_CS, max_distance_m)  # the kernel sees the points in cell order
    frames = local_frames(np.asarray(n_CS, dtype=np.float64)[cells.order])
    n_sorted, e_y, e_z = (np.ascontiguousarray(frames[:, k]) for k in range(3))
    p_sorted = p_CS[cells.order]
    position = np.empty(len(p_CS), np.int64)
    position[cells.order] = np.arange(len(p_CS))
    grid = cells.arrays()
    quantization = (table.n_distance, table.n_angle, table.n_alpha, table.distance_step_m, table.angle_step_rad)
    angles = _angle_lookup(table.n_angle, table.angle_step_rad, float(spread_margin))
    sorted_references = position[references]
    model_index, alpha_bin, votes = (np.zeros(len(references), np.int64) for _ in range(3))
    if allowed is None:
        allowed = np.zeros((0, 0), np.uint8)
    elif allowed.shape != (len(references), n_model * table.n_alpha):
        raise ValueError(f"allowed: expected shape {(len(references), n_model * table.n_alpha)}, got {allowed.shape}")

    def run(block: tuple[int, int]) -> None:
        _vote_block(block[0], block[1], p_sorted, n_sorted, e_y, e_z, sorted_references, grid,
                    float(max_distance_m), table.offsets, table.vote_cell, n_model, quantization, angles, int(cap),
                    float(spread_margin), allowed, model_index, alpha_bin, votes)

    # The kernel releases the GIL: blocks of reference points run in threads, each writing its
    # own rows, so the result does not depend on the number of threads.
    workers = max(1, min(kernel_threads(), len(references) // 64))
    pairs = candidate_pairs(p_CS, max_distance_m) * len(references) / len(p_CS)
    loud = pairs > LOUD_PAIRS
    edges = np.linspace(0, len(references), (40 if loud else 4 * workers) + 1).astype(np.int64)
    if loud:
        _log.info("voting: %d reference points, %.2g candidate pairs (progress every 10 %%)", len(references), pairs)
    start, reported = time.perf_counter(), 0
    with ThreadPoolExecutor(workers) as pool:
        futures = [pool.submit(run, block) for block in zip(edges[:-1], edges[1:])]
        for done, future in enumerate(as_completed(futures), start=1):
            future.result()
            if loud and 10 * done // len(futures) > reported:
                reported = 10 * done // len(futures)
                _log.info("voting: %d %% in %.1f s", 10 * reported, time.perf_counter() - start)
    centre = alpha_bin + (0.5 if spread_margin > 0 else 0.0)
    return Votes(references, model_index, centre * (2 * math.pi / table.n_alpha), np.maximum(votes, 0).astype(float))


@numba.njit(cache=True)
def _angle_rank(c, angle_step_rad, margin):
    """3 bin + 0, 1 or 2 of the angle acos(c): 0 within `margin` (a fraction of a bin) of the bin's
    lower edge, 2 within it of the upper edge, else 1; computed as the numpy voting did."""
    value = math.acos(min(max(c, -1.0), 1.0)) / angle_step_rad
    bin_a = math.floor(value)
    frac = value - bin_a
    near = 0 if frac < margin else 2 if frac > 1 - margin else 1
    return 3 * bin_a + near


@numba.njit(cache=True)
def _angle_lookup(n_angle, angle_step_rad, margin):
    """The angle ranks (`_angle_rank`) of cosines without an acos per value.

    The rank falls as c grows, so rank(c) = #{j : c <= thresholds[j]}, thresholds[j] the largest
    cosine of rank > j (found by bisection on the same acos, so the ranks are exactly those of
    `_angle_rank`). grid_start (G,) counts the thresholds above each of G equal cells of [-1, 1],
    where the count of a cosine starts.

    Returns:
        thresholds (3 n_angle + 3,) non-increasing; grid_start (G,) int64.
    """
    n_ranks = 3 * n_angle + 3
    thresholds = np.full(n_ranks, -np.inf)
    for j in range(n_ranks):
        if _angle_rank(-1.0, angle_step_rad, margin) <= j:
            continue
        lo, hi = -1.0, 1.0  # rank(lo) > j
        if _angle_rank(hi, angle_step_rad, margin) > j:
            lo = hi
        while True:
            mid = 0.5 * (lo + hi)
            if mid == lo or mid == hi:
                break
            if _angle_rank(mid, angle_step_rad, margin) > j:
                lo = mid
            else:
                hi = mid
        thresholds[j] = lo
    cells = 4096
    grid_start = np.zeros(cells, np.int64)
    for g in range(cells):
        top = -1.0 + (g + 1) * (2.0 / cells) + 1e-9  # above every cosine put in cell g
        while grid_start[g] < n_ranks and thresholds[grid_start[g]] >= top:
            grid_start[g] += 1
    return thresholds, grid_start


@numba.njit(cache=True, nogil=True)
def _vote_block(lo, hi, p_CS, n_CS, e_y, e_z, references, grid, max_distance_m, offsets, vote_cell, n_model,
                quantization, angles, cap, margin, allowed, out_model, out_alpha, out_votes):
    """PPF voting for the reference points lo:hi (Drost et al. 2010 section 3.3, with the
    improvements of Vidal et al. 2018).

    For each reference point s_r = p_CS[references[i]], every scene point s_i within
    max_distance_m (Vidal: pairs limited to the model diameter) gives the pair feature F(s_r, s_i)
    (|d| m and three angles rad, as `pair_features`) and alpha_s (`pair_alpha`), bin a_s. Its
    quantized key, and the key across each bin edge its value lies within `margin` of (Vidal's
    neighbouring bins), select the model pairs of that feature in the table; each (key, a_s) votes
    once per reference point (Vidal's flags, one bit per alpha bin). A selected model pair
    (m_r, a_m) casts one vote for (m_r, a_s - a_m mod n_alpha) (Drost's alpha = alpha_s -
    alpha_m): at vote_cell + a_s of a doubled (N, 2 n_alpha) accumulator whose halves are summed
    at the end. A bin with more than `cap` entries (cap > 0) gives a window of `cap` consecutive
    entries starting at the phase ((i mod 48) K + key) n_alpha + a_s modulo (count - cap + 1), K
    the number of keys: the numpy voting this replaces worked on chunks of 48 reference points,
    and that phase keeps its results. With margin > 0 a vote also counts in the previous alpha
    bin (Vidal's spread), so the peak's alpha lies between two bins.

    Args:
        lo, hi: the positions in `references` to vote for.
        p_CS, n_CS: (S, 3) scene points (metres) and unit normals, sorted by cell; e_y, e_z:
            (S, 3) the 2nd and 3rd rows of their local frames (`local_frames`).
        references: (R,) int64 indices of the reference points (in the sorted points).
        grid: `grid.cell_grid(p_CS, max_distance_m).arrays()`.
        offsets, vote_cell: the table's (`PpfTable`); n_model: N model points.
        quantization: (n_distance, n_angle, n_alpha, distance_step_m, angle_step_rad).
        angles: `_angle_lookup(n_angle, angle_step_rad, margin)`, the angle bins from cosines.
        cap: the most entries of a bin one pair votes for (0 = all).
        margin: the spread margin, a fraction of a bin (0 = no spread).
        allowed: (R, N n_alpha) uint8, the cells each reference point's peak may be taken from,
            or (0, 0): all.
        out_model, out_alpha, out_votes: (R,) int64, written at lo:hi: the model point, alpha bin
            and (spread) count of each reference's peak, the first maximum in (m_r, alpha) order.
    """
    n_distance, n_angle, n_alpha, distance_step_m, angle_step_rad = quantization
    thresholds, grid_start = angles
    half_grid = len(grid_start) / 2.0
    n_keys = len(offsets) - 1
    flags = np.zeros((n_keys, (n_alpha + 63) // 64), np.uint64)
    stamp = np.full(n_keys, -1, np.int64)
    accumulator = np.zeros(n_model * 2 * n_alpha, np.int32)
    folded = np.empty(n_alpha + 1, np.int64)
    r2 = max_distance_m * max_distance_m
    alpha_scale = n_alpha / (2.0 * math.pi)
    strides = np.array([n_angle ** 3, n_angle * n_angle, n_angle, 1], np.int64)
    limits = np.array([n_distance - 1, n_angle - 1, n_angle - 1, n_angle - 1], np.int64)
    cosines = np.empty(3)
    restricted = allowed.shape[0] > 0
    runs = np.empty((9, 2), np.int64)
    keys = np.empty(9, np.int64)
    for i in range(lo, hi):
        r = references[i]
        local = i % 48
        for run in range(column_runs(grid, r, runs)):
            for s in range(runs[run, 0], runs[run, 1]):
                if s == r:
                    continue
                d0 = p_CS[s, 0] - p_CS[r, 0]
                d1 = p_CS[s, 1] - p_CS[r, 1]
                d2 = p_CS[s, 2] - p_CS[r, 2]
                dd = d0 * d0 + d1 * d1 + d2 * d2
                if dd > r2:
                    continue
                dist = math.sqrt(dd)
                length = max(dist, 1e-12)
                h0, h1, h2 = d0 / length, d1 / length, d2 / length
                cosines[0] = n_CS[r, 0] * h0 + n_CS[r, 1] * h1 + n_CS[r, 2] * h2
                cosines[1] = n_CS[s, 0] * h0 + n_CS[s, 1] * h1 + n_CS[s, 2] * h2
                cosines[2] = n_CS[r, 0] * n_CS[s, 0] + n_CS[r, 1] * n_CS[s, 1] + n_CS[r, 2] * n_CS[s, 2]
                scaled = dist / distance_step_m
                bin_d = math.floor(scaled)
                own = min(bin_d, limits[0]) * strides[0]
                n_own = 1
                if margin > 0:
                    frac = scaled - bin_d
                    if frac < margin and bin_d > 0:
                        keys[n_own] = -strides[0]
                        n_own += 1
                    if frac > 1 - margin and bin_d < limits[0]:
                        keys[n_own] = strides[0]
                        n_own += 1
                for k in range(3):
                    # rank = 3 bin + (0: within margin of the lower edge, 1: not near, 2: near
                    # the upper edge), as from acos(c) / angle_step_rad (`_angle_lookup`).
                    c = min(max(cosines[k], -1.0), 1.0)
                    rank = grid_start[min(int((c + 1.0) * half_grid), len(grid_start) - 1)]
                    while rank < len(thresholds) and c <= thresholds[rank]:
                        rank += 1
                    bin_a, near = rank // 3, rank % 3
                    own += min(bin_a, limits[k + 1]) * strides[k + 1]
                    if near == 0 and bin_a > 0:
                        keys[n_own] = -strides[k + 1]
                        n_own += 1
                    if near == 2 and bin_a < limits[k + 1]:
                        keys[n_own] = strides[k + 1]
                        n_own += 1
                keys[0] = 0
                for q in range(n_own):
                    keys[q] += own
                alpha = math.atan2(e_z[r, 0] * d0 + e_z[r, 1] * d1 + e_z[r, 2] * d2,
                                   e_y[r, 0] * d0 + e_y[r, 1] * d1 + e_y[r, 2] * d2)
                a_s = int(math.floor((alpha + math.pi) * alpha_scale))  # >= 0: alpha >= -pi
                if a_s >= n_alpha:
                    a_s -= n_alpha
                word, bit = a_s // 64, np.uint64(1) << np.uint64(a_s % 64)
                for q in range(n_own):
                    k = keys[q]
                    first = offsets[k]
                    count = offsets[k + 1] - first
                    if count == 0:
                        continue
                    if stamp[k] != i:
                        stamp[k] = i
                        flags[k, :] = 0
                    if flags[k, word] & bit:
                        continue
                    flags[k, word] |= bit
                    taken = min(count, cap) if cap > 0 else count
                    start = first
                    if count > taken:
                        start += ((local * n_keys + k) * n_alpha + a_s) % (count - taken + 1)
                    for e in range(start, start + taken):
                        accumulator[vote_cell[e] + a_s] += 1
        best, best_votes = 0, -1
        for m in range(n_model):  # the peak, folding the halves and clearing them for the next point
            row = 2 * m * n_alpha
            for a in range(n_alpha):
                folded[a] = accumulator[row + a] + accumulator[row + n_alpha + a]
                accumulator[row + a] = 0
                accumulator[row + n_alpha + a] = 0
            folded[n_alpha] = folded[0] if margin > 0 else 0  # the spread: bin a + 1, wrapped
            for a in range(n_alpha):
                if restricted and allowed[i, m * n_alpha + a] == 0:
                    continue
                count_a = folded[a] + (folded[a + 1] if margin > 0 else 0)
                if count_a > best_votes:
                    best, best_votes = m * n_alpha + a, count_a
        out_model[i] = best // n_alpha
        out_alpha[i] = best % n_alpha
        out_votes[i] = best_votes


def poses_from_votes(votes: Votes, p_PM: np.ndarray, n_PM: np.ndarray, p_CS: np.ndarray,
                     n_CS: np.ndarray) -> np.ndarray:
    """The pose X_CP = T_s^-1 R_x(alpha) T_m of each peak (Drost eq. 2): (H, 4, 4)."""
    R_m = local_frames(n_PM[votes.model_index])
    R_s = local_frames(n_CS[votes.reference])
    c, s = np.cos(votes.alpha_rad), np.sin(votes.alpha_rad)
    R_x = np.zeros((len(c), 3, 3))
    R_x[:, 0, 0] = 1.0
    R_x[:, 1, 1], R_x[:, 1, 2], R_x[:, 2, 1], R_x[:, 2, 2] = c, -s, s, c
    R = np.transpose(R_s, (0, 2, 1)) @ R_x @ R_m
    X = np.tile(np.eye(4), (len(c), 1, 1))
    X[:, :3, :3] = R
    X[:, :3, 3] = p_CS[votes.reference] - np.einsum("hij,hj->hi", R, p_PM[votes.model_index])
    return X
