"""The perception step of paper III-B, one LiDAR frame at a time (Fig. 1, "Perception").

Per observation: integrate the odometry increment into the odometry pose
(with ``scan_matching``, kit, beyond the paper: corrected by aligning the frame
with the map so far, :mod:`fprepro.perception.scan_matching`),
update the egocentric occupancy map (III-B.1), flatten it and extract the
waypoint subgraph (III-B.1, Fig. 4), and extract the outer boundary of the
frame (III-B.2, Fig. 5) next to the raw horizontal slice.  Robot side only:
inputs are observations and the robot's own geometry, never the floorplan's
scale or the true pose.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fprepro.geometry import Pose2D
from fprepro.floorplan.gvd import brushfire_gvd
from fprepro.perception.boundary import outer_boundary_of, raw_slice
from fprepro.perception.occupancy import EgocentricMap, FlatMap
from fprepro.perception.scan_matching import band_points, match_to_map
from fprepro.perception.waypoints import WaypointSubgraph, waypoint_subgraph
from fprepro.scan import Scan
from fprepro.sensors import Observation, OdometryIncrement, PerceptionSpec, PointCloud, RobotSpec
from fprepro.stages import GVDMethod


@dataclass(frozen=True)
class PerceptionResult:
    """What perception hands the localization and graph stages for one frame."""

    outer_boundary: Scan
    raw_slice: Scan
    waypoints: WaypointSubgraph | None
    flat: FlatMap
    odom: Pose2D


@dataclass
class Perception:
    """Stateful robot-side perception: the egocentric map and the odometry pose."""

    spec: PerceptionSpec
    robot: RobotSpec
    prune_radius_m: float = 0.8
    gvd: GVDMethod = brushfire_gvd      # the waypoint subgraph's GVD method, the floorplan's by default
    odom: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    noisy_odometry: bool = False        # the robot's own odometry: occupied_decay and scan_matching apply
    map: EgocentricMap = field(init=False)
    matched_frames: int = 0             # frames whose odometry pose scan matching corrected
    _flat: FlatMap | None = field(default=None, init=False, repr=False)   # the map as of the last frame
    _since_match: tuple[float, float] = field(default=(0.0, 0.0), init=False, repr=False)  # m, rad unmatched

    def __post_init__(self):
        decay = self.spec.occupied_decay if self.noisy_odometry else 0.0
        self.map = EgocentricMap(self.spec, (self.robot.floor_clearance, self.robot.height), decay)

    @classmethod
    def from_environment(cls, env, noisy_odometry: bool = False) -> "Perception":
        """From anything with ``perception`` and ``robot`` specs (e.g. :class:`fprepro.sim.config.Environment`);
        ``noisy_odometry``: the robot drives on its own odometry, not the evaluator's true increments."""
        return cls(env.perception, env.robot, noisy_odometry=noisy_odometry)

    def boundaries(self, cloud: PointCloud) -> tuple[Scan, Scan]:
        """Outer boundary and raw slice of one frame (sensor frame, metres)."""
        s = self.spec
        return (outer_boundary_of(cloud, s),
                raw_slice(cloud, s.beams, s.slice_max_elevation_deg, s.kernel))

    def matched(self, cloud: PointCloud, increment: OdometryIncrement) -> Pose2D:
        """The pose the odometry ``increment`` predicts, or with ``scan_matching`` (noisy odometry only) the
        frame's returns aligned with the map so far (:mod:`fprepro.perception.scan_matching`)."""
        predicted = increment.apply(self.odom)
        if not (self.noisy_odometry and self.spec.scan_matching) or self._flat is None:
            return predicted
        xy = band_points(cloud.points, cloud.sensor_height, self.map.band, self.spec.cell)
        step = increment.delta
        driven, turned = self._since_match
        since = (driven + float(np.hypot(step.x, step.y)), turned + abs(step.theta))
        match = match_to_map(self._flat, xy, predicted, since_match=since)
        self.matched_frames += match.matched
        self._since_match = (0.0, 0.0) if match.matched else since
        return match.pose

    def step(self, obs: Observation, waypoints: bool = True) -> PerceptionResult:
        """One perception step on an observation."""
        self.odom = self.matched(obs.cloud, obs.odometry)
        self.map.update(obs.cloud, self.odom)
        flat = self._flat = self.map.flatten()
        wp = waypoint_subgraph(flat, self.prune_radius_m, self.gvd) if waypoints else None
        ob, rs = self.boundaries(obs.cloud)
        return PerceptionResult(ob, rs, wp, flat, self.odom)
