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


@dataclass(frozen=True)
class FlatMap:
    """The 2D map: ``state[row, col]`` (row = y, col = x) in {UNKNOWN, FREE, OCCUPIED}.

    Cell ``(row, col)`` covers ``origin + (col, row) * cell`` to one cell further, odometry frame, metres.
    """

    state: np.ndarray
    origin: tuple[float, float]
    cell: float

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
        self.integrate(*self.frame_cells(sensor, to_odom(cloud, odom)))
        self.frames += 1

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
        """The 2D map over the robot's height band (Fig. 4a)."""
        c = self.spec.cell
        k0 = max(int(np.floor(self.band[0] / c)), 0)
        k1 = min(int(np.ceil(self.band[1] / c)), self.shape[2])
        occupied_t, free_t = np.float32(self.spec.occupied_threshold), np.float32(self.spec.free_threshold)
        o = (float(self.origin[0]), float(self.origin[1]))
        if self.compiled:
            return FlatMap(kernels.flatten_band(self.log_odds, k0, k1, occupied_t, free_t, OCCUPIED, FREE), o, float(c))
        hi = self.log_odds[:, :, k0:k1].max(axis=2, initial=-np.inf)
        lo = self.log_odds[:, :, k0:k1].min(axis=2, initial=np.inf)
        occ = hi > occupied_t
        free = ~occ & (lo < free_t)
        state = (OCCUPIED * occ + FREE * free).astype(np.uint8).T
        return FlatMap(np.ascontiguousarray(state), o, float(c))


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
    """Segments ``origin -> pts`` cut where they leave the box ``[lo, hi]`` (origin inside)."""
    out = np.array(pts, dtype=float)
    outside = np.flatnonzero(~inside_box(out, lo, hi, closed=True))
    v = out[outside] - origin
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = np.where(v > 0, (hi - origin) / v, np.inf)
        t_lo = np.where(v < 0, (lo - origin) / v, np.inf)
    t = np.minimum(1.0, np.minimum(t_hi, t_lo).min(axis=1))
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
