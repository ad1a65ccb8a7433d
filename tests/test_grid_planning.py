"""Grid planning for the SLAM and Floorplan Grid baselines (paper IV-C), against known answers; the kit's
local detour on the egocentric map."""
from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from fprepro.errors import FpreproError
from fprepro.navigation.grid import GridPlanner, OccupancyGrid2D, grid_astar, inflate, local_detour, path_length
from fprepro.navigation.mppi import ObstacleField

SQRT2 = np.sqrt(2.0)
EIGHT_MOVES = {(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)} - {(0, 0)}


def steps_are_moves(path: np.ndarray) -> bool:
    return all(tuple(int(v) for v in d) in EIGHT_MOVES for d in np.diff(path, axis=0))


def test_inflating_one_cell_by_two_gives_the_euclidean_disc():
    occ = np.zeros((11, 13), bool)
    occ[5, 6] = True
    disc = np.zeros_like(occ)
    for r in range(11):
        for c in range(13):
            disc[r, c] = (r - 5) ** 2 + (c - 6) ** 2 <= 4
    assert disc.sum() == 13
    np.testing.assert_array_equal(inflate(occ, 2), disc)
    np.testing.assert_array_equal(inflate(occ, 0), occ)
    assert not inflate(np.zeros((4, 4), bool), 3).any()


def test_astar_on_an_empty_grid_is_the_octile_distance():
    free = np.ones((20, 30), bool)
    path = grid_astar(free, (0, 0), (19, 29))
    assert path.dtype.kind == "i" and path.shape[1] == 2
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (19, 29)
    assert steps_are_moves(path)
    octile = 29 + (SQRT2 - 1) * 19                  # max(dr, dc) + (sqrt2 - 1) * min(dr, dc)
    assert path_length(path, 1.0) == pytest.approx(octile, abs=1e-9)
    assert path_length(path, 0.05) == pytest.approx(0.05 * octile, abs=1e-9)
    assert len(path) == 30                           # 19 diagonal + 10 straight steps, plus the start


def test_astar_goes_through_the_gap_and_fails_without_it():
    free = np.ones((20, 20), bool)
    free[:, 10] = False
    free[15, 10] = True
    path = grid_astar(free, (2, 2), (2, 17))
    assert path is not None and steps_are_moves(path)
    assert any(tuple(p) == (15, 10) for p in path)
    assert free[path[:, 0], path[:, 1]].all()
    # optimal: octile (2,2)->(15,10) plus octile (15,10)->(2,17) = (13 + 8 (sqrt2-1)) + (13 + 7 (sqrt2-1))
    assert path_length(path, 1.0) == pytest.approx(26 + 15 * (SQRT2 - 1), abs=1e-9)
    free[15, 10] = False
    assert grid_astar(free, (2, 2), (2, 17)) is None


def dijkstra_length(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Reference: the same 8-connected move rules, edge by edge, solved by scipy's Dijkstra."""
    h, w = free.shape
    rows, cols, costs = [], [], []
    for r in range(h):
        for c in range(w):
            for dr, dc in EIGHT_MOVES:
                r2, c2 = r + dr, c + dc
                if not (0 <= r2 < h and 0 <= c2 < w and free[r, c] and free[r2, c2]):
                    continue
                if dr and dc and not (free[r + dr, c] or free[r, c + dc]):
                    continue
                rows.append(r * w + c)
                cols.append(r2 * w + c2)
                costs.append(SQRT2 if dr and dc else 1.0)
    graph = coo_matrix((costs, (rows, cols)), shape=(h * w, h * w)).tocsr()
    return float(dijkstra(graph, indices=start[0] * w + start[1])[goal[0] * w + goal[1]])


@pytest.mark.parametrize("seed", range(6))
def test_astar_is_optimal_on_random_obstacles(seed):
    rng = np.random.default_rng(seed)
    free = rng.random((25, 25)) > 0.3
    free[0, 0] = free[24, 24] = True
    best = dijkstra_length(free, (0, 0), (24, 24))
    path = grid_astar(free, (0, 0), (24, 24))
    if not np.isfinite(best):
        assert path is None
        return
    assert steps_are_moves(path) and free[path[:, 0], path[:, 1]].all()
    assert path_length(path, 1.0) == pytest.approx(best, abs=1e-6)


def test_no_diagonal_between_two_blocked_orthogonal_cells():
    free = np.ones((3, 3), bool)
    free[0, 1] = free[1, 0] = False                  # a corner: (0,0) -> (1,1) would squeeze between them
    free[1, 2] = free[2, 1] = False                  # and so would (1,1) -> (2,2)
    assert grid_astar(free, (0, 0), (1, 1)) is None
    assert grid_astar(free, (1, 1), (2, 2)) is None
    free[1, 0] = True                                # one side open: the diagonal is legal
    path = grid_astar(free, (0, 0), (1, 1))
    assert path.tolist() == [[0, 0], [1, 1]]
    assert path_length(path, 1.0) == pytest.approx(SQRT2)


def test_astar_rejects_a_blocked_start_and_an_outside_goal():
    free = np.ones((5, 5), bool)
    free[2, 2] = False
    with pytest.raises(FpreproError, match="start cell .* not free"):
        grid_astar(free, (2, 2), (4, 4))
    with pytest.raises(FpreproError, match="goal cell .* outside"):
        grid_astar(free, (0, 0), (5, 1))
    with pytest.raises(FpreproError, match="goal cell .* outside"):
        grid_astar(free, (0, 0), (-1, 1))


def test_astar_on_a_400_grid_is_the_diagonal():
    free = np.ones((400, 400), bool)
    t0 = time.perf_counter()
    path = grid_astar(free, (0, 0), (399, 399))
    print(f"grid_astar 400x400 corner to corner: {1e3 * (time.perf_counter() - t0):.1f} ms")
    np.testing.assert_array_equal(path, np.stack([np.arange(400)] * 2, axis=1))


def box_scan(pose_xy: np.ndarray, width: float, height: float, n_rays: int = 360) -> np.ndarray:
    """Hit points of ``n_rays`` rays from ``pose_xy`` inside the box ``[0, width] x [0, height]``."""
    a = np.arange(n_rays) * (2 * np.pi / n_rays) + 0.001
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    hi = np.array([width, height])
    with np.errstate(divide="ignore"):
        t = np.where(d > 0, (hi - pose_xy) / d, np.where(d < 0, -pose_xy / d, np.inf)).min(axis=1)
    return pose_xy + d * t[:, None]


def wall_points(width: float, height: float, step: float = 0.02) -> np.ndarray:
    xs = np.arange(0.0, width + 1e-9, step)
    ys = np.arange(0.0, height + 1e-9, step)
    return np.concatenate([np.stack([xs, np.zeros_like(xs)], 1), np.stack([xs, np.full_like(xs, height)], 1),
                           np.stack([np.zeros_like(ys), ys], 1), np.stack([np.full_like(ys, width), ys], 1)])


def test_slam_grid_of_a_box_room_has_walls_on_the_walls_and_a_free_interior():
    width, height, cell = 4.0, 3.0, 0.05
    grid = OccupancyGrid2D(shape=(80, 100), origin=(-0.5, -0.5), cell=cell)
    poses = np.array([[2.0, 1.5], [0.7, 0.6], [3.3, 0.6], [0.7, 2.4], [3.3, 2.4]])
    t0 = time.perf_counter()
    for p in poses:
        grid.update(p, box_scan(p, width, height))
    print(f"5 scans of 360 rays: {1e3 * (time.perf_counter() - t0):.1f} ms")
    rows, cols = np.mgrid[0:80, 0:100]
    centres = np.stack([(cols + 0.5) * cell - 0.5, (rows + 0.5) * cell - 0.5], axis=-1).reshape(-1, 2)
    walls = cKDTree(wall_points(width, height))
    to_wall = walls.query(centres)[0].reshape(80, 100)
    occ = grid.occupied
    assert occ.sum() > 200                           # the walls are 14 m, 280 cells long
    assert to_wall[occ].max() <= cell + 0.01         # within one cell (+ the 2 cm wall sampling)
    wall_cells = np.zeros_like(occ)
    wr, wc = np.floor((wall_points(width, height)[:, ::-1] + 0.5) / cell).astype(int).T
    wall_cells[wr, wc] = True
    assert wall_cells.sum() == 280 and occ[wall_cells].mean() > 0.95    # and the walls are found
    x, y = centres[:, 0].reshape(80, 100), centres[:, 1].reshape(80, 100)
    inside = (x > 0) & (x < width) & (y > 0) & (y < height)
    interior = inside & (to_wall > 0.3)             # a convex empty room: every interior cell is visible
    assert grid.known_free[interior].mean() > 0.9
    outside = ~inside & (to_wall > cell)
    assert grid.unknown[outside].all()               # no ray passes a wall
    assert not (grid.occupied & grid.known_free).any()
    assert (grid.occupied | grid.known_free | grid.unknown).all()
    assert grid.log_odds.max() <= 3.5 and grid.log_odds.min() >= -2.0


def test_slam_grid_counts_a_cell_once_per_scan_and_clips_outside_returns():
    grid = OccupancyGrid2D(shape=(10, 10), origin=(0.0, 0.0), cell=1.0)
    # two returns in cell (row 2, col 8) and a far return beyond the right edge along row 5
    grid.update(np.array([0.5, 5.5]), np.array([[8.2, 2.3], [8.7, 2.6], [25.0, 5.5]]))
    assert grid.log_odds[2, 8] == pytest.approx(0.85)
    np.testing.assert_allclose(grid.log_odds[5, :], -0.4)          # free up to the edge, no hit
    assert grid.occupied.sum() == 1
    planning = grid.planning_free(1.0)
    assert not planning[2, 8] and not planning[2, 7] and not planning[1, 8] and planning[1, 7]
    assert planning[grid.unknown & ~inflate(grid.occupied, 1.0)].all()   # unknown is optimistic (free)
    assert planning[grid.known_free & ~inflate(grid.occupied, 1.0)].all()


def test_grid_planner_returns_metres_and_none_when_unreachable():
    free = np.ones((20, 20), bool)
    free[10:15, 10] = free[10:15, 14] = free[10, 10:15] = free[14, 10:15] = False   # a closed box
    planner = GridPlanner(free, origin=(1.0, 2.0), cell=0.1)
    way = planner.plan(np.array([1.05, 2.05]), np.array([2.93, 2.07]))
    assert way.shape == (20, 2)
    np.testing.assert_allclose(way[0], [1.05, 2.05])
    np.testing.assert_allclose(way[-1], [2.95, 2.05])
    np.testing.assert_allclose(np.linalg.norm(np.diff(way, axis=0), axis=1), 0.1)
    assert planner.plan(np.array([1.05, 2.05]), np.array([2.25, 3.25])) is None   # inside the box
    with pytest.raises(FpreproError, match="outside"):
        planner.plan(np.array([0.5, 2.05]), np.array([2.0, 2.5]))


def test_grid_planner_snaps_a_start_inside_the_margin_to_the_nearest_free_cell():
    occ = np.zeros((20, 20), bool)
    occ[:, 0] = True                                  # a wall along x = 0
    free = ~inflate(occ, 2)                           # columns 0..2 blocked
    planner = GridPlanner(free, origin=(0.0, 0.0), cell=1.0)
    way = planner.plan(np.array([1.5, 5.5]), np.array([10.5, 5.5]))
    np.testing.assert_allclose(way[0], [3.5, 5.5])
    np.testing.assert_allclose(way[-1], [10.5, 5.5])
    wide = ~inflate(occ, 5)                           # columns 0..5 blocked: no free cell within 3 of col 1
    with pytest.raises(FpreproError, match="no free cell lies within 3 cells"):
        GridPlanner(wide, (0.0, 0.0), 1.0).plan(np.array([1.5, 5.5]), np.array([10.5, 5.5]))


# ------------------------------------------------------------------ the kit's local detour (PlannerOptions.local_detour)

def _corridor(gap_m: float) -> tuple[ObstacleField, np.ndarray]:
    """A 3 m wide corridor along x (0.1 m cells, walls at y = 0 and y = 3 m) with a cabinet across it from the
    lower wall at x = 4.0-4.5 m, leaving ``gap_m`` free below the upper wall; every cell seen free but the
    cabinet's back (x > 4.1 m: in its shadow)."""
    occ = np.zeros((31, 90), bool)
    occ[0, :] = occ[30, :] = True
    top = 30 - int(round(gap_m / 0.1))
    occ[:top, 40:45] = True
    seen = ~occ
    seen[1:top, 41:50] = False
    return ObstacleField(occ, (0.0, 0.0), 0.1), seen


def _clearance_along(field: ObstacleField, path: np.ndarray) -> float:
    dense = np.concatenate([a + np.linspace(0, 1, 20)[:, None] * (b - a) for a, b in zip(path[:-1], path[1:])])
    return float(field.distance(dense).min())


def test_a_path_through_a_cabinet_gets_a_detour_through_the_gap_and_rejoins_it():
    field, seen = _corridor(gap_m=0.8)
    path = np.array([[2.0, 1.0], [8.0, 1.0]])              # the floorplan edge, straight through the cabinet
    way = local_detour(path, field, seen, 0.2)
    assert way is not None
    assert _clearance_along(field, path) == 0.0 and _clearance_along(field, way) >= 0.2 - 1e-9
    assert way[:, 1].max() > 2.3                         # through the gap by the upper wall
    np.testing.assert_allclose(way[0], path[0])
    np.testing.assert_allclose(way[-1], path[-1])        # and on to the rest of the path


def test_no_detour_where_the_path_is_clear_or_where_no_way_round_is_short_enough():
    field, seen = _corridor(gap_m=0.8)
    assert local_detour(np.array([[2.0, 2.5], [3.5, 2.5]]), field, seen, 0.2) is None      # clear ahead
    assert local_detour(np.array([[2.0, 1.0], [8.0, 1.0]]), field, seen, 0.2, ahead_m=1.0) is None   # beyond the look
    closed, seen_closed = _corridor(gap_m=0.3)           # narrower than the robot: no way round
    assert local_detour(np.array([[2.0, 1.0], [8.0, 1.0]]), closed, seen_closed, 0.2) is None


def test_compiled_astar_gives_the_numpy_references_path_cell_for_cell():
    """Random clutter and open rooms with blocks (where equal-cost paths tie and the heap's key order decides):
    the numba search and the numpy reference return the same cells, or both none."""
    rng = np.random.default_rng(7)
    for trial in range(24):
        h, w = (int(v) for v in rng.integers(20, 160, 2))
        if trial % 2:
            free = rng.random((h, w)) > rng.uniform(0.05, 0.35)
        else:
            free = np.ones((h, w), bool)
            for _ in range(int(rng.integers(1, 10))):
                r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
                free[r:r + int(rng.integers(3, 40)), c:c + int(rng.integers(3, 40))] = False
        cells = np.argwhere(free)
        a, b = (tuple(int(v) for v in cells[i]) for i in rng.integers(len(cells), size=2))
        fast, ref = grid_astar(free, a, b, kernel="numba"), grid_astar(free, a, b, kernel="numpy")
        assert (fast is None and ref is None) or np.array_equal(fast, ref), trial
    with pytest.raises(FpreproError, match="unknown A\\* kernel"):
        grid_astar(np.ones((3, 3), bool), (0, 0), (2, 2), kernel="cython")
