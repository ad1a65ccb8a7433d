"""Compiled kernels of the robot's localization step (paper III-C.3) and of the AMCL baseline (IV-B.2), numba.

Each kernel computes what a numpy function beside it computes -- that one stays the tested reference,
selected with ``FilterConfig(kernel="numpy")`` / ``AmclConfig(kernel="numpy")`` (:data:`fprepro.kernels.KERNELS`) -- in
one pass over the particles, with no ``(N, K)`` or ``(N, beams)`` temporaries and no per-call overhead of
a few dozen numpy calls:

- :func:`mixture_log_density` -- :func:`fprepro.localization.particle_filter.mixture_log_density`, the
  paper's GPS-like mixture at every particle (its ``logsumexp`` with SciPy's arithmetic: the maxima and
  their count taken out of the sum, the plain sum where that is not finite);
- :func:`supported_log_mean` -- the log of each hypothesis' Gaussian averaged over the weighted particles
  (:meth:`ParticleFilter.supported`); :func:`logsumexp` of a 1-D array;
- :func:`normalise_log_weights` -- the update's ``lw - logsumexp(lw)`` and the effective sample size;
- :func:`low_variance_indices` -- :func:`~fprepro.localization.particle_filter.low_variance_resample`
  for the one uniform offset drawn by the caller, a merge of the sorted positions into the cumulative sum
  (``searchsorted(side="right")``'s answer);
- :func:`move_particles` -- the odometry motion model's move with the caller's standard-normal draws
  (:meth:`ParticleFilter.predict`); :func:`weighted_pose` -- :meth:`ParticleFilter.estimate`;
- :func:`likelihood_field_weights` -- :func:`fprepro.localization.amcl.likelihood_field_weights`, nav2's
  ``1 + sum pz^3`` per particle, one beam end point at a time, ``pz^3`` looked up per map cell (numpy
  computes it once per map, :meth:`~fprepro.localization.amcl.LikelihoodField.pz_cubed`) and the beams
  summed in numpy's pairwise order: bit for bit the reference;
- :func:`kld_count` -- :func:`fprepro.localization.amcl.kld_count`, nav2's KLD stop (exact: integer bins).

Random numbers are never drawn here: the callers draw them from their ``numpy.random.Generator``, the
same draws in the same order as the numpy path, so one seed gives the same particles on both.  The
arithmetic is the reference's, step by step, but sums run in order (numpy's are pairwise) and ``exp`` /
``log`` are the C library's (numpy's own SIMD ones differ in the last bit for a few per cent of
arguments), so results agree to a few units in the last place, not bit for bit
(``tests/test_localization_compiled.py`` states the tolerance).

``cache=True``: compiled once per machine into ``__pycache__`` (numba's cache), loaded afterwards.
"""
from __future__ import annotations

import math

import numba
import numpy as np

LOG_2PI = math.log(2.0 * math.pi)
TWO_PI = 2.0 * math.pi


@numba.njit(cache=True)
def wrap_angle(a):
    """:func:`fprepro.geometry.wrap_angle` of one angle: ``[-pi, pi)`` (Python's float ``%``, as numpy's)."""
    return (a + np.pi) % TWO_PI - np.pi


@numba.njit(cache=True)
def wrap_residual(a):
    """:func:`fprepro.geometry.wrap_residual` of one residual: ``(-pi, pi]``."""
    return np.pi - (np.pi - a) % TWO_PI


@numba.njit(cache=True)
def logsumexp(a):
    """``log(sum(exp(a)))`` of a 1-D array with SciPy's arithmetic (:func:`particle_filter.logsumexp`)."""
    a_max = -np.inf
    for v in a:
        if np.isnan(v):
            return np.nan
        if v > a_max:
            a_max = v
    if a_max == -np.inf or a_max == np.inf:
        return a_max
    m, s = 0.0, 0.0
    for v in a:
        if v == a_max:
            m += 1.0
        else:
            s += np.exp(v - a_max)
    if s != 0.0:
        s = s / m
    return np.log1p(s) + np.log(m) + a_max


@numba.njit(cache=True)
def _log_norms(sigma):
    """``-1/2 log((2 pi)^3 det Sigma_k)`` per component, ``sigma`` ``(K, 3)``."""
    k = sigma.shape[0]
    out = np.empty(k)
    for j in range(k):
        out[j] = -0.5 * (3 * LOG_2PI + (np.log(sigma[j, 0] ** 2) + np.log(sigma[j, 1] ** 2)
                                        + np.log(sigma[j, 2] ** 2)))
    return out


@numba.njit(cache=True)
def _maha(x, i, mu, sigma, j):
    """Squared Mahalanobis distance of pose ``x[i]`` to ``mu[j]`` under ``diag(sigma[j]^2)``, heading
    residual wrapped (:func:`particle_filter.squared_mahalanobis`, the same sum order)."""
    qx = ((x[i, 0] - mu[j, 0]) / sigma[j, 0]) ** 2
    qy = ((x[i, 1] - mu[j, 1]) / sigma[j, 1]) ** 2
    qt = (wrap_residual(x[i, 2] - mu[j, 2]) / sigma[j, 2]) ** 2
    return (qx + qy) + qt


@numba.njit(cache=True)
def mixture_log_density(x, mu, sigma):
    """``log p(x)`` ``(N,)`` of the equal-weight mixture with means ``mu`` ``(K, 3)`` and per-component
    standard deviations ``sigma`` ``(K, 3)`` at poses ``x`` ``(N, 3)`` (arguments checked by the caller)."""
    n, k = x.shape[0], mu.shape[0]
    log_norm = _log_norms(sigma)
    log_k = np.log(k)
    a = np.empty(k)
    out = np.empty(n)
    for i in range(n):
        for j in range(k):
            a[j] = log_norm[j] - 0.5 * _maha(x, i, mu, sigma, j)
        out[i] = logsumexp(a) - log_k
    return out


@numba.njit(cache=True)
def supported_log_mean(log_weights, x, mu, sigma):
    """``(K,)``: ``logsumexp_i(log_weights_i - maha_ik / 2)``, each hypothesis' unnormalised Gaussian
    averaged over the weighted particles (:meth:`ParticleFilter.supported`)."""
    n, k = x.shape[0], mu.shape[0]
    a = np.empty(n)
    out = np.empty(k)
    for j in range(k):
        for i in range(n):
            a[i] = log_weights[i] - 0.5 * _maha(x, i, mu, sigma, j)
        out[j] = logsumexp(a)
    return out


@numba.njit(cache=True)
def normalise_log_weights(log_weights, log_lik):
    """``(lw - total, total, ess)`` with ``lw = log_weights + log_lik``, ``total = logsumexp(lw)`` and
    ``ess = 1 / sum(exp(lw - total)^2)`` (the normalised weights' effective sample size)."""
    lw = log_weights + log_lik
    total = logsumexp(lw)
    out = lw - total
    s = 0.0
    for v in out:
        w = np.exp(v)
        s += w ** 2
    return out, total, 1.0 / s


@numba.njit(cache=True)
def low_variance_indices(log_weights, u):
    """Systematic resampling's ``N`` indices for the offset ``u`` in ``[0, 1/N)``: positions ``u + i/N``
    placed in the cumulative normalised weights (``searchsorted(side="right")``, clipped to ``N - 1``)."""
    n = log_weights.size
    w = np.exp(log_weights)
    c = np.cumsum(w / w.sum())
    idx = np.empty(n, np.int64)
    j = 0
    for i in range(n):
        pos = u + i / n
        while j < n and c[j] <= pos:
            j += 1
        idx[i] = min(j, n - 1)
    return idx


@numba.njit(cache=True)
def move_particles(p, e, rot1, trans, rot2, sd_r1, sd_t, sd_r2, ppm, rel, jitter):
    """The odometry model's move of particles ``p`` ``(N, 3)`` in place: ``rot1 + sd_r1 e0``, a translation
    of ``(trans + sd_t e1) * ppm_i`` pixels, ``rot2 + sd_r2 e2``; ``ppm_i = ppm exp(rel jitter_i)`` when
    ``rel > 0`` (else ``ppm``).  ``e`` ``(N, 3)`` and ``jitter`` ``(N,)`` are the caller's normal draws."""
    for i in range(p.shape[0]):
        r1 = rot1 + sd_r1 * e[i, 0]
        t = trans + sd_t * e[i, 1]
        r2 = rot2 + sd_r2 * e[i, 2]
        s = ppm * np.exp(rel * jitter[i]) if rel > 0 else ppm
        t_px = t * s
        heading = p[i, 2] + r1
        p[i, 0] += t_px * np.cos(heading)
        p[i, 1] += t_px * np.sin(heading)
        p[i, 2] = wrap_angle(heading + r2)


@numba.njit(cache=True)
def weighted_pose(log_weights, p):
    """``(x, y, theta)``: weighted means of x and y, the weighted circular mean of theta in ``[-pi, pi)``."""
    x = y = sn = cs = 0.0
    for i in range(p.shape[0]):
        w = np.exp(log_weights[i])
        x += w * p[i, 0]
        y += w * p[i, 1]
        sn += w * np.sin(p[i, 2])
        cs += w * np.cos(p[i, 2])
    return x, y, wrap_angle(np.arctan2(sn, cs))


# ---------------------------------------------------------------------------- AMCL (nav2's models)

@numba.njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's pairwise summation of ``a[lo:lo + n]`` for ``n <= 128``: one block, eight accumulators."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def pairwise_sum(a, lo, n):
    """``sum(a[lo:lo + n])`` in numpy's order (its pairwise summation: ranges over 128 split in halves at a
    multiple of 8, :func:`_block_sum` below), so a sum here is ``np.sum``'s to the last bit.  The halving is
    walked with an explicit stack (numba's cache cannot reload a caller of a recursive function)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    los = np.empty(128, np.int64)
    ns = np.empty(128, np.int64)
    split = np.zeros(128, np.bool_)
    vals = np.empty(128)
    top, nv = 0, 0
    los[0], ns[0] = lo, n
    while top >= 0:
        start, m = los[top], ns[top]
        if m <= 128:
            vals[nv] = _block_sum(a, start, m)
            nv += 1
            top -= 1
        elif split[top]:                        # both halves summed: left one first on the value stack
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            split[top] = False
            top -= 1
        else:
            half = m // 2
            half -= half % 8
            split[top] = True
            los[top + 1], ns[top + 1], split[top + 1] = start + half, m - half, False    # right half, after
            los[top + 2], ns[top + 2], split[top + 2] = start, half, False               # left half, first
            top += 2
    return vals[0]


@numba.njit(cache=True)
def likelihood_field_weights(p, r, a, pz3, pz3_off, resolution):
    """nav2's ``1 + sum_beams pz^3`` ``(N,)`` for particles ``p`` ``(N, 3)`` (metres) and the kept beams'
    ranges ``r`` and angles ``a``: each beam's end point is looked up in ``pz3`` ``(H, W)``, the field's
    ``pz^3`` per cell (:meth:`~fprepro.localization.amcl.LikelihoodField.pz_cubed`), ``pz3_off`` off the map;
    the beams are summed in numpy's order (:func:`pairwise_sum`)."""
    h, w = pz3.shape
    terms = np.empty(r.size)
    out = np.empty(p.shape[0])
    for i in range(p.shape[0]):
        for b in range(r.size):
            heading = p[i, 2] + a[b]
            col = np.floor((p[i, 0] + r[b] * np.cos(heading)) / resolution)
            row = np.floor((p[i, 1] + r[b] * np.sin(heading)) / resolution)
            inside = 0 <= col < w and 0 <= row < h
            terms[b] = pz3[np.int64(row), np.int64(col)] if inside else pz3_off
        out[i] = 1.0 + pairwise_sum(terms, 0, r.size)
    return out


@numba.njit(cache=True)
def kld_count(codes, limits):
    """How many of the drawn samples (bin ``codes`` in draw order) nav2's KLD loop keeps: it stops after
    the first sample ``i`` (0-based) with ``i + 1 > limits[k - 1]``, ``k`` the bins occupied so far;
    ``limits[k - 1]`` is :func:`~fprepro.localization.amcl.kld_sample_limit` of ``k``."""
    seen = set()
    for i in range(codes.size):
        seen.add(codes[i])
        if i + 1 > limits[len(seen) - 1]:
            return i + 1
    return codes.size
