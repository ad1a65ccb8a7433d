"""Virtual laser scans on the floorplan (paper III-A.2).

"We use the fast voxel traversal algorithm [13] ... to obtain a virtual
laserscan for each vertex."  This is Amanatides & Woo's traversal, vectorised
over every beam of every requested pose at once in numpy: each ray keeps its
current cell ``(cx, cy)``, the ray parameters ``tMaxX``, ``tMaxY`` of the next
cell boundaries and the steps ``tDeltaX = 1/|dx|``, ``tDeltaY = 1/|dy|``;
one iteration advances every live ray by one cell (x first on a tie, so a ray
never slips between two diagonal wall cells).

Acceleration that keeps the result exact: where the current cell's clearance
``d`` (distance from its centre to the nearest occupied cell centre) is large,
no occupied cell can be met within ``d - sqrt(2)`` along the ray, so the ray
jumps ``d - 1.5`` pixels and the traversal restarts from there.  The first
occupied cell met is the same as plain traversal's.

Ranges are in floorplan pixels: the ray parameter at which the ray enters the
first occupied cell (the image border counts as a wall).

Two kernels run it (:data:`fprepro.kernels.KERNELS`): ``numba`` (the default), each ray's loop compiled, and ``numpy``, the
reference above with every live ray advanced per iteration; they do the same float operations per ray, so
the ranges are equal bit for bit (``tests/test_floorplan.py``).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.floorplan.io import clearance as clearance_map
from fprepro.scan import DEFAULT_BEAMS, Scan, beam_angles

JUMP_MIN_CLEARANCE = 3.0
SAFE_MARGIN = 1.5


def _cell_state(ox, oy, dx, dy, t):
    """Cell indices and next-boundary ray parameters at ray parameter ``t``."""
    px, py = ox + t * dx, oy + t * dy
    cx, cy = np.floor(px), np.floor(py)
    with np.errstate(divide="ignore", invalid="ignore"):
        tmx = np.where(dx > 0, (cx + 1 - ox) / dx, np.where(dx < 0, (cx - ox) / dx, np.inf))
        tmy = np.where(dy > 0, (cy + 1 - oy) / dy, np.where(dy < 0, (cy - oy) / dy, np.inf))
    return cx.astype(np.int64), cy.astype(np.int64), tmx, tmy


def cast_rays(free: np.ndarray, origins: np.ndarray, angles: np.ndarray, max_range: float,
              clearance: np.ndarray | None = None, kernel: str = "numba") -> np.ndarray:
    """Ranges (pixels) of rays from ``origins`` (M, 2) at ``angles`` (M,) until the first occupied cell.

    ``free`` is the free-space mask; ``clearance`` its :func:`fprepro.floorplan.io.clearance`
    (computed if not given).  Rays with no hit within ``max_range`` return ``max_range``.
    """
    check_kernel(kernel, "ray-cast")
    h, w = free.shape
    if clearance is None:
        clearance = clearance_map(free)
    occ = np.ones((h + 2, w + 2), bool)          # a one-cell wall around the image
    occ[1:-1, 1:-1] = ~free
    dist = np.zeros((h + 2, w + 2))
    dist[1:-1, 1:-1] = clearance
    occ_f, dist_f, W = occ.ravel(), dist.ravel(), w + 2
    ox = np.asarray(origins[:, 0], float) + 1.0
    oy = np.asarray(origins[:, 1], float) + 1.0
    dx, dy = np.cos(angles), np.sin(angles)
    dx = np.where(np.abs(dx) < 1e-12, 0.0, dx)
    dy = np.where(np.abs(dy) < 1e-12, 0.0, dy)
    if kernel == "numba":
        return _cast_compiled(occ_f, dist_f, W, ox, oy, dx, dy, float(max_range))
    out = np.full(ox.shape, float(max_range))
    idx = np.arange(ox.size)
    t = np.zeros(ox.size)
    cx, cy, tmx, tmy = _cell_state(ox, oy, dx, dy, t)
    with np.errstate(divide="ignore"):
        tdx, tdy = 1.0 / np.abs(dx), 1.0 / np.abs(dy)
    sx, sy = np.sign(dx).astype(np.int64), np.sign(dy).astype(np.int64)
    state = [ox, oy, dx, dy, t, cx, cy, tmx, tmy, tdx, tdy, sx, sy]
    while idx.size:
        ox, oy, dx, dy, t, cx, cy, tmx, tmy, tdx, tdy, sx, sy = state
        lin = cy * W + cx
        hit = occ_f[lin]
        out[idx[hit]] = np.minimum(t[hit], max_range)
        live = ~hit & (t < max_range)
        if not live.all():
            idx = idx[live]
            state = [a[live] for a in state]
            ox, oy, dx, dy, t, cx, cy, tmx, tmy, tdx, tdy, sx, sy = state
            lin = lin[live]
        if not idx.size:
            break
        d = dist_f[lin]
        jump = d >= JUMP_MIN_CLEARANCE
        if jump.any():
            t[jump] += d[jump] - SAFE_MARGIN
            cx[jump], cy[jump], tmx[jump], tmy[jump] = _cell_state(ox[jump], oy[jump], dx[jump], dy[jump], t[jump])
        step = ~jump
        stepx = step & (tmx <= tmy)
        stepy = step & ~stepx
        t[stepx] = tmx[stepx]
        cx[stepx] += sx[stepx]
        tmx[stepx] += tdx[stepx]
        t[stepy] = tmy[stepy]
        cy[stepy] += sy[stepy]
        tmy[stepy] += tdy[stepy]
    return out


@numba.njit(cache=True)
def next_boundary(o: float, c: float, d: float) -> float:
    """The ray parameter (from the origin ``o``, in cell ``c``) of the next cell boundary along one axis (``inf``
    for an axis the ray does not move on); shared with the LiDAR's walls cast (:mod:`fprepro.sim.lidar_walls`)."""
    if d > 0:
        return (c + 1 - o) / d
    if d < 0:
        return (c - o) / d
    return np.inf


@numba.njit(cache=True)
def _cast_compiled(occ, dist, W, ox, oy, dx, dy, max_range):
    """:func:`cast_rays`' loop ray by ray (the padded flat grids, origins in padded pixels)."""
    out = np.full(ox.shape[0], max_range)
    for i in range(ox.shape[0]):
        x0, y0, ux, uy = ox[i], oy[i], dx[i], dy[i]
        tdx = 1.0 / abs(ux) if ux != 0 else np.inf
        tdy = 1.0 / abs(uy) if uy != 0 else np.inf
        sx = 1 if ux > 0 else (-1 if ux < 0 else 0)
        sy = 1 if uy > 0 else (-1 if uy < 0 else 0)
        t = 0.0
        fx, fy = math.floor(x0 + t * ux), math.floor(y0 + t * uy)
        cx, cy = int(fx), int(fy)
        tmx, tmy = next_boundary(x0, fx, ux), next_boundary(y0, fy, uy)
        while True:
            lin = cy * W + cx
            if occ[lin]:
                out[i] = min(t, max_range)
                break
            if not t < max_range:
                break
            d = dist[lin]
            if d >= JUMP_MIN_CLEARANCE:
                t += d - SAFE_MARGIN
                fx, fy = math.floor(x0 + t * ux), math.floor(y0 + t * uy)
                cx, cy = int(fx), int(fy)
                tmx, tmy = next_boundary(x0, fx, ux), next_boundary(y0, fy, uy)
            elif tmx <= tmy:
                t = tmx
                cx += sx
                tmx += tdx
            else:
                t = tmy
                cy += sy
                tmy += tdy
    return out


def default_max_range(shape: tuple[int, int]) -> float:
    """The image diagonal: no beam inside the plan is longer."""
    return float(np.hypot(*shape))


def check_free_poses(free: np.ndarray, points: np.ndarray) -> None:
    """Refuse scan origins outside the image or inside an obstacle."""
    h, w = free.shape
    col = np.floor(points[:, 0]).astype(int)
    row = np.floor(points[:, 1]).astype(int)
    outside = (col < 0) | (col >= w) | (row < 0) | (row >= h)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise FpreproError(f"scan pose ({points[i, 0]:.1f}, {points[i, 1]:.1f}) px is outside the "
                           f"{w}x{h} px floorplan; give a pose inside the image")
    inside = ~free[row, col]
    if inside.any():
        i = int(np.flatnonzero(inside)[0])
        raise FpreproError(f"scan pose ({points[i, 0]:.1f}, {points[i, 1]:.1f}) px lies inside an obstacle; "
                           "a scan must start in free space")


def virtual_ranges(free: np.ndarray, points: np.ndarray, beams: int = DEFAULT_BEAMS,
                   max_range: float | None = None, clearance: np.ndarray | None = None,
                   headings: np.ndarray | None = None) -> np.ndarray:
    """Range array ``(N, beams)`` in pixels of 360° virtual scans at ``points`` (N, 2) (x, y px).

    Beam ``j`` of pose ``i`` points at ``headings[i] + 2*pi*j/beams`` in the floorplan frame
    (headings default to 0).
    """
    if beams < 8:
        raise FpreproError(f"a scan needs at least 8 beams, got {beams}")
    points = np.atleast_2d(np.asarray(points, float))
    check_free_poses(free, points)
    max_range = default_max_range(free.shape) if max_range is None else float(max_range)
    if max_range <= 0:
        raise FpreproError(f"maximum range must be positive, got {max_range}")
    n = points.shape[0]
    head = np.zeros(n) if headings is None else np.asarray(headings, float)
    ang = (head[:, None] + beam_angles(beams)[None, :]).ravel()
    origins = np.repeat(points, beams, axis=0)
    return cast_rays(free, origins, ang, max_range, clearance).reshape(n, beams)


def virtual_scans(free: np.ndarray, points: np.ndarray, beams: int = DEFAULT_BEAMS,
                  max_range: float | None = None, clearance: np.ndarray | None = None,
                  headings: np.ndarray | None = None) -> list[Scan]:
    """:func:`virtual_ranges` wrapped as :class:`fprepro.scan.Scan` objects (unit "px")."""
    max_range = default_max_range(free.shape) if max_range is None else float(max_range)
    ranges = virtual_ranges(free, points, beams, max_range, clearance, headings)
    return [Scan(r, max_range, "px") for r in ranges]
