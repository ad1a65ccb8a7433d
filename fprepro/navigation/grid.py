"""Grid planning for the navigation baselines (paper IV-C).

Two of the paper's baselines plan on an occupancy grid: **SLAM** ("build a grid map and use A* for
planning ... the SLAM starts with an empty map") and **Floorplan Grid** ("use the floorplan image as a
grid map and use A* for planning").  Both plan here with 8-connected A* (:func:`grid_astar`) on a grid
inflated by the robot radius (:func:`inflate`), so the robot can be treated as a point.  The SLAM
baseline's map is :class:`OccupancyGrid2D`, built online from scans taken at the true pose (the paper
uses ground-truth odometry for all methods).

Conventions:

- Grids are indexed ``[row, col]`` with row = y and col = x.
- A grid has ``origin`` ``(x, y)``, the metres of the lower corner of cell ``(0, 0)``, and ``cell``
  metres; cell ``(row, col)`` covers ``origin + (col, row) * cell`` to one cell further and its
  centre is ``origin + (col + 0.5, row + 0.5) * cell``.
- For planning, unknown cells are optimistic (free): only cells believed occupied, and those within
  the robot radius of them, are blocked.
- A diagonal move is illegal only when *both* orthogonal neighbours it passes between are blocked
  (no squeezing through a corner); on an inflated grid that is enough to keep the robot clear.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass, field

import numba
import numpy as np

from fprepro.clearance import distance_to_occupied
from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.navigation.mppi import OFF_GRID_DISTANCE, ObstacleField, densify
from fprepro.perception.occupancy import clip_to_box

SQRT2 = float(np.sqrt(2.0))
# the 8 moves (d_row, d_col): 4 orthogonal, then 4 diagonal
MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)], np.int64)
MOVE_COST = np.where(np.abs(MOVES).sum(axis=1) == 2, SQRT2, 1.0)
SNAP_CELLS = 3
DETOUR_AHEAD_M = 4.0          # local_detour: the stretch of the global path checked against the egocentric map
DETOUR_MARGINS_M = (0.1, 0.0)  # ... and the clearance beyond the robot radius its detour keeps (first try, fallback)
DETOUR_STRETCH, DETOUR_SLACK_M = 2.0, 2.0   # ... and the longest detour: this times the stretch it replaces, plus this


def inflate(occupied: np.ndarray, radius_cells: float, kernel: str = "numba") -> np.ndarray:
    """Cells within ``radius_cells`` (Euclidean, centre to centre) of an occupied cell, occupied included
    (:func:`fprepro.clearance.distance_to_occupied`, compiled unless ``kernel = "numpy"``)."""
    occupied = np.asarray(occupied, bool)
    if radius_cells < 0:
        raise FpreproError(f"inflation radius {radius_cells} cells is negative; give a radius >= 0")
    if not occupied.any():
        return np.zeros_like(occupied)
    return distance_to_occupied(occupied, kernel) <= radius_cells


def octile(d_row: np.ndarray | float, d_col: np.ndarray | float) -> np.ndarray | float:
    """Octile distance (cells) for offsets ``d_row, d_col``: the 8-connected shortest path on an empty grid."""
    a, b = np.abs(d_row), np.abs(d_col)
    return np.maximum(a, b) + (SQRT2 - 1.0) * np.minimum(a, b)


def check_cell(free: np.ndarray, cell: tuple[int, int], name: str) -> None:
    """Raise :class:`FpreproError` unless ``cell`` is inside ``free`` and free."""
    r, c = int(cell[0]), int(cell[1])
    h, w = free.shape
    if not (0 <= r < h and 0 <= c < w):
        raise FpreproError(f"A* {name} cell {(r, c)} is outside the {h}x{w} grid")
    if not free[r, c]:
        raise FpreproError(f"A* {name} cell {(r, c)} is not free (occupied or inside the inflated margin)")


def grid_astar(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
               kernel: str = "numba") -> np.ndarray | None:
    """Shortest 8-connected path on ``free`` (bool ``[row, col]``) from ``start`` to ``goal`` (row, col).

    Step costs 1 and sqrt(2), octile heuristic (admissible and consistent, so the path is optimal).
    Heap keys are ``(f rounded to 1e-6 cells, h, cell)``: the rounding makes paths of equal cost tie
    despite float noise in g, and the tie goes to the cell nearer the goal, so open areas are crossed
    without expanding every equally short path.  Returns an ``(n, 2)`` int array of ``(row, col)``
    from start to goal inclusive, or ``None`` if the goal is unreachable.  The search runs on flat
    arrays padded with a blocked border (g, parent, closed, the heuristic and the legal moves of
    every cell), so the loop does no bounds checks: compiled (``kernel="numba"``, :func:`astar_search`) or the
    numpy reference (``"numpy"``, :func:`astar_search_numpy`: one node's moves vectorised), the same path.
    """
    free = np.asarray(free, bool)
    check_cell(free, start, "start")
    check_cell(free, goal, "goal")
    wp = free.shape[1] + 2
    legal, off = legal_moves(free)
    s = (int(start[0]) + 1) * wp + int(start[1]) + 1
    t = (int(goal[0]) + 1) * wp + int(goal[1]) + 1
    n = legal.shape[0]
    d_row = np.abs(np.arange(n // wp, dtype=float) - t // wp)[:, None]
    d_col = np.abs(np.arange(wp, dtype=float) - t % wp)[None, :]
    heur = octile(d_row, d_col).reshape(-1)            # to the goal, every padded cell
    search = astar_search if check_kernel(kernel, "A*") == "numba" else astar_search_numpy
    found, parent = search(legal, off, MOVE_COST, heur, s, t)
    return trace(parent, s, t, wp) if found else None


def astar_search_numpy(legal: np.ndarray, off: np.ndarray, cost: np.ndarray, heur: np.ndarray, s: int, t: int):
    """The reference of :func:`astar_search`: Python's heap, each node's moves as numpy arrays."""
    n = legal.shape[0]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, bool)
    g[s] = 0.0
    heap: list[tuple[float, float, int]] = [(round(float(heur[s]), 6), float(heur[s]), s)]
    while heap:
        cur = heapq.heappop(heap)[2]
        if closed[cur]:
            continue                                     # a stale entry
        if cur == t:
            return True, parent
        closed[cur] = True
        nb, ng = cur + off, g[cur] + cost
        better = legal[cur] & (ng < g[nb] - 1e-9)
        if not better.any():
            continue
        nb, ng = nb[better], ng[better]
        g[nb] = ng
        parent[nb] = cur
        hn = heur[nb]
        for key in zip((ng + hn).round(6).tolist(), hn.tolist(), nb.tolist()):
            heapq.heappush(heap, key)
    return False, parent


@numba.njit(cache=True)
def astar_search(legal: np.ndarray, off: np.ndarray, cost: np.ndarray, heur: np.ndarray, s: int, t: int):
    """The A* loop of :func:`grid_astar` on padded flat cells: ``(goal reached, parent)``.  Heap keys
    ``(f rounded to 1e-6, h, cell)`` as numpy rounds (``rint(f * 1e6) / 1e6``)."""
    n = legal.shape[0]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    g[s] = 0.0
    heap = [(np.rint(heur[s] * 1e6) / 1e6, heur[s], np.int64(s))]
    while len(heap) > 0:
        cur = heapq.heappop(heap)[2]
        if closed[cur]:
            continue                                     # a stale entry
        if cur == t:
            return True, parent
        closed[cur] = True
        for k in range(off.shape[0]):
            # with a consistent heuristic a closed cell already has its least g, so no closed test is needed
            nb = cur + off[k]
            ng = g[cur] + cost[k]
            if legal[cur, k] and ng < g[nb] - 1e-9:
                g[nb] = ng
                parent[nb] = cur
                heapq.heappush(heap, (np.rint((ng + heur[nb]) * 1e6) / 1e6, heur[nb], nb))
    return False, parent


def legal_moves(free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(legal, off)``: ``legal[i, k]`` says move ``k`` from padded flat cell ``i`` is allowed, ``off[k]``
    is its flat offset.

    The grid is padded with one blocked cell each side (row width ``w + 2``).  A move needs a free
    target; a diagonal also needs at least one of the two orthogonal cells it passes between free.
    """
    wp = free.shape[1] + 2
    passable = np.pad(free, 1, constant_values=False).reshape(-1)
    n = passable.size
    ext = np.pad(passable, wp + 1, constant_values=False)

    def shifted(o: int) -> np.ndarray:                  # shifted(o)[i] = passable[i + o]
        return ext[wp + 1 + o: wp + 1 + o + n]

    off = MOVES[:, 0] * wp + MOVES[:, 1]
    legal = np.empty((n, len(MOVES)), bool)
    for k, (dr, dc) in enumerate(MOVES.tolist()):
        ok = passable & shifted(int(off[k]))
        if dr and dc:
            ok &= shifted(dr * wp) | shifted(dc)
        legal[:, k] = ok
    return legal, off


def trace(parent: np.ndarray, s: int, t: int, wp: int) -> np.ndarray:
    """The ``(row, col)`` path from padded flat index ``s`` to ``t`` by following ``parent``."""
    path = [t]
    while path[-1] != s:
        path.append(int(parent[path[-1]]))
    flat = np.array(path[::-1], np.int64)
    return np.stack([flat // wp - 1, flat % wp - 1], axis=1)


def path_length(cells: np.ndarray, cell_m: float) -> float:
    """Length (m) of a polyline of ``(row, col)`` cells of ``cell_m`` metres; 0 for fewer than 2 cells."""
    cells = np.asarray(cells, float).reshape(-1, 2)
    if len(cells) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(cells, axis=0), axis=1).sum() * cell_m)


def world_to_cell(xy: np.ndarray, origin: tuple[float, float], cell: float) -> tuple[int, int]:
    """The ``(row, col)`` of the cell holding world point ``xy`` (m); may lie outside the grid."""
    x, y = (np.asarray(xy, float).reshape(2) - np.asarray(origin, float)) / cell
    return int(np.floor(y)), int(np.floor(x))


def cell_centres(cells: np.ndarray, origin: tuple[float, float], cell: float) -> np.ndarray:
    """World ``(x, y)`` metres of the centres of ``(row, col)`` cells, shape ``(n, 2)``."""
    rc = np.asarray(cells, float).reshape(-1, 2)
    return (rc[:, ::-1] + 0.5) * cell + np.asarray(origin, float)


def snap_to_free(free: np.ndarray, rc: tuple[int, int], name: str, max_cells: int = SNAP_CELLS) -> tuple[int, int]:
    """``rc`` if free, else the nearest free cell within ``max_cells`` (Euclidean; first in row order on a tie).

    Raises :class:`FpreproError` when ``rc`` is outside the grid or no free cell is that close.
    """
    h, w = free.shape
    r, c = rc
    if not (0 <= r < h and 0 <= c < w):
        raise FpreproError(f"planner {name} cell {rc} is outside the {h}x{w} grid")
    if free[r, c]:
        return rc
    r0, r1, c0, c1 = max(r - max_cells, 0), min(r + max_cells + 1, h), max(c - max_cells, 0), min(c + max_cells + 1, w)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    d2 = np.where(free[r0:r1, c0:c1], (rr - r) ** 2 + (cc - c) ** 2, np.inf)
    k = int(np.argmin(d2))
    if not d2.flat[k] <= max_cells ** 2:
        raise FpreproError(f"planner {name} cell {rc} is blocked and no free cell lies within {max_cells} cells")
    return int(rr.flat[k]), int(cc.flat[k])


def local_detour(path: np.ndarray, field: ObstacleField, seen_free: np.ndarray, radius_m: float,
                 ahead_m: float = DETOUR_AHEAD_M, margins_m: tuple[float, ...] = DETOUR_MARGINS_M) -> np.ndarray | None:
    """A way round what blocks the global path just ahead (kit, beyond the paper; ``PlannerOptions.local_detour``).

    ``path`` (metres, ``path[0]`` the robot) is checked over its first ``ahead_m`` against ``field`` (the
    egocentric map's obstacle field).  Where it passes closer than
    ``radius_m`` to an occupied cell -- a floorplan edge through furniture the plan does not draw -- 8-connected
    A* over the cells the egocentric map has seen free (``seen_free``, the field's grid) that keep the radius
    plus each margin in turn of clearance runs from the robot to the first point past the blockage that is
    such a cell; the detour then joins the rest of the path.  Where the seen-free cells give none (the path
    beyond lies in the obstacle's shadow), the same with unknown cells optimistic, as the grid baselines plan.
    A detour longer than ``DETOUR_STRETCH`` times the path it replaces plus ``DETOUR_SLACK_M`` is refused:
    with unknown cells optimistic the way round a sofa once ran out through a hole in the scan of a wall.
    None: the path ahead is clear, or the map shows no short way round (MPPI follows the path as it is).
    MPPI alone finds no gap beside an obstacle the path runs into: its path cost pulls it into the obstacle
    and its obstacle cost holds it off (traced on the gallery's hm3d_8, a 0.76 m gap beside a cabinet)."""
    pts, s = densify(path, field.cell)
    clearance = field.distance(pts)
    blocked = np.flatnonzero((s <= ahead_m) & (clearance < radius_m))
    if not blocked.size:
        return None
    cells = np.floor((pts - np.asarray(field.origin)) / field.cell).astype(int)
    on_map = (cells >= 0).all(1) & (cells[:, 0] < seen_free.shape[1]) & (cells[:, 1] < seen_free.shape[0])
    seen = np.zeros(len(pts), bool)
    seen[on_map] = seen_free[cells[on_map, 1], cells[on_map, 0]]
    after = np.arange(len(pts)) > blocked[-1]
    for free, rejoin in ((seen_free, seen), (True, on_map)):        # seen-free cells, then unknown ones optimistic
        for margin in margins_m:
            way = _detour_to(pts, s, np.flatnonzero(after & rejoin & (clearance > radius_m + margin)),
                             GridPlanner(free & (field.clearance > radius_m + margin), field.origin, field.cell))
            if way is not None:
                return way
    return None


def _detour_to(pts: np.ndarray, s: np.ndarray, rejoin: np.ndarray, planner: "GridPlanner") -> np.ndarray | None:
    """The detour from ``pts[0]`` to the first of the ``rejoin`` indices on ``planner``'s grid, then the rest of
    ``pts`` (arc lengths ``s``); None if there is no rejoin point, no path or only one too long."""
    if not rejoin.size:
        return None
    try:
        way = planner.plan(pts[0], pts[rejoin[0]])
    except FpreproError:                        # the robot or the rejoin point is off the map or walled in
        return None
    if way is None or path_length(np.vstack([pts[:1], way]), 1.0) > DETOUR_STRETCH * s[rejoin[0]] + DETOUR_SLACK_M:
        return None
    return np.vstack([pts[:1], way, pts[rejoin[0] + 1:]])


@dataclass
class GridPlanner:
    """A* on a fixed planning grid; a :class:`fprepro.stages.GlobalPlanner`.

    ``free`` is the bool planning grid ``[row, col]``, already inflated by the robot radius;
    ``origin`` (m) and ``cell`` (m) place it in the planner's frame.  A start or goal in a blocked cell
    (typically the robot standing next to a wall, inside the inflated margin) is snapped to the
    nearest free cell within 3 cells before planning; farther than that, or outside the grid, is an
    :class:`FpreproError`.
    """

    free: np.ndarray
    origin: tuple[float, float]
    cell: float

    def __post_init__(self):
        self.free = np.asarray(self.free, bool)
        if self.free.ndim != 2 or self.cell <= 0:
            raise FpreproError(f"planning grid of shape {self.free.shape} and cell {self.cell} m; "
                               "give a 2D bool grid and a cell > 0")

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """Waypoints ``(n, 2)`` in metres (cell centres) from start to goal, or ``None`` if unreachable."""
        start = snap_to_free(self.free, world_to_cell(start_xy, self.origin, self.cell), "start")
        goal = snap_to_free(self.free, world_to_cell(goal_xy, self.origin, self.cell), "goal")
        cells = grid_astar(self.free, start, goal)
        return None if cells is None else cell_centres(cells, self.origin, self.cell)


@numba.njit(cache=True)
def mark_rays(gs: np.ndarray, ends: np.ndarray, stop: np.ndarray, step: float, h: int, w: int,
              mark: np.ndarray) -> None:
    """:meth:`OccupancyGrid2D.ray_samples` compiled: each ray walked from ``gs`` every ``step`` cells to
    ``stop`` cells short of its end, the cell of each sample set in the flat ``mark`` (``h x w``) directly,
    with the same float64 arithmetic in the same order (so the same cells) and no arrays of samples."""
    for i in range(ends.shape[0]):
        v0, v1 = ends[i, 0] - gs[0], ends[i, 1] - gs[1]
        length = np.sqrt(v0 * v0 + v1 * v1)
        count = max(np.int64(np.floor((length - stop[i]) / step)) + 1, 1)
        norm = max(length, 1e-9)
        u0, u1 = v0 / norm, v1 / norm
        for k in range(count):
            t = min(k * step, length)
            col = min(max(np.int64(np.floor(gs[0] + u0 * t)), 0), w - 1)
            row = min(max(np.int64(np.floor(gs[1] + u1 * t)), 0), h - 1)
            mark[row * w + col] = True


@dataclass
class OccupancyGrid2D:
    """The SLAM baseline's 2D log-odds map, fixed extent, built online from scans at the true pose.

    ``shape`` is ``(rows, cols)``; log-odds start at 0 (unknown) and are updated by the standard inverse
    sensor model, ``l <- clamp(l + l_hit)`` for a cell holding a return and ``l <- clamp(l + l_miss)``
    for a cell a ray passed through, each cell at most once per :meth:`update`.
    """

    shape: tuple[int, int]
    origin: tuple[float, float]
    cell: float
    log_odds_hit: float = 0.85
    log_odds_miss: float = -0.4
    log_odds_min: float = -2.0
    log_odds_max: float = 3.5
    ray_step: float = 0.5                      # ray sampling step, cells
    kernel: str = "numba"                      # rays (:func:`mark_rays`) and inflation compiled, or numpy
    log_odds: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.shape = (int(self.shape[0]), int(self.shape[1]))
        if min(self.shape) < 1 or self.cell <= 0:
            raise FpreproError(f"occupancy grid of shape {self.shape} and cell {self.cell} m; "
                               "give at least 1x1 cells and a cell > 0")
        check_kernel(self.kernel, "occupancy grid")
        self.log_odds = np.zeros(self.shape, np.float32)

    def to_grid(self, xy: np.ndarray) -> np.ndarray:
        """World ``(x, y)`` metres to continuous grid units ``(x = col, y = row)`` from cell (0, 0)'s corner."""
        return (np.asarray(xy, float) - np.asarray(self.origin, float)) / self.cell

    def flat_index(self, g: np.ndarray) -> np.ndarray:
        """Flat ``[row, col]`` indices of points in grid units (clipped into the grid)."""
        h, w = self.shape
        col = np.clip(np.floor(g[:, 0]).astype(np.int64), 0, w - 1)
        row = np.clip(np.floor(g[:, 1]).astype(np.int64), 0, h - 1)
        return row * w + col

    def update(self, sensor_xy: np.ndarray, points_xy: np.ndarray) -> None:
        """Integrate one scan: ``sensor_xy`` (2,) and obstacle returns ``points_xy`` (m, 2), world metres.

        Cells along each ray are passed (miss), the cells holding returns are hit; a cell both hit and
        passed counts as hit.  A return outside the grid is clipped to the grid edge: its ray marks free
        space up to the edge and it makes no hit.  The sensor must lie inside the grid.
        """
        hit, passed = self.scan_cells(sensor_xy, points_xy)
        flat = self.log_odds.reshape(-1)
        flat[passed] += np.float32(self.log_odds_miss)
        flat[hit] += np.float32(self.log_odds_hit)
        np.clip(self.log_odds, self.log_odds_min, self.log_odds_max, out=self.log_odds)

    def scan_cells(self, sensor_xy: np.ndarray, points_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distinct flat indices of the cells a scan hits and of those its rays pass (hits excluded)."""
        size = np.array(self.shape[::-1], float)            # (cols, rows) = extent in x, y
        gs = self.to_grid(sensor_xy).reshape(2)
        if not np.all((gs >= 0) & (gs < size)):
            raise FpreproError(f"sensor at {tuple(np.round(np.asarray(sensor_xy, float), 3))} m is outside "
                               "the occupancy grid; make the grid cover the whole run")
        gp = self.to_grid(points_xy).reshape(-1, 2)
        inside = np.all((gp >= 0) & (gp < size), axis=1)
        ends = clip_to_box(gs, gp, np.full(2, 1e-6), size - 1e-6)
        # rays to returns stop half a cell short of the return; clipped rays run to the grid edge
        stop = np.where(inside, 0.5, 0.0)
        mark = np.zeros(self.log_odds.size, bool)
        if self.kernel == "numba":
            mark_rays(gs, ends, stop, float(self.ray_step), self.shape[0], self.shape[1], mark)
        else:
            mark[self.ray_samples(gs, ends, stop)] = True
        mark[self.flat_index(ends[~inside])] = True         # the edge cell a clipped ray reaches
        hit = np.unique(self.flat_index(gp[inside]))
        mark[hit] = False
        return hit, np.flatnonzero(mark)

    def ray_samples(self, gs: np.ndarray, ends: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """Flat indices of points every ``ray_step`` cells from ``gs`` to ``stop`` cells short of each end,
        all rays at once."""
        v = ends - gs
        length = np.sqrt((v * v).sum(axis=1))
        count = np.maximum(np.floor((length - stop) / self.ray_step).astype(np.int64) + 1, 1)
        ray = np.repeat(np.arange(len(ends)), count)
        first = np.repeat(np.cumsum(count) - count, count)
        t = np.minimum((np.arange(ray.size) - first) * self.ray_step, length[ray])
        u = v / np.maximum(length, 1e-9)[:, None]
        return self.flat_index(gs + u[ray] * t[:, None])

    @property
    def occupied(self) -> np.ndarray:
        return self.log_odds > 0

    @property
    def known_free(self) -> np.ndarray:
        return self.log_odds < 0

    @property
    def unknown(self) -> np.ndarray:
        return self.log_odds == 0

    def planning_free(self, radius_cells: float) -> np.ndarray:
        """Plannable cells: not within ``radius_cells`` of an occupied cell (unknown counts as free)."""
        return ~inflate(self.occupied, radius_cells, self.kernel)

    def planner(self, radius_cells: float) -> GridPlanner:
        """A :class:`GridPlanner` on the current map inflated by ``radius_cells``."""
        return GridPlanner(self.planning_free(radius_cells), self.origin, self.cell)
