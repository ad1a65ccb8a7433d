"""Recorded runs, the kit's "bag" (paper IV-B.2): a route driven once, replayed by every localization method.

A route (floorplan pixels, declared per evaluation scene in ``environment/scenes.toml`` as ``route``,
or generated through far-apart FTG nodes for any other plan) is driven once per (scene, route, seed)
by the simulator's scripted driver in the cluttered world, one LiDAR frame per 0.1 s.  Two streams
are stored apart:

- :class:`RobotStream` -- what the robot side may read: per frame the outer boundary (III-B.2; by the
  robot's ``[perception] boundary_estimator`` and, beside it, by the paper's largest distance), the
  raw horizontal slice as a 2-D laser scan (metres, sensor frame, 360 beams), the noisy odometry
  increment (metres, radians, in the previous odometry pose's frame) and the time stamp;
- :class:`TruthStream` -- the evaluator's: true poses (world metres), the true metres per pixel (the mean of
  the x and y scales of an as-built world) and ``frame``, the world's drawing -> world map
  (:class:`~fprepro.geometry.FloorplanToWorld`: the affine part of the as-built perturbation, which is how
  every method's estimate, in drawing pixels, is compared with the truth).

Every method replays the same frames, so Table II compares methods on identical data, and a method
reruns in seconds.  Recordings are cached under ``FPREPRO_CACHE/recordings`` by a key of the config
and the version of the code that produced them (:func:`fprepro.paths.code_version`).
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import networkx as nx
import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.raycast import virtual_ranges
from fprepro.floorplan.io import Floorplan
from fprepro.floorplan import cleanup, io as floorplan_io, line_drawing, raycast
from fprepro.floorplan.sources import open_floorplan, source_file
from fprepro.geometry import FloorplanToWorld, Pose2D
from fprepro.perception import boundary as boundary_module, kernels as perception_kernels
from fprepro.perception.boundary import outer_boundary_of, raw_slice
from fprepro.paths import REPO, cache_dir, code_version, config_hash, entry_lock, file_sha256, versioned_name
from fprepro.scan import Scan
from fprepro.sensors import OdometryIncrement
from fprepro.sim import driver, lidar, lidar_walls, robot, simulation, world
from fprepro.sim.config import EXACT, AsBuiltSpec, ClutterSpec, Environment, load_environment
from fprepro.sim.driver import PathFollower, route
from fprepro.sim.simulation import make_simulation
from fprepro.sim.world import configuration_space

DRIVER_LOOKAHEAD_M = 0.35      # the scripted driver's pure-pursuit lookahead (corners of 1 m doors)
KIDNAP_MIN_M = 4.0             # a kidnapping moves the robot at least this far (straight line)
BUILDING_SCALE_EVERY = 10     # Recording.building_scale: every 10th frame's true pose (1 s apart)
BUILDING_SCALE_BEAMS = 120
# the code a recording is made with (its cache key): the simulator, the LiDAR's backends and the raster cast they
# share, the robot-side boundary and raw slice recorded with each frame and their kernels, the plan's loading
RECORDING_SOURCES = (boundary_module, perception_kernels, driver, lidar, lidar_walls, raycast, robot, simulation,
                     world, cleanup, line_drawing, floorplan_io)


@dataclass(frozen=True)
class RouteSpec:
    """What is driven: a plan at a true scale, its clutter, the route's places (pixels), frames, seed."""

    name: str
    source: str                          # the floorplan (fprepro.floorplan.sources.open_floorplan)
    places_px: tuple[tuple[float, float], ...]
    meters_per_pixel: float
    clutter: ClutterSpec
    seed: int = 0
    max_frames: int = 800
    wall_height: float = 2.6
    odometry_scale: float = 1.0          # multiplies alpha1..alpha4 (the office stand-in uses 3)
    kidnap_at_s: float | None = None     # teleport the robot ahead along its route at this time (no odometry)
    asbuilt: AsBuiltSpec = EXACT         # the building against its drawing (fprepro.sim.world.as_built_free)


@dataclass
class RobotStream:
    """Per frame, robot side: outer boundary and raw slice (metres, sensor frame), odometry increment, stamp."""

    stamps: np.ndarray          # (n,) s
    outer: np.ndarray           # (n, beams) m
    outer_hit: np.ndarray       # (n, beams) bool
    slice: np.ndarray           # (n, beams) m
    slice_hit: np.ndarray       # (n, beams) bool
    odometry: np.ndarray        # (n, 3) dx, dy (m), dtheta (rad) in the previous odometry frame
    max_range: float
    outer_max: np.ndarray | None = None       # (n, beams) m: the paper's outer boundary (largest distance per bin)
    outer_max_hit: np.ndarray | None = None   # (n, beams) bool

    def __len__(self) -> int:
        return int(self.stamps.size)

    def outer_scan(self, i: int, paper_boundary: bool = False) -> Scan:
        """Frame ``i``'s outer boundary: the robot's (``boundary_estimator``), or the paper's maximum."""
        r, hit = (self.outer_max, self.outer_max_hit) if paper_boundary else (self.outer, self.outer_hit)
        return Scan(r[i].astype(np.float64), self.max_range, "m", 0.0, hit[i])

    def slice_scan(self, i: int) -> Scan:
        return Scan(self.slice[i].astype(np.float64), self.max_range, "m", 0.0, self.slice_hit[i])

    def increment(self, i: int) -> OdometryIncrement:
        """Odometry into frame ``i``; frame 0's is zero (every method starts at frame 0's pose)."""
        return OdometryIncrement(Pose2D(*map(float, self.odometry[i])) if i else Pose2D(0.0, 0.0, 0.0))


@dataclass
class TruthStream:
    """Evaluator side: true poses ``(n, 3)`` in world metres and radians, the true (mean) metres per pixel and
    the drawing -> world map (``frame``; default: the exact extrusion at ``meters_per_pixel``)."""

    poses_m: np.ndarray
    meters_per_pixel: float
    kidnap_frame: int | None = None      # first frame after the teleport (None: not kidnapped)
    frame: FloorplanToWorld | None = None

    def __post_init__(self):
        if self.frame is None:
            self.frame = FloorplanToWorld(self.meters_per_pixel, self.meters_per_pixel)

    def poses_px(self) -> np.ndarray:
        """The true poses in the drawing's pixels ``(n, 3)``."""
        return self.frame.poses_to_floorplan_px(self.poses_m)


@dataclass
class Recording:
    spec: RouteSpec
    robot: RobotStream
    truth: TruthStream
    key: str
    _building_scale: float | None = field(default=None, repr=False, compare=False)

    @property
    def route_m(self) -> float:
        """Length of the driven path (true, metres)."""
        return float(np.hypot(*np.diff(self.truth.poses_m[:, :2], axis=0).T).sum())

    def building_scale(self, every: int = BUILDING_SCALE_EVERY, beams: int = BUILDING_SCALE_BEAMS) -> float:
        """The metres per drawing pixel the building shows along this route (evaluator side; computed once).

        At the true pose of every ``every``-th frame: the building's own virtual scan (its as-built walls on
        the world grid, :func:`fprepro.sim.world.as_built_free`, no furniture) against the drawing's at the
        same pose mapped by ``truth.frame``; the mean over all beams where both hit a wall within the
        LiDAR's range of their ratio, metres to drawing pixels (trimmed by a tenth each side).  In an exact world it is the true scale to
        within the raycast's pixel; in an as-built world it is the one scale a similarity fit of what this
        route sees can reach: the aspect-ratio error and the local wall shifts are both in it, so
        ``scale_estimate / building_scale - 1`` is the estimator's own error."""
        if self._building_scale is None:
            self._building_scale = building_scale_along(_plan(self.spec), self.spec.asbuilt,
                                                        self.truth.meters_per_pixel, self.truth.poses_m[::every],
                                                        self.robot.max_range, beams)
        return self._building_scale


def _source_digest(source: str) -> str | None:
    """The SHA-256 of a user's image file (so an edited plan is never replayed from a stale recording)."""
    path = Path(source_file(source))                  # raw:, line:, solid: read the same file
    return file_sha256(path) if path.is_file() else None


def recording_version() -> str:
    """The version of the code that records a route (:func:`fprepro.paths.code_version`): in every
    recording's key, and leading its file name (:func:`fprepro.eval.cache.prune_cache` removes other versions')."""
    return code_version(*RECORDING_SOURCES, record_route, _record, route_start, route_follower, drive_path, kidnap_pose)


def recording_key(spec: RouteSpec, env: Environment) -> str:
    return config_hash({"kind": "recording-v1", "spec": asdict(spec), "file": _source_digest(spec.source),
                        "robot": asdict(env.robot),
                        "lidar": asdict(env.lidar), "odometry": asdict(env.odometry),
                        "perception": asdict(env.perception), "code": recording_version()})


def route_start(places_px) -> Pose2D:
    """Where a route starts (floorplan pixels): at its first place, heading to the second."""
    places = np.asarray(places_px, float)
    d = places[1] - places[0]
    return Pose2D(float(places[0, 0]), float(places[0, 1]), float(np.arctan2(d[1], d[0])))


def route_follower(sim, places_px, radius: float) -> PathFollower:
    """The scripted driver for a route: the collision-free path from the robot through the places after
    the first (world metres), followed with :data:`DRIVER_LOOKAHEAD_M`."""
    places_m = sim.world.frame.to_world_m(sim.world.snap_to_free(np.asarray(places_px, float)[1:], radius))
    return PathFollower(drive_path(sim, places_m, radius), lookahead=DRIVER_LOOKAHEAD_M)


def drive_path(sim, places_m: np.ndarray, radius: float) -> np.ndarray:
    """The driver's collision-free path (world metres) from the robot through every place in turn."""
    start = np.array([sim.robot.pose.x, sim.robot.pose.y])
    legs = [route(sim.world, tuple(a), tuple(b), radius) for a, b in zip(np.vstack([start, places_m[:-1]]), places_m)]
    return np.vstack(legs)


def record_route(spec: RouteSpec, env: Environment | None = None, cache: bool = True) -> Recording:
    """Drive ``spec`` once (or load it from the cache) and return both streams."""
    env = env or load_environment()
    key = recording_key(spec, env)
    path = cache_dir("recordings") / versioned_name(recording_version(), f"{spec.name.replace('/', '_')}-{key}.npz")
    if not cache:
        return _record(spec, env, key)
    try:
        return _load(path, spec, key)
    except FileNotFoundError:            # not recorded yet, or pruned since (another version's)
        pass
    with entry_lock(path):               # one recorder; processes beside it wait and load what it saved
        try:
            return _load(path, spec, key)
        except FileNotFoundError:
            rec = _record(spec, env, key)
            _save(path, rec)
            return rec


def _record(spec: RouteSpec, env: Environment, key: str) -> Recording:
    """Drive ``spec`` in its world: both streams (:func:`record_route` without the cache)."""
    if len(spec.places_px) < 2:
        raise FpreproError(f"{spec.name}: a route needs at least two places")
    if spec.odometry_scale != 1.0:
        env = replace(env, odometry=type(env.odometry)(*(spec.odometry_scale * a for a in asdict(env.odometry).values())))
    rows = {k: [] for k in ("stamps", "outer", "outer_hit", "slice", "slice_hit", "odometry", "truth", "outer_max",
                            "outer_max_hit")}
    p = env.perception
    with make_simulation(_plan(spec), spec.meters_per_pixel, route_start(spec.places_px), spec.clutter, spec.seed, env,
                         spec.wall_height, asbuilt=spec.asbuilt) as sim:
        follower = route_follower(sim, spec.places_px, env.robot.radius)
        sim.observe()                                   # frame 0 resets the odometry; it is not recorded
        blocked, kidnap_frame = False, None
        for frame in range(spec.max_frames):
            if spec.kidnap_at_s is not None and kidnap_frame is None and sim.time >= spec.kidnap_at_s:
                pose, follower.index = kidnap_pose(sim, follower.path, follower.index)
                sim.teleport(pose)
                kidnap_frame = frame
            v, w, done = follower.command(sim.robot.pose)
            if done:
                break
            # a driver that touched something turns on the spot towards its path before going on
            blocked = sim.command(0.0 if blocked else v, w).collided
            obs = sim.observe()
            ob, om = outer_boundary_of(obs.cloud, p), outer_boundary_of(obs.cloud, replace(p, boundary_estimator="max"))
            rs = raw_slice(obs.cloud, p.beams, p.slice_max_elevation_deg)
            d = obs.odometry.delta
            for k, val in (("stamps", obs.stamp), ("outer", ob.ranges), ("outer_hit", ob.hit), ("slice", rs.ranges),
                           ("slice_hit", rs.hit), ("odometry", (d.x, d.y, d.theta)),
                           ("truth", sim.robot.pose.as_array()), ("outer_max", om.ranges), ("outer_max_hit", om.hit)):
                rows[k].append(val)
        max_range, frame = float(env.lidar.max_range), sim.world.frame
    if len(rows["stamps"]) < 2:
        raise FpreproError(f"{spec.name}: the route gave fewer than two frames")
    if spec.kidnap_at_s is not None and kidnap_frame is None:
        raise FpreproError(f"{spec.name}: the route ends at {rows['stamps'][-1]:.1f} s, before the kidnapping at "
                           f"{spec.kidnap_at_s:g} s; choose an earlier --kidnap-at")
    rec = Recording(spec, RobotStream(np.array(rows["stamps"]), np.array(rows["outer"], np.float32),
                                      np.array(rows["outer_hit"]), np.array(rows["slice"], np.float32),
                                      np.array(rows["slice_hit"]), np.array(rows["odometry"]), max_range,
                                      np.array(rows["outer_max"], np.float32), np.array(rows["outer_max_hit"])),
                    TruthStream(np.array(rows["truth"]), spec.meters_per_pixel, kidnap_frame, frame), key)
    return rec


def building_scale_along(plan: Floorplan, asbuilt: AsBuiltSpec, meters_per_pixel: float, poses_m: np.ndarray,
                         max_range_m: float, beams: int = BUILDING_SCALE_BEAMS) -> float:
    """:meth:`Recording.building_scale` for ``plan`` built as ``asbuilt`` at ``meters_per_pixel`` (the mean
    scale), seen from the true poses ``poses_m`` (n, 3) (world metres); poses that fall inside a wall of
    the drawing or of the building (a shifted wall) are left out."""
    s = float(meters_per_pixel)
    building, frame = world.as_built_free(plan.free, s, asbuilt)
    drawn = frame.poses_to_floorplan_px(poses_m)
    in_building = poses_m[:, :2] / s                      # the world grid: cells of s metres from the origin
    ok = plan.is_free(drawn[:, 0], drawn[:, 1]) & Floorplan(building).is_free(in_building[:, 0], in_building[:, 1])
    if not ok.any():
        raise FpreproError(f"{plan.name}: no true pose of the route lies in free space of both the drawing and "
                           "the building; cannot measure the building's scale")
    r_drawn = virtual_ranges(plan.free, drawn[ok, :2], beams, max_range_m / s, headings=drawn[ok, 2])
    r_built = virtual_ranges(building, in_building[ok], beams, max_range_m / s, headings=poses_m[ok, 2]) * s
    hit = (r_drawn < 0.99 * max_range_m / s) & (r_built < 0.99 * max_range_m) & (r_drawn > 2.0)
    ratio = r_built[hit] / r_drawn[hit]
    ratio = np.sort(ratio[np.abs(ratio / s - 1.0) < 0.5])  # a beam past a door edge in one and not the other
    cut = len(ratio) // 10                                 # trimmed: the tenth each side (a median would lock
    return float(ratio[cut:len(ratio) - cut].mean()) if ratio.size else s   # onto the beams no shift reached)


def _plan(spec: RouteSpec) -> Floorplan:
    return open_floorplan(spec.source, base=REPO)


def _save(path, rec: Recording) -> None:
    r, t = rec.robot, rec.truth
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")   # one per process: sweep workers record in parallel
    np.savez_compressed(tmp, stamps=r.stamps, outer=r.outer, outer_hit=r.outer_hit, slice=r.slice,
                        slice_hit=r.slice_hit, odometry=r.odometry, max_range=r.max_range, outer_max=r.outer_max,
                        outer_max_hit=r.outer_max_hit,
                        truth=t.poses_m, meters_per_pixel=t.meters_per_pixel, frame=(t.frame.sx, t.frame.sy),
                        kidnap_frame=-1 if t.kidnap_frame is None else t.kidnap_frame)
    tmp.replace(path)


def _load(path, spec: RouteSpec, key: str) -> Recording:
    z = np.load(path)
    robot_stream = RobotStream(z["stamps"], z["outer"], z["outer_hit"], z["slice"], z["slice_hit"], z["odometry"],
                               float(z["max_range"]), z["outer_max"], z["outer_max_hit"])
    k = int(z["kidnap_frame"])
    frame = FloorplanToWorld(*map(float, z["frame"]))
    return Recording(spec, robot_stream, TruthStream(z["truth"], float(z["meters_per_pixel"]), None if k < 0 else k,
                                                     frame), key)


def kidnap_pose(sim, path_m: np.ndarray, index: int) -> tuple[Pose2D, int]:
    """Where a kidnapping puts the robot, and its index on the path: a collision-free point of its own
    path after ``index``, at least :data:`KIDNAP_MIN_M` away (straight line) and past 40 % of the path
    left, heading along the path."""
    p = np.array([sim.robot.pose.x, sim.robot.pose.y])
    i = int(index)
    ahead = path_m[i:]
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ahead, axis=0).T))])
    far = np.hypot(*(ahead - p).T) >= KIDNAP_MIN_M
    for j in np.flatnonzero(far & (along >= 0.4 * along[-1])).tolist() + np.flatnonzero(far).tolist():
        if j + 1 >= len(ahead):
            continue
        d = ahead[j + 1] - ahead[j]
        pose = Pose2D(float(ahead[j, 0]), float(ahead[j, 1]), float(np.arctan2(d[1], d[0])))
        if not sim.robot.collides(pose):
            return pose, i + j
    raise FpreproError(f"no kidnapping possible: the route left has no free point {KIDNAP_MIN_M:g} m away; "
                       "choose an earlier --kidnap-at")


def reachable_cells(sim, margin: float = 0.1) -> np.ndarray:
    """Drawing pixels where the robot fits with ``margin`` to spare, in the largest connected part of the
    building's cluttered free space (simulator truth: the route generator may use it, the robot may not)."""
    s = sim.world.meters_per_pixel
    cs = configuration_space(sim.world.free_with_clutter(), (sim.robot.spec.radius + margin) / s)
    labels, k = ndimage.label(cs)
    if k == 0:
        raise FpreproError(f"{sim.world.plan.name}: no route possible, no free space fits the robot")
    return sim.world.in_drawing(labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:])))


def generated_route(graph: nx.Graph, reachable: np.ndarray, places: int = 6, seed: int = 0) -> list[tuple[float, float]]:
    """A seeded route through ``places`` far-apart FTG nodes that the robot can reach (``reachable`` cells),
    chosen by farthest-point sampling from a random node and visited in nearest-neighbour order; pixels."""
    nodes = [n for n in graph.nodes if reachable[int(graph.nodes[n]["y"]), int(graph.nodes[n]["x"])]]
    if len(nodes) < 2:
        raise FpreproError("no route possible: fewer than two FTG nodes lie where the robot can drive")
    xy = np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in nodes])
    rng = np.random.default_rng(seed)
    chosen = [int(rng.integers(len(nodes)))]
    d = np.hypot(*(xy - xy[chosen[0]]).T)
    for _ in range(min(places, len(nodes)) - 1):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.hypot(*(xy - xy[i]).T))
    order, left = [chosen[0]], set(chosen[1:])
    while left:
        last = xy[order[-1]]
        nxt = min(left, key=lambda i: np.hypot(*(xy[i] - last)))
        order.append(nxt)
        left.remove(nxt)
    return [tuple(map(float, xy[i])) for i in order]



def user_route_spec(floorplan: str, meters_per_pixel: float, seed: int, frames: int, env: Environment | None = None,
                    kidnap_at_s: float | None = None) -> RouteSpec:
    """A seeded route through six far-apart reachable FTG nodes of a user's floorplan, in a world cluttered
    with the default clutter (seed ``seed``) at the true scale ``meters_per_pixel``."""
    env = env or load_environment()
    plan = open_floorplan(floorplan)
    clutter = replace(env.default_clutter, seed=int(seed))
    with make_simulation(plan, meters_per_pixel, None, clutter, seed, env) as sim:
        reach = reachable_cells(sim)
    places = generated_route(interpret(plan).graph, reach, 6, seed)
    source = str(Path(floorplan).resolve()) if Path(floorplan).exists() else floorplan
    return RouteSpec(f"user/{plan.name}", source, tuple(places), meters_per_pixel, clutter, seed, frames,
                     kidnap_at_s=kidnap_at_s)
