"""The LiDAR cast the way the simulated walls stand (paper IV: the VLP-16 in the simulated world).

The world (:func:`fprepro.sim.world.build_world`) is a vertical extrusion of the building's free mask on the
world grid (cells of ``s`` metres): a wall face on every cell edge between a free and an occupied cell (the
grid's border counts as occupied) from the floor ``z = 0`` to ``wall_height``, a floor slab whose top is the
plane ``z = 0`` and, optionally, a ceiling slab whose underside is ``z = wall_height`` (both spanning
``SLAB_MARGIN`` metres beyond the grid), and the furniture as axis-aligned boxes ``[x0, x1] x [y0, y1] x
[0, height]``.  So the 3-D ray cast of Embree on that mesh splits into three exact pieces:

- **Walls**, one horizontal cast per column of rays (the rays of one origin and one azimuth: a spinning
  LiDAR's rings): Amanatides & Woo's grid traversal on the free mask, as
  :mod:`fprepro.floorplan.raycast` does for the virtual scans (the same clearance jumps, which keep it
  exact), stopping at the first cell edge where occupancy changes; the horizontal range ``r`` is the exact
  distance to that cell boundary.  A ray of that column whose horizontal part has length ``c`` (the cosine
  of its elevation) meets that face at ``t = r / c``, if the height there lies within ``[0, wall_height]``;
  otherwise the floor or the ceiling stops it first (or, without a ceiling, it passes over every wall:
  heights only grow along a rising ray).
- **Floor and ceiling** in closed form: ``t = -z0 / dz`` (``dz < 0``), ``t = (wall_height - z0) / dz``
  (``dz > 0``), where the point lies on the slab.
- **Furniture**: a slab test in 3-D, only for the rays of columns whose horizontal line crosses the box's
  footprint (the box's azimuth interval, tested once per column).

The nearest of the three is the ray's range.  Everything in float64 on the world's own numbers (the mesh's
vertices are the same products ``s * c``), so the ranges agree with Embree's float32 cast to well under a
millimetre (``tests/test_lidar_walls.py``).  Rays must start above the floor and below the wall tops, on
the slabs (the sensor in the world).

Measured (``python -m fprepro bench sim``, hm3d_1, 50 poses, one run, 2-core machine): a 28,800-ray frame
(``Lidar.scan``) 2.1 ms against Embree's 14.3 ms and pybullet's 170 ms; 0 of 1.44 M rays differ from Embree by
more than 1 mm.
"""
from __future__ import annotations

import numba
import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.io import clearance
from fprepro.floorplan.raycast import JUMP_MIN_CLEARANCE, SAFE_MARGIN, next_boundary
from fprepro.sim.world import SLAB_MARGIN


@numba.njit(cache=True)
def _occupied(occ: np.ndarray, cx: int, cy: int) -> bool:
    """Occupancy of cell ``(cx, cy)`` of the grid padded by one occupied cell (anything beyond: occupied)."""
    if cx < -1 or cy < -1 or cx > occ.shape[1] - 2 or cy > occ.shape[0] - 2:
        return True
    return occ[cy + 1, cx + 1]


@numba.njit(cache=True)
def wall_range(occ: np.ndarray, clear: np.ndarray, px: float, py: float, ux: float, uy: float,
               limit: float) -> float:
    """Cells along the unit ray ``(px, py) + t (ux, uy)`` (grid cells) to the first cell edge where occupancy
    changes; ``inf`` if none within ``limit``.  ``clear``: padded clearance of the free cells (cells), for the
    exact jumps of :mod:`fprepro.floorplan.raycast`."""
    cx, cy = int(np.floor(px)), int(np.floor(py))
    start = _occupied(occ, cx, cy)
    tmx, tmy = next_boundary(px, cx, ux), next_boundary(py, cy, uy)
    tdx = 1.0 / abs(ux) if ux != 0 else np.inf
    tdy = 1.0 / abs(uy) if uy != 0 else np.inf
    sx, sy = (1 if ux > 0 else -1), (1 if uy > 0 else -1)
    t = 0.0
    while True:
        d = 0.0 if start else clear[cy + 1, cx + 1]      # a free start stays inside the grid until the hit
        if d >= JUMP_MIN_CLEARANCE:                      # no occupied cell within d - sqrt(2): jump
            t += d - SAFE_MARGIN
            if t > limit:
                return np.inf
            cx, cy = int(np.floor(px + t * ux)), int(np.floor(py + t * uy))
            tmx, tmy = next_boundary(px, cx, ux), next_boundary(py, cy, uy)
            continue
        if tmx <= tmy:                                   # x first on a tie, as the virtual scans
            t, cx, tmx = tmx, cx + sx, tmx + tdx
        else:
            t, cy, tmy = tmy, cy + sy, tmy + tdy
        if t > limit:
            return np.inf
        if _occupied(occ, cx, cy) != start:
            return t


@numba.njit(cache=True)
def _slab(o: float, d: float, a: float, b: float, lo: float, hi: float) -> tuple[float, float]:
    """The interval ``[lo, hi]`` of ray parameters cut to where ``o + t d`` lies within ``[a, b]`` (empty:
    ``lo > hi``)."""
    if d == 0:
        return (lo, hi) if a <= o <= b else (np.inf, -np.inf)
    t0, t1 = (a - o) / d, (b - o) / d
    return max(lo, min(t0, t1)), min(hi, max(t0, t1))


@numba.njit(cache=True)
def _footprint_crossed(ox: float, oy: float, ux: float, uy: float, boxes: np.ndarray, k: int, limit: float) -> bool:
    """Whether the horizontal ray ``(ox, oy) + h (ux, uy)``, ``0 <= h <= limit``, crosses the footprint of box
    ``k`` (a vertical column, ``ux = uy = 0``: whether it stands on it)."""
    lo, hi = _slab(ox, ux, boxes[k, 0], boxes[k, 3], 0.0, limit)
    lo, hi = _slab(oy, uy, boxes[k, 1], boxes[k, 4], lo, hi)
    return lo <= hi


@numba.njit(cache=True)
def box_range(ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, boxes: np.ndarray, k: int) -> float:
    """Slab test: ray parameter of the first face of box ``k`` (a row ``x0, y0, z0, x1, y1, z1`` of ``boxes``)
    the ray ``o + t d`` meets at ``t >= 0`` (its way out if it starts inside); ``inf`` for a miss."""
    lo, hi = _slab(ox, dx, boxes[k, 0], boxes[k, 3], -np.inf, np.inf)
    lo, hi = _slab(oy, dy, boxes[k, 1], boxes[k, 4], lo, hi)
    lo, hi = _slab(oz, dz, boxes[k, 2], boxes[k, 5], lo, hi)
    if lo > hi or hi < 0:
        return np.inf
    return lo if lo >= 0 else hi


@numba.njit(cache=True)
def plane_range(ox: float, oy: float, oz: float, dx: float, dy: float, dz: float, z: float,
                slab: np.ndarray) -> float:
    """Ray parameter where ``o + t d`` meets the plane at height ``z`` within the slab ``(x0, y0, x1, y1)``
    (``t > 0``); ``inf`` otherwise."""
    if dz == 0:
        return np.inf
    t = (z - oz) / dz
    if t <= 0:
        return np.inf
    x, y = ox + t * dx, oy + t * dy
    return t if slab[0] <= x <= slab[2] and slab[1] <= y <= slab[3] else np.inf


@numba.njit(cache=True)
def inside_world(origins: np.ndarray, slab: np.ndarray, wall_height: float) -> bool:
    """Whether every origin ``(N, 3)`` lies over the slab ``(x0, y0, x1, y1)``, above the floor and below the
    wall tops."""
    for i in range(origins.shape[0]):
        x, y, z = origins[i, 0], origins[i, 1], origins[i, 2]
        if not (slab[0] <= x <= slab[2] and slab[1] <= y <= slab[3] and 0.0 < z < wall_height):
            return False
    return True


@numba.njit(cache=True)
def _column_casts(occ, clear, s, origins, directions, columns, n_columns, length, boxes):
    """Per column: the horizontal wall range (metres), and the boxes whose footprints its line crosses
    (``crossed[j, :count[j]]``)."""
    first = np.full(n_columns, -1)
    for i in range(columns.size):
        if first[columns[i]] < 0:
            first[columns[i]] = i
    wall = np.full(n_columns, np.inf)
    crossed = np.empty((n_columns, boxes.shape[0]), np.int64)
    count = np.zeros(n_columns, np.int64)
    for j in range(n_columns):
        i = first[j]
        if i < 0:
            continue
        ox, oy = origins[i, 0], origins[i, 1]
        c = np.hypot(directions[i, 0], directions[i, 1])
        ux, uy = (directions[i, 0] / c, directions[i, 1] / c) if c > 0 else (0.0, 0.0)
        if c > 0:
            wall[j] = wall_range(occ, clear, ox / s, oy / s, ux, uy, length / s) * s
        for k in range(boxes.shape[0]):
            if _footprint_crossed(ox, oy, ux, uy, boxes, k, length):
                crossed[j, count[j]] = k
                count[j] += 1
    return wall, crossed, count


@numba.njit(cache=True)
def frame_ranges(occ, clear, s, origins, directions, columns, n_columns, length, wall_height, ceiling, slab,
                 boxes):
    """Range ``(N,)`` of every ray ``origins + t directions`` (unit, (N, 3), metres) to the nearest wall,
    floor, ceiling (``ceiling``) or box within ``length``; ``inf`` for a miss.  ``columns`` (N,): the rays'
    columns (one origin, one vertical plane each), ``0 <= columns < n_columns``."""
    wall, crossed, count = _column_casts(occ, clear, s, origins, directions, columns, n_columns, length, boxes)
    out = np.empty(columns.size)
    for i in range(columns.size):
        j = columns[i]
        ox, oy, oz = origins[i, 0], origins[i, 1], origins[i, 2]
        dx, dy, dz = directions[i, 0], directions[i, 1], directions[i, 2]
        best = plane_range(ox, oy, oz, dx, dy, dz, 0.0, slab)
        if ceiling:
            best = min(best, plane_range(ox, oy, oz, dx, dy, dz, wall_height, slab))
        c = np.sqrt(dx * dx + dy * dy)
        if c > 0 and wall[j] < np.inf:
            t = wall[j] / c
            if 0.0 <= oz + t * dz <= wall_height:
                best = min(best, t)
        for m in range(count[j]):
            best = min(best, box_range(ox, oy, oz, dx, dy, dz, boxes, crossed[j, m]))
        out[i] = best if best < length else np.inf
    return out


class WallsCaster:
    """The ``walls`` LiDAR backend: the world's walls, floor, ceiling and furniture cast in pieces (module
    docstring), built once per world from ``World.free``, ``World.clutter`` and the wall height."""

    def __init__(self, world):
        free = np.asarray(world.free, bool)
        h, w = free.shape
        self.s = float(world.meters_per_pixel)
        self.occ = np.ones((h + 2, w + 2), np.bool_)
        self.occ[1:-1, 1:-1] = ~free
        self.clear = np.zeros((h + 2, w + 2))
        self.clear[1:-1, 1:-1] = clearance(free)
        self.wall_height = float(world.wall_height)
        self.ceiling = world.ceiling_body is not None
        ex, ey = world.extent
        self.slab = np.array([-SLAB_MARGIN, -SLAB_MARGIN, ex + SLAB_MARGIN, ey + SLAB_MARGIN])
        self.boxes = np.array([[p.x0, p.y0, 0.0, p.x1, p.y1, p.height] for p in world.clutter], float).reshape(-1, 6)

    def cast(self, origins: np.ndarray, directions: np.ndarray, length: float,
             columns: np.ndarray | None = None) -> np.ndarray:
        """Distance ``(N,)`` along each unit ray to its first hit within ``length`` metres, ``inf`` for a miss.
        ``columns`` (N,) groups rays of one origin and one azimuth (a LiDAR's rings), cast horizontally once;
        without it every ray is its own column."""
        origins = np.ascontiguousarray(origins, float)
        if not inside_world(origins, self.slab, self.wall_height):
            raise FpreproError(f"the walls LiDAR backend casts from inside the world (0 < z < {self.wall_height:g} m, "
                               "on the floor slab); use the embree backend for rays from elsewhere")
        columns = np.arange(origins.shape[0]) if columns is None else np.asarray(columns, np.int64)
        n_columns = int(columns.max()) + 1 if columns.size else 0
        return frame_ranges(self.occ, self.clear, self.s, origins, np.ascontiguousarray(directions, float), columns,
                            n_columns, float(length), self.wall_height, self.ceiling, self.slab, self.boxes)
