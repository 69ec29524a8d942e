"""A small dense linear system solved in place, compiled: the 3 x 3 plane fits of the noise
measurement and the 6 x 6 point-to-plane ICP step (numba kernels call it per point or per step)."""

import numba


@numba.njit(cache=True, nogil=True)
def solve_in_place(M, x):
    """Solves M y = x for a small square M (n, n) by Gaussian elimination with partial pivoting;
    y is written into x (n,) and M is reduced in place. Returns det M; 0.0 for a zero pivot (x is
    then left part-reduced: the caller discards it)."""
    n = M.shape[0]
    det = 1.0
    for c in range(n):
        pivot = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[pivot, c]):
                pivot = r
        if pivot != c:
            det = -det
            for k in range(n):
                M[c, k], M[pivot, k] = M[pivot, k], M[c, k]
            x[c], x[pivot] = x[pivot], x[c]
        det *= M[c, c]
        if M[c, c] == 0.0:
            return 0.0
        for r in range(c + 1, n):
            f = M[r, c] / M[c, c]
            for k in range(c, n):
                M[r, k] -= f * M[c, k]
            x[r] -= f * x[c]
    for c in range(n - 1, -1, -1):
        total = x[c]
        for k in range(c + 1, n):
            total -= M[c, k] * x[k]
        x[c] = total / M[c, c]
    return det
