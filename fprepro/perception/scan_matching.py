"""Scan-to-map matching of the odometry pose (kit, beyond the paper; paper III-B integrates the odometry as given).

With the robot's own odometry (Probabilistic Robotics' motion model, ``robot.toml [odometry]``) the heading
drifts a few degrees over a turn, and the egocentric map (III-B.1), integrated at the odometry pose, puts a
wall seen before and after the turn into different cells: traced on hm3d_9 with the estimated pose, walls
3-5 cells thick that close a 0.57 m door in the flattened map (1 cell thick with the true odometry).

Before a frame is integrated, its returns in the robot's height band are aligned with the occupied cells of
the map so far, starting from the odometry's prediction: point-to-point ICP in 2D (Besl and McKay 1992),
each iteration's rigid fit in closed form (the 2D case of Umeyama 1991), nearest neighbours by a k-d tree,
pairs farther apart than ``max_pair_m`` dropped.  The matched pose is kept only when the fit is well
supported (``min_points`` returns, ``min_inlier_fraction`` of them within ``inlier_m`` of a wall cell, and no
fewer than at the prediction) and moves the prediction by no more than the odometry can have drifted since the
last matched frame (a base of 3 cm and 1.1 degrees plus a share of the motion since: :class:`ScanMatchSettings`;
a fixed gate of a few times one frame's error never recovers once a fast turn has put the odometry past it);
otherwise the odometry's pose stands.  Only ``gain`` of a believed correction is taken (a complementary
filter): each match is off by about a centimetre and a few tenths of a degree against 10 cm cells, and taking it
whole lets those errors add up as a random walk (fed the true odometry on hm3d_1 route 1, seed index 0, 742
frames: 0.41 m and 4.8 degrees off at the end at gain 1, 0.11 m and 2.0 at 0.3, 0.05 m and 0.3 at 0.1).
Robot side only: observations and the robot's own map, no scale, no truth.

Off by default (``robot.toml [perception] scan_matching``: the paper's odometry as given), and with noisy
odometry only (with the evaluator's true increments there is nothing to correct).  Its first version (gain 1,
a fixed gate of 0.25 m / 0.1 rad) measured on Table III's estimated-pose row (full profile, three seeds): SR
0.875 -> 0.889, SPL 0.797 -> 0.816, within the seeds' spread; on hm3d_9 seed index 0 the odometry heading at the
end of route 1 0.8 degrees off instead of 9.7.  Tracing hm3d_1 then found the larger cause of a smeared map: the
simulator's odometry noise blew up on steps backwards (:func:`fprepro.sim.robot.sample_odometry`, fixed).  A
frame costs about 3.6 ms more (0.9 ms the band, 2.7 ms the ICP, 437 returns against 535 wall cells).  In its
present form (a fifth of each correction, the motion-scaled gate), with the odometry fixed, the row measured SR
0.847 ± 0.020 and SPL 0.782 with it against 0.875 ± 0.034 and 0.795 without: hm3d_9 1.00 against 0.96, hm3d_5
0.96 against 0.92, hm3d_1 0.58 against 0.75 -- so it stays off.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from fprepro.geometry import Pose2D, Similarity2D, wrap_angle
from fprepro.perception.occupancy import FlatMap


@dataclass(frozen=True)
class ScanMatchSettings:
    """The ICP's settings (metres, radians)."""

    max_pair_m: float = 0.30          # a return farther than this from every wall cell is not paired
    inlier_m: float = 0.10            # a return this close to a wall cell after the fit supports it
    iterations: int = 10
    min_points: int = 50              # fewer paired returns (after thinning to one per cell): no match
    min_inlier_fraction: float = 0.6
    # the largest correction believed: a base plus a share of the motion since the last match (odometry drifts
    # with motion: about 22 % of a turn and 22 % of a step at 1 sigma, robot.toml [odometry])
    max_shift_m: float = 0.03
    shift_per_m: float = 0.3          # m of correction per m driven since the last match
    max_turn_rad: float = 0.02
    turn_per_rad: float = 0.5         # rad of correction per rad turned since the last match
    turn_per_m: float = 0.2           # rad of correction per m driven since the last match
    gain: float = 0.2                 # the share of a believed correction taken (1: the matched pose itself)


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


def _moved(xy: np.ndarray, theta: float, t: np.ndarray) -> np.ndarray:
    """Sensor-frame points at the pose ``(t, theta)``: ``R(theta) p + t`` for each row ``p``."""
    return Similarity2D(1.0, float(theta), (float(t[0]), float(t[1]))).apply(xy)


def _inlier_fraction(tree: cKDTree, xy: np.ndarray, theta: float, t: np.ndarray, within_m: float) -> float:
    d, _ = tree.query(_moved(xy, theta, t), distance_upper_bound=within_m)
    return float(np.isfinite(d).mean())


def match_to_map(flat: FlatMap, xy: np.ndarray, predicted: Pose2D,
                 settings: ScanMatchSettings = ScanMatchSettings(), since_match: tuple[float, float] = (0.0, 0.0)
                 ) -> ScanMatch:
    """Align the returns ``xy`` (sensor frame, 2D, metres) with the wall cells of ``flat``, from ``predicted``
    (odometry frame); ``since_match``: metres driven and radians turned by the odometry since the last
    matched frame, which widen the believed correction; see the module docstring."""
    target = wall_cells(flat)
    if len(xy) < settings.min_points or len(target) < settings.min_points:
        return ScanMatch(predicted, False, 0.0)
    tree = cKDTree(target)
    theta, t = predicted.theta, np.array([predicted.x, predicted.y])
    for _ in range(settings.iterations):
        moved = _moved(xy, theta, t)
        d, j = tree.query(moved, distance_upper_bound=settings.max_pair_m)
        paired = np.isfinite(d)
        if paired.sum() < settings.min_points:
            return ScanMatch(predicted, False, 0.0)
        step_theta, step_t = rigid_fit(moved[paired], target[j[paired]])
        cs, ss = np.cos(step_theta), np.sin(step_theta)
        theta, t = theta + step_theta, np.array([[cs, -ss], [ss, cs]]) @ t + step_t
        if abs(step_theta) < 1e-4 and np.hypot(*step_t) < 1e-4:
            break
    inliers = _inlier_fraction(tree, xy, theta, t, settings.inlier_m)
    before = _inlier_fraction(tree, xy, predicted.theta, np.array([predicted.x, predicted.y]), settings.inlier_m)
    turn = abs(float(wrap_angle(theta - predicted.theta)))
    shift = float(np.hypot(t[0] - predicted.x, t[1] - predicted.y))
    driven, turned = since_match
    max_shift = settings.max_shift_m + settings.shift_per_m * driven
    max_turn = settings.max_turn_rad + settings.turn_per_rad * turned + settings.turn_per_m * driven
    if inliers < max(settings.min_inlier_fraction, before) or shift > max_shift or turn > max_turn:
        return ScanMatch(predicted, False, inliers)
    g = settings.gain
    x, y = predicted.x + g * (t[0] - predicted.x), predicted.y + g * (t[1] - predicted.y)
    th = predicted.theta + g * float(wrap_angle(theta - predicted.theta))   # the short way round
    return ScanMatch(Pose2D(float(x), float(y), float(wrap_angle(th))), True, inliers)
