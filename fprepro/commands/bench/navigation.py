"""Navigation benchmark (paper III-E, IV-C): the robot-side step of ours, and graph A* against grid A*.

Drives the first declared navigation route of a scene (hm3d_1 by default) for ``--frames`` LiDAR frames
with the whole scaleless system -- the robot's own localization as pose source (``--pose estimated``
of ``navigate``) -- and reports medians in milliseconds:

- ``step_ms``: everything the robot does in one frame: perception (egocentric map, the waypoint
  subgraph every 5th frame, the outer boundary), localization (III-C), the update of ``H`` (III-D.2),
  global planning when it replans (III-E), and MPPI;
- ``graph_update_ms``: one augmentation of ``H`` with a waypoint subgraph (frames that have one);
- ``plan_graph_ms``: one weighted A* on ``H`` (the agent's replans), and its peer ``plan_grid_ms``:
  the Floorplan Grid baseline's 8-connected A* on the inflated floorplan image, from the same pose to
  the same goal at the same scale, in the same run; ``grid_over_graph`` is their ratio;
- ``mppi_ms``: one MPPI command; ``perception_ms`` and ``localization_ms``: the two largest parts of a step.

Targets: ``grid_over_graph`` >= 10 (the paper's case for a sparse graph) and ``step_ms`` <= 33 ms on
2 cores (three times real time at the LiDAR's 10 Hz).
"""
from __future__ import annotations

import time
from functools import wraps

import numpy as np

STEP_TARGET_MS = 33.0
RATIO_TARGET = 10.0


def add_arguments(parser) -> None:
    parser.add_argument("--scene", default="hm3d_1", help="scene whose first navigation route is driven")
    parser.add_argument("--frames", type=int, default=150, help="frames timed (default 150; the first 5 warm up)")


def _timed(fn, into: list):
    """``fn`` that appends its wall time (ms) to ``into``."""
    @wraps(fn)
    def wrapper(*a, **kw):
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        into.append((time.perf_counter() - t0) * 1000)
        return out
    return wrapper


def run(args) -> dict:
    # heavy (torch, pybullet): loaded only when this benchmark runs
    import torch

    from fprepro.errors import FpreproError
    from fprepro.eval.navigation import WAYPOINT_EVERY
    from fprepro.floorplan.interpreter import interpret
    from fprepro.floorplan.sources import open_floorplan
    from fprepro.geometry import Pose2D, odometry_to_floorplan
    from fprepro.localization.encoder import load_encoder
    from fprepro.localization.localizer import PreparedFloorplan, ScalelessLocalizer
    from fprepro.navigation.agent import NavigationAgent
    from fprepro.paths import REPO
    from fprepro.perception.pipeline import Perception
    from fprepro.sim.config import load_environment
    from fprepro.sim.simulation import make_simulation
    if args.frames < 10:
        raise FpreproError(f"--frames must be at least 10, got {args.frames}")
    torch.set_num_threads(2)
    env = load_environment()
    sc = env.scene(args.scene)
    if not sc.nav_routes:
        raise FpreproError(f"scene {args.scene} declares no navigation routes (nav_routes in scenes.toml)")
    plan = open_floorplan(sc.source, base=REPO)
    it = interpret(plan)
    agent = NavigationAgent.for_environment("ours", it.graph, plan.free, env)
    grid = NavigationAgent.for_environment("fp-grid", it.graph, plan.free, env)     # the peer's planner
    encoder = load_encoder()
    loc = ScalelessLocalizer(PreparedFloorplan.build(plan, encoder, interpretation=it), encoder,
                             np.random.default_rng(0))
    t = {k: [] for k in ("perception", "localization", "graph_update", "plan_graph", "plan_grid", "mppi", "step")}
    agent.update_maps = _timed(agent.update_maps, [])          # all frames; kept below for waypoint frames
    update_all = agent.update_maps.__wrapped__
    graph_planner = agent._graph_plan
    agent.mppi.command = _timed(agent.mppi.command, t["mppi"])
    (sx, sy), goal = sc.nav_routes[0]
    goal = np.asarray(goal, float)
    mpp = sc.true_meters_per_pixel
    heading = float(np.arctan2(goal[1] - sy, goal[0] - sx))
    with make_simulation(plan, mpp, None, sc.clutter, 0, env, sc.wall_height) as sim:
        sim.teleport(Pose2D(sx * mpp, sy * mpp, heading))
        sim.observe()
        perception = Perception.from_environment(env)
        loc.start_tracking(Pose2D(sx, sy, heading))
        for k in range(args.frames):
            obs = sim.observe()
            waypoints = k % WAYPOINT_EVERY == 0
            t0 = time.perf_counter()
            result = perception.step(obs, waypoints=waypoints)
            t1 = time.perf_counter()
            est = loc.step(result.outer_boundary, obs.odometry)
            t["perception"].append((t1 - t0) * 1000)
            t["localization"].append((time.perf_counter() - t1) * 1000)
            agent.update_maps = _timed(update_all, t["graph_update"]) if waypoints else update_all
            agent._graph_plan = _timed(graph_planner, t["plan_graph"])
            v, w, arrived = agent.step(sim.time, result, obs.cloud, est.pose, est.pixels_per_meter, goal)
            t["step"].append((time.perf_counter() - t0) * 1000)
            if est.pixels_per_meter is not None and len(t["plan_grid"]) < len(t["plan_graph"]):
                pose_px = odometry_to_floorplan(result.odom, est.pose, est.pixels_per_meter).apply_pose(result.odom)
                grid._grid_plan(pose_px, goal, est.pixels_per_meter)          # warm: inflation cached per scale
                t0 = time.perf_counter()
                grid._grid_plan(pose_px, goal, est.pixels_per_meter)
                t["plan_grid"].append((time.perf_counter() - t0) * 1000)
            if arrived:
                break
            sim.command(v, w)
    warm = ("step", "mppi", "perception", "localization")
    med = {k: float(np.median(v[5:] if k in warm else v)) if v else None for k, v in t.items()}
    ratio = med["plan_grid"] / med["plan_graph"] if med["plan_grid"] and med["plan_graph"] else None
    return {"scene": args.scene, "frames": len(t["step"]) - 5, "pose": "estimated",
            "step_ms": round(med["step"], 2), "perception_ms": _r(med["perception"]),
            "localization_ms": _r(med["localization"]), "graph_update_ms": _r(med["graph_update"]),
            "plan_graph_ms": _r(med["plan_graph"]), "plan_grid_ms": _r(med["plan_grid"]),
            "grid_over_graph": _r(ratio, 1), "mppi_ms": _r(med["mppi"]),
            "plans": len(t["plan_graph"]), "waypoint_nodes": len(agent.graph.nodes("waypoint")),
            "step_target_ms": STEP_TARGET_MS, "step_target_met": bool(med["step"] <= STEP_TARGET_MS),
            "ratio_target": RATIO_TARGET, "ratio_target_met": bool(ratio is not None and ratio >= RATIO_TARGET)}


def _r(x, nd: int = 3):
    return None if x is None else round(float(x), nd)
