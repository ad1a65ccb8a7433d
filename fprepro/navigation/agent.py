"""The robot side of navigation (paper III-E, IV-C): global plan on a method's map, MPPI to follow it.

One :class:`NavigationAgent` per method of Table III, all with the same MPPI local planner
(:mod:`fprepro.navigation.mppi`) on the egocentric map's occupancy:

- ``ours`` -- the hierarchical graph ``H`` (III-D), augmented with every waypoint subgraph, and the
  weighted A* on it (:class:`~fprepro.navigation.planner.WeightedGraphPlanner`);
- ``fp-nodes`` -- *F Node Only*: the same weighted A* on the floorplan layer alone (no augmentation);
- ``fp-grid`` -- *Floorplan Grid*: 8-connected A* on the floorplan image inflated by the robot radius;
- ``slam`` -- *SLAM*: A* on a 2-D occupancy grid built online from the LiDAR (empty at the start,
  unknown cells optimistic), inflated by the robot radius.

Frames: MPPI runs in the egocentric map's frame (metres; the odometry frame, or with ``robot.toml
[navigation] map_frame = "localized"`` the odometry corrected by the localizer's estimate,
:mod:`fprepro.perception.pipeline`; ``result.odom`` is the pose in it); global plans are made in the
floorplan frame (pixels; the SLAM grid in the map's frame) and moved with the similarity
:func:`fprepro.geometry.odometry_to_floorplan` built from the pose source's pose and scale.  A global
replan happens every ``replan_period`` seconds and, for the graph methods, as soon as the next node of
the path becomes a floorplan node.  The pose source (truth handed over by the evaluator, or the robot's own
localization) is the caller's; the agent never reads ground truth itself.

The paper's planner and the kit's extensions of it (:class:`PlannerOptions`, one named switch each;
presets :data:`PLANNER_PRESETS` ``paper`` and ``kit``):

- ``follow_gvd_polylines`` -- a graph path follows each floorplan edge's GVD polyline (kit); off, the
  edges of ``H`` are straight segments between nodes, as the paper's A* path is (III-E);
- ``prune_blocked_edges`` -- edges of ``H`` the egocentric map shows blocked are dropped or charged
  (kit, :meth:`HierarchicalGraph.remove_blocked_edges`); off, the paper's ``H`` (occupied nodes removed only);
- ``hysteresis`` -- a new graph path replaces the current one only when ``SWITCH_GAIN`` cheaper (kit);
- ``stall_recovery`` -- when the robot has driven less than 0.15 m in 4 s it backs up for 1.5 s, marks
  the graph edge it was on ``blocked`` and replans (kit, like nav2's behaviour tree; every method);
- ``stop_distance`` -- the robot stops at ``stop_distance`` from the goal by its own estimate (kit);
  off, at ``goal_tolerance``, the success radius;
- ``goal_component_start`` -- when A* from the nearest node finds nothing, start from the nearest node
  connected to the goal (kit);
- ``relaxed_inflation`` -- the SLAM grid is searched once more with half the inflation when the full
  one finds no path (kit);
- ``local_detour`` -- where the global path just ahead runs through something the egocentric map shows
  (furniture across a floorplan edge), A* on that map finds the way round and MPPI follows it
  (kit, :func:`fprepro.navigation.grid.local_detour`; every method);
- ``pose_gate`` -- the pose source's map from odometry to the floorplan is held while it jumps by more than
  ``POSE_JUMP_M`` from one frame to the next, for at most ``POSE_JUMP_FRAMES`` frames (a jump that persists
  is a relocalization and is taken); with the robot's own localization a single frame's estimate now and then
  lands a metre off and springs back, and every such frame moved the goal, the plan and the waypoint nodes
  it added (kit; no effect with the true pose, which never jumps);
- ``surface_clearance`` -- MPPI and the local detour measure clearance on the egocentric map's surface
  sub-cells near the robot (``robot.toml [perception] surface_subcells``,
  :meth:`fprepro.perception.occupancy.FlatMap.obstacle_grid`), and MPPI's collision radius is the robot's plus
  half a sub-cell, not half a map cell (kit; every method; without sub-cells in the map it changes nothing).
  Between 0.1 m cell centres a 0.65 m corridor read 0.20 m of clearance, under the 0.25 m collision radius,
  and the robot stalled in it (docs/traces.md);
- ``progress_on_path`` -- where several of the path's first segments pass the robot about equally near
  (within ``PROGRESS_TOL`` of the nearest; a spur of ``H``: the path runs out to a node behind the robot and
  back past it), MPPI is fed the path from the furthest of them that the robot sees clear, not from the
  nearest (the graph methods; a grid path has no spurs); off, from the nearest, which on a spur alternates between
  the node behind and the way on at every frame and the robot dithers on the spot (traced on hm3d_9 with the
  estimated pose).  Off in both presets: measured on Table III's estimated-pose row (full, 3 seeds) it fixed that
  route but moved SR from 0.88 to 0.85 on average (hm3d_5 0.92 -> 1.00, hm3d_1 0.83 -> 0.67), no gain beyond the
  seeds' spread; ``PlannerOptions(progress_on_path=True)`` turns it on.

The paper gives the baselines A* on their grid (inflated by the robot radius) and nothing else.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import networkx as nx
import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, Similarity2D, odometry_to_floorplan
from fprepro.graph.hierarchical import FLOORPLAN, HierarchicalGraph
from fprepro.navigation.grid import GridPlanner, OccupancyGrid2D, inflate, local_detour
from fprepro.navigation.mppi import Mppi, MppiConfig, ObstacleField
from fprepro.navigation.planner import WeightedGraphPlanner
from fprepro.perception.occupancy import to_odom
from fprepro.perception.pipeline import PerceptionResult, jump_at
from fprepro.sensors import NavigationSpec, PointCloud

METHODS = ("ours", "fp-nodes", "fp-grid", "slam")
GRAPH_METHODS = ("ours", "fp-nodes")    # the methods whose global path runs over graph nodes


@dataclass(frozen=True)
class PlannerOptions:
    """The kit's extensions of the paper's global planner and agent (see the module docstring)."""

    follow_gvd_polylines: bool = True
    prune_blocked_edges: bool = True
    hysteresis: bool = True
    stall_recovery: bool = True
    stop_distance: bool = True
    goal_component_start: bool = True
    relaxed_inflation: bool = True
    local_detour: bool = True
    pose_gate: bool = True
    surface_clearance: bool = True
    progress_on_path: bool = False                # off in both presets (see the module docstring)


PLANNER_PRESETS = {"paper": PlannerOptions(**{f.name: False for f in fields(PlannerOptions)}),
                   "kit": PlannerOptions()}


def planner_options(preset: str, nav: NavigationSpec | None = None) -> PlannerOptions:
    """The options of preset ``paper`` or ``kit`` (kit: ``prune_blocked_edges`` as ``nav`` sets it,
    ``environment/robot.toml [navigation]``)."""
    if preset not in PLANNER_PRESETS:
        raise FpreproError(f"unknown planner preset {preset!r}; use {' or '.join(PLANNER_PRESETS)}")
    options = PLANNER_PRESETS[preset]
    if preset == "kit" and nav is not None:
        options = replace(options, prune_blocked_edges=nav.prune_blocked_edges)
    return options
SLAM_CELL_M = 0.1            # the SLAM baseline's grid cell (m), the egocentric map's
SLAM_EXTENT_M = 80.0         # its side (m), centred on the first pose: any of the kit's buildings fits
SWITCH_GAIN = 0.2             # a new graph path replaces the current one only if it is 20 % cheaper
NO_PATH_TURN = 0.3            # rad/s: turning on the spot while there is no path (or no scale estimate yet)
STALL_S, STALL_M = 4.0, 0.15  # stalled: less than STALL_M metres driven in the last STALL_S seconds
RECOVERY_V, RECOVERY_S = -0.15, 1.5   # the recovery every method shares: back up this fast (m/s) this long (s), replan
PROGRESS_TOL = 0.2            # m: progress_on_path, segments this much further than the nearest count as as near
DETOUR_HOLD_S = 1.0           # a local detour is followed this long before the path ahead is checked again
POSE_JUMP_M, POSE_JUMP_FRAMES = 0.3, 10   # pose_gate: a jump of the pose source this large is held this many frames


def _clear(a: np.ndarray, b: np.ndarray, field: ObstacleField, radius: float, step: float = 0.05) -> bool:
    """Whether the segment ``a -> b`` (metres) keeps ``radius`` clearance in ``field``."""
    n = int(np.ceil(np.hypot(*(b - a)) / step)) + 1
    return bool(field.distance(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)).min() >= radius)


def along_edges(g: nx.Graph, nodes: list, follow_polylines: bool = True) -> tuple[np.ndarray, list]:
    """The points (px) of a node path with the layer of each point (None for the points inside a polyline:
    they are not nodes).  With ``follow_polylines`` (kit) the path follows each floorplan edge's GVD
    polyline (the FTG's edges are GVD curves, the line of greatest clearance; their chords cut corners);
    without (the paper), it is the nodes joined by straight segments."""
    pts, layers = [_node_xy(g, nodes[0])], [g.nodes[nodes[0]]["layer"]]
    for u, v in zip(nodes[:-1], nodes[1:]):
        line = g.edges[u, v].get("polyline") if follow_polylines else None
        if line is not None and len(line) > 2:
            line = np.asarray(line, float)
            if np.hypot(*(line[0] - _node_xy(g, u))) > np.hypot(*(line[-1] - _node_xy(g, u))):
                line = line[::-1]
            inner = line[1:-1][::max(1, len(line) // 20)]      # at most ~20 points per edge
            pts += list(inner)
            layers += [None] * len(inner)
        pts.append(_node_xy(g, v))
        layers.append(g.nodes[v]["layer"])
    return np.array(pts, float), layers


def _node_xy(g: nx.Graph, n) -> np.ndarray:
    return np.array([g.nodes[n]["x"], g.nodes[n]["y"]], float)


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
    options: PlannerOptions = field(default_factory=PlannerOptions)
    graph: HierarchicalGraph = field(init=False)
    slam: OccupancyGrid2D | None = field(init=False, default=None)
    path_odom: np.ndarray | None = field(init=False, default=None)
    path_nodes: list = field(init=False, default_factory=list)
    last_plan_t: float = field(init=False, default=-np.inf)
    plans: int = field(init=False, default=0)
    plan_failures: int = field(init=False, default=0)
    recoveries: int = field(init=False, default=0)
    _track: list = field(init=False, default_factory=list, repr=False)    # (t, x, y) odometry, the stall window
    _recover_until: float = field(init=False, default=-np.inf, repr=False)
    _next_floorplan: object = field(init=False, default=None, repr=False)  # the floorplan node that last triggered a replan
    _node_ids: list = field(init=False, default_factory=list, repr=False)  # the current graph path's node ids
    _fixed: WeightedGraphPlanner | GridPlanner | None = field(init=False, default=None, repr=False)
    _fixed_ppm: float | None = field(init=False, default=None, repr=False)    # the scale _fixed was made at
    _detour: tuple | None = field(init=False, default=None, repr=False)       # (plans, t, path): the local detour held
    _to_fp: Similarity2D | None = field(init=False, default=None, repr=False)  # pose_gate: the odometry -> floorplan map taken
    _held: int = field(init=False, default=0, repr=False)                     # pose_gate: frames the last jump was held

    def __post_init__(self):
        if self.method not in METHODS:
            raise FpreproError(f"unknown navigation method {self.method!r}; use {', '.join(METHODS)}")
        self.graph = HierarchicalGraph.from_ftg(self.ftg)

    @classmethod
    def for_environment(cls, method: str, ftg: nx.Graph, floorplan_free: np.ndarray, env, seed: int = 0,
                        mppi: MppiConfig | None = None, preset: str = "kit") -> "NavigationAgent":
        """From anything with ``navigation`` and ``robot`` specs (e.g. :class:`fprepro.sim.config.Environment`),
        with the planner preset ``preset`` (``paper`` or ``kit``, :func:`planner_options`)."""
        r = env.robot
        options = planner_options(preset, env.navigation)
        config = mppi or env.mppi
        p = getattr(env, "perception", None)
        if options.surface_clearance and p is not None and p.surface_subcells > 1:    # half a sub-cell, not a cell
            config = replace(config, robot_radius=config.robot_radius - 0.5 * p.cell * (1 - 1 / p.surface_subcells))
        return cls(method, ftg, floorplan_free, env.navigation, r.radius, (r.floor_clearance, r.height),
                   Mppi(config, np.random.default_rng([seed, 23])), options)

    # -- global planning
    def _graph_planner(self) -> WeightedGraphPlanner:
        """Ours: a planner on ``H`` as it is now; F Node Only: one planner on the fixed floorplan layer."""
        if self.method == "ours":
            return WeightedGraphPlanner(self.graph.graph, self.nav.floorplan_weight)
        if self._fixed is None:
            self._fixed = WeightedGraphPlanner(self.graph.floorplan_layer(), self.nav.floorplan_weight)
        return self._fixed

    def _graph_plan(self, pose_px: Pose2D, goal_px: np.ndarray) -> tuple[np.ndarray | None, list]:
        """A* on the method's graph; the current path is kept unless the new one is clearly cheaper
        (``SWITCH_GAIN``) or the current one lost an edge or had one marked blocked (hysteresis: two
        near-equal routes round an obstacle otherwise alternate at every replan and the robot dithers)."""
        planner = self._graph_planner()
        g = planner.graph
        here = np.array([pose_px.x, pose_px.y])
        nodes = planner.node_path(here, goal_px)
        if nodes is None and self.options.goal_component_start:
            nodes = planner.node_path(here, goal_px, within_goal_component=True)
        if nodes is None:
            return None, []
        if self._node_ids and self.options.hysteresis:
            rest = self._node_ids[self._node_index(here, g):]
            if planner.path_cost(here, rest) <= planner.path_cost(here, nodes) / (1.0 - SWITCH_GAIN):
                nodes = rest
        self._node_ids = list(nodes)
        xy, layers = along_edges(g, nodes, self.options.follow_gvd_polylines)
        return np.vstack([xy, goal_px[None]]), layers

    def _block_current_edge(self, here: np.ndarray) -> None:
        """After a stall, mark the graph edge the robot was driving along ``blocked`` (graph methods)."""
        if self.method not in GRAPH_METHODS or len(self._node_ids) < 2:
            self._node_ids = []
            return
        g = self._graph_planner().graph
        i = min(self._node_index(here, g), len(self._node_ids) - 2)
        u, v = self._node_ids[i], self._node_ids[i + 1]
        if g.has_edge(u, v):
            g.edges[u, v]["blocked"] = True
        self._node_ids = []

    def _node_index(self, here: np.ndarray, g: nx.Graph) -> int:
        """The index in the current node path of the node nearest ``here`` (px) among those still in ``g``."""
        d = [np.hypot(g.nodes[n]["x"] - here[0], g.nodes[n]["y"] - here[1]) if n in g else np.inf
             for n in self._node_ids]
        return int(np.argmin(d))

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
        radii = (self.robot_radius_m, 0.5 * self.robot_radius_m) if self.options.relaxed_inflation else (self.robot_radius_m,)
        for radius in radii:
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
        if self.method in GRAPH_METHODS:
            path_px, self.path_nodes = self._graph_plan(pose_px, goal_px)
        elif self.method == "fp-grid":
            path_px = self._grid_plan(pose_px, goal_px, to_fp.scale)
        else:
            path_px = None
            path = self._slam_plan(odom, to_fp.inverse().apply(goal_px[None])[0])
        if self.method != "slam":
            path = None if path_px is None else to_fp.inverse().apply(path_px)
        self.path_odom = path

    def _next_floorplan_node(self, odom: Pose2D):
        """The index of the path's next point (the first not yet reached) when it is a floorplan node, else None."""
        if not self.path_nodes or self.path_odom is None:
            return None
        d = np.hypot(*(self.path_odom[:len(self.path_nodes)] - [odom.x, odom.y]).T)
        i = int(np.argmin(d))
        nxt = min(i + 1, len(self.path_nodes) - 1) if d[i] < self.nav.goal_tolerance else i
        return tuple(np.round(self.path_odom[nxt], 2)) if self.path_nodes[nxt] == FLOORPLAN else None

    def _should_replan(self, t: float, odom: Pose2D) -> bool:
        """III-E: every ``replan_period`` seconds, and when the next node becomes a floorplan node (once per
        such node: replanning at every frame while it stays next only makes the path flicker)."""
        if t - self.last_plan_t <= 0.45:
            return False
        nxt = self._next_floorplan_node(odom)
        new_floorplan = nxt is not None and nxt != self._next_floorplan
        if nxt is not None:
            self._next_floorplan = nxt
        return self.path_odom is None or t - self.last_plan_t >= self.nav.replan_period or new_floorplan

    def _stalled(self, t: float, odom: Pose2D) -> bool:
        """Whether the robot moved less than ``STALL_M`` over the last ``STALL_S`` seconds."""
        self._track.append((t, odom.x, odom.y))
        while self._track and self._track[0][0] < t - STALL_S:
            self._track.pop(0)
        t0, x0, y0 = self._track[0]
        return t - t0 >= STALL_S - 0.15 and np.hypot(odom.x - x0, odom.y - y0) < STALL_M

    def reset_route(self) -> None:
        """Forget the path, the stall window and MPPI's nominal sequence (the maps persist)."""
        self.path_odom, self.path_nodes, self.last_plan_t = None, [], -np.inf
        self._track, self._recover_until, self._next_floorplan, self._node_ids = [], -np.inf, None, []
        self._detour, self._to_fp, self._held = None, None, 0
        self.mppi.reset()

    # -- one frame
    def update_maps(self, result: PerceptionResult, cloud: PointCloud, to_fp: Similarity2D) -> None:
        """Grow ``H`` (ours) or the SLAM grid (slam) with this frame's perception."""
        if self.method == "ours" and result.waypoints is not None and len(result.waypoints):
            clearance = self.robot_radius_m if self.options.prune_blocked_edges else 0.0
            self.graph.augment(result.waypoints.graph, to_fp, self.nav.d_min, result.flat, clearance)
        if self.method == "slam":
            odom = result.odom
            if self.slam is None:
                n = int(round(SLAM_EXTENT_M / SLAM_CELL_M))
                half = SLAM_EXTENT_M / 2.0
                self.slam = OccupancyGrid2D((n, n), (odom.x - half, odom.y - half), SLAM_CELL_M)
            p = to_odom(cloud, odom)
            band = (p[:, 2] >= self.band[0]) & (p[:, 2] <= self.band[1])
            self.slam.update(np.array([odom.x, odom.y]), p[band, :2])

    def step(self, t: float, result: PerceptionResult, cloud: PointCloud, pose_px: Pose2D,
             pixels_per_meter: float | None, goal_px: np.ndarray) -> tuple[float, float, bool]:
        """``(v, omega, arrived)`` for time ``t`` (s), this frame's perception and the pose source's pose
        (floorplan pixels) and scale (pixels per metre; None while a localizer has no estimate yet)."""
        if pixels_per_meter is None:                   # the localizer has no scale yet: look round on the spot
            return 0.0, NO_PATH_TURN, False
        odom = result.odom
        to_fp = odometry_to_floorplan(odom, pose_px, pixels_per_meter)
        if self.options.pose_gate:
            to_fp = self._gated(to_fp, odom)
        goal_odom = to_fp.inverse().apply(np.asarray(goal_px, float)[None])[0]
        stop = self.nav.stop_distance if self.options.stop_distance else self.nav.goal_tolerance
        if np.hypot(goal_odom[0] - odom.x, goal_odom[1] - odom.y) < stop:
            return 0.0, 0.0, True
        self.update_maps(result, cloud, to_fp)
        if t < self._recover_until:
            return RECOVERY_V, 0.0, False
        if self.options.stall_recovery and self._stalled(t, odom):    # pressed against something MPPI sees no way past
            self.recoveries += 1
            self._block_current_edge(np.array([pose_px.x, pose_px.y]))
            self._recover_until, self._track, self.path_odom = t + RECOVERY_S, [], None
            self.mppi.reset()
            return RECOVERY_V, 0.0, False
        if self._should_replan(t, odom):
            self.replan(t, odom, to_fp, np.asarray(goal_px, float))
        if self.path_odom is None:
            return 0.0, NO_PATH_TURN, False            # no path: turn on the spot, look around, replan
        f = result.flat
        xy = np.array([odom.x, odom.y])
        if self.options.surface_clearance:
            occupied, origin, cell, free = f.obstacle_grid(xy)
        else:
            occupied, origin, cell, free = f.occupied, f.origin, f.cell, f.free
        field = ObstacleField(occupied, origin, cell, self.mppi.config.kernel)
        v, w = self.mppi.command(odom.as_array(), self._ahead(t, xy, field, free), field)
        return v, w, False

    def _gated(self, to_fp: Similarity2D, odom: Pose2D) -> Similarity2D:
        """``pose_gate``: the map taken last frame while the new one moves the robot or a point 2 m ahead of it
        by more than ``POSE_JUMP_M`` (for at most ``POSE_JUMP_FRAMES`` frames in a row), else the new one."""
        if self._to_fp is not None and self._held < POSE_JUMP_FRAMES:
            if jump_at(to_fp, self._to_fp, odom) / to_fp.scale > POSE_JUMP_M:
                self._held += 1
                return self._to_fp
        self._to_fp, self._held = to_fp, 0
        return to_fp

    def _ahead(self, t: float, xy: np.ndarray, field: ObstacleField, seen_free: np.ndarray) -> np.ndarray:
        """The path MPPI follows: :meth:`path_ahead`, or with ``local_detour`` the way round what blocks it
        (a detour, or the finding that there is none, is held ``DETOUR_HOLD_S`` or until the next global plan,
        then the path ahead is checked again)."""
        if not self.options.local_detour:
            return self.path_ahead(xy, field)
        held = self._detour
        if held is not None and held[0] == self.plans and t - held[1] < DETOUR_HOLD_S:
            return self.path_ahead(xy, field, held[2])           # held[2] None: the global path (none found)
        ahead = self.path_ahead(xy, field)
        way = local_detour(ahead, field, seen_free, self.robot_radius_m)
        self._detour = (self.plans, t, way)
        return ahead if way is None else way

    def path_ahead(self, xy: np.ndarray, field: ObstacleField, path: np.ndarray | None = None,
                   segments: int = 10) -> np.ndarray:
        """The global path (or ``path``) from the robot at ``xy`` (odometry metres) on, for MPPI.

        A graph path starts at the node nearest the robot, which is often behind it (and an interlayer
        edge can put two nodes a few centimetres apart there); MPPI would first drive back to it.  The
        robot is projected on the path's first ``segments`` segments; the path continues from the end of
        the nearest segment when the straight line to that point is clear by the robot radius in the
        egocentric map, else from the robot's foot point on that segment (not from the segment's start:
        a long edge whose end is hidden behind clutter would send the robot back to the node behind it,
        and with every replan to the next node further back -- traced on hm3d_9 with the estimated pose)."""
        p = self.path_odom if path is None else path
        n = min(len(p) - 1, segments)
        if n < 1:
            return np.vstack([xy, p])
        a, ab = p[:n], p[1:n + 1] - p[:n]
        t = np.clip(np.einsum("ij,ij->i", xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
        foot = a + t[:, None] * ab
        d = np.hypot(*(foot - xy).T)
        k = int(np.argmin(d))
        if self.options.progress_on_path and self.method in GRAPH_METHODS:
            for j in np.flatnonzero((d <= d[k] + PROGRESS_TOL) & (np.arange(n) > k))[::-1]:
                if _clear(xy, p[j + 1], field, self.robot_radius_m):
                    return np.vstack([xy, p[j + 1:]])
        if _clear(xy, p[k + 1], field, self.robot_radius_m):
            return np.vstack([xy, p[k + 1:]])
        return np.vstack([xy, foot[k], p[k + 1:]])
