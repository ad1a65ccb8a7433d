"""MPPI's rollout scores in one compiled pass (paper III-E; the cost terms of :mod:`fprepro.navigation.mppi`).

The numpy version (:meth:`fprepro.navigation.mppi.Mppi._costs`) builds every term as a ``(K, T)`` array and
finds each state's nearest path point with a k-d tree; here one numba loop over the ``K x T`` states adds
the same five terms -- path tracking, progress, heading, obstacle, control -- without temporaries.  The
nearest densified path point is found by brute force over the path points that can be nearest to any
state: a state within ``r`` of the pose has its nearest point within ``r + d0`` of itself (``d0`` the
pose's distance to the path), so only points within ``2 r + d0`` of the pose are candidates
(:func:`candidate_points`).  Same distances as the k-d tree, the sums in another order: the costs agree
with the reference to ~1e-12 relative (``tests/test_mppi.py``).
"""
from __future__ import annotations

import math

import numba
import numpy as np


def candidate_points(points: np.ndarray, pose_xy: np.ndarray, states_xy: np.ndarray) -> np.ndarray:
    """The densified path points that can be the nearest of some state (see the module docstring)."""
    r = float(np.sqrt(((states_xy - pose_xy) ** 2).sum(axis=-1)).max())
    d = np.sqrt(((points - pose_xy) ** 2).sum(axis=1))
    keep = d <= 2.0 * r + d.min() + 1e-9
    return np.ascontiguousarray(points[keep])


@numba.njit(cache=True)
def _nearest(px: np.ndarray, x: float, y: float) -> float:
    best = np.inf
    for i in range(px.shape[0]):
        dx, dy = x - px[i, 0], y - px[i, 1]
        d = dx * dx + dy * dy
        if d < best:
            best = d
    return math.sqrt(best)


@numba.njit(cache=True)
def _clearance(clear: np.ndarray, ox: float, oy: float, cell: float, far: float, x: float, y: float) -> float:
    col, row = math.floor((x - ox) / cell), math.floor((y - oy) / cell)
    if row < 0 or col < 0 or row >= clear.shape[0] or col >= clear.shape[1]:
        return far
    return clear[int(row), int(col)]


@numba.njit(cache=True)
def _obstacle(d: float, radius: float, inflation: float, weight: float, collision: float) -> float:
    if d < radius:
        return collision * (2.0 - max(d, 0.0) / radius)
    if d < radius + inflation:
        return weight * (inflation - (d - radius)) / inflation
    return 0.0


@numba.njit(cache=True)
def rollout_costs(states, eps, nominal, inv_var, path_px, target, clear, field, weights, near):
    """``S_k`` of every rollout ``states`` ``(K, T+1, 3)`` with noise ``eps`` ``(K, T, 2)``.

    ``field``: ``(ox, oy, cell, off-grid distance, use)``, ``use`` 0 for no obstacles; ``weights``:
    ``(path, progress, heading, obstacle, collision, inflation, radius, gamma)``."""
    k_n, t_n = eps.shape[0], eps.shape[1]
    w_path, w_prog, w_head, w_obst, collision, inflation, radius, gamma = (
        weights[0], weights[1], weights[2], weights[3], weights[4], weights[5], weights[6], weights[7])
    out = np.empty(k_n)
    for k in range(k_n):
        path = head = obst = control = 0.0
        for t in range(1, t_n + 1):
            x, y, th = states[k, t, 0], states[k, t, 1], states[k, t, 2]
            path += _nearest(path_px, x, y)
            dx, dy = target[0] - x, target[1] - y
            if math.hypot(dx, dy) > near:
                a = math.atan2(dy, dx) - th
                head += abs(math.atan2(math.sin(a), math.cos(a)))
            if field[4] > 0:
                d = _clearance(clear, field[0], field[1], field[2], field[3], x, y)
                obst += _obstacle(d, radius, inflation, w_obst, collision)
            for j in range(2):
                control += nominal[t - 1, j] * inv_var[j] * eps[k, t - 1, j]
        xe, ye = states[k, t_n, 0] - target[0], states[k, t_n, 1] - target[1]
        out[k] = (w_path * (path / t_n) + w_prog * math.hypot(xe, ye) + w_head * (head / t_n) + obst / t_n
                  + gamma * control)
    return out
