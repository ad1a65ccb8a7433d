"""Egocentric 3D occupancy map (paper III-B.1).

"A fixed-size egocentric 3D occupancy map that integrates and maintains
information from multiple frames ... the grids are updated probabilistically by
using raycasting of the 3D LiDAR points ... as the robot moves in the
environment, we shift the data in the occupancy map such that the robot is
always kept centered on the map."

The map is a grid of ``nx x ny x nz`` cells of ``cell`` metres, axis-aligned
with the odometry frame, covering ``[origin, origin + n*cell)`` in x and y and
``[0, size_z)`` above the floor in z.  Each cell holds the log-odds of
occupancy, ``l = log(p / (1 - p))``, updated per frame by the standard inverse
sensor model (Probabilistic Robotics, occupancy grid mapping)::

    l_t = clamp(l_{t-1} + l_hit,  l_min, l_max)   for a cell holding a return
    l_t = clamp(l_{t-1} + l_miss, l_min, l_max)   for a cell a ray passed through

As in OctoMap's discretised insertion, each frame updates each cell at most
once (a cell both hit and passed counts as hit), and rays are cast from the
sensor to the centres of the distinct end cells; rays are sampled every
``ray_step`` cells, all rays of a frame at once (no Python loop over rays).
Returns outside the map mark free space up to the map border.  The carving, the
update and the flattening run as compiled kernels (:mod:`fprepro.perception.kernels`,
``robot.toml [perception] kernel = "numba"``, bit-identical); the numpy code here is
their reference (``kernel = "numpy"``).

Fading (kit, beyond the paper): with ``occupied_decay`` > 0 every occupied cell loses that much log-odds
per frame, down to 0 (unknown), before the frame is integrated; a cell the LiDAR keeps hitting stays
saturated, one no longer hit fades in about ``log_odds_max / occupied_decay`` frames (3.5 s at 10 Hz).  It is for odometry
with noise (the robot's own): its drift puts a wall seen from different poses in different cells, a
VLP-16's 16 rings clear only the cells they pass, and the smear closes doors in the flattened map
(traced on hm3d_9: walls 3-5 cells thick with the estimated pose, 1 cell with the true odometry).
:class:`fprepro.perception.pipeline.Perception` turns it on only when told its odometry is noisy.  It is
off by default (``robot.toml [perception] occupied_decay``): at 0.1 it helped on hm3d_9 and hurt more on
the furniture-heavy hm3d_1 (the numbers are in robot.toml).

Surface sub-cells (kit, beyond the paper): with ``surface_subcells`` n > 1 the map also keeps, per
occupied column, which of its n x n sub-cells the height band's returns fell in (a 2-D mark grid shifted
with the map; a column that is no longer occupied loses its marks).  The flattened map carries the marks
(:attr:`FlatMap.marks`), and the local planner measures clearance on the occupied sub-cells within
``OBSTACLE_WINDOW_M`` of the robot (:meth:`FlatMap.obstacle_grid`; an occupied column with no marks all of
its sub-cells), as nav2's local costmap is a finer window than its global one: a 0.65 m corridor between 0.1 m cells reads 0.20 m from
cell centre to cell centre, under MPPI's 0.25 m collision radius, and stalls the robot (docs/traces.md);
on 0.05 m sub-cells it reads what the walls leave.  Off (1) is the paper's map.

Shifting: the map origin is kept at ``round(robot / cell) - n/2`` cells, an
integer number of cells, so the data moves by whole cells and a wall cell stays
at the same odometry-frame position; cells that enter across the border are
unknown (``l = 0``).  Flattening (Fig. 4a): a column is occupied if any cell in
the robot's height band is occupied, free if none is and one is free, unknown
otherwise.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.geometry import Pose2D
from fprepro.perception import kernels
from fprepro.sensors import PerceptionSpec, PointCloud

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
OBSTACLE_WINDOW_M = 5.0     # m: surface sub-cells give clearance within this of the robot (local detours look 4 m ahead)


@dataclass(frozen=True)
class FlatMap:
    """The 2D map: ``state[row, col]`` (row = y, col = x) in {UNKNOWN, FREE, OCCUPIED}.

    Cell ``(row, col)`` covers ``origin + (col, row) * cell`` to one cell further, odometry frame, metres.
    """

    state: np.ndarray
    origin: tuple[float, float]
    cell: float
    marks: np.ndarray | None = None     # surface sub-cells [row, col] the band's returns fell in, or None (off)

    @property
    def subcells(self) -> int:
        """Surface sub-cells per cell and axis (1: none kept)."""
        return 1 if self.marks is None else self.marks.shape[0] // self.state.shape[0]

    def obstacle_grid(self, xy: np.ndarray, half_m: float = OBSTACLE_WINDOW_M) -> tuple[np.ndarray, tuple[float, float],
                                                                                      float, np.ndarray]:
        """``(occupied, origin, cell, free)`` for clearance near odometry ``xy`` (m): the whole map's cells, or
        with surface sub-cells those within ``half_m`` of ``xy`` (whole cells; an occupied cell with no marks
        all of its sub-cells), each free cell's sub-cells free."""
        if self.marks is None:
            return self.occupied, self.origin, self.cell, self.free
        k, (rows, cols) = self.subcells, self.state.shape
        h = int(np.ceil(half_m / self.cell))
        c, r = np.floor((np.asarray(xy, float) - self.origin) / self.cell).astype(int)
        r0, r1, c0, c1 = max(r - h, 0), min(r + h + 1, rows), max(c - h, 0), min(c + h + 1, cols)
        if r0 >= r1 or c0 >= c1:
            return np.zeros((1, 1), bool), self.origin, self.cell, np.zeros((1, 1), bool)
        occ, free = self.occupied[r0:r1, c0:c1], self.free[r0:r1, c0:c1]
        m = self.marks[r0 * k:r1 * k, c0 * k:c1 * k]
        blank = occ & ~m.reshape(r1 - r0, k, c1 - c0, k).any(axis=(1, 3))
        up = lambda a: np.repeat(np.repeat(a, k, axis=0), k, axis=1)
        origin = (self.origin[0] + c0 * self.cell, self.origin[1] + r0 * self.cell)
        return m | up(blank), origin, self.cell / k, up(free)

    @property
    def free(self) -> np.ndarray:
        return self.state == FREE

    @property
    def occupied(self) -> np.ndarray:
        return self.state == OCCUPIED

    def cell_to_odom(self, xy_cells: np.ndarray) -> np.ndarray:
        """Continuous cell coordinates ``(x = col, y = row)`` to odometry-frame metres."""
        return np.asarray(xy_cells, float) * self.cell + np.asarray(self.origin)

    def odom_to_cell(self, xy_m: np.ndarray) -> np.ndarray:
        return (np.asarray(xy_m, float) - np.asarray(self.origin)) / self.cell


@dataclass
class EgocentricMap:
    """A robot-centred 3D log-odds grid; ``band`` is the robot's height band (m above the floor)."""

    spec: PerceptionSpec
    band: tuple[float, float]
    occupied_decay: float = 0.0                     # log-odds per frame off every occupied cell (see the module docstring)
    log_odds: np.ndarray = field(init=False)
    origin_index: np.ndarray = field(init=False)     # (ix0, iy0): odometry cell of grid cell (0, 0)
    frames: int = 0
    _mark: np.ndarray = field(init=False, repr=False)      # one flag per cell (0 between frames), reused
    _spare: np.ndarray = field(init=False, repr=False)     # the grid's second buffer, for shifts
    marks: np.ndarray | None = field(init=False, repr=False)     # [ix, iy] surface sub-cell marks (surface_subcells > 1)

    def __post_init__(self):
        n = int(round(self.spec.size_xy / self.spec.cell))
        nz = int(round(self.spec.size_z / self.spec.cell))
        if n < 4 or nz < 1 or n % 2:
            raise FpreproError(f"egocentric map of {n}x{n}x{nz} cells; size_xy / cell must be an even number >= 4")
        check_kernel(self.spec.kernel, "perception")
        if not self.occupied_decay >= 0:
            raise FpreproError(f"occupied_decay must be >= 0 log-odds per frame, got {self.occupied_decay!r} "
                               "(robot.toml [perception])")
        self.log_odds = np.zeros((n, n, nz), np.float32)
        self._spare = np.zeros_like(self.log_odds)
        self._mark = np.zeros(self.log_odds.size, np.uint8)
        self.origin_index = np.array([-n // 2, -n // 2])
        k = self.subcells
        if k < 1:
            raise FpreproError(f"surface_subcells must be an integer >= 1, got {self.spec.surface_subcells!r} "
                               "(robot.toml [perception]; 1 turns it off)")
        self.marks = np.zeros((n * k, n * k), bool) if k > 1 else None

    @property
    def subcells(self) -> int:
        return int(self.spec.surface_subcells)

    @property
    def compiled(self) -> bool:
        """Whether the numba kernels run (``spec.kernel``), not the numpy reference."""
        return self.spec.kernel == "numba"

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.log_odds.shape

    @property
    def origin(self) -> np.ndarray:
        """Odometry-frame metres of the lower corner of grid cell (0, 0)."""
        return self.origin_index * self.spec.cell

    def centre_index(self, xy: np.ndarray) -> np.ndarray:
        return np.floor(np.asarray(xy, float) / self.spec.cell + 0.5).astype(int) - self.shape[0] // 2

    def recentre(self, xy: np.ndarray) -> np.ndarray:
        """Shift the data so the robot at odometry ``xy`` (m) is at the centre; returns the shift (cells)."""
        new = self.centre_index(xy)
        d = new - self.origin_index
        if d.any():
            self.log_odds, self._spare = shifted(self.log_odds, int(d[0]), int(d[1]), out=self._spare), self.log_odds
            if self.marks is not None:
                k = self.subcells
                self.marks = shifted(self.marks, int(d[0]) * k, int(d[1]) * k)
            self.origin_index = new
        return d

    def update(self, cloud: PointCloud, odom: Pose2D) -> None:
        """Integrate one frame taken at odometry pose ``odom`` (recentres first)."""
        self.recentre(np.array([odom.x, odom.y]))
        decay = np.float32(self.occupied_decay)
        if decay > 0 and self.compiled:
            kernels.decay_occupied(self.log_odds.reshape(-1), decay)
        elif decay > 0:
            self.log_odds -= np.clip(self.log_odds, 0.0, decay)
        sensor = np.array([odom.x, odom.y, cloud.sensor_height])
        pts = to_odom(cloud, odom)
        self.integrate(*self.frame_cells(sensor, pts))
        if self.marks is not None:
            self.mark_surface(pts)
        self.frames += 1

    def band_cells(self) -> tuple[int, int]:
        """The z cells ``[k0, k1)`` flattening looks at: those the robot's height band touches."""
        c = self.spec.cell
        return max(int(np.floor(self.band[0] / c)), 0), min(int(np.ceil(self.band[1] / c)), self.shape[2])

    def mark_surface(self, pts: np.ndarray) -> None:
        """Mark the sub-cells of the returns ``pts`` (odometry frame, z above the floor) in the band's cells."""
        k0, k1 = self.band_cells()
        c = self.spec.cell
        if self.compiled:
            kernels.mark_surface(self.marks, np.ascontiguousarray(pts, np.float64), float(self.origin[0]),
                                 float(self.origin[1]), k0 * c, k1 * c, self.subcells / c)
            return
        z = pts[:, 2]
        inband = (z >= k0 * c) & (z < k1 * c)
        sub = np.floor((pts[inband, :2] - self.origin) * (self.subcells / c)).astype(np.int64)
        n = self.marks.shape[0]
        ok = (sub[:, 0] >= 0) & (sub[:, 0] < n) & (sub[:, 1] >= 0) & (sub[:, 1] < n)
        self.marks[sub[ok, 0], sub[ok, 1]] = True

    def integrate(self, hit_cells: np.ndarray, free_cells: np.ndarray) -> None:
        """The inverse sensor model on the cells a frame hit and passed (flat indices, disjoint)."""
        flat = self.log_odds.reshape(-1)
        s = self.spec
        hit, miss, lo, hi = (np.float32(v) for v in (s.log_odds_hit, s.log_odds_miss, s.log_odds_min, s.log_odds_max))
        if self.compiled:
            kernels.integrate(flat, hit_cells, free_cells, hit, miss, lo, hi)
            return
        flat[free_cells] = np.clip(flat[free_cells] + miss, lo, hi)
        flat[hit_cells] = np.clip(flat[hit_cells] + hit, lo, hi)    # repeats: once

    def to_grid(self, pts: np.ndarray) -> np.ndarray:
        """Odometry-frame points (z above the floor) in continuous grid units (cells from cell (0, 0, 0))."""
        lo = np.array([*self.origin, 0.0])
        return (np.asarray(pts, float) - lo) / self.spec.cell

    def flat_index(self, g: np.ndarray) -> np.ndarray:
        """Flat cell indices of points in grid units (all inside the grid)."""
        _, ny, nz = self.shape
        i = np.floor(g).astype(np.int64)
        return (i[:, 0] * ny + i[:, 1]) * nz + i[:, 2]

    def frame_cells(self, sensor: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat indices of the cells a frame hits and of those its rays pass (the passed ones each once,
        hits excluded; the numpy reference lists a hit cell once per return, sorts the passed ones).

        ``sensor`` (3,) and ``pts`` (N, 3) in the odometry frame, z above the floor.
        """
        shape = np.array(self.shape, float)
        gs = self.to_grid(sensor[None, :])[0]
        if not inside_box(gs[None, :], np.zeros(3), shape)[0]:
            raise FpreproError(f"sensor at {sensor} m is outside the egocentric map (robot.toml [perception] size_z "
                               "must exceed the sensor's height)")
        if self.compiled:
            lo = np.array([*self.origin, 0.0])
            return kernels.frame_cells(gs, np.ascontiguousarray(pts, np.float64), lo, float(self.spec.cell),
                                       np.array(self.shape, np.int64), np.float32(self.spec.ray_step), self._mark)
        gp = self.to_grid(pts)
        inside = inside_box(gp, np.zeros(3), shape)
        hit = self.flat_index(gp[inside])
        end = clip_to_box(gs, gp, np.full(3, 1e-6), shape - 1e-6)
        mark = self._mark                                   # all 0 between frames
        mark[self.flat_index(end)] = 1                      # distinct end cells
        targets = np.flatnonzero(mark)
        centres = np.stack(np.unravel_index(targets, self.shape), axis=1) + 0.5
        mark[targets] = 0
        mark[self.ray_samples(gs, centres)] = 1
        mark[hit] = 0
        free = np.flatnonzero(mark)
        mark[free] = 0
        return hit, free

    def ray_samples(self, gs: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Flat indices of cells sampled every ``ray_step`` cells from ``gs`` towards ``ends`` (grid units),
        stopping half a cell short of each end.  One pass per axis over all samples of all rays (each ray's
        direction repeated, not gathered; the cell index assembled in floating point, exact below 2**53)."""
        step = self.spec.ray_step
        v = (ends - gs).astype(np.float32)
        length = np.sqrt((v * v).sum(axis=1))
        count = np.maximum(np.floor((length - 0.5) / step).astype(np.int64) + 1, 0)
        first = np.cumsum(count) - count
        t = (np.arange(int(count.sum())) - np.repeat(first, count)).astype(np.float32)
        t *= np.float32(step)                                   # exact: small integers times 0.5
        u = v / np.maximum(length, 1e-6)[:, None]
        _, ny, nz = self.shape
        flat = None
        for axis, stride in ((0, ny * nz), (1, nz), (2, 1)):
            c = np.repeat(u[:, axis], count)
            c *= t
            cell = np.floor(c + gs[axis])                       # float64, as gs is
            flat = cell * stride if flat is None else flat + cell * stride
        return flat.astype(np.int64)

    def flatten(self) -> FlatMap:
        """The 2D map over the robot's height band (Fig. 4a), with its surface sub-cells when kept."""
        c = self.spec.cell
        k0, k1 = self.band_cells()
        occupied_t, free_t = np.float32(self.spec.occupied_threshold), np.float32(self.spec.free_threshold)
        o = (float(self.origin[0]), float(self.origin[1]))
        if self.compiled:
            state = kernels.flatten_band(self.log_odds, k0, k1, occupied_t, free_t, OCCUPIED, FREE)
        else:
            hi = self.log_odds[:, :, k0:k1].max(axis=2, initial=-np.inf)
            lo = self.log_odds[:, :, k0:k1].min(axis=2, initial=np.inf)
            occ = hi > occupied_t
            free = ~occ & (lo < free_t)
            state = np.ascontiguousarray((OCCUPIED * occ + FREE * free).astype(np.uint8).T)
        return FlatMap(state, o, float(c), None if self.marks is None else self.flat_marks(state == OCCUPIED))

    def flat_marks(self, occupied: np.ndarray) -> np.ndarray:
        """The surface marks ``[row, col]`` of the occupied cells ``occupied[row, col]``; the marks of every
        other column are dropped for good."""
        k, n = self.subcells, occupied.shape[0]
        if self.compiled:
            return kernels.occupied_marks(self.marks, occupied, k)
        self.marks.reshape(n, k, n, k)[...] &= occupied.T[:, None, :, None]
        return np.ascontiguousarray(self.marks.T)


def to_odom(cloud: PointCloud, odom: Pose2D) -> np.ndarray:
    """Cloud points into the odometry frame, z measured from the floor."""
    ct, st = np.cos(odom.theta), np.sin(odom.theta)
    p = cloud.points.astype(np.float64)
    x = odom.x + ct * p[:, 0] - st * p[:, 1]
    y = odom.y + st * p[:, 0] + ct * p[:, 1]
    return np.stack([x, y, p[:, 2] + cloud.sensor_height], axis=1)


def inside_box(pts: np.ndarray, lo: np.ndarray, hi: np.ndarray, closed: bool = False) -> np.ndarray:
    """Whether each point ``(N, d)`` lies in the box ``[lo, hi)`` (``closed``: ``[lo, hi]``), column by column
    (a reduction over rows of two or three is numpy's slow case)."""
    below_hi = np.less_equal if closed else np.less
    ok = (pts[:, 0] >= lo[0]) & below_hi(pts[:, 0], hi[0])
    for k in range(1, pts.shape[1]):
        ok &= (pts[:, k] >= lo[k]) & below_hi(pts[:, k], hi[k])
    return ok


def clip_to_box(origin: np.ndarray, pts: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Segments ``origin -> pts`` cut where they leave the box ``[lo, hi]``.  The origin should lie inside; one on
    a face, just outside ``[lo, hi]`` in an axis its segment goes out along, gives the origin (``t`` is at least 0),
    not a point extrapolated backwards (the SLAM grid's sensor on its edge cell)."""
    out = np.array(pts, dtype=float)
    outside = np.flatnonzero(~inside_box(out, lo, hi, closed=True))
    v = out[outside] - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = np.where(v > 0, (hi - origin) / v, np.inf)
        t_lo = np.where(v < 0, (lo - origin) / v, np.inf)
    t = np.maximum(np.minimum(1.0, np.minimum(t_hi, t_lo).min(axis=1)), 0.0)
    out[outside] = origin + v * t[:, None]
    return out


def shifted(grid: np.ndarray, dx: int, dy: int, out: np.ndarray | None = None) -> np.ndarray:
    """``grid`` with its data moved by ``(-dx, -dy)`` cells; cells entering at the border are 0 (unknown).
    ``out``: a buffer of the same shape to write into (not ``grid`` itself)."""
    if out is None:
        out = np.zeros_like(grid)
    else:
        out[...] = 0
    nx, ny = grid.shape[:2]
    if abs(dx) >= nx or abs(dy) >= ny:
        return out
    sx = slice(max(dx, 0), nx + min(dx, 0))
    sy = slice(max(dy, 0), ny + min(dy, 0))
    tx = slice(max(-dx, 0), nx + min(-dx, 0))
    ty = slice(max(-dy, 0), ny + min(-dy, 0))
    out[tx, ty] = grid[sx, sy]
    return out
