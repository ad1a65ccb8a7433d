"""A scripted driver for demonstrations (paper IV: the robot driven along routes).

Simulator side, like a teleoperator who can see the world: :func:`route` finds a
collision-free path between two world points on the true free space with
clutter (Dijkstra over the configuration-space cells, cost growing near
obstacles so the path keeps to the middle), and :func:`pure_pursuit` (or
:class:`PathFollower`, for routes that pass a place twice) turns the true pose
and the path into ``(v, omega)`` commands.  Navigation proper
(III-E) is robot-side and lives elsewhere; this only moves the robot so that
perception has something to see.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from skimage.graph import route_through_array

from fprepro.errors import FpreproError
from fprepro.floorplan.io import clearance
from fprepro.geometry import Pose2D, meters_to_pixels, pixels_to_meters, wrap_angle
from fprepro.sim.world import World


def route(world: World, start_m: tuple[float, float], goal_m: tuple[float, float], radius: float,
          spacing: float = 0.25, snap_m: float = 0.5) -> np.ndarray:
    """Waypoints ``(n, 2)`` in world metres from start to goal, about ``spacing`` apart.  A start or goal
    where the robot does not fit (an as-built wall or furniture where the drawing shows free floor) moves to
    the nearest cell where it does, within ``snap_m``."""
    s = world.meters_per_pixel
    free = world.free_with_clutter()
    d = clearance(free) * s
    ok = d > radius
    cost = np.where(ok, 1.0 + 1.0 / np.maximum(d - radius, 0.05), np.inf)
    (sc, sr), (gc, gr) = _snapped(np.floor(meters_to_pixels(np.array([start_m, goal_m]), s)).astype(int), ok, snap_m / s)
    labels = ndimage.label(ok)[0]
    if not (ok[sr, sc] and ok[gr, gc]) or labels[sr, sc] != labels[gr, gc]:
        raise FpreproError("no collision-free route between the two points for this robot")
    cells, _ = route_through_array(np.where(np.isfinite(cost), cost, 1e9), (sr, sc), (gr, gc),
                                   fully_connected=True, geometric=True)
    xy = pixels_to_meters(np.array(cells)[:, ::-1] + 0.5, s)
    seg = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    keep = np.searchsorted(seg, np.arange(0.0, seg[-1], spacing))
    return np.vstack([xy[keep], xy[-1:]])


def _snapped(cells: np.ndarray, ok: np.ndarray, max_cells: float) -> np.ndarray:
    """Grid cells ``(n, 2)`` (column, row) outside ``ok`` moved to the nearest ``ok`` cell within ``max_cells``."""
    cells = np.clip(cells, 0, np.array(ok.shape[::-1]) - 1)
    bad = ~ok[cells[:, 1], cells[:, 0]]
    if bad.any():
        dist, (rows, cols) = ndimage.distance_transform_edt(~ok, return_indices=True)
        c = cells[bad]
        near = dist[c[:, 1], c[:, 0]] <= max_cells
        cells[np.flatnonzero(bad)[near]] = np.stack([cols[c[near, 1], c[near, 0]], rows[c[near, 1], c[near, 0]]], 1)
    return cells


def _steer(pose: Pose2D, target: np.ndarray, v_max: float, omega_max: float) -> tuple[float, float]:
    """``(v, omega)`` towards ``target``: turn in proportion to the bearing, slow down when it is large."""
    err = float(wrap_angle(np.arctan2(target[1] - pose.y, target[0] - pose.x) - pose.theta))
    omega = float(np.clip(2.0 * err, -omega_max, omega_max))
    return v_max * max(0.0, np.cos(err)) ** 2, omega


def pure_pursuit(pose: Pose2D, path: np.ndarray, lookahead: float = 0.6, v_max: float = 0.5,
                 omega_max: float = 1.2) -> tuple[float, float, bool]:
    """``(v, omega, done)`` that steer ``pose`` along ``path`` towards its end (stateless: for paths that
    do not pass the same place twice; :class:`PathFollower` for those that do)."""
    p = np.array([pose.x, pose.y])
    dist = np.hypot(*(path - p).T)
    if dist[-1] < 0.15:
        return 0.0, 0.0, True
    i = int(np.argmin(dist))
    ahead = np.flatnonzero((dist >= lookahead) & (np.arange(len(path)) > i))
    target = path[ahead[0]] if ahead.size else path[-1]
    return (*_steer(pose, target, v_max, omega_max), False)


@dataclass
class PathFollower:
    """Pure pursuit that remembers how far along ``path`` (world metres) it is.

    The nearest path point is searched only from the last one to ``window_m`` further along, so a route
    that comes back through the same corridor is followed in order instead of flipping between its two
    passes (which a stateless nearest-point search does, leaving the robot turning on the spot).
    """

    path: np.ndarray
    lookahead: float = 0.6
    v_max: float = 0.5
    omega_max: float = 1.2
    window_m: float = 1.5
    index: int = 0

    def __post_init__(self):
        self.path = np.asarray(self.path, float).reshape(-1, 2)
        if len(self.path) == 0:
            raise FpreproError("PathFollower needs a path with at least one point")
        # a leg's end and the next leg's start coincide: one point each, or the nearest-point search stops on
        # the first of two and a route that ends on a repeated point is never done (it turned on the spot)
        self.path = self.path[np.r_[True, np.hypot(*np.diff(self.path, axis=0).T) > 1e-9]]
        self._along = np.r_[0.0, np.cumsum(np.hypot(*np.diff(self.path, axis=0).T))]

    def command(self, pose: Pose2D) -> tuple[float, float, bool]:
        """``(v, omega, done)`` for the current true pose."""
        p = np.array([pose.x, pose.y])
        if self.index >= len(self.path) - 1 and np.hypot(*(self.path[-1] - p)) < 0.15:
            return 0.0, 0.0, True
        stop = int(np.searchsorted(self._along, self._along[self.index] + self.window_m, side="right"))
        seg = self.path[self.index:max(stop, self.index + 1)]
        self.index += int(np.argmin(np.hypot(*(seg - p).T)))
        if self.index >= len(self.path) - 1 and np.hypot(*(self.path[-1] - p)) < 0.15:
            return 0.0, 0.0, True
        dist = np.hypot(*(self.path[self.index:] - p).T)
        ahead = np.flatnonzero(dist >= self.lookahead)
        j = self.index + ahead[0] if ahead.size else len(self.path) - 1
        target = self.path[min(j, self._next_cusp())]
        return (*_steer(pose, target, self.v_max, self.omega_max), False)

    def _next_cusp(self) -> int:
        """The first point after the one the robot is at where the path turns back on itself (a dead end the
        route visits and leaves the way it came); the driver goes to it before it aims beyond it, or pure
        pursuit would aim at the way back from short of the tip and turn on the spot there."""
        s = np.diff(self.path[self.index:], axis=0)              # no zero-length segments (__post_init__)
        back = np.flatnonzero(np.einsum("ij,ij->i", s[:-1], s[1:]) < 0)
        return self.index + int(back[0] + 1) if back.size else len(self.path) - 1
