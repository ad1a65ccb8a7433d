"""Scan-to-map matching of the odometry pose (kit, beyond the paper; paper III-B integrates the odometry as given).

With the robot's own odometry (Probabilistic Robotics' motion model, ``robot.toml [odometry]``) the heading
drifts a few degrees over a turn, and the egocentric map (III-B.1), integrated at the odometry pose, puts a
wall seen before and after the turn into different cells: traced on hm3d_9 with the estimated pose, walls
3-5 cells thick that close a 0.57 m door in the flattened map (1 cell thick with the true odometry).

Before a frame is integrated, its returns in the robot's height band are aligned with the occupied cells of
the map so far, starting from the odometry's prediction: point-to-point ICP in 2D (Besl and McKay 1992),
each iteration's rigid fit in closed form (the 2D case of Umeyama 1991), nearest neighbours by a k-d tree,
pairs farther apart than ``max_pair_m`` dropped.  The matched pose is kept only when the fit is well
supported (``min_points`` returns, ``min_inlier_fraction`` of them within ``inlier_m`` of a wall cell) and
moves the prediction by at most ``max_shift_m`` / ``max_turn_rad``; otherwise the odometry's pose stands.
Robot side only: observations and the robot's own map, no scale, no truth.

On by default (``robot.toml [perception] scan_matching``), with noisy odometry only (with the evaluator's true
increments there is nothing to correct).  Measured on Table III's estimated-pose row (full profile, three seeds,
686 s on 2 workers): SR 0.875 ± 0.034 -> 0.889 ± 0.020, SPL 0.797 -> 0.816 -- within the seeds' spread, the
routes that fail are others (hm3d_9 0.88 -> 0.96, hm3d_5 0.92 -> 0.88, hm3d_1 0.83 both); on hm3d_9 seed index 0
the odometry heading at the end of route 1 is 0.8 degrees off instead of 9.7, and route 2, lost before to a door
closed by smeared walls, is reached.  A frame costs about 3.6 ms more (0.9 ms the band, 2.7 ms the ICP).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from fprepro.geometry import Pose2D, wrap_angle
from fprepro.perception.occupancy import FlatMap


@dataclass(frozen=True)
class ScanMatchSettings:
    """The ICP's settings (metres, radians)."""

    max_pair_m: float = 0.30          # a return farther than this from every wall cell is not paired
    inlier_m: float = 0.10            # a return this close to a wall cell after the fit supports it
    iterations: int = 10
    min_points: int = 50              # fewer paired returns (after thinning to one per cell): no match
    min_inlier_fraction: float = 0.5
    max_shift_m: float = 0.25         # a larger correction of one frame's prediction is not believed
    max_turn_rad: float = 0.10


@dataclass(frozen=True)
class ScanMatch:
    """The outcome for one frame: the pose to integrate at, and whether it is the matched one."""

    pose: Pose2D
    matched: bool
    inlier_fraction: float


def band_points(points: np.ndarray, sensor_height: float, band: tuple[float, float], cell: float) -> np.ndarray:
    """The returns (sensor frame, metres) in the height band ``band`` (m above the floor), in 2D, thinned to
    one per ``cell`` (the first of each)."""
    z = points[:, 2] + sensor_height
    xy = points[(z >= band[0]) & (z <= band[1]), :2].astype(np.float64)
    if len(xy) == 0:
        return xy
    ij = np.floor(xy / cell).astype(np.int64)
    _, first = np.unique((ij[:, 0] << 32) + ij[:, 1], return_index=True)     # one integer per cell
    return xy[np.sort(first)]


def wall_cells(flat: FlatMap) -> np.ndarray:
    """Centres of the occupied cells of a flattened map, odometry frame (m)."""
    rows, cols = np.nonzero(flat.occupied)
    return flat.cell_to_odom(np.stack([cols, rows], axis=1) + 0.5)


def rigid_fit(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray]:
    """The rotation angle and translation that take points ``a`` closest to ``b`` in least squares (2D)."""
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    h = (a - ma).T @ (b - mb)
    theta = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
    c, s = np.cos(theta), np.sin(theta)
    return theta, mb - np.array([[c, -s], [s, c]]) @ ma


def match_to_map(flat: FlatMap, xy: np.ndarray, predicted: Pose2D,
                 settings: ScanMatchSettings = ScanMatchSettings()) -> ScanMatch:
    """Align the returns ``xy`` (sensor frame, 2D, metres) with the wall cells of ``flat``, from ``predicted``
    (odometry frame); see the module docstring."""
    target = wall_cells(flat)
    if len(xy) < settings.min_points or len(target) < settings.min_points:
        return ScanMatch(predicted, False, 0.0)
    tree = cKDTree(target)
    theta, t = predicted.theta, np.array([predicted.x, predicted.y])
    for _ in range(settings.iterations):
        c, s = np.cos(theta), np.sin(theta)
        moved = xy @ np.array([[c, s], [-s, c]]) + t
        d, j = tree.query(moved, distance_upper_bound=settings.max_pair_m)
        paired = np.isfinite(d)
        if paired.sum() < settings.min_points:
            return ScanMatch(predicted, False, 0.0)
        step_theta, step_t = rigid_fit(moved[paired], target[j[paired]])
        cs, ss = np.cos(step_theta), np.sin(step_theta)
        theta, t = theta + step_theta, np.array([[cs, -ss], [ss, cs]]) @ t + step_t
        if abs(step_theta) < 1e-4 and np.hypot(*step_t) < 1e-4:
            break
    c, s = np.cos(theta), np.sin(theta)
    d, _ = tree.query(xy @ np.array([[c, s], [-s, c]]) + t, distance_upper_bound=settings.inlier_m)
    inliers = float(np.isfinite(d).mean())
    turn = abs((theta - predicted.theta + np.pi) % (2 * np.pi) - np.pi)
    shift = float(np.hypot(t[0] - predicted.x, t[1] - predicted.y))
    if inliers < settings.min_inlier_fraction or shift > settings.max_shift_m or turn > settings.max_turn_rad:
        return ScanMatch(predicted, False, inliers)
    return ScanMatch(Pose2D(float(t[0]), float(t[1]), float(wrap_angle(theta))), True, inliers)
