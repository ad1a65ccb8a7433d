"""The clearance of every cell of an occupancy grid: the exact Euclidean distance transform (paper III-E: the
local planner's obstacle cost; IV-C: the grid baselines' inflation by the robot radius).

``distance_to_occupied(occupied)`` is, for each cell, the distance in cells from its centre to the nearest
occupied cell's centre (0 on occupied cells) -- what ``scipy.ndimage.distance_transform_edt(~occupied)``
gives, and that call stays the reference (``kernel = "numpy"``).  The compiled kernel (``"numba"``, the
default) is the separable algorithm of Felzenszwalb and Huttenlocher (2012, "Distance transforms of sampled
functions"): per column the squared distance to the nearest occupied cell of that column, then per row the
lower envelope of the parabolas ``(x - q)^2 + g(q)^2``.  Every squared distance is an integer, held
exactly, and its square root is taken once, so the result equals scipy's bit for bit
(``tests/test_clearance.py``).  It runs without scipy's feature-transform arrays: the local planner builds
one field a frame over the 5 m window of surface sub-cells (200 x 200), where scipy takes ~2.5 ms.
"""
from __future__ import annotations

import numba
import numpy as np
from scipy.ndimage import distance_transform_edt

from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel


def distance_to_occupied(occupied: np.ndarray, kernel: str = "numba") -> np.ndarray:
    """Distance (cells, float64) from each cell of the 2-D bool grid ``occupied`` to its nearest occupied
    cell; a grid with no occupied cell has no finite distance, and is refused."""
    occ = np.asarray(occupied)
    if occ.ndim != 2 or occ.dtype != bool or not occ.any():
        raise FpreproError(f"the distance transform needs a 2-D bool grid with an occupied cell, got {occ.dtype} "
                           f"of shape {occ.shape}")
    if check_kernel(kernel, "distance transform") == "numpy":
        return distance_transform_edt(~occ)
    return _edt(np.ascontiguousarray(occ))


@numba.njit(cache=True)
def _envelope(f: np.ndarray, out: np.ndarray, v: np.ndarray, z: np.ndarray, h: np.ndarray) -> None:
    """``out[x] = sqrt(min_q (x - q)^2 + f[q])`` over one line (Felzenszwalb and Huttenlocher's 1-D transform);
    ``v``, ``z`` and ``h`` are work arrays (the envelope's parabolas, their boundaries, ``f[q] + q^2``)."""
    n = f.shape[0]
    for q in range(n):
        h[q] = f[q] + q * q
    k = 0
    v[0] = 0
    z[0], z[1] = -np.inf, np.inf
    for q in range(1, n):
        s = (h[q] - h[v[k]]) / (2.0 * (q - v[k]))
        while s <= z[k]:                           # z[0] = -inf: k never falls below 0
            k -= 1
            s = (h[q] - h[v[k]]) / (2.0 * (q - v[k]))
        k += 1
        v[k] = q
        z[k], z[k + 1] = s, np.inf
    k = 0
    for x in range(n):
        while z[k + 1] < x:
            k += 1
        d = x - v[k]
        out[x] = np.sqrt(d * d + f[v[k]])


@numba.njit(cache=True)
def _edt(occ: np.ndarray) -> np.ndarray:
    rows, cols = occ.shape
    big = float((rows + cols) ** 2 + 1)            # above any squared distance on the grid: "none in this line"
    g = np.empty((rows, cols))
    last = np.full(cols, -1, np.int64)             # per column: the nearest occupied row above, then below
    for r in range(rows):                          # (row by row, in memory order)
        for c in range(cols):
            if occ[r, c]:
                last[c] = r
            g[r, c] = big if last[c] < 0 else float((r - last[c]) * (r - last[c]))
    last[:] = -1
    for r in range(rows - 1, -1, -1):
        for c in range(cols):
            if occ[r, c]:
                last[c] = r
            if last[c] >= 0:
                d = float((last[c] - r) * (last[c] - r))
                if d < g[r, c]:
                    g[r, c] = d
    out = np.empty((rows, cols))
    v = np.empty(cols, np.int64)
    z = np.empty(cols + 1)
    h = np.empty(cols)
    for r in range(rows):                          # per row: the lower envelope of the columns' parabolas
        _envelope(g[r], out[r], v, z, h)
    return out
