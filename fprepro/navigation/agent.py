"""The robot side of navigation (paper III-E, IV-C): global plan on a method's map, MPPI to follow it.

One :class:`NavigationAgent` per method of Table III, all with the same MPPI local planner
(:mod:`fprepro.navigation.mppi`) on the egocentric map's occupancy:

- ``ours`` -- the hierarchical graph ``H`` (III-D), augmented with every waypoint subgraph, and the
  weighted A* on it (:class:`~fprepro.navigation.planner.WeightedGraphPlanner`);
- ``fp-nodes`` -- *F Node Only*: the same weighted A* on the floorplan layer alone (no augmentation);
- ``fp-grid`` -- *Floorplan Grid*: 8-connected A* on the floorplan image inflated by the robot radius;
- ``slam`` -- *SLAM*: A* on a 2-D occupancy grid built online from the LiDAR (empty at the start,
  unknown cells optimistic), inflated by the robot radius.

Frames: MPPI runs in the odometry frame (metres); global plans are made in the floorplan frame (pixels;
the SLAM grid in the odometry frame) and moved with the similarity
:func:`fprepro.geometry.odometry_to_floorplan` built from the pose source's pose and scale.  A global
replan happens every ``replan_period`` seconds and, for the graph methods, as soon as the next node of
the path is a floorplan node.  The pose source (truth handed over by the evaluator, or the robot's own
localization) is the caller's; the agent never reads ground truth itself.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, Similarity2D, odometry_to_floorplan
from fprepro.graph.hierarchical import FLOORPLAN, HierarchicalGraph
from fprepro.navigation.grid import GridPlanner, OccupancyGrid2D, inflate
from fprepro.navigation.mppi import Mppi, MppiConfig, ObstacleField
from fprepro.navigation.planner import WeightedGraphPlanner
from fprepro.perception.occupancy import to_odom
from fprepro.perception.pipeline import PerceptionResult
from fprepro.sensors import NavigationSpec, PointCloud

METHODS = ("ours", "fp-nodes", "fp-grid", "slam")
SLAM_CELL_M = 0.1            # the SLAM baseline's grid cell (m), the egocentric map's
SLAM_EXTENT_M = 80.0         # its side (m), centred on the first pose: any of the kit's buildings fits


@dataclass
class NavigationAgent:
    """One method's planner and the shared MPPI; :meth:`step` turns one frame into ``(v, omega)``."""

    method: str
    ftg: nx.Graph
    floorplan_free: np.ndarray
    nav: NavigationSpec
    robot_radius_m: float
    band: tuple[float, float]                      # the robot's height band (m above the floor), for SLAM
    mppi: Mppi = field(default_factory=Mppi)
    graph: HierarchicalGraph = field(init=False)
    slam: OccupancyGrid2D | None = field(init=False, default=None)
    path_odom: np.ndarray | None = field(init=False, default=None)
    path_nodes: list = field(init=False, default_factory=list)
    last_plan_t: float = field(init=False, default=-np.inf)
    plans: int = field(init=False, default=0)
    plan_failures: int = field(init=False, default=0)
    _fixed: WeightedGraphPlanner | GridPlanner | None = field(init=False, default=None, repr=False)
    _fixed_ppm: float | None = field(init=False, default=None, repr=False)    # the scale _fixed was made at

    def __post_init__(self):
        if self.method not in METHODS:
            raise FpreproError(f"unknown navigation method {self.method!r}; use {', '.join(METHODS)}")
        self.graph = HierarchicalGraph.from_ftg(self.ftg)

    @classmethod
    def for_environment(cls, method: str, ftg: nx.Graph, floorplan_free: np.ndarray, env, seed: int = 0,
                        mppi: MppiConfig | None = None) -> "NavigationAgent":
        """From anything with ``navigation`` and ``robot`` specs (e.g. :class:`fprepro.sim.config.Environment`)."""
        r = env.robot
        config = mppi or MppiConfig(robot_radius=r.radius)
        return cls(method, ftg, floorplan_free, env.navigation, r.radius, (r.floor_clearance, r.height),
                   Mppi(config, np.random.default_rng([seed, 23])))

    # -- global planning
    def _graph_planner(self) -> WeightedGraphPlanner:
        """Ours: a planner on ``H`` as it is now; F Node Only: one planner on the fixed floorplan layer."""
        if self.method == "ours":
            return WeightedGraphPlanner(self.graph.graph, self.nav.floorplan_weight)
        if self._fixed is None:
            self._fixed = WeightedGraphPlanner(self.graph.floorplan_layer(), self.nav.floorplan_weight)
        return self._fixed

    def _graph_plan(self, pose_px: Pose2D, goal_px: np.ndarray) -> tuple[np.ndarray | None, list]:
        planner = self._graph_planner()
        g = planner.graph
        nodes = planner.node_path(np.array([pose_px.x, pose_px.y]), goal_px)
        if nodes is None:
            return None, []
        xy = np.array([[g.nodes[n]["x"], g.nodes[n]["y"]] for n in nodes], float)
        return np.vstack([xy, goal_px[None]]), [g.nodes[n]["layer"] for n in nodes]

    def _grid_plan(self, pose_px: Pose2D, goal_px: np.ndarray, ppm: float) -> np.ndarray | None:
        """Floorplan Grid: A* on the plan inflated by the robot radius at scale ``ppm`` (inflated again only
        when the scale changes)."""
        if self._fixed is None or self._fixed_ppm != ppm:
            blocked = inflate(~np.asarray(self.floorplan_free, bool), self.robot_radius_m * ppm)
            self._fixed, self._fixed_ppm = GridPlanner(~blocked, (0.0, 0.0), 1.0), ppm
        return self._fixed.plan(np.array([pose_px.x, pose_px.y]), goal_px)

    def _slam_plan(self, odom: Pose2D, goal_odom: np.ndarray) -> np.ndarray | None:
        """A* on the SLAM grid inflated by the robot radius; if that finds nothing (the robot squeezed
        through a gap the cell-rounded inflation closes behind it), once more with half the inflation."""
        start = np.array([odom.x, odom.y])
        for radius in (self.robot_radius_m, 0.5 * self.robot_radius_m):
            try:
                path = self.slam.planner(radius / self.slam.cell).plan(start, goal_odom)
            except FpreproError:
                path = None
            if path is not None:
                return path
        return None

    def replan(self, t: float, odom: Pose2D, to_fp: Similarity2D, goal_px: np.ndarray) -> None:
        """A new global path, stored in the odometry frame (None when the planner finds none, e.g. with
        the robot inside a grid's inflated margin: it keeps turning and tries again)."""
        try:
            self._replan(odom, to_fp, goal_px)
        except FpreproError:
            self.path_odom, self.path_nodes = None, []
            self.plan_failures += 1
        self.last_plan_t = t
        self.plans += 1

    def _replan(self, odom: Pose2D, to_fp: Similarity2D, goal_px: np.ndarray) -> None:
        pose_px = to_fp.apply_pose(odom)
        self.path_nodes = []
        if self.method in ("ours", "fp-nodes"):
            path_px, self.path_nodes = self._graph_plan(pose_px, goal_px)
        elif self.method == "fp-grid":
            path_px = self._grid_plan(pose_px, goal_px, to_fp.scale)
        else:
            path_px = None
            path = self._slam_plan(odom, to_fp.inverse().apply(goal_px[None])[0])
        if self.method != "slam":
            path = None if path_px is None else to_fp.inverse().apply(path_px)
        self.path_odom = path

    def _next_is_floorplan(self, odom: Pose2D) -> bool:
        """Whether the path's next node (the first not yet reached) is a floorplan node."""
        if not self.path_nodes or self.path_odom is None:
            return False
        d = np.hypot(*(self.path_odom[:len(self.path_nodes)] - [odom.x, odom.y]).T)
        i = int(np.argmin(d))
        nxt = min(i + 1, len(self.path_nodes) - 1) if d[i] < self.nav.goal_tolerance else i
        return self.path_nodes[nxt] == FLOORPLAN

    # -- one frame
    def update_maps(self, result: PerceptionResult, cloud: PointCloud, to_fp: Similarity2D) -> None:
        """Grow ``H`` (ours) or the SLAM grid (slam) with this frame's perception."""
        if self.method == "ours" and result.waypoints is not None and len(result.waypoints):
            self.graph.augment(result.waypoints.graph, to_fp, self.nav.d_min, result.flat)
        if self.method == "slam":
            odom = result.odom
            if self.slam is None:
                n = int(round(SLAM_EXTENT_M / SLAM_CELL_M))
                half = SLAM_EXTENT_M / 2.0
                self.slam = OccupancyGrid2D((n, n), (odom.x - half, odom.y - half), SLAM_CELL_M)
            p = to_odom(cloud, odom)
            band = (p[:, 2] >= self.band[0]) & (p[:, 2] <= self.band[1])
            self.slam.update(np.array([odom.x, odom.y]), p[band, :2])

    def step(self, t: float, result: PerceptionResult, cloud: PointCloud, pose_px: Pose2D, pixels_per_meter: float,
             goal_px: np.ndarray) -> tuple[float, float, bool]:
        """``(v, omega, arrived)`` for time ``t`` (s), this frame's perception and the pose source's pose
        (floorplan pixels) and scale (pixels per metre)."""
        odom = result.odom
        to_fp = odometry_to_floorplan(odom, pose_px, pixels_per_meter)
        goal_odom = to_fp.inverse().apply(np.asarray(goal_px, float)[None])[0]
        if np.hypot(goal_odom[0] - odom.x, goal_odom[1] - odom.y) < self.nav.goal_tolerance:
            return 0.0, 0.0, True
        self.update_maps(result, cloud, to_fp)
        if (self.path_odom is None or t - self.last_plan_t >= self.nav.replan_period
                or self._next_is_floorplan(odom)) and t - self.last_plan_t > 0.45:
            self.replan(t, odom, to_fp, np.asarray(goal_px, float))
        if self.path_odom is None:
            return 0.0, 0.3, False                     # no path: turn on the spot, look around, replan
        f = result.flat
        v, w = self.mppi.command(odom.as_array(), np.vstack([[odom.x, odom.y], self.path_odom]),
                                 ObstacleField(f.occupied, f.origin, f.cell))
        return v, w, False
