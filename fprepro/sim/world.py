"""The simulated world: a floorplan's as-built building at its true scale, plus clutter (paper IV).

The paper's robot lives in Habitat on HM3D; the kit's lives in a pybullet
DIRECT world built here from any floorplan and a true metres-per-pixel ``s``
that only the simulator and the evaluator know (``shared/DESIGN.md``):

- **Walls**: every pixel edge between an occupied cell (the image border counts
  as occupied, as for the virtual scans of III-A.2) and a free cell becomes a
  vertical face from the floor to ``wall_height``; collinear edges are merged
  into runs, so the walls are one concave triangle mesh of a few thousand
  quads, not a box per pixel.  The floorplan frame maps to the world frame by
  ``x_w = s * x_px``, ``y_w = s * y_px`` (:mod:`fprepro.geometry`), so a wall
  face at pixel boundary ``x_px = c`` stands at ``x_w = s * c``.
- **As built** (beyond the paper; ``shared/DESIGN.md`` "The drawing is not the building"): the
  walls are extruded from :func:`as_built_free`, the drawing resampled onto the **world grid** (cells
  of ``s`` metres from the world origin) through a known affine map, an aspect-ratio error ``delta``
  (``x_w = s (1 + delta/2) x_px``, ``y_w = s (1 - delta/2) y_px``,
  :class:`fprepro.geometry.FloorplanToWorld`, ``World.frame``), and a smooth seeded displacement of
  the walls (:func:`wall_displacement`), local and not part of that map.  Every simulator-side mask
  (``World.free``, clutter, configuration space, the driver's routes) lives on the world grid; with
  zero perturbation the world grid is the drawing's pixel grid and the world the exact extrusion.
- **Floor** and an optional flat **ceiling** at ``wall_height``.
- ``World.mesh``: every surface a LiDAR ray can stop at (the wall faces, the
  floor and ceiling slabs, every clutter box as 12 triangles) as one triangle
  mesh in metres, built once; the ray engine (:mod:`fprepro.sim.lidar`) casts
  against it.
- **Clutter** the floorplan does not show (the discrepancy the paper is about; placed in the drawing, then
  carried into an as-built building by :func:`carry_clutter`):
  seeded axis-aligned boxes of furniture kinds from ``environment/scenes.toml``,
  low ones (tables, beds, sofas; 0.4--0.9 m) that the LiDAR sees over and tall
  ones (shelves, wardrobes; 1.6--2.0 m) that hide the walls behind them.  A piece
  is kept only if the robot's configuration space (free cells farther than the
  body radius from every obstacle) keeps exactly as many connected parts as
  before, so every room stays reachable.

Each world owns its ``BulletClient``; there is no global pybullet connection.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient
from scipy import ndimage

from fprepro.console import quiet_fds
from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan, clearance
from fprepro.geometry import FloorplanToWorld, check_scale, pixels_to_meters
from fprepro.sim.config import EXACT, AsBuiltSpec, ClutterSpec, FurnitureKind

FLOOR_THICKNESS = 0.1
SLAB_MARGIN = 1.0           # the floor and ceiling slabs reach this far beyond the world grid (m)
WALL_RGBA = (0.55, 0.55, 0.6, 1.0)
LOW_RGBA = (0.9, 0.6, 0.2, 1.0)
TALL_RGBA = (0.2, 0.45, 0.85, 1.0)
FLOOR_RGBA = (0.95, 0.95, 0.92, 1.0)


@dataclass(frozen=True)
class ClutterPiece:
    """An axis-aligned box of furniture in the world frame (metres)."""

    kind: str
    tall: bool
    x0: float
    y0: float
    x1: float
    y1: float
    height: float

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)


# ---------------------------------------------------------------- wall geometry
def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal runs of True along axis 0 of ``mask`` (a, b): ``(column, start, stop)`` arrays."""
    m = np.zeros((mask.shape[0] + 2, mask.shape[1]), np.int8)
    m[1:-1] = mask
    d = np.diff(m, axis=0)                          # +1 at a run's start, -1 after its end
    cs, rs = np.nonzero(d.T == 1)
    ce, re = np.nonzero(d.T == -1)
    return cs, rs, re                                # nonzero on d.T is ordered by column, then row


def wall_segments(free: np.ndarray) -> np.ndarray:
    """Wall faces of a free mask as segments ``(n, 4)``: ``x0, y0, x1, y1`` in floorplan pixels.

    A face lies on every pixel edge between a free cell and an occupied cell or
    the image border; collinear neighbouring edges are merged into one segment.
    """
    occ = np.ones((free.shape[0] + 2, free.shape[1] + 2), bool)
    occ[1:-1, 1:-1] = ~np.asarray(free, bool)
    vert = occ[1:-1, :-1] != occ[1:-1, 1:]          # (h, w+1): edge at x = c between cols c-1 and c
    horz = occ[:-1, 1:-1] != occ[1:, 1:-1]          # (h+1, w): edge at y = r between rows r-1 and r
    c, r0, r1 = _runs(vert)                          # runs down the rows of each x boundary
    v = np.stack([c, r0, c, r1], axis=1)
    r, c0, c1 = _runs(horz.T)                        # runs along the columns of each y boundary
    h = np.stack([c0, r, c1, r], axis=1)
    return np.concatenate([v, h]).astype(np.float64)


def wall_mesh(segments_m: np.ndarray, height: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(4n, 3)`` and triangle indices ``(6n,)`` of vertical quads over ``segments_m``."""
    n = segments_m.shape[0]
    x0, y0, x1, y1 = segments_m.T
    z0, z1 = np.zeros(n), np.full(n, float(height))
    verts = np.stack([np.stack([x0, y0, z0], 1), np.stack([x1, y1, z0], 1),
                      np.stack([x1, y1, z1], 1), np.stack([x0, y0, z1], 1)], axis=1).reshape(-1, 3)
    base = 4 * np.arange(n)[:, None]
    tris = (base + np.array([0, 1, 2, 0, 2, 3])[None, :]).ravel()
    return verts, tris.astype(np.int32)


def occupied_rectangles(free: np.ndarray) -> np.ndarray:
    """The occupied cells as rectangles ``(n, 4)``: ``x0, y0, x1, y1`` pixels (exclusive ends).

    Row runs of occupied cells, merged down the rows where consecutive rows have
    the same run (the wall tops of the top view).
    """
    r, c0, c1 = _runs(~np.asarray(free, bool).T)            # runs along each row
    if not r.size:
        return np.zeros((0, 4))
    order = np.lexsort((r, c1, c0))
    r, c0, c1 = r[order], c0[order], c1[order]
    new = np.ones(r.size, bool)
    new[1:] = (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (r[1:] != r[:-1] + 1)
    first = np.flatnonzero(new)
    last = np.r_[first[1:], r.size] - 1
    return np.stack([c0[first], r[first], c1[first], r[last] + 1], axis=1).astype(np.float64)


def cap_mesh(rects_m: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal quads over rectangles ``(n, 4)`` (metres) at height ``z``."""
    x0, y0, x1, y1 = rects_m.T
    zz = np.full(x0.size, float(z))
    verts = np.stack([np.stack([x0, y0, zz], 1), np.stack([x1, y0, zz], 1),
                      np.stack([x1, y1, zz], 1), np.stack([x0, y1, zz], 1)], axis=1).reshape(-1, 3)
    base = 4 * np.arange(x0.size)[:, None]
    return verts, (base + np.array([0, 1, 2, 0, 2, 3])[None, :]).ravel().astype(np.int32)


# ---------------------------------------------------------------- as built
def wall_displacement(shape: tuple[int, int], cell_m: float, spec: AsBuiltSpec) -> np.ndarray:
    """A smooth seeded displacement ``(2, h, w)`` (metres, x then y) at the centres of a world grid.

    Each component is white noise on a lattice of ``wall_shift_length_m / 4`` smoothed by a Gaussian of
    ``wall_shift_length_m``, scaled to standard deviation ``wall_shift_m`` and interpolated bilinearly:
    walls within a room's length move by about one offset, walls farther apart independently.
    """
    if spec.wall_shift_m == 0:
        return np.zeros((2, *shape))
    lattice, sigma, pad = spec.wall_shift_length_m / 4.0, 4.0, 16     # lattice cells; pad: the kernel's reach
    coarse = (int(np.ceil(shape[0] * cell_m / lattice)) + 2 + 2 * pad, int(np.ceil(shape[1] * cell_m / lattice)) + 2 + 2 * pad)
    noise = np.random.default_rng([spec.seed, 23]).standard_normal((2, *coarse))
    # a Gaussian of sigma cells leaves white noise with std 1 / (2 sqrt(pi) sigma): scaled to wall_shift_m
    smooth = np.stack([ndimage.gaussian_filter(n, sigma) for n in noise]) * (spec.wall_shift_m * 2 * np.sqrt(np.pi) * sigma)
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    at = np.stack([(rows + 0.5) * cell_m / lattice + pad, (cols + 0.5) * cell_m / lattice + pad])
    return np.stack([ndimage.map_coordinates(c, at, order=1, mode="nearest") for c in smooth])


def as_built_free(free: np.ndarray, meters_per_pixel: float, spec: AsBuiltSpec = EXACT
                  ) -> tuple[np.ndarray, FloorplanToWorld]:
    """The building's free mask on the world grid (cells of ``meters_per_pixel`` metres) and the affine
    map drawing -> world (:meth:`FloorplanToWorld.with_aspect_error`).

    A world cell centre ``w`` shows the drawing at ``A^-1 (w - d(w))`` (``A`` the affine map, ``d``
    :func:`wall_displacement`), nearest pixel; outside the drawing is occupied.  ``spec`` all zero:
    the drawing itself, unchanged.
    """
    s = check_scale(meters_per_pixel)
    frame = FloorplanToWorld.with_aspect_error(s, spec.aspect_error)
    free = np.asarray(free, bool)
    if spec.exact:
        return free, frame
    h, w = free.shape
    shape = (max(1, int(round(h * frame.sy / s))), max(1, int(round(w * frame.sx / s))))
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    world = np.stack([(cols + 0.5) * s, (rows + 0.5) * s], axis=-1) - np.moveaxis(wall_displacement(shape, s, spec), 0, -1)
    px = np.floor(frame.to_floorplan_px(world)).astype(int)
    inside = (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0) & (px[..., 1] < h)
    out = np.zeros(shape, bool)
    out[inside] = free[px[..., 1][inside], px[..., 0][inside]]
    return out, frame


# ---------------------------------------------------------------- clutter placement
def footprint_cells(piece: ClutterPiece, meters_per_pixel: float, shape: tuple[int, int]) -> tuple[slice, slice]:
    """Rows and columns of the floorplan cells a piece's footprint overlaps (clipped to the image)."""
    s = check_scale(meters_per_pixel)
    c0, c1 = int(np.floor(piece.x0 / s)), int(np.ceil(piece.x1 / s))
    r0, r1 = int(np.floor(piece.y0 / s)), int(np.ceil(piece.y1 / s))
    return slice(max(r0, 0), min(r1, shape[0])), slice(max(c0, 0), min(c1, shape[1]))


def clutter_mask(pieces, meters_per_pixel: float, shape: tuple[int, int], tall_only: bool = False) -> np.ndarray:
    """Floorplan-pixel mask of the cells clutter footprints overlap."""
    m = np.zeros(shape, bool)
    for p in pieces:
        if p.tall or not tall_only:
            m[footprint_cells(p, meters_per_pixel, shape)] = True
    return m


def configuration_space(free: np.ndarray, radius_px: float) -> np.ndarray:
    """Cells where a disc of ``radius_px`` fits: clearance above the radius."""
    return clearance(free) > radius_px


@dataclass
class _Placer:
    """State of the seeded clutter placement (one scene)."""

    free: np.ndarray
    s: float
    radius_px: float
    spec: ClutterSpec
    rng: np.random.Generator
    cspace: np.ndarray = field(init=False)
    parts: int = field(init=False)
    taken: np.ndarray = field(init=False)
    wall_cells: np.ndarray = field(init=False)
    nearest: np.ndarray = field(init=False)
    room_cells: np.ndarray = field(init=False)
    dist: np.ndarray = field(init=False)
    clear: np.ndarray | None = field(init=False)     # cells no piece may cover (ClutterSpec.keep_clear_px)

    def __post_init__(self):
        occ = np.pad(~self.free, 1, constant_values=True)
        dist, idx = ndimage.distance_transform_edt(~occ, return_indices=True)
        self.dist = dist[1:-1, 1:-1]
        self.nearest = idx[:, 1:-1, 1:-1] - 1                  # (2, h, w) nearest occupied (row, col)
        self.cspace = self.dist > self.radius_px
        self.parts = ndimage.label(self.cspace)[1]
        self.taken = np.zeros_like(self.free)
        self.wall_cells = np.flatnonzero(self.free & (self.dist <= 1.5))
        self.room_cells = np.flatnonzero(self.cspace)
        self.clear = _discs(self.free.shape, self.spec.keep_clear_px, self.spec.keep_clear_m / self.s)

    def _against_wall(self, length: float, depth: float):
        if not self.wall_cells.size:
            return None
        k = self.wall_cells[self.rng.integers(self.wall_cells.size)]
        r, c = np.unravel_index(k, self.free.shape)
        orr, oc = self.nearest[:, r, c]
        s, gap = self.s, self.spec.wall_gap
        yc = (r + 0.5) * s + self.rng.uniform(-0.5, 0.5) * length
        xc = (c + 0.5) * s + self.rng.uniform(-0.5, 0.5) * length
        if abs(oc - c) >= abs(orr - r):                           # wall to the left or right
            xw = (oc + 1) * s + gap if oc < c else oc * s - gap
            x0, x1 = (xw, xw + depth) if oc < c else (xw - depth, xw)
            return x0, yc - length / 2, x1, yc + length / 2
        yw = (orr + 1) * s + gap if orr < r else orr * s - gap
        y0, y1 = (yw, yw + depth) if orr < r else (yw - depth, yw)
        return xc - length / 2, y0, xc + length / 2, y1

    def _interior(self, length: float, depth: float):
        k = self.room_cells[self.rng.integers(self.room_cells.size)]
        r, c = np.unravel_index(k, self.free.shape)
        lx, ly = (length, depth) if self.rng.random() < 0.5 else (depth, length)
        xc, yc = (c + 0.5) * self.s, (r + 0.5) * self.s
        return xc - lx / 2, yc - ly / 2, xc + lx / 2, yc + ly / 2

    def _candidate(self, kind: FurnitureKind) -> ClutterPiece | None:
        u = self.rng.uniform
        length, depth, height = u(*kind.length), u(*kind.depth), u(*kind.height)
        box = self._against_wall(length, depth) if kind.against_wall else self._interior(length, depth)
        return None if box is None else ClutterPiece(kind.name, kind.tall, *map(float, box), float(height))

    def try_place(self, piece: ClutterPiece) -> bool:
        rows, cols = footprint_cells(piece, self.s, self.free.shape)
        if (piece.x0 < 0 or piece.y0 < 0 or rows.stop <= rows.start or cols.stop <= cols.start
                or rows.stop * self.s < piece.y1 or cols.stop * self.s < piece.x1):
            return False
        pad = int(np.ceil(self.radius_px)) + 1
        if self.clear is not None and self.clear[rows, cols].any():
            return False
        if not self.free[rows, cols].all() or self.taken[max(rows.start - 2, 0):rows.stop + 2,
                                                         max(cols.start - 2, 0):cols.stop + 2].any():
            return False
        wr = slice(max(rows.start - pad, 0), min(rows.stop + pad, self.free.shape[0]))
        wc = slice(max(cols.start - pad, 0), min(cols.stop + pad, self.free.shape[1]))
        window = np.ones((wr.stop - wr.start, wc.stop - wc.start), bool)
        window[rows.start - wr.start:rows.stop - wr.start, cols.start - wc.start:cols.stop - wc.start] = False
        near = ndimage.distance_transform_edt(window) <= self.radius_px
        trial = self.cspace.copy()
        trial[wr, wc] &= ~near
        if ndimage.label(trial)[1] != self.parts:
            return False
        self.cspace = trial
        self.taken[rows, cols] = True
        return True

    def place(self) -> list[ClutterPiece]:
        tall = [k for k in self.spec.kinds if k.tall]
        low = [k for k in self.spec.kinds if not k.tall]
        target = self.spec.density * self.free.sum() * self.s ** 2
        pieces, area = [], 0.0
        for _ in range(self.spec.attempts):
            if area >= target or not self.room_cells.size:
                break
            group = tall if (tall and (not low or self.rng.random() < self.spec.tall_fraction)) else low
            piece = self._candidate(group[self.rng.integers(len(group))])
            if piece is not None and self.try_place(piece):
                pieces.append(piece)
                area += piece.area
        return pieces


def carry_clutter(pieces: list[ClutterPiece], free: np.ndarray, frame: FloorplanToWorld, spec: AsBuiltSpec,
                  robot_radius: float, clutter: ClutterSpec) -> list[ClutterPiece]:
    """The drawing's furniture carried into its as-built building: each piece's centre through the affine
    map and the local wall shift (:func:`wall_displacement`), its size kept, so a piece against a wall stays
    against it and the furniture is the same across as-built errors; a piece that no longer fits (in a
    shifted wall, or closing a passage) is left out.  ``free``: the building on the world grid."""
    if not pieces:
        return []
    s = frame.mean_scale
    at = frame.to_world_m(np.array([p.centre for p in pieces]) / s)
    cell = np.clip(np.floor(at / s).astype(int), 0, np.array(free.shape[::-1]) - 1)
    at = at + wall_displacement(free.shape, s, spec)[:, cell[:, 1], cell[:, 0]].T
    placer = _Placer(free, s, robot_radius / s, clutter, np.random.default_rng(0))
    out = []
    for p, (x, y) in zip(pieces, at):
        hx, hy = (p.x1 - p.x0) / 2, (p.y1 - p.y0) / 2
        q = replace(p, x0=float(x - hx), y0=float(y - hy), x1=float(x + hx), y1=float(y + hy))
        if placer.try_place(q):
            out.append(q)
    return out


def _discs(shape: tuple[int, int], centres_px, radius_px: float) -> np.ndarray | None:
    """Cells within ``radius_px`` of the cell of a centre ``(x, y)`` (pixels); None without centres."""
    if not len(centres_px) or radius_px <= 0:
        return None
    cells = np.floor(np.asarray(centres_px, float).reshape(-1, 2)).astype(int)
    cells = cells[(cells >= 0).all(axis=1) & (cells[:, 0] < shape[1]) & (cells[:, 1] < shape[0])]
    seeds = np.ones(shape, bool)
    seeds[cells[:, 1], cells[:, 0]] = False
    return ndimage.distance_transform_edt(seeds) <= radius_px


def place_clutter(free: np.ndarray, meters_per_pixel: float, robot_radius: float,
                  spec: ClutterSpec) -> list[ClutterPiece]:
    """Seeded clutter for a floorplan at its true scale; every room stays reachable (for the robot's radius
    plus ``spec.passage_margin_m``)."""
    if spec.density < 0:
        raise FpreproError(f"clutter density must be >= 0, got {spec.density}")
    if spec.density == 0 or not spec.kinds:
        return []
    s = check_scale(meters_per_pixel)
    return _Placer(np.asarray(free, bool), s, (robot_radius + spec.passage_margin_m) / s, spec,
                   np.random.default_rng(spec.seed)).place()


# ---------------------------------------------------------------- the pybullet world
@dataclass
class World:
    """A pybullet DIRECT world built from a floorplan's as-built building at its true scale.

    Ground truth: only the simulator and the evaluator read ``meters_per_pixel`` (the world grid's cell,
    the mean of the x and y scales), ``frame`` (drawing pixels <-> world metres, the evaluator's one
    conversion), ``free`` (the building on the world grid), ``plan`` and ``clutter``.
    """

    client: BulletClient
    plan: Floorplan
    meters_per_pixel: float
    wall_height: float
    clutter: list[ClutterPiece]
    wall_body: int
    clutter_bodies: list[int]
    floor_body: int
    ceiling_body: int | None
    triangles: int
    mesh: tuple[np.ndarray, np.ndarray] = field(repr=False, default=None)   # every surface a ray can hit
    casters: dict = field(repr=False, default_factory=dict)   # the LiDAR's ray casters by backend (sim.lidar)
    free: np.ndarray = field(repr=False, default=None)        # the building's free mask on the world grid
    frame: FloorplanToWorld = None                            # drawing pixels -> world metres (affine part)
    asbuilt: AsBuiltSpec = EXACT

    def __post_init__(self):
        if self.free is None:
            self.free = np.asarray(self.plan.free, bool)
        if self.frame is None:
            self.frame = FloorplanToWorld(self.meters_per_pixel, self.meters_per_pixel)

    @property
    def obstacle_bodies(self) -> list[int]:
        """Bodies a robot collides with (the floor and ceiling are not among them)."""
        return [self.wall_body, *self.clutter_bodies]

    @property
    def extent(self) -> tuple[float, float]:
        """World size ``(x, y)`` in metres."""
        h, w = self.free.shape
        return (w * self.meters_per_pixel, h * self.meters_per_pixel)

    def free_with_clutter(self) -> np.ndarray:
        """The building's free mask minus clutter footprints (world grid), the simulator's truth."""
        return self.free & ~clutter_mask(self.clutter, self.meters_per_pixel, self.free.shape)

    def grid_cells(self, points_px) -> np.ndarray:
        """Drawing points ``(..., 2)`` (pixels) as world-grid coordinates (cells, x = column)."""
        return self.frame.to_world_m(points_px) / self.meters_per_pixel

    def snap_to_free(self, points_px, radius_m: float, max_m: float = 1.0) -> np.ndarray:
        """Drawing points ``(n, 2)`` (pixels) where the robot of ``radius_m`` does not fit in the building (an
        as-built wall or a piece of furniture on the spot the drawing shows free) moved to the nearest world-grid
        cell where it fits, within ``max_m``; the others unchanged.  Drawing pixels out."""
        pts = np.array(points_px, float).reshape(-1, 2)
        cs = configuration_space(self.free_with_clutter(), radius_m / self.meters_per_pixel)
        cells = np.floor(self.grid_cells(pts)).astype(int)
        inside = (cells >= 0).all(axis=1) & (cells[:, 0] < cs.shape[1]) & (cells[:, 1] < cs.shape[0])
        bad = ~inside | ~cs[np.clip(cells[:, 1], 0, cs.shape[0] - 1), np.clip(cells[:, 0], 0, cs.shape[1] - 1)]
        if not bad.any():
            return pts
        dist, (rows, cols) = ndimage.distance_transform_edt(~cs, return_indices=True)
        c = np.clip(cells[bad], 0, np.array(cs.shape[::-1]) - 1)
        if (dist[c[:, 1], c[:, 0]] * self.meters_per_pixel > max_m).any():
            raise FpreproError(f"{self.plan.name}: a route point lies more than {max_m:g} m from where the robot fits "
                               "in the building (furniture or an as-built wall stands there); lower the clutter or the "
                               "as-built error, or move the point")
        near = np.stack([cols[c[:, 1], c[:, 0]], rows[c[:, 1], c[:, 0]]], axis=1) + 0.5
        pts[bad] = self.frame.to_floorplan_px(near * self.meters_per_pixel)
        return pts

    def in_drawing(self, grid_mask: np.ndarray) -> np.ndarray:
        """A world-grid mask sampled at the drawing's pixel centres (drawing-shaped; outside: False)."""
        h, w = self.plan.shape
        rows, cols = np.mgrid[0:h, 0:w]
        at = np.floor(self.grid_cells(np.stack([cols + 0.5, rows + 0.5], axis=-1))).astype(int)
        ok = (at[..., 0] >= 0) & (at[..., 0] < grid_mask.shape[1]) & (at[..., 1] >= 0) & (at[..., 1] < grid_mask.shape[0])
        out = np.zeros((h, w), bool)
        out[ok] = grid_mask[at[..., 1][ok], at[..., 0][ok]]
        return out

    def close(self) -> None:
        for caster in self.casters.values():
            getattr(caster, "close", lambda: None)()
        self.casters.clear()
        try:
            self.client.disconnect()
        except pb.error:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def new_client() -> BulletClient:
    """A fresh pybullet DIRECT client, one per world (no global connection)."""
    with quiet_fds(stdout=True, stderr=False):
        return BulletClient(connection_mode=pb.DIRECT)


BOX_CORNERS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
BOX_TRIANGLES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                          [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


def box_mesh(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(8n, 3)`` and triangles ``(12n, 3)`` of axis-aligned boxes ``lo -> hi`` ``(n, 3)`` (metres)."""
    lo, hi = np.atleast_2d(lo).astype(float), np.atleast_2d(hi).astype(float)
    verts = (lo[:, None, :] + BOX_CORNERS[None] * (hi - lo)[:, None, :]).reshape(-1, 3)
    tris = (8 * np.arange(lo.shape[0])[:, None, None] + BOX_TRIANGLES[None]).reshape(-1, 3)
    return verts, tris.astype(np.int32)


def merged_mesh(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """One triangle mesh (vertices ``(m, 3)``, triangles ``(k, 3)``) of several, indices renumbered."""
    verts, tris, base = [], [], 0
    for v, t in parts:
        verts.append(np.asarray(v, float).reshape(-1, 3))
        tris.append(np.asarray(t, np.int64).reshape(-1, 3) + base)
        base += verts[-1].shape[0]
    return np.concatenate(verts), np.concatenate(tris).astype(np.int32)


def concave_mesh_body(client: BulletClient, vertices: np.ndarray, triangles: np.ndarray, visual: int = -1) -> int:
    """A static body of one concave triangle mesh (metres): the walls, or the LiDAR reference's whole world."""
    col = client.createCollisionShape(pb.GEOM_MESH, vertices=np.asarray(vertices, float).tolist(),
                                      indices=np.asarray(triangles, np.int32).ravel().tolist(),
                                      flags=pb.GEOM_FORCE_CONCAVE_TRIMESH)
    return client.createMultiBody(0, col, visual)


def _box(client: BulletClient, lo, hi, rgba=None) -> int:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    half = ((hi - lo) / 2).tolist()
    col = client.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
    vis = client.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba) if rgba else -1
    return client.createMultiBody(0, col, vis, basePosition=((hi + lo) / 2).tolist())


def _wall_visual(client: BulletClient, free: np.ndarray, s: float, wall_height: float) -> int:
    """Visual shape of the walls: their tops (what a camera above sees), occupied cells merged into rectangles."""
    rects = occupied_rectangles(free)
    if not rects.size:
        return -1
    verts, tris = cap_mesh(pixels_to_meters(rects.reshape(-1, 2), s).reshape(-1, 4), wall_height)
    return client.createVisualShape(pb.GEOM_MESH, vertices=verts.tolist(), indices=tris.tolist(), rgbaColor=WALL_RGBA)


def build_world(plan: Floorplan, meters_per_pixel: float, clutter: ClutterSpec | None = None,
                wall_height: float = 2.6, ceiling: bool = True, robot_radius: float = 0.2,
                pieces: list[ClutterPiece] | None = None, asbuilt: AsBuiltSpec = EXACT) -> World:
    """The pybullet world of ``plan``'s as-built building (``asbuilt``, :func:`as_built_free`; default the
    exact extrusion) at true scale ``meters_per_pixel`` with seeded clutter (placed in the building).

    ``pieces`` overrides the seeded placement (for tests: a known table, a known shelf).
    """
    s = check_scale(meters_per_pixel)
    if wall_height <= 0:
        raise FpreproError(f"wall height must be positive, got {wall_height}")
    free, frame = as_built_free(plan.free, s, asbuilt)
    if pieces is None and clutter is not None:      # placed in the drawing at the mean scale, carried into the building
        pieces = carry_clutter(place_clutter(plan.free, s, robot_radius, clutter), free, frame, asbuilt, robot_radius,
                               clutter) if not asbuilt.exact else place_clutter(plan.free, s, robot_radius, clutter)
    pieces = [] if pieces is None else pieces
    client = new_client()
    verts, tris = wall_mesh(pixels_to_meters(wall_segments(free).reshape(-1, 2), s).reshape(-1, 4),
                            wall_height)
    walls = concave_mesh_body(client, verts, tris, _wall_visual(client, free, s, wall_height))
    w, h = free.shape[1] * s, free.shape[0] * s
    m = SLAB_MARGIN
    slabs = [((-m, -m, -FLOOR_THICKNESS), (w + m, h + m, 0))]
    if ceiling:
        slabs.append(((-m, -m, wall_height), (w + m, h + m, wall_height + FLOOR_THICKNESS)))
    floor = _box(client, *slabs[0], FLOOR_RGBA)
    ceil = _box(client, *slabs[1]) if ceiling else None
    boxes = slabs + [((p.x0, p.y0, 0), (p.x1, p.y1, p.height)) for p in pieces]
    bodies = [_box(client, (p.x0, p.y0, 0), (p.x1, p.y1, p.height), TALL_RGBA if p.tall else LOW_RGBA)
              for p in pieces]
    mesh = merged_mesh((verts, tris), box_mesh(np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes])))
    return World(client, plan, s, float(wall_height), list(pieces), walls, bodies, floor, ceil, int(tris.size // 3),
                 mesh, free=free, frame=frame, asbuilt=asbuilt)


def top_view(world: World, pixels: int = 512) -> np.ndarray:
    """An RGB image ``(pixels, pixels, 3)`` of the world seen from straight above (pybullet's renderer).

    Image axes follow the floorplan: column = +x, row = +y, the world's larger
    side filling the image.  The ceiling is lifted out of the way for the shot.
    """
    w, h = world.extent
    size = max(w, h)
    dist = 20.0 * size
    c = world.client
    fov = float(np.degrees(2 * np.arctan(size / 2 / (dist - world.wall_height))))
    view = c.computeViewMatrix([w / 2, h / 2, dist], [w / 2, h / 2, 0], [0, -1, 0])
    proj = c.computeProjectionMatrixFOV(fov, 1.0, dist - world.wall_height - 1, dist + 1)
    if world.ceiling_body is not None:
        pos, orn = c.getBasePositionAndOrientation(world.ceiling_body)
        c.resetBasePositionAndOrientation(world.ceiling_body, [pos[0], pos[1], 2 * dist], orn)
    try:
        img = c.getCameraImage(pixels, pixels, view, proj, renderer=pb.ER_TINY_RENDERER)[2]
    finally:
        if world.ceiling_body is not None:
            c.resetBasePositionAndOrientation(world.ceiling_body, pos, orn)
    rgb = np.asarray(img, np.uint8).reshape(pixels, pixels, 4)[..., :3]
    return np.ascontiguousarray(rgb[:, ::-1])       # the camera's right is -x: mirror to column = +x
