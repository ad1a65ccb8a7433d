"""Navigation episodes and Table III's metrics (paper IV-C): SR, SPL, SPL_first.

Per scene, point-goal routes (start and goal in floorplan pixels) are run in sequence in the cluttered
pybullet world; the method's map (``H`` or the SLAM grid) persists from route to route and is empty
before the first.  Each route: the robot is put at the start, heading to the goal; every LiDAR frame
perception steps, the agent (:class:`fprepro.navigation.agent.NavigationAgent`) plans and MPPI drives.

Pose source ``truth`` -- the paper's setting, ground-truth odometry: the evaluator hands the robot the
true odometry increments, its true pose in the floorplan frame and the true scale (a privilege, labelled
as such in Table III); in an as-built world (:func:`fprepro.sim.world.as_built_free`) that is the true
world pose mapped into the drawing by the world's affine map (``World.frame``) and the mean of its x and
y scales.  Pose source ``estimated`` -- beyond the paper, the whole scaleless system: noisy
odometry, and the pose and scale of the robot's own localizer (III-C, :class:`ScalelessLocalizer`); the
evaluator gives it only each route's start pose in floorplan pixels (the task's), never the scale.

Routes (:func:`scene_routes`): set ``paper`` (the default) is drawn the paper's way (IV-C: 8 chained routes
between FTG nodes the robot reaches, geodesic 5-12 m, seeded; ``environment/nav_routes_paper.toml`` from
``tools/write_nav_routes.py --paper``); set ``kit`` (``nav_routes`` in scenes.toml) keeps only routes drivable
with 0.15 m to spare at most 1.15x the geodesic.  Table III's rows (:data:`TABLE3_ROWS`) run every method
with the planner preset ``paper`` (as the paper describes it) and ``kit`` (with the kit's extensions).

Success: the robot stops within ``goal_tolerance`` (two robot radii) of the goal within a time budget of
``3 x`` the shortest path at ``v_max`` plus ``BUDGET_MARGIN_S``; a robot stuck against clutter fails by
timeout.  ``SPL = 1/N sum S_i l_i / max(p_i, l_i)`` with ``l_i`` the geodesic shortest path on the true
free space with clutter (the as-built building's, on the world grid; start and goal in drawing pixels
mapped there by ``World.frame``), eroded by the robot radius (``skimage.graph.MCP_Geometric``), and ``p_i`` the
driven path; ``SPL_first`` is the first route's.
"""
from __future__ import annotations

import json
import time
import tomllib
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.ndimage import label
from skimage.graph import MCP_Geometric

from fprepro.errors import FpreproError
from fprepro.floorplan.interpreter import InterpreterConfig, interpret
from fprepro.floorplan.sources import open_floorplan
from fprepro.geometry import Pose2D, Similarity2D, odometry_to_floorplan, relative_pose, wrap_angle
from fprepro.localization.encoder import load_encoder
from fprepro.localization.localizer import PreparedFloorplan, ScalelessLocalizer
from fprepro.navigation.agent import NavigationAgent
from fprepro.paths import DATA, ENVIRONMENT, REPO, write_table
from fprepro.perception.pipeline import Perception
from fprepro.sensors import Observation, OdometryIncrement
from fprepro.sim.config import Environment, load_environment
from fprepro.sim.simulation import make_simulation
from fprepro.sim.world import configuration_space
from fprepro.stages import SceneEncoder

BUDGET_FACTOR = 3.0
BUDGET_MARGIN_S = 20.0
WAYPOINT_EVERY = 5          # frames between waypoint subgraphs (2 Hz at the LiDAR's 10 Hz)


@dataclass
class RouteResult:
    success: bool
    path_m: float
    shortest_m: float
    time_s: float
    spl: float
    trajectory_px: np.ndarray
    replans: list = field(default_factory=list)     # (t, global path in true floorplan px) whenever a plan was made
    turn_deg_per_frame: float = 0.0                 # mean |heading change| per frame (true heading, degrees)
    recoveries: int = 0                             # stall recoveries (back up, block the edge, replan) on this route
    estimated: EstimatedPoseTrace | None = None     # estimated pose source only: what the robot believed, per frame

    def summary(self) -> dict:
        out = {"success": self.success, "path_m": round(self.path_m, 3), "shortest_m": round(self.shortest_m, 3),
               "spl": round(self.spl, 4), "time_s": round(self.time_s, 1),
               "turn_deg_per_frame": round(self.turn_deg_per_frame, 3), "recoveries": self.recoveries}
        if self.estimated is not None:
            out["pose_error_max_m"] = self.estimated.max_error_m
        return out


@dataclass
class EstimatedPoseTrace:
    """For ``--pose estimated``: the robot's own pose per frame (floorplan px, NaN before it has a scale), its
    error against the truth (m), and the egocentric map at the frame of the largest error with the maps
    from its frame into the floorplan by the robot's estimate and by the truth (evaluator side, for figures)."""

    pose_px: np.ndarray                             # (n, 3) x, y, theta
    error_m: np.ndarray                             # (n,) position error, NaN before a scale estimate
    period_s: float = 0.1                           # s between frames
    heading_error_deg: np.ndarray | None = None     # (n,) the estimate's heading error, NaN before a scale estimate
    odometry_drift_deg: np.ndarray | None = None    # (n,) the raw odometry's heading drift since the route's start
    worst_frame: int = -1
    worst_map: object = None                        # fprepro.perception.occupancy.FlatMap of that frame
    worst_to_fp_estimated: Similarity2D | None = None
    worst_to_fp_true: Similarity2D | None = None

    @property
    def max_error_m(self) -> float | None:
        """The largest position error (m; None: no frame had a scale estimate)."""
        e = self.error_m[np.isfinite(self.error_m)]
        return round(float(e.max()), 3) if len(e) else None


def spl(results: list[RouteResult]) -> float:
    """Success weighted by path length, ``1/N sum S_i l_i / max(p_i, l_i)``."""
    return float(np.mean([r.success * r.shortest_m / max(r.path_m, r.shortest_m) for r in results]))


def robot_cspace(sim, radius_m: float) -> np.ndarray:
    """The true free space with clutter, eroded by the robot radius (floorplan pixels; evaluator side)."""
    return configuration_space(sim.world.free_with_clutter(), radius_m / sim.world.meters_per_pixel)


def geodesic_m(cs: np.ndarray, start_px: np.ndarray, goal_px: np.ndarray, meters_per_pixel: float) -> float:
    """Shortest path (m) between two points (pixels) on the configuration space ``cs`` (:func:`robot_cspace`)."""
    (sc, sr), (gc, gr) = np.floor(start_px).astype(int), np.floor(goal_px).astype(int)
    if not (cs[sr, sc] and cs[gr, gc]):
        raise FpreproError(f"route {tuple(start_px)} -> {tuple(goal_px)} px: start or goal where the robot "
                           "does not fit (in a wall or in clutter)")
    mcp = MCP_Geometric(np.where(cs, 1.0, np.inf), fully_connected=True)
    costs, _ = mcp.find_costs([(sr, sc)], [(gr, gc)])
    if not np.isfinite(costs[gr, gc]):
        raise FpreproError(f"route {tuple(start_px)} -> {tuple(goal_px)} px: the goal cannot be reached")
    path = string_pulled(np.array(mcp.traceback((gr, gc)), float)[:, ::-1] + 0.5, cs)
    return float(np.hypot(*np.diff(path, axis=0).T).sum() * meters_per_pixel)


def _visible(a: np.ndarray, b: np.ndarray, free: np.ndarray) -> bool:
    """Whether the straight segment ``a -> b`` (pixels, x = col) stays on ``free`` cells."""
    n = int(np.ceil(np.hypot(*(b - a)) * 2)) + 2
    p = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    return bool(free[p[:, 1].astype(int), p[:, 0].astype(int)].all())


def blocked_segments(path_px: np.ndarray, free: np.ndarray) -> list[int]:
    """The indices ``i`` of the segments ``path_px[i] -> path_px[i + 1]`` (pixels) that leave ``free``
    (evaluator side: e.g. a straight edge of the paper's F Node Only through a wall corner)."""
    return [i for i in range(len(path_px) - 1) if not _visible(path_px[i], path_px[i + 1], free)]


def string_pulled(path: np.ndarray, free: np.ndarray) -> np.ndarray:
    """An 8-connected grid path shortened by line of sight (each point joined to the farthest point it
    sees), so its length approaches the continuous geodesic instead of overestimating it by up to 8 %."""
    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = i + 1
        while j + 1 < len(path) and _visible(path[i], path[j + 1], free):
            j += 1
        out.append(path[j])
        i = j
    return np.array(out)


POSE_SOURCES = ("truth", "estimated")


def run_route(sim, agent: NavigationAgent, env: Environment, start_px, goal_px, seed: int = 0,
              localizer: ScalelessLocalizer | None = None, step_times: list | None = None) -> RouteResult:
    """One point-goal route (see the module docstring).  Without ``localizer`` the pose source is the
    truth; with it, the robot's own localization: noisy odometry, and the pose and scale the localizer
    estimates from the outer boundary (it is told the route's start pose in floorplan pixels, as the task
    gives it, never the scale).  Success: the robot stopped and its *true* position is within the goal
    tolerance.  ``step_times`` (optional): receives ``time.perf_counter()`` at the start of every step
    (simulator and robot side; ``python -m fprepro bench sim``)."""
    mpp = sim.world.meters_per_pixel
    start_px, goal_px = np.asarray(start_px, float), np.asarray(goal_px, float)
    shortest = geodesic_m(robot_cspace(sim, env.robot.radius), *sim.world.grid_cells([start_px, goal_px]), mpp)
    heading = float(np.arctan2(goal_px[1] - start_px[1], goal_px[0] - start_px[0]))
    sim.teleport(sim.world.frame.pose_to_world_m(Pose2D(start_px[0], start_px[1], heading)))
    sim.observe()                                             # drop the odometry of the teleport
    perception = Perception.from_environment(env, noisy_odometry=localizer is not None)
    if localizer is None:
        perception.odom = sim.robot.pose                     # truth: odometry frame = world frame
    else:
        localizer.start_tracking(Pose2D(start_px[0], start_px[1], heading))
    agent.reset_route()
    budget = BUDGET_FACTOR * shortest / agent.mppi.config.v_max + BUDGET_MARGIN_S
    prev, t, driven, success, traj, replans = sim.robot.pose, 0.0, 0.0, False, [], []
    turned, recoveries, trace = 0.0, agent.recoveries, _Trace(sim.period) if localizer is not None else None
    for k in range(int(np.ceil(budget / sim.period))):
        if step_times is not None:
            step_times.append(time.perf_counter())
        obs = sim.observe()
        true = sim.robot.pose
        if localizer is None:
            obs = Observation(obs.cloud, OdometryIncrement(relative_pose(true, prev)), obs.stamp)
        result = perception.step(obs, waypoints=agent.method == "ours" and k % WAYPOINT_EVERY == 0)
        if localizer is None:
            pose_px, ppm = sim.world.frame.pose_to_floorplan_px(true), 1.0 / mpp    # truth: the mean scale
        else:
            est = localizer.step(result.outer_boundary, obs.odometry)
            pose_px, ppm = est.pose, est.pixels_per_meter
            perception.localize(pose_px, ppm)             # map_frame localized: the next frames placed through it
            trace.add(result, est, true, sim, mpp, perception.odom)
        plans = agent.plans
        v, w, arrived = agent.step(t, result, obs.cloud, pose_px, ppm, goal_px)
        traj.append(tuple(sim.world.frame.to_floorplan_px(true.xy)))
        if agent.plans != plans and agent.path_odom is not None:      # for figures: the plan in the true frame
            to_true = odometry_to_floorplan(result.odom, sim.world.frame.pose_to_floorplan_px(true), 1.0 / mpp)
            replans.append((t, to_true.apply(agent.path_odom)))
        if arrived:
            success = bool(np.hypot(*(true.xy - sim.world.frame.to_world_m(goal_px))) <= agent.nav.goal_tolerance)
            break
        sim.command(v, w)
        nxt = sim.robot.pose
        driven += float(np.hypot(nxt.x - true.x, nxt.y - true.y))
        turned += abs(float(wrap_angle(nxt.theta - true.theta)))
        prev, t = true, t + sim.period
    score = success * shortest / max(driven, shortest)
    return RouteResult(success, driven, shortest, t, score, np.array(traj), replans,
                       float(np.degrees(turned) / max(len(traj), 1)), agent.recoveries - recoveries,
                       None if trace is None else trace.done())


class _Trace:
    """Collects :class:`EstimatedPoseTrace` frame by frame (keeps only the worst frame's map)."""

    def __init__(self, period_s: float):
        self.period_s, self.poses, self.errors, self.worst = period_s, [], [], (-np.inf, -1, None, None, None)
        self.headings, self.drifts, self.first = [], [], None

    def add(self, result, est, true: Pose2D, sim, mpp: float, odom: Pose2D) -> None:
        if self.first is None:
            self.first = odom.theta - true.theta
        self.drifts.append(float(np.degrees(wrap_angle(odom.theta - true.theta - self.first))))
        if est.pixels_per_meter is None:
            self.poses.append((np.nan, np.nan, np.nan))
            self.errors.append(np.nan)
            self.headings.append(np.nan)
            return
        p = est.pose
        self.poses.append((p.x, p.y, p.theta))
        err = float(np.hypot(*(sim.world.frame.to_world_m(np.array([p.x, p.y])) - true.xy)))
        self.errors.append(err)
        self.headings.append(float(np.degrees(wrap_angle(p.theta - sim.world.frame.pose_to_floorplan_px(true).theta))))
        if err > self.worst[0]:
            to_true = odometry_to_floorplan(result.odom, sim.world.frame.pose_to_floorplan_px(true), 1.0 / mpp)
            to_est = odometry_to_floorplan(result.odom, p, est.pixels_per_meter)
            self.worst = (err, len(self.errors) - 1, result.flat, to_est, to_true)

    def done(self) -> EstimatedPoseTrace:
        _, k, flat, to_est, to_true = self.worst
        return EstimatedPoseTrace(np.array(self.poses, float).reshape(-1, 3), np.array(self.errors, float),
                                  self.period_s, np.array(self.headings, float), np.array(self.drifts, float),
                                  k, flat, to_est, to_true)


def run_episodes(scene: str, method: str, routes: list, seed: int = 0, env: Environment | None = None,
                 progress=None, pose: str = "truth", interpreter: InterpreterConfig | None = None,
                 encoder: SceneEncoder | None = None, prepared: PreparedFloorplan | None = None,
                 step_times: list | None = None, preset: str = "kit") -> list[RouteResult]:
    """``routes`` (``[(start_px, goal_px), ...]``) in sequence in ``scene``'s cluttered world, with the pose
    source ``pose`` (``truth`` or ``estimated``: the localization of III-C, one localizer for the whole
    sequence, so its scale estimate carries over from route to route).  ``interpreter`` and ``encoder``
    swap the FTG's making and the retrieval encoder (default: the kit's); ``prepared``: the plan's prepared
    floorplan for the localizer, when the caller has it already (a sweep builds it once per plan);
    ``step_times``: see :func:`run_route`; ``preset``: the planner's, ``paper`` or ``kit``
    (:func:`fprepro.navigation.agent.planner_options`)."""
    if pose not in POSE_SOURCES:
        raise FpreproError(f"unknown pose source {pose!r}; use {' or '.join(POSE_SOURCES)}")
    env = env or load_environment()
    sc = env.scene(scene)
    plan = open_floorplan(sc.source, base=REPO)
    it = interpret(plan, interpreter) if interpreter is not None else interpret(plan)
    agent = NavigationAgent.for_environment(method, it.graph, plan.free, env, seed, preset=preset)
    localizer = None
    if pose == "estimated":
        encoder = encoder if encoder is not None else load_encoder()
        if prepared is None:
            prepared = PreparedFloorplan.build(plan, encoder, interpretation=it)   # after H copied the FTG
        localizer = ScalelessLocalizer(prepared, encoder, np.random.default_rng([seed, 31]))
    out = []
    with make_simulation(plan, sc.true_meters_per_pixel, None, sc.clutter, seed, env, sc.wall_height,
                         asbuilt=sc.asbuilt) as sim:
        routes = sim.world.snap_to_free(np.reshape(routes, (-1, 2)), env.robot.radius).reshape(-1, 2, 2)  # as built
        for i, (start, goal) in enumerate(routes):
            out.append(run_route(sim, agent, env, start, goal, seed, localizer, step_times))
            if progress:
                progress(f"{scene} {method} ({pose} pose) route {i + 1}/{len(routes)}: {out[-1].summary()}")
    return out


PASSAGE_MARGIN_M = 0.15      # the kit's draw: a route's short way must stay drivable with this much room each side
DETOUR_LIMIT = 1.15          # ... and be at most this much longer than the geodesic the SPL is measured against


def generated_routes(sim, graph, n: int, seed: int = 0, min_m: float = 5.0, max_m: float = 12.0,
                     radius_m: float = 0.2, margin_m: float = PASSAGE_MARGIN_M,
                     detour_limit: float | None = DETOUR_LIMIT
                     ) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """``n`` point-goal routes chained through FTG nodes the robot can reach (each route starts where the
    last ended), every one with a geodesic length in ``[min_m, max_m]`` (pixels out; seeded).  The geodesic
    is measured on the configuration space of ``radius_m``; a route must also be drivable on that of
    ``radius_m + margin_m``.

    - The kit's draw (``detour_limit`` a number): that wider way is at most ``detour_limit`` times the
      geodesic (a shortest way through a gap the robot fits by a few centimetres is a test of the
      simulator's contact model, not of the planner).
    - The paper's draw (IV-C, ``detour_limit=None``): every goal of that length the robot reaches, however
      long the way it can drive; ``margin_m`` is then what the robot needs to see a passage as open (one
      cell of its egocentric map), not room to spare."""
    mpp = sim.world.meters_per_pixel
    cs, wide = robot_cspace(sim, radius_m), robot_cspace(sim, radius_m + margin_m)
    nodes = [n_ for n_ in graph.nodes if wide[int(graph.nodes[n_]["y"]), int(graph.nodes[n_]["x"])]]
    if len(nodes) < 2:
        raise FpreproError("no route possible: fewer than two FTG nodes lie where the robot can drive with room "
                           "to spare; is --meters-per-pixel right?")
    xy = np.array([[graph.nodes[k]["x"], graph.nodes[k]["y"]] for k in nodes], float) + 0.5
    rng = np.random.default_rng(seed)
    ok = wide[np.floor(xy[:, 1]).astype(int), np.floor(xy[:, 0]).astype(int)]    # the pixel geodesic_m checks
    if detour_limit is None:                                # the paper's draw: the nodes the robot reaches
        ok &= _in_largest_component(wide, xy)
    if ok.sum() < 2:
        raise FpreproError("no route possible: fewer than two FTG nodes lie where the robot can drive with room "
                           "to spare; is --meters-per-pixel right?")
    limit = np.inf if detour_limit is None else detour_limit
    i = rng.integers(len(xy))
    while not ok[i]:
        i = rng.integers(len(xy))
    here = xy[i]
    routes = []
    for _ in range(50 * n):
        if len(routes) == n:
            break
        cand = xy[rng.integers(len(xy))]
        d = np.hypot(*(cand - here)) * mpp
        if not min_m * 0.7 <= d <= max_m or _drawn(routes, here, cand):
            continue
        try:
            g = geodesic_m(cs, here, cand, mpp)
            ok = min_m <= g <= max_m and geodesic_m(wide, here, cand, mpp) <= limit * g
        except FpreproError:
            continue
        if ok:
            routes.append((tuple(map(float, here)), tuple(map(float, cand))))
            here = cand
    if len(routes) < n:
        raise FpreproError(f"only {len(routes)} of {n} routes of {min_m:g}-{max_m:g} m found on this floorplan")
    return routes


def _drawn(routes: list, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the route between ``a`` and ``b`` (either way) is among ``routes`` already."""
    pair = {tuple(map(float, a)), tuple(map(float, b))}
    return any({s, g} == pair for s, g in routes)


def _in_largest_component(cs: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Whether each point (px) lies in the connected part of ``cs`` that holds most of the points."""
    labels, _ = label(cs, structure=np.ones((3, 3), bool))
    own = labels[np.floor(xy[:, 1]).astype(int), np.floor(xy[:, 0]).astype(int)]
    counts = np.bincount(own[own > 0]) if (own > 0).any() else np.zeros(1, int)
    return (own > 0) & (own == int(np.argmax(counts)))


# ---------------------------------------------------------------------------- Table III

class Table3Row(NamedTuple):
    """A row of Table III: its label, the agent's method, the pose source, the planner preset
    (:data:`fprepro.navigation.agent.PLANNER_PRESETS`) and the paper's row it is compared with ("": none,
    a row beyond the paper)."""

    label: str
    method: str
    pose: str
    preset: str
    paper: str


# The one list of Table III's methods (the sweeps reuse it): the paper's planners as the paper describes them
# (straight edges of H, none of the kit's extensions; the baselines A* on their grid), then the kit's.
TABLE3_ROWS = (Table3Row("SLAM (paper)", "slam", "truth", "paper", "SLAM"),
               Table3Row("Floorplan Grid (paper)", "fp-grid", "truth", "paper", "Floorplan Grid"),
               Table3Row("F Node Only (paper)", "fp-nodes", "truth", "paper", "F Node Only"),
               Table3Row("Ours (paper)", "ours", "truth", "paper", "Ours (F + W Node)"),
               Table3Row("SLAM", "slam", "truth", "kit", "SLAM"),
               Table3Row("Floorplan Grid", "fp-grid", "truth", "kit", "Floorplan Grid"),
               Table3Row("F Node Only", "fp-nodes", "truth", "kit", "F Node Only"),
               Table3Row("Ours (F + W Node)", "ours", "truth", "kit", "Ours (F + W Node)"),
               Table3Row("Ours, estimated pose", "ours", "estimated", "kit", ""))


def table3_row(label: str) -> Table3Row:
    """The row of :data:`TABLE3_ROWS` labelled ``label``."""
    for row in TABLE3_ROWS:
        if row.label == label:
            return row
    raise FpreproError(f"no Table III row {label!r}; its rows: {', '.join(r.label for r in TABLE3_ROWS)}")
PROFILE_ROUTES = {"quick": 1, "full": 8}     # quick: a first look, the shortest route (scene_routes)
PROFILE_SCENES = {"quick": ("hm3d_1",), "full": None}      # None: every evaluation scene


def metrics(results: list[RouteResult]) -> dict:
    """SR, SPL and SPL_first of one method's routes on one scene."""
    return {"sr": float(np.mean([r.success for r in results])), "spl": spl(results), "spl_first": spl(results[:1]),
            "routes": [r.summary() for r in results]}


ROUTE_SETS = ("paper", "kit")
PAPER_ROUTES = ENVIRONMENT / "nav_routes_paper.toml"


def paper_routes(scene: str) -> list:
    """The scene's routes drawn the paper's way (IV-C: reachable goals, geodesic 5-12 m, no room-to-spare
    filter), from ``environment/nav_routes_paper.toml`` (``tools/write_nav_routes.py --paper``)."""
    table = tomllib.loads(PAPER_ROUTES.read_text()).get(scene, {})
    return [((float(a), float(b)), (float(c), float(d))) for a, b, c, d in table.get("nav_routes", [])]


def scene_routes(scene: str, profile: str, env: Environment, route_set: str = "paper") -> list:
    """The routes ``profile`` runs of ``scene``'s route set: ``paper`` (the default, the paper's draw,
    :func:`paper_routes`) or ``kit`` (``nav_routes`` in scenes.toml: drivable with room to spare).  ``full``:
    the first eight, chained; ``quick``: the set's shortest route (start to goal, straight), alone."""
    if route_set not in ROUTE_SETS:
        raise FpreproError(f"unknown route set {route_set!r}; use {' or '.join(ROUTE_SETS)}")
    routes = paper_routes(scene) if route_set == "paper" else list(env.scene(scene).nav_routes)
    if not routes:
        where = "environment/nav_routes_paper.toml (tools/write_nav_routes.py --paper)" if route_set == "paper" \
            else "nav_routes in scenes.toml"
        raise FpreproError(f"scene {scene} declares no {route_set} navigation routes; add them to {where}")
    if profile == "quick":          # a first look: the set's shortest route alone (its claims are not judged)
        return [min(routes, key=lambda r: float(np.hypot(r[1][0] - r[0][0], r[1][1] - r[0][1])))]
    return routes[:PROFILE_ROUTES[profile]]


def table3_markdown(table: dict) -> str:
    paper = json.loads((DATA / "paper_table3.json").read_text())
    cols = table["scenes"] + ["average"]
    head = "| method | " + " | ".join(f"{sc} SR | {sc} SPL | {sc} SPL_first" for sc in cols) + " |"
    lines = [head, "|---" * (3 * len(cols) + 1) + "|"]
    for row, paper_row in [(r.label, r.paper) for r in TABLE3_ROWS if r.label in table["rows"]]:
        values, cells = table["rows"][row], []
        for sc in cols:
            p = paper["rows"].get(paper_row, {}).get(paper["scene_map"].get(sc, sc), {})
            cells += [f"{values[sc][k]:.2f}" + (f" ± {values[sc][k + '_std']:.2f}" if table["seeds"] > 1 and
                                                 k + "_std" in values[sc] else "")
                      + (f" ({p[k]:.2f})" if k in p else "") for k in ("sr", "spl", "spl_first")]
        lines.append(f"| {row} | " + " | ".join(cells) + " |")
    lines += ["", f"Kit's value (± std over seeds when there are several; paper's value in brackets). Profile {table['profile']}, {table['seeds']} seed(s); "
                  f"{table['note']}. Success: stopped within 0.4 m of the goal within 3x the shortest path at v_max "
                  "+ 20 s; SPL against the geodesic on the true free space with clutter, eroded by the robot radius."]
    return "\n".join(lines)


def write_table3(table: dict) -> tuple:
    return write_table("table3", table, table3_markdown(table))
