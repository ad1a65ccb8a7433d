"""What the robot's sensors deliver and what the robot knows of itself (paper III-B inputs).

The exchange types between the simulator (or a real robot) and the robot-side
stages live here, so that both sides import them and neither imports the
other (``shared/DESIGN.md``: data flows one way):

- :class:`PointCloud` -- one LiDAR frame in the sensor frame (x forward, y left,
  z up, metres, origin at the LiDAR);
- :class:`OdometryIncrement` -- wheel-odometry motion since the last frame, in
  the previous odometry pose's frame (metres, radians);
- :class:`Observation` -- a frame, its odometry increment and its time stamp;
- :class:`RobotSpec`, :class:`LidarSpec`, :class:`PerceptionSpec` -- the
  robot's own geometry, its sensor and the robot-side perception settings
  (``environment/robot.toml``).  None of them holds a floorplan scale.

Ground truth (the true pose, the true metres-per-pixel) is not here: it lives
in :mod:`fprepro.sim` and :mod:`fprepro.eval` only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fprepro.geometry import Pose2D, compose_pose


@dataclass(frozen=True)
class RobotSpec:
    """Body and sensor mount (metres)."""

    radius: float = 0.20
    height: float = 0.60
    sensor_height: float = 0.55
    floor_clearance: float = 0.10
    max_step: float = 0.05


LIDAR_BACKENDS = ("walls", "embree", "pybullet")      # the simulator's ray engines (fprepro.sim.lidar)


@dataclass(frozen=True)
class LidarSpec:
    """A multi-ring spinning LiDAR (VLP-16-like by default)."""

    rings: int = 16
    elevation_min_deg: float = -15.0
    elevation_max_deg: float = 15.0
    azimuth_steps: int = 1800
    rate_hz: float = 10.0
    max_range: float = 100.0
    min_range: float = 0.30
    range_noise_sigma: float = 0.03
    threads: int = 2                   # rayTestBatch numThreads (the pybullet backend)
    backend: str = "walls"             # the simulator's ray engine: walls, embree or pybullet (fprepro.sim.lidar)

    @property
    def rays(self) -> int:
        return self.rings * self.azimuth_steps

    def elevations(self) -> np.ndarray:
        """Ring elevations (radians), ring 0 lowest."""
        return np.deg2rad(np.linspace(self.elevation_min_deg, self.elevation_max_deg, self.rings))


@dataclass(frozen=True)
class PerceptionSpec:
    """Robot-side settings of III-B (metres, log-odds); no floorplan scale."""

    cell: float = 0.10
    size_xy: float = 16.0
    size_z: float = 2.0
    log_odds_hit: float = 0.85
    log_odds_miss: float = -0.4
    log_odds_min: float = -2.0
    log_odds_max: float = 3.5
    occupied_threshold: float = 0.0
    free_threshold: float = 0.0
    ray_step: float = 0.5
    beams: int = 360
    boundary_min_height: float = 0.15
    boundary_max_height: float = 2.20
    slice_max_elevation_deg: float = 1.5
    boundary_estimator: str = "far-median"    # the outer boundary per angle: the kit's, or "max" (the paper's)
    boundary_far_window: float = 0.12          # m: the far cluster of the kit's estimator (perception.boundary)
    occupied_decay: float = 0.0                # log-odds per frame off every occupied cell, with noisy odometry only
    scan_matching: bool = False                # kit: the odometry pose aligned with the map, noisy odometry only
    kernel: str = "numba"                      # the map's and the outer boundary's kernels: numba, or the numpy reference
    surface_subcells: int = 1                  # kit: where in an occupied column its returns fell, n x n per cell (1: off)


@dataclass(frozen=True)
class NavigationSpec:
    """Robot-side settings of III-D / III-E (metres, seconds); distances in metres are converted to
    floorplan pixels with the robot's scale estimate, never with the true scale."""

    d_min: float = 0.5                 # a waypoint this close to an existing one is merged into it (m)
    floorplan_weight: float = 10.0     # w^f: cost and heuristic factor on entering a floorplan node
    replan_period: float = 2.0         # global replanning every T seconds (and when the next node is a floorplan node)
    goal_tolerance: float = 0.4        # success: the robot stopped this close to its goal (m): two robot radii
    stop_distance: float = 0.25        # the robot stops when its own pose estimate is this close to the goal (m)
    prune_blocked_edges: bool = True   # kit: drop edges of H the egocentric map shows blocked (False: the paper's H)
    map_frame: str = "odometry"        # the egocentric map's frame: "odometry" (paper III-B) or "localized" (kit, noisy odometry only)


@dataclass(frozen=True)
class PointCloud:
    """LiDAR returns in the sensor frame: ``points (N, 3)`` metres, ``ring (N,)``, ``azimuth (N,)`` step index."""

    points: np.ndarray
    ring: np.ndarray
    azimuth: np.ndarray
    elevations: np.ndarray        # (rings,) radians, ring 0 lowest
    azimuth_steps: int
    sensor_height: float          # mount height above the floor (m), the robot's own geometry
    max_range: float              # the sensor's range (m)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def ranges(self) -> np.ndarray:
        return np.linalg.norm(self.points, axis=1)


@dataclass(frozen=True)
class OdometryIncrement:
    """Noisy wheel-odometry motion since the last observation, in the previous odometry pose's frame."""

    delta: Pose2D

    def apply(self, pose: Pose2D) -> Pose2D:
        """``pose ⊕ delta``: the odometry pose after this increment."""
        return compose_pose(pose, self.delta)


@dataclass(frozen=True)
class Observation:
    """One LiDAR frame and the odometry increment that led to it."""

    cloud: PointCloud
    odometry: OdometryIncrement
    stamp: float
