"""What the simulator hands the evaluator: ground truth (paper IV).

The robot side gets :class:`fprepro.sensors.Observation` s (point clouds in
the sensor frame, odometry increments) and never the true pose, the true scale
or the world.  Ground truth goes to the evaluator through :class:`GroundTruth`.
"""
from __future__ import annotations

from dataclasses import dataclass

from fprepro.geometry import FloorplanToWorld, Pose2D


@dataclass(frozen=True)
class GroundTruth:
    """The evaluator's view: true pose (world metres), true metres-per-pixel (the mean of the x and y scales of
    an as-built world), the plan's name, and ``frame``, the drawing -> world map (its affine part)."""

    pose: Pose2D
    meters_per_pixel: float
    plan_name: str
    frame: FloorplanToWorld | None = None     # None: the exact extrusion at meters_per_pixel

    def __post_init__(self):
        if self.frame is None:
            object.__setattr__(self, "frame", FloorplanToWorld(self.meters_per_pixel, self.meters_per_pixel))

    @property
    def pose_px(self) -> Pose2D:
        """The true pose in the drawing's pixels."""
        return self.frame.pose_to_floorplan_px(self.pose)
