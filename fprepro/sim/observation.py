"""What the simulator hands the robot (paper III-B inputs): observations only.

The robot side gets a :class:`PointCloud` in the sensor frame (x forward, y
left, z up, metres, origin at the LiDAR) and :class:`OdometryIncrement` s from
its wheels; never the true pose, the true scale or the world.  Ground truth goes
to the evaluator through :class:`GroundTruth`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fprepro.geometry import Pose2D, Similarity2D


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
        return compose(pose, self.delta)


@dataclass(frozen=True)
class Observation:
    """One LiDAR frame and the odometry increment that led to it."""

    cloud: PointCloud
    odometry: OdometryIncrement
    stamp: float


@dataclass(frozen=True)
class GroundTruth:
    """The evaluator's view: true pose (world metres), true metres-per-pixel, the plan's name."""

    pose: Pose2D
    meters_per_pixel: float
    plan_name: str


def compose(pose: Pose2D, delta: Pose2D) -> Pose2D:
    """Pose composition ``pose ⊕ delta`` (a rigid motion is a :class:`Similarity2D` of scale 1)."""
    return Similarity2D(1.0, pose.theta, (pose.x, pose.y)).apply_pose(delta)


def relative(a: Pose2D, b: Pose2D) -> Pose2D:
    """``a ⊖ b``... the motion ``d`` with ``b ⊕ d = a``."""
    return Similarity2D(1.0, b.theta, (b.x, b.y)).inverse().apply_pose(a)
