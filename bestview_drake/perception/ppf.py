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

From Vidal, Lin, Lladó and Martí ("A method for 6D pose estimation of free-form rigid objects using
point pair features on range data", Sensors 2018, the best PPF method of the BOP challenge 2017/18):
scene pairs are limited to the model diameter; a feature value close to a bin edge also votes in
the neighbouring bin (in the direction of its quantization error); the votes of a reference point
for one (feature, alpha_s) are cast once only (their flag array, here a sort); and the alpha
votes spread to the neighbouring alpha bins. One addition of ours keeps numpy voting fast: a scene
pair votes for at most `cap` model pairs of a bin. A fuller bin (coplanar pairs all share a few)
is stored in a fixed pseudo-random order and each pair takes a window of `cap` entries at its own
phase. This weights ambiguous features down, much as the inverse bin frequency of Hinterstoisser
et al. ("Going further with point pair features", ECCV 2016) does.

Shapes: model points p_PM (N, 3) and normals n_PM (N, 3) in the part frame P, metres; scene points
p_CS (S, 3), normals n_CS (S, 3) in the cloud frame C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

# Reference points voted for together: bounds the accumulator at chunk x N x n_alpha counts.
_CHUNK = 48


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
    """

    distance_step_m: float
    angle_step_rad: float
    n_distance: int
    n_angle: int
    n_alpha: int
    offsets: np.ndarray
    model_cell: np.ndarray
    alpha_bin: np.ndarray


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


def _spread_keys(table: PpfTable, scaled: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """The pair's own key and, for each value within `margin` of a bin edge, the key across it.

    Returns:
        keys (Q,) and the index (Q,) of the pair each key belongs to.
    """
    bins = np.floor(scaled).astype(np.int64)
    own = _keys(table, bins)
    keys, owners = [own], [np.arange(len(bins))]
    if margin > 0:
        frac = scaled - bins
        a = table.n_angle
        for dim, stride in enumerate((a**3, a * a, a, 1)):
            below, above = frac[:, dim] < margin, frac[:, dim] > 1 - margin
            limit = (table.n_distance if dim == 0 else a) - 1
            below &= bins[:, dim] > 0
            above &= bins[:, dim] < limit
            for chosen, sign in ((below, -1), (above, 1)):
                keys.append(own[chosen] + sign * stride)
                owners.append(np.flatnonzero(chosen))
    return np.concatenate(keys), np.concatenate(owners)


def vote(table: PpfTable, n_model: int, p_CS: np.ndarray, n_CS: np.ndarray, references: np.ndarray,
         max_distance_m: float, cap: int, spread_margin: float) -> Votes:
    """Votes in the (model point, alpha) accumulator of each reference point; returns its peaks.

    Args:
        table: the model's table (`train_ppf`).
        n_model: N, the number of model points the table was trained on.
        p_CS, n_CS: (S, 3) sampled scene points and unit normals.
        references: (R,) indices of the reference points.
        max_distance_m: scene pairs farther apart than this (the model diameter) are skipped.
        cap: the most model pairs a scene pair votes for (0 = all).
        spread_margin: fraction of a bin; values this close to an edge also vote across it, and
            alpha votes spread to the neighbouring bins (0 = neither).
    """
    tree = cKDTree(p_CS)
    frames = local_frames(n_CS)
    n_alpha, n_keys = table.n_alpha, len(table.offsets) - 1
    peaks = []
    for start in range(0, len(references), _CHUNK):
        r_chunk = references[start:start + _CHUNK]
        lists = tree.query_ball_point(p_CS[r_chunk], max_distance_m)
        lengths = np.fromiter(map(len, lists), np.int64, len(lists))
        s = np.concatenate(lists).astype(np.int64) if lengths.sum() else np.zeros(0, np.int64)
        local = np.repeat(np.arange(len(r_chunk)), lengths)
        r = r_chunk[local]
        keep = r != s
        r, s, local = r[keep], s[keep], local[keep]
        d = p_CS[s] - p_CS[r]
        alpha_s = _alpha_bin(pair_alpha(frames[r], d), n_alpha)
        keys, owner = _spread_keys(table, _scaled(table, pair_features(d, n_CS[r], n_CS[s])), spread_margin)
        # Vidal's flags: one vote set per (reference, feature, alpha_s).
        code = np.sort((local[owner] * n_keys + keys) * n_alpha + alpha_s[owner])
        code = code[np.concatenate(([True], code[1:] != code[:-1]))]
        alpha_s = code % n_alpha
        keys = (code // n_alpha) % n_keys
        local = code // (n_alpha * n_keys)
        first = table.offsets[keys]
        count = table.offsets[keys + 1] - first
        taken = np.minimum(count, cap) if cap > 0 else count
        # A window of `taken` consecutive entries of the (shuffled) bin, starting at a phase that
        # differs between pairs: entry = first + phase + (vote number within the pair).
        phase = code % (count - taken + 1)
        ends = np.cumsum(taken)
        entry = np.repeat((first + phase - (ends - taken)).astype(np.int32), taken)
        entry += np.arange(len(entry), dtype=np.int32)
        # The cell of (m_r, alpha_s - alpha_m modulo n_alpha) in the reference's accumulator.
        alpha_s_vote = np.repeat(alpha_s.astype(np.int16), taken)
        alpha_m_vote = table.alpha_bin[entry]
        cell = np.repeat((local * n_model * n_alpha).astype(np.int32), taken) + table.model_cell[entry]
        cell += alpha_s_vote
        cell -= alpha_m_vote
        cell += n_alpha * (alpha_m_vote > alpha_s_vote)
        accumulator = np.bincount(cell, minlength=len(r_chunk) * n_model * n_alpha).reshape(-1, n_alpha)
        if spread_margin > 0:  # each vote also counts in the previous alpha bin: peaks at k + 1/2
            wrapped = accumulator[:, 0].copy()
            accumulator[:, :-1] += accumulator[:, 1:]
            accumulator[:, -1] += wrapped
        flat = accumulator.reshape(len(r_chunk), -1)
        best = np.argmax(flat, axis=1)
        peaks.append((r_chunk, best // n_alpha, best % n_alpha, flat[np.arange(len(r_chunk)), best]))
    if not peaks:
        empty = np.zeros(0, np.int64)
        return Votes(empty, empty, np.zeros(0), np.zeros(0))
    reference, model_index, alpha_bin, votes = (np.concatenate(x) for x in zip(*peaks))
    centre = alpha_bin + (0.5 if spread_margin > 0 else 0.0)
    return Votes(reference, model_index, centre * (2 * math.pi / n_alpha), votes.astype(float))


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
