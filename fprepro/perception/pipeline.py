"""The perception step of paper III-B, one LiDAR frame at a time (Fig. 1, "Perception").

Per observation: integrate the odometry increment into the odometry pose
(with ``scan_matching``, kit, beyond the paper: corrected by aligning the frame
with the map so far, :mod:`fprepro.perception.scan_matching`),
update the egocentric occupancy map (III-B.1), flatten it and extract the
waypoint subgraph (III-B.1, Fig. 4), and extract the outer boundary of the
frame (III-B.2, Fig. 5) next to the raw horizontal slice.  Robot side only:
inputs are observations and the robot's own geometry, never the floorplan's
scale or the true pose.

The map's frame (``map_frame``, from ``robot.toml [navigation] map_frame``, :data:`MAP_FRAMES`):

- ``odometry`` -- the paper's III-B: each frame is integrated at the odometry pose as given.  With the
  robot's own odometry its heading drifts (20-35 degrees over a long route at alpha1 = 0.05), and a wall seen
  twice lands 3-5 cells thick and closes doors;
- ``localized`` (kit, noisy odometry only) -- each frame is integrated at the odometry pose corrected by
  the localizer's estimate, as ROS places each scan of its global costmap through ``map -> odom``
  (:class:`LocalizedFrame`): the map frame ``L`` is fixed per route (anchored on the first estimate with a
  scale: ``L`` is floorplan pixels divided by the scale estimate, turned and shifted so that the first
  pose is the odometry's), the correction ``C: odometry -> L`` is rigid and moves each frame a share
  ``LOCALIZED_GAIN`` of the way to the one the estimate implies (the localizer's frame-to-frame noise is
  averaged over ~1/gain frames, the drift of the odometry is slow); an estimate that jumps by more than
  ``JUMP_M`` (at the robot or 2 m ahead of it) is held for up to ``JUMP_FRAMES`` frames and then, still
  there, taken whole (a relocalization).  The correction found after frame ``k`` places frame ``k + 1``
  (the estimate of a frame comes after its perception).  :attr:`PerceptionResult.odom` is the pose in the
  map's frame, so every consumer of the map (MPPI, the waypoint subgraph, the global path) works in ``L``.
  Robot side only: the estimate, never the truth.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, Similarity2D, odometry_to_floorplan, wrap_angle
from fprepro.floorplan.gvd import brushfire_gvd
from fprepro.perception.boundary import outer_boundary_of, raw_slice
from fprepro.perception.occupancy import EgocentricMap, FlatMap
from fprepro.perception.scan_matching import band_points, match_to_map
from fprepro.perception.waypoints import WaypointSubgraph, waypoint_subgraph
from fprepro.scan import Scan
from fprepro.sensors import Observation, OdometryIncrement, PerceptionSpec, PointCloud, RobotSpec
from fprepro.stages import GVDMethod

MAP_FRAMES = ("odometry", "localized")
LOCALIZED_GAIN = 0.05         # localized: the share of the way to the estimate's correction taken per frame
JUMP_M, JUMP_FRAMES = 0.3, 10  # localized: an estimate this far off (m) is held this many frames
PROBE_AHEAD_M = 2.0           # a jump is measured at the robot and this far ahead of it
IDENTITY = Similarity2D(1.0, 0.0, (0.0, 0.0))


def jump_at(a: Similarity2D, b: Similarity2D, pose: Pose2D, ahead_m: float = PROBE_AHEAD_M) -> float:
    """How far apart two maps put the robot at ``pose`` or a point ``ahead_m`` ahead of it (the larger;
    in the maps' target units): a change of heading counts as what it moves at that distance."""
    probe = np.array([[pose.x, pose.y],
                      [pose.x + ahead_m * np.cos(pose.theta), pose.y + ahead_m * np.sin(pose.theta)]])
    return float(np.hypot(*(a.apply(probe) - b.apply(probe)).T).max())


@dataclass
class LocalizedFrame:
    """``map_frame = "localized"``: the rigid correction ``odometry -> L`` from the localizer's estimates
    (see the module docstring; ROS's ``map -> odom``, smoothed and gated)."""

    gain: float = LOCALIZED_GAIN
    correction: Similarity2D = IDENTITY
    held: int = 0                                   # frames the current jump has been held
    _anchor: Similarity2D | None = field(default=None, repr=False)   # L -> floorplan px (its scale unused)

    def update(self, odom: Pose2D, pose_px: Pose2D, pixels_per_meter: float) -> Similarity2D:
        """The correction after one estimate: ``odom`` the raw odometry pose (m), ``pose_px`` and
        ``pixels_per_meter`` the localizer's pose (floorplan px) and scale at the same frame."""
        placed = self.correction.apply_pose(odom)
        if self._anchor is None:
            self._anchor = odometry_to_floorplan(placed, pose_px, pixels_per_meter)
        a = self._anchor
        believed = Similarity2D(pixels_per_meter, a.rotation, a.translation).inverse().apply_pose(pose_px)
        target = odometry_to_floorplan(odom, believed, 1.0)
        jumped = jump_at(self.correction, target, odom) > JUMP_M
        if jumped and self.held < JUMP_FRAMES:
            self.held += 1
            return self.correction
        g = 1.0 if jumped else self.gain
        self.held = 0
        moved = Pose2D(placed.x + g * (believed.x - placed.x), placed.y + g * (believed.y - placed.y),
                       float(wrap_angle(placed.theta + g * wrap_angle(believed.theta - placed.theta))))
        self.correction = odometry_to_floorplan(odom, moved, 1.0)
        return self.correction


@dataclass(frozen=True)
class PerceptionResult:
    """What perception hands the localization and graph stages for one frame."""

    outer_boundary: Scan
    raw_slice: Scan
    waypoints: WaypointSubgraph | None
    flat: FlatMap
    odom: Pose2D                 # the pose in the map's frame (map_frame localized: the corrected odometry)


@dataclass
class Perception:
    """Stateful robot-side perception: the egocentric map and the odometry pose."""

    spec: PerceptionSpec
    robot: RobotSpec
    prune_radius_m: float = 0.8
    gvd: GVDMethod = brushfire_gvd      # the waypoint subgraph's GVD method, the floorplan's by default
    odom: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    noisy_odometry: bool = False        # the robot's own odometry: occupied_decay, scan_matching, map_frame apply
    map_frame: str = "odometry"         # the map's frame (see the module docstring; robot.toml [navigation])
    map: EgocentricMap = field(init=False)
    frame: LocalizedFrame | None = field(init=False, default=None)   # map_frame localized (noisy odometry only)
    matched_frames: int = 0             # frames whose odometry pose scan matching corrected
    _flat: FlatMap | None = field(default=None, init=False, repr=False)   # the map as of the last frame
    _since_match: tuple[float, float] = field(default=(0.0, 0.0), init=False, repr=False)  # m, rad unmatched

    def __post_init__(self):
        decay = self.spec.occupied_decay if self.noisy_odometry else 0.0
        self.map = EgocentricMap(self.spec, (self.robot.floor_clearance, self.robot.height), decay)
        if self.map_frame not in MAP_FRAMES:
            raise FpreproError(f"unknown map_frame {self.map_frame!r} (robot.toml [navigation]); use "
                               f"{' or '.join(MAP_FRAMES)}")
        if self.noisy_odometry and self.map_frame == "localized":
            self.frame = LocalizedFrame()

    def placed(self, odom: Pose2D) -> Pose2D:
        """An odometry pose in the map's frame (itself unless map_frame is localized)."""
        return odom if self.frame is None else self.frame.correction.apply_pose(odom)

    def localize(self, pose_px: Pose2D, pixels_per_meter: float | None) -> None:
        """Tell perception the localizer's estimate of the last frame (floorplan px, pixels per metre; None
        while it has no scale): with map_frame localized the next frames are placed through it."""
        if self.frame is not None and pixels_per_meter is not None:
            self.frame.update(self.odom, pose_px, pixels_per_meter)

    @classmethod
    def from_environment(cls, env, noisy_odometry: bool = False) -> "Perception":
        """From anything with ``perception`` and ``robot`` specs (e.g. :class:`fprepro.sim.config.Environment`);
        ``noisy_odometry``: the robot drives on its own odometry, not the evaluator's true increments."""
        return cls(env.perception, env.robot, noisy_odometry=noisy_odometry, map_frame=env.navigation.map_frame)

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
        match = match_to_map(self._flat, xy, self.placed(predicted), since_match=since)
        self.matched_frames += match.matched
        self._since_match = (0.0, 0.0) if match.matched else since
        return match.pose if self.frame is None else self.frame.correction.inverse().apply_pose(match.pose)

    def step(self, obs: Observation, waypoints: bool = True) -> PerceptionResult:
        """One perception step on an observation."""
        self.odom = self.matched(obs.cloud, obs.odometry)
        placed = self.placed(self.odom)
        self.map.update(obs.cloud, placed)
        flat = self._flat = self.map.flatten()
        wp = waypoint_subgraph(flat, self.prune_radius_m, self.gvd) if waypoints else None
        ob, rs = self.boundaries(obs.cloud)
        return PerceptionResult(ob, rs, wp, flat, placed)
