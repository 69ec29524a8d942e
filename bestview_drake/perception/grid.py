"""Points binned in cubic cells, for the radius searches of the compiled loops (PPF voting, normals).

`cell_grid(p, edge_m)` sorts the points by cell; every point within edge_m of a point lies in the
3 x 3 x 3 cells around its own, and the cells of one (x, y) column are consecutive keys, so a
search visits 9 runs of the sorted points (`column_runs`). Unlike a KD-tree this needs no tree
walk in the loops, and the points of a cell lie together in memory.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numba
import numpy as np
from scipy.ndimage import distance_transform_cdt


def kernel_threads() -> int:
    """Threads for the compiled loops: OMP_NUM_THREADS when set (a planner worker process sets 1,
    so N workers use N cores), else the cores this process may use. Results do not depend on it."""
    value = os.environ.get("OMP_NUM_THREADS", "")
    if value.isdigit() and int(value) > 0:
        return int(value)
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


@dataclass(frozen=True)
class CellGrid:
    """Points sorted by cubic cell.

    Fields:
        order: (S,) the points' indices in cell order: the kernels take p[order].
        cell: (S, 3) int64 cell coordinates (from 0) of the sorted points.
        cell_keys: (C,) sorted linear keys (x extent_y + y) extent_z + z of the occupied cells.
        cell_start: (C + 1,) int64: the sorted points of cell_keys[c] are cell_start[c]:cell_start[c + 1].
        extent: (3,) int64 cells along each axis.
    """

    order: np.ndarray
    cell: np.ndarray
    cell_keys: np.ndarray
    cell_start: np.ndarray
    extent: np.ndarray

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(cell, cell_keys, cell_start, extent): what the kernels take."""
        return self.cell, self.cell_keys, self.cell_start, self.extent


def cell_grid(p: np.ndarray, edge_m: float) -> CellGrid:
    """Bins (S, 3) finite points (S >= 1), metres, in cubic cells of edge `edge_m` (> 0)."""
    if not (len(p) >= 1 and edge_m > 0 and np.isfinite(edge_m)):
        raise ValueError(f"cell_grid: expected at least one point and a positive cell edge, got {len(p)} points, "
                         f"edge {edge_m} m")
    cell = np.floor((p - p.min(axis=0)) / edge_m).astype(np.int64)
    extent = cell.max(axis=0) + 1
    key = (cell[:, 0] * extent[1] + cell[:, 1]) * extent[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    cell_keys, cell_start = np.unique(key[order], return_index=True)
    return CellGrid(order, cell[order], cell_keys, np.append(cell_start, len(p)).astype(np.int64), extent)


@numba.njit(cache=True, nogil=True)
def column_runs(grid, i, runs):
    """The runs of sorted points in the 3 x 3 x 3 cells around sorted point i's: fills runs (9, 2)
    with [start, end) pairs and returns how many are filled."""
    cell, cell_keys, cell_start, extent = grid
    n_runs = 0
    z_lo, z_hi = max(cell[i, 2] - 1, 0), min(cell[i, 2] + 1, extent[2] - 1)
    for dx in range(-1, 2):
        cx = cell[i, 0] + dx
        if cx < 0 or cx >= extent[0]:
            continue
        for dy in range(-1, 2):
            cy = cell[i, 1] + dy
            if cy < 0 or cy >= extent[1]:
                continue
            base = (cx * extent[1] + cy) * extent[2]
            first = np.searchsorted(cell_keys, base + z_lo)
            last = np.searchsorted(cell_keys, base + z_hi, side="right")
            if last > first:
                runs[n_runs, 0] = cell_start[first]
                runs[n_runs, 1] = cell_start[last]
                n_runs += 1
    return n_runs


@dataclass(frozen=True)
class PointGrid:
    """Points (and their normals) sorted by cubic cell, with a dense table of where each cell's
    points start, for nearest-point lookups within a radius (`nearest_within`): what a KD-tree
    query with a distance bound gives, without the tree walk.

    Fields:
        p, n: (S, 3) the points and normals in cell order (`order`).
        order: (S,) their indices in the points given to `point_grid`.
        origin: (3,) the corner of cell (0, 0, 0); edge_m: the cell edge, metres.
        extent: (3,) int64 cells along each axis.
        start: (K + 1,) int64, K = the product of extent: the sorted points of the cell with key
            (x extent_y + y) extent_z + z are start[key]:start[key + 1].
        empty_rings: (K,) int32, per cell the Chebyshev distance (in cells) to the nearest cell
            with points (0: it has some): the rings of cells a search may skip.
    """

    p: np.ndarray
    n: np.ndarray
    order: np.ndarray
    origin: np.ndarray
    edge_m: float
    extent: np.ndarray
    start: np.ndarray
    empty_rings: np.ndarray

    def arrays(self) -> tuple:
        """(p, origin, edge_m, extent, start, empty_rings): what the kernels take (`nearest_one`)."""
        return self.p, self.origin, self.edge_m, self.extent, self.start, self.empty_rings


#: The most cells of a `PointGrid`: a cloud whose box holds more at the edge asked for gets
#: larger cells (the lookups stay exact, each visits more points).
MAX_GRID_CELLS = 2_000_000


def point_grid(p: np.ndarray, n: np.ndarray, edge_m: float) -> PointGrid:
    """The finite points p (S, 3), S >= 1, and normals n (S, 3) binned in cells of edge_m (> 0),
    or larger where the box of p would hold more than MAX_GRID_CELLS of them."""
    if not (len(p) >= 1 and edge_m > 0 and np.isfinite(edge_m)):
        raise ValueError(f"point_grid: expected at least one point and a positive cell edge, got {len(p)} points, "
                         f"edge {edge_m} m")
    origin = p.min(axis=0)
    size = p.max(axis=0) - origin
    edge_m = max(float(edge_m), float(np.prod(size + edge_m) / MAX_GRID_CELLS) ** (1 / 3))
    cell = np.floor((p - origin) / edge_m).astype(np.int64)
    extent = cell.max(axis=0) + 1
    key = (cell[:, 0] * extent[1] + cell[:, 1]) * extent[2] + cell[:, 2]
    order = np.argsort(key, kind="stable")
    counts = np.bincount(key, minlength=int(np.prod(extent)))
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    empty_rings = distance_transform_cdt(counts.reshape(tuple(extent)) == 0, metric="chessboard")
    return PointGrid(np.ascontiguousarray(p[order]), np.ascontiguousarray(n[order]), order, origin, edge_m, extent,
                     start, empty_rings.ravel().astype(np.int32))


def nearest_within(grid: PointGrid, q: np.ndarray, radius_m: np.ndarray) -> np.ndarray:
    """(Q,) int64 the index (into the points given to `point_grid`) of the nearest point to each of
    q (Q, 3) within its radius_m (Q,) metres, -1 where none lies that close: the nearest neighbour
    a KD-tree gives (of equally near ones, the first in cell order), where it lies that close."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    radius_m = np.ascontiguousarray(np.broadcast_to(radius_m, (len(q),)), dtype=np.float64)
    nearest = np.full(len(q), -1, np.int64)
    if len(grid.p) and len(q):
        _nearest_kernel(q, radius_m, grid.arrays(), nearest)
    hit = nearest >= 0
    nearest[hit] = grid.order[nearest[hit]]
    return nearest


@numba.njit(cache=True, nogil=True)
def _nearest_kernel(q, radius_m, grid, nearest):
    """nearest[i] = `nearest_one` of q[i] within radius_m[i] (sorted index, -1 when none)."""
    for i in range(len(q)):
        nearest[i] = nearest_one(q[i, 0], q[i, 1], q[i, 2], radius_m[i], grid)[0]


@numba.njit(cache=True, nogil=True)
def nearest_one(x, y, z, radius_m, grid):
    """(index, squared distance) of the sorted point of a `PointGrid` (`PointGrid.arrays()`)
    nearest to (x, y, z) within radius_m, (-1, inf) when none.

    The cells are visited in rings of growing Chebyshev distance k from the point's cell, only
    those the cube of half-edge radius_m about the point overlaps, from the first ring that can
    hold points (`PointGrid.empty_rings`); after ring k every point left lies at least k edges
    away, so the search stops once the nearest found is that close.
    """
    p, origin, edge_m, extent, start, empty_rings = grid
    best, best_gap = -1, np.inf
    if not radius_m > 0:
        return best, best_gap
    lo0 = max(int(math.floor((x - radius_m - origin[0]) / edge_m)), 0)
    hi0 = min(int(math.floor((x + radius_m - origin[0]) / edge_m)), extent[0] - 1)
    lo1 = max(int(math.floor((y - radius_m - origin[1]) / edge_m)), 0)
    hi1 = min(int(math.floor((y + radius_m - origin[1]) / edge_m)), extent[1] - 1)
    lo2 = max(int(math.floor((z - radius_m - origin[2]) / edge_m)), 0)
    hi2 = min(int(math.floor((z + radius_m - origin[2]) / edge_m)), extent[2] - 1)
    if lo0 > hi0 or lo1 > hi1 or lo2 > hi2:
        return best, best_gap
    c0 = int(math.floor((x - origin[0]) / edge_m))
    c1 = int(math.floor((y - origin[1]) / edge_m))
    c2 = int(math.floor((z - origin[2]) / edge_m))
    limit = radius_m * radius_m
    rings = max(c0 - lo0, hi0 - c0, c1 - lo1, hi1 - c1, c2 - lo2, hi2 - c2)
    outside = max(-c0, c0 - extent[0] + 1, -c1, c1 - extent[1] + 1, -c2, c2 - extent[2] + 1)
    if outside > 0:  # the rings nearer than the grid's box are empty
        first = outside
    else:
        first = empty_rings[(c0 * extent[1] + c1) * extent[2] + c2]
    if (first - 1) * edge_m > radius_m:
        return best, best_gap
    for k in range(first, rings + 1):
        for cx in range(max(c0 - k, lo0), min(c0 + k, hi0) + 1):
            for cy in range(max(c1 - k, lo1), min(c1 + k, hi1) + 1):
                base = (cx * extent[1] + cy) * extent[2]
                if abs(cx - c0) == k or abs(cy - c1) == k:  # the ring's whole column
                    z_a, z_b, z_step = max(c2 - k, lo2), min(c2 + k, hi2), 1
                else:  # only its two ends
                    z_a, z_b, z_step = c2 - k, c2 + k, max(2 * k, 1)
                for cz in range(z_a, z_b + 1, z_step):
                    if cz < lo2 or cz > hi2:
                        continue
                    for j in range(start[base + cz], start[base + cz + 1]):
                        gap = (p[j, 0] - x) ** 2 + (p[j, 1] - y) ** 2 + (p[j, 2] - z) ** 2
                        if gap <= limit and gap < best_gap:
                            best, best_gap = j, gap
        if best >= 0 and best_gap <= (k * edge_m) ** 2:
            break
    return best, best_gap
