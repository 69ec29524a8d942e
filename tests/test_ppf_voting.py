"""The compiled PPF voting against a straightforward reference, and the compiled pose clustering."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bestview_drake.geometry.poses import rotation_angle
from bestview_drake.perception.clustering import cluster_poses
from bestview_drake.perception.ppf import local_frames, pair_alpha, pair_features, train_ppf, vote


def _oriented_box(rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Points on the faces of a 60 x 40 x 30 mm box, with outward normals, metres."""
    half = np.array([0.03, 0.02, 0.015])
    axis = rng.integers(0, 3, count)
    sign = rng.choice([-1.0, 1.0], count)
    p = rng.uniform(-half, half, (count, 3))
    p[np.arange(count), axis] = sign * half[axis]
    n = np.zeros((count, 3))
    n[np.arange(count), axis] = sign
    return p, n


def _reference_vote(table, n_model, p, n, references, max_distance, cap, margin):
    """Drost's voting with Vidal's spread and flags, one pair at a time, as ppf.vote documents it."""
    n_alpha, n_keys = table.n_alpha, len(table.offsets) - 1
    a = table.n_angle
    strides = (a**3, a * a, a, 1)
    limits = (table.n_distance - 1, a - 1, a - 1, a - 1)
    steps = np.array([table.distance_step_m] + [table.angle_step_rad] * 3)
    frames = local_frames(n)
    peaks = []
    for i, r in enumerate(references):
        accumulator = np.zeros((n_model, n_alpha), np.int64)
        cast = set()
        for s in range(len(p)):
            d = p[s] - p[r]
            if s == r or np.linalg.norm(d) > max_distance:
                continue
            scaled = pair_features(d[None], n[r][None], n[s][None])[0] / steps
            bins = np.floor(scaled).astype(int)
            own = sum(min(max(b, 0), lim) * st for b, lim, st in zip(bins, limits, strides))
            keys = [own]
            for b, frac, lim, st in zip(bins, scaled - bins, limits, strides):
                if margin > 0 and frac < margin and b > 0:
                    keys.append(own - st)
                if margin > 0 and frac > 1 - margin and b < lim:
                    keys.append(own + st)
            alpha = pair_alpha(frames[r][None], d[None])[0]
            a_s = int(math.floor((alpha + math.pi) * n_alpha / (2 * math.pi))) % n_alpha
            for key in keys:
                if (key, a_s) in cast:
                    continue
                cast.add((key, a_s))
                first, count = table.offsets[key], table.offsets[key + 1] - table.offsets[key]
                taken = min(count, cap) if cap > 0 else count
                phase = (((i % 48) * n_keys + key) * n_alpha + a_s) % (count - taken + 1)
                for e in range(first + phase, first + phase + taken):
                    accumulator[table.model_cell[e] // n_alpha, (a_s - table.alpha_bin[e]) % n_alpha] += 1
        if margin > 0:
            accumulator = accumulator + np.roll(accumulator, -1, axis=1)
        best = int(np.argmax(accumulator))
        peaks.append((best // n_alpha, best % n_alpha, accumulator.flat[best]))
    return np.array(peaks)


@pytest.mark.parametrize("cap, margin", [(0, 0.0), (0, 0.25), (4, 0.25), (16, 0.1)])
def test_compiled_voting_equals_the_reference(cap, margin):
    rng = np.random.default_rng(3)
    p_PM, n_PM = _oriented_box(rng, 70)
    diameter = float(np.linalg.norm([0.06, 0.04, 0.03]))
    table = train_ppf(p_PM, n_PM, 0.05 * diameter, math.radians(12.0), diameter)
    assert np.diff(table.offsets).max() > 4  # the cap's windows are exercised
    # The scene: the box moved, with noisy normals, and some clutter farther than d away.
    X = np.eye(4)
    X[:3, :3] = Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_matrix()
    X[:3, 3] = [0.1, -0.05, 0.4]
    p_box, n_box = _oriented_box(rng, 90)
    n_box = n_box + rng.normal(0, 0.05, n_box.shape)
    p_CS = np.vstack([p_box @ X[:3, :3].T + X[:3, 3], rng.uniform(0.3, 0.5, (20, 3))])
    n_CS = np.vstack([n_box @ X[:3, :3].T, rng.normal(size=(20, 3))])
    n_CS /= np.linalg.norm(n_CS, axis=1, keepdims=True)
    references = np.arange(len(p_CS))

    votes = vote(table, len(p_PM), p_CS, n_CS, references, diameter, cap, margin)
    expected = _reference_vote(table, len(p_PM), p_CS, n_CS, references, diameter, cap, margin)
    np.testing.assert_array_equal(votes.reference, references)
    np.testing.assert_array_equal(votes.model_index, expected[:, 0])
    centre = expected[:, 1] + (0.5 if margin > 0 else 0.0)
    np.testing.assert_allclose(votes.alpha_rad, centre * 2 * math.pi / table.n_alpha)
    np.testing.assert_array_equal(votes.votes, expected[:, 2])
    assert votes.votes.max() > 10


def test_voting_without_references_or_points_is_empty():
    p, n = _oriented_box(np.random.default_rng(0), 20)
    table = train_ppf(p, n, 0.005, math.radians(12.0), 0.08)
    assert len(vote(table, 20, p, n, np.zeros(0, np.int64), 0.08, 0, 0.25).votes) == 0
    assert len(vote(table, 20, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64), 0.08, 0, 0.25).votes) == 0


def test_clustering_groups_poses_within_both_thresholds():
    rng = np.random.default_rng(5)
    X = np.tile(np.eye(4), (60, 1, 1))
    centres = [Rotation.from_euler("z", 0, degrees=True), Rotation.from_euler("z", 90, degrees=True)]
    truth = rng.integers(0, 2, 60)
    for k in range(60):
        jitter = Rotation.from_rotvec(rng.normal(0, math.radians(3), 3))
        X[k, :3, :3] = (jitter * centres[truth[k]]).as_matrix()
        X[k, :3, 3] = [0.0, 0.1 * truth[k], 0.0] + rng.normal(0, 0.001, 3)
    weights = rng.uniform(1, 2, 60)
    clusters, total, size = cluster_poses(X, weights, 0.01, math.radians(30), 5)
    assert len(clusters) == 2 and sorted(size) == sorted(np.bincount(truth))
    np.testing.assert_allclose(sorted(total), sorted([weights[truth == 0].sum(), weights[truth == 1].sum()]))
    for X_c in clusters:
        k = int(round(X_c[1, 3] / 0.1))
        assert rotation_angle(X_c[:3, :3], centres[k].as_matrix()) < math.radians(2)
