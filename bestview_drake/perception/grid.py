"""Points binned in cubic cells, for the radius searches of the compiled loops (PPF voting, normals).

`cell_grid(p, edge_m)` sorts the points by cell; every point within edge_m of a point lies in the
3 x 3 x 3 cells around its own, and the cells of one (x, y) column are consecutive keys, so a
search visits 9 runs of the sorted points (`column_runs`). Unlike a KD-tree this needs no tree
walk in the loops, and the points of a cell lie together in memory.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numba
import numpy as np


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
