"""Sets of voxels covered by axis-aligned boxes: the OctoMap's obstacles and a cloud's collision
geometry (few boxes, each a convex piece for Drake). Pure numpy; indices and corners in voxel
units (a voxel of side s at index i spans [s i, s (i + 1)))."""

from __future__ import annotations

import numpy as np


def merge_voxels(index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Covers a set of voxels exactly with few axis-aligned boxes (greedy: grow along x, then y, then z).

    Args:
        index: (N, 3) integer voxel indices.

    Returns:
        (lower, upper): (M, 3) integer corners of the boxes, lower inclusive, upper exclusive, in
        voxel units. Every voxel lies in exactly one box; no box holds a free voxel.
    """
    index = np.asarray(index, dtype=np.int64).reshape(-1, 3)
    if len(index) == 0:
        return np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3), dtype=np.int64)
    origin = index.min(axis=0)
    local = index - origin
    grid = np.zeros(local.max(axis=0) + 1, dtype=bool)
    grid[tuple(local.T)] = True
    lowers, uppers = [], []
    for i, j, k in sorted(map(tuple, local), key=lambda v: (v[2], v[1], v[0])):
        if not grid[i, j, k]:
            continue  # already in a box
        x = i + 1
        while x < grid.shape[0] and grid[x, j, k]:
            x += 1
        y = j + 1
        while y < grid.shape[1] and grid[i:x, y, k].all():
            y += 1
        z = k + 1
        while z < grid.shape[2] and grid[i:x, j:y, z].all():
            z += 1
        grid[i:x, j:y, k:z] = False
        lowers.append((i, j, k))
        uppers.append((x, y, z))
    return np.array(lowers) + origin, np.array(uppers) + origin
