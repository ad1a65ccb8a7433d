"""Compiled kernels of the perception step (paper III-B.1 map, III-B.2 outer boundary), numba.

Each kernel computes what a numpy function beside it computes -- that one stays the tested reference,
selected with ``robot.toml [perception] kernel = "numpy"`` (:data:`fprepro.kernels.KERNELS`) -- with the same
float32/float64 arithmetic in the same order, so the results are bit-identical
(``tests/test_perception_compiled.py``), but one pass over the data and no large temporaries:

- :func:`frame_cells` -- :meth:`fprepro.perception.occupancy.EgocentricMap.frame_cells`, the free-space
  carving: each ray of a frame is walked from the sensor to the centre of its distinct end cell every
  ``ray_step`` cells, stopping half a cell short, and each cell it samples is marked directly in a flag
  grid (the numpy version builds all ~300,000 samples of a frame as arrays, axis by axis);
- :func:`integrate` -- the log-odds update of the cells a frame hit and passed (inverse sensor model,
  clamped), and :func:`decay_occupied` the optional fading;
- :func:`flatten_band` -- :meth:`~fprepro.perception.occupancy.EgocentricMap.flatten`, the height band's
  maximum and minimum per column in one pass;
- :func:`mark_surface` and :func:`occupied_marks` -- the surface sub-cells
  (:meth:`~fprepro.perception.occupancy.EgocentricMap.mark_surface`, ``flat_marks``): the band's returns
  marked without the masks and index arrays, the marks of columns no longer occupied dropped while the
  kept ones are copied out transposed;
- :func:`far_median_ranges` -- the kit's outer boundary (:mod:`fprepro.perception.boundary`), its two
  far-cluster medians (:func:`far_cluster_median`) by a counting sort into groups and an insertion sort
  of each group's far cluster only, instead of a lexsort of all values; :func:`nearest_per_beam` the raw
  slice (:func:`fprepro.perception.boundary.raw_slice`) without the masks and ``np.minimum.at``.

``cache=True``: compiled once per machine into ``__pycache__`` (numba's cache), loaded afterwards.
"""
from __future__ import annotations

import numba
import numpy as np

UNMARKED, END, HIT, PASSED = 0, 1, 2, 3  # flags of one cell during one frame (all UNMARKED between frames)


@numba.njit(cache=True)
def _cell(g0, g1, g2, ny, nz):
    """Flat index of the cell holding grid point ``(g0, g1, g2)`` (:meth:`EgocentricMap.flat_index`)."""
    return (np.int64(np.floor(g0)) * ny + np.int64(np.floor(g1))) * nz + np.int64(np.floor(g2))


@numba.njit(cache=True)
def _clip_to_box(g0, g1, g2, gs, hi0, hi1, hi2):
    """A return's ray end (grid units): the return, or where its segment from the sensor ``gs`` leaves the
    box ``[1e-6, hi]`` (:func:`fprepro.perception.occupancy.clip_to_box`, the same float64 steps)."""
    lo = 1e-6
    if lo <= g0 <= hi0 and lo <= g1 <= hi1 and lo <= g2 <= hi2:
        return g0, g1, g2
    v0, v1, v2 = g0 - gs[0], g1 - gs[1], g2 - gs[2]
    t = 1.0
    if v0 > 0:
        t = min(t, (hi0 - gs[0]) / v0)
    elif v0 < 0:
        t = min(t, (lo - gs[0]) / v0)
    if v1 > 0:
        t = min(t, (hi1 - gs[1]) / v1)
    elif v1 < 0:
        t = min(t, (lo - gs[1]) / v1)
    if v2 > 0:
        t = min(t, (hi2 - gs[2]) / v2)
    elif v2 < 0:
        t = min(t, (lo - gs[2]) / v2)
    t = max(t, 0.0)
    return gs[0] + v0 * t, gs[1] + v1 * t, gs[2] + v2 * t


@numba.njit(cache=True)
def _ray_samples(target, gs, ny, nz, step, out):
    """Flat indices of the cells sampled every ``step`` cells (float32) from ``gs`` towards the centre of
    cell ``target``, stopping half a cell short, into ``out``; returns their count
    (:meth:`EgocentricMap.ray_samples`, the same float32 and float64 steps).  No branch: LLVM vectorises it."""
    c0 = np.float64(target // (ny * nz)) + 0.5
    c1 = np.float64((target // nz) % ny) + 0.5
    c2 = np.float64(target % nz) + 0.5
    v0, v1, v2 = np.float32(c0 - gs[0]), np.float32(c1 - gs[1]), np.float32(c2 - gs[2])
    length = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    count = max(np.int64(np.floor((length - np.float32(0.5)) / step)) + 1, 0)
    norm = max(length, np.float32(1e-6))
    u0, u1, u2 = v0 / norm, v1 / norm, v2 / norm
    g0, g1, g2 = gs[0], gs[1], gs[2]
    for j in range(count):
        t = np.float32(j) * step
        out[j] = _cell(np.float64(u0 * t) + g0, np.float64(u1 * t) + g1, np.float64(u2 * t) + g2, ny, nz)
    return count


@numba.njit(cache=True)
def frame_cells(gs, pts, lo, cell, shape, step, mark):
    """The distinct cells a frame hits and those its rays pass, hits excluded (flat indices; the sets of
    :meth:`EgocentricMap.frame_cells`, in the order first met).  ``gs`` the sensor in grid units, ``pts``
    ``(N, 3)`` the returns in the odometry frame (z above the floor), ``lo`` the grid's lower corner (m),
    ``step`` the ray step (cells, float32), ``mark`` one UNMARKED flag per cell, UNMARKED again on return;
    the sensor inside the grid (the caller's check)."""
    n0, n1, n2 = np.float64(shape[0]), np.float64(shape[1]), np.float64(shape[2])
    ny, nz = shape[1], shape[2]
    hi0, hi1, hi2 = n0 - 1e-6, n1 - 1e-6, n2 - 1e-6
    n = pts.shape[0]
    hits = np.empty(n, np.int64)
    ends = np.empty(n, np.int64)
    n_hits = n_ends = 0
    for i in range(n):
        g0, g1, g2 = (pts[i, 0] - lo[0]) / cell, (pts[i, 1] - lo[1]) / cell, (pts[i, 2] - lo[2]) / cell
        if 0.0 <= g0 < n0 and 0.0 <= g1 < n1 and 0.0 <= g2 < n2:
            hits[n_hits] = _cell(g0, g1, g2, ny, nz)
            n_hits += 1
        e0, e1, e2 = _clip_to_box(g0, g1, g2, gs, hi0, hi1, hi2)
        e = _cell(e0, e1, e2, ny, nz)
        if mark[e] == UNMARKED:                 # distinct end cells
            mark[e] = END
            ends[n_ends] = e
            n_ends += 1
    for i in range(n_ends):
        mark[ends[i]] = UNMARKED
    distinct = 0
    for i in range(n_hits):                     # each hit cell once; HIT keeps the rays from passing it
        if mark[hits[i]] == UNMARKED:
            mark[hits[i]] = HIT
            hits[distinct] = hits[i]
            distinct += 1
    d0, d1, d2 = max(gs[0], n0 - gs[0]), max(gs[1], n1 - gs[1]), max(gs[2], n2 - gs[2])   # the longest ray
    samples = np.empty(np.int64(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) / step) + 2, np.int64)
    passed = np.empty(mark.size, np.int64)
    n_passed = 0
    for i in range(n_ends):
        for j in range(_ray_samples(ends[i], gs, ny, nz, step, samples)):
            c = samples[j]
            if mark[c] == UNMARKED:
                mark[c] = PASSED
                passed[n_passed] = c
                n_passed += 1
    for i in range(distinct):
        mark[hits[i]] = UNMARKED
    for i in range(n_passed):
        mark[passed[i]] = UNMARKED
    return hits[:distinct].copy(), passed[:n_passed].copy()


@numba.njit(cache=True)
def integrate(flat, hits, passed, l_hit, l_miss, l_min, l_max):
    """``l = clamp(l + l_hit)`` on each of ``hits``, ``clamp(l + l_miss)`` on each of ``passed`` (float32,
    ``flat`` the log-odds grid raveled; each cell listed once)."""
    for c in passed:
        flat[c] = min(max(flat[c] + l_miss, l_min), l_max)
    for c in hits:
        flat[c] = min(max(flat[c] + l_hit, l_min), l_max)


@numba.njit(cache=True)
def decay_occupied(flat, decay):
    """Every occupied cell (``l > 0``) loses ``min(l, decay)`` log-odds (float32)."""
    for i in range(flat.size):
        flat[i] -= min(max(flat[i], np.float32(0.0)), decay)


@numba.njit(cache=True)
def flatten_band(log_odds, k0, k1, occupied_threshold, free_threshold, occupied, free):
    """``state[row = y, col = x]`` of the height band ``k0:k1`` of ``log_odds[x, y, z]``: ``occupied`` where
    the band's maximum exceeds ``occupied_threshold``, else ``free`` where its minimum is under
    ``free_threshold``, else 0 (unknown).  Thresholds in the grid's float32."""
    nx, ny = log_odds.shape[0], log_odds.shape[1]
    state = np.zeros((ny, nx), np.uint8)
    for ix in range(nx):
        for iy in range(ny):
            hi, lo = -np.inf, np.inf
            for k in range(k0, k1):
                x = log_odds[ix, iy, k]
                hi, lo = max(hi, x), min(lo, x)
            if hi > occupied_threshold:
                state[iy, ix] = occupied
            elif lo < free_threshold:
                state[iy, ix] = free
    return state


@numba.njit(cache=True)
def mark_surface(marks, pts, lo0, lo1, z0, z1, scale):
    """Mark ``marks[ix, iy]`` for each point of ``pts`` (N, 3) with ``z0 <= z < z1``, at sub-cell
    ``floor((xy - lo) * scale)`` where that lies on the grid."""
    n0, n1 = marks.shape
    for i in range(pts.shape[0]):
        z = pts[i, 2]
        if z < z0 or not z < z1:
            continue
        a = np.floor((pts[i, 0] - lo0) * scale)
        b = np.floor((pts[i, 1] - lo1) * scale)
        if 0 <= a < n0 and 0 <= b < n1:
            marks[np.int64(a), np.int64(b)] = True


@numba.njit(cache=True)
def occupied_marks(marks, occupied, k):
    """Drop the marks ``marks[ix, iy]`` of every column not ``occupied[row, col]`` (``k`` x ``k`` sub-cells
    a cell); returns the marks transposed, ``[row, col]``."""
    n0, n1 = marks.shape
    out = np.zeros((n1, n0), np.bool_)
    for col in range(n0 // k):
        for row in range(n1 // k):
            keep = occupied[row, col]
            for a in range(col * k, col * k + k):
                for b in range(row * k, row * k + k):
                    if marks[a, b]:
                        if keep:
                            out[b, a] = True
                        else:
                            marks[a, b] = False
    return out


@numba.njit(cache=True)
def far_cluster_median(values, groups, n, window):
    """``(n,)`` per group: the median of its values within ``window`` of its largest (NaN: an empty group);
    :func:`fprepro.perception.boundary.far_cluster_median`."""
    count = np.zeros(n, np.int64)
    for g in groups:
        count[g] += 1
    start = np.empty(n, np.int64)
    acc = 0
    for g in range(n):
        start[g] = acc
        acc += count[g]
    fill = start.copy()
    v = np.empty(values.size)
    for i in range(values.size):
        v[fill[groups[i]]] = values[i]
        fill[groups[i]] += 1
    out = np.full(n, np.nan)
    for g in range(n):
        a, b = start[g], start[g] + count[g]
        if a == b:
            continue
        far = v[a]
        for i in range(a + 1, b):
            far = max(far, v[i])
        m = a                                   # the far cluster to the front of the group, then sorted
        for i in range(a, b):
            if v[i] >= far - window:
                v[m] = v[i]
                m += 1
        for i in range(a + 1, m):               # insertion sort: a far cluster holds a few values
            x, j = v[i], i - 1
            while j >= a and v[j] > x:
                v[j + 1] = v[j]
                j -= 1
            v[j + 1] = x
        m -= a
        out[g] = 0.5 * (v[a + (m - 1) // 2] + v[a + m // 2])
    return out


@numba.njit(cache=True)
def far_median_ranges(points, keep, azimuth, step_beam, steps, beams, window):
    """``(beams,)`` the far-median outer boundary of the kept returns (NaN: no return): per azimuth step the
    far-cluster median of the XY distances, per beam that of its steps' medians
    (:func:`fprepro.perception.boundary._far_median_ranges`); ``step_beam`` the beam of each step."""
    r = np.empty(points.shape[0])
    g = np.empty(points.shape[0], np.int64)
    m = 0
    for i in range(points.shape[0]):
        if keep[i]:
            r[m] = np.hypot(np.float64(points[i, 0]), np.float64(points[i, 1]))
            g[m] = azimuth[i]
            m += 1
    per_step = far_cluster_median(r[:m], g[:m], steps, window)
    m = 0
    for s in range(steps):                      # the steps that saw something, and their beams
        if np.isfinite(per_step[s]):
            r[m] = per_step[s]
            g[m] = step_beam[s]
            m += 1
    return far_cluster_median(r[:m], g[:m], beams, window)


@numba.njit(cache=True)
def nearest_per_beam(points, ring, horizontal, azimuth, step_beam, beams):
    """``(beams,)`` the nearest XY distance per beam of the returns of the rings flagged ``horizontal``
    (inf: none), :func:`fprepro.perception.boundary.raw_slice`; ``step_beam`` the beam of each azimuth step."""
    r = np.full(beams, np.inf)
    for i in range(points.shape[0]):
        if 0 <= ring[i] < horizontal.size and horizontal[ring[i]]:
            b = step_beam[azimuth[i]]
            r[b] = min(r[b], np.hypot(np.float64(points[i, 0]), np.float64(points[i, 1])))
    return r
