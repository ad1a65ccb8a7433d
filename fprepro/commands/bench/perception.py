"""Perception (III-B): LiDAR frame, map update, waypoints, outer boundary, whole step vs the 10 Hz budget.

Times, as medians over repeats, on a catalogue scene (default hm3d_1, cluttered):
one full VLP-16 frame through pybullet (``lidar_frame_s``, the simulator's
cost), one egocentric map update (``occupancy_update_s``), flattening plus
waypoint-subgraph extraction (``waypoints_s``), outer boundary plus raw slice
(``outer_boundary_s``) and the robot-side perception step on one observation
(``step_s`` = odometry + map update + flattening + waypoints + boundaries).
``step_over_budget`` is ``step_s`` over the 0.1 s of a 10 Hz LiDAR period;
``sim_step_s`` adds the simulated LiDAR frame to the step.
"""
from __future__ import annotations

import numpy as np

from fprepro.perception.boundary import outer_boundary, raw_slice
from fprepro.perception.pipeline import Perception
from fprepro.perception.waypoints import waypoint_subgraph
from fprepro.sim.config import load_environment
from fprepro.sim.simulation import scene_simulation
from fprepro.timing import median_time as _median_time

BUDGET_S = 0.1


def add_arguments(p) -> None:
    p.add_argument("--scene", default="hm3d_1", help="catalogue scene to time in (default hm3d_1)")
    p.add_argument("--repeats", type=int, default=9, help="repeats per timing; medians are reported")


def run(args) -> dict:
    env = load_environment()
    repeats = max(1, int(args.repeats))
    with scene_simulation(args.scene, env=env) as sim:
        perception = Perception.from_environment(env)
        for _ in range(3):                                  # a map with some history, the robot turning
            sim.command(0.0, 0.5)
            perception.step(sim.observe())
        obs = sim.observe()
        lidar_s = _median_time(sim.observe, repeats)
        update_s = _median_time(lambda: perception.map.update(obs.cloud, perception.odom), repeats)
        waypoints_s = _median_time(lambda: waypoint_subgraph(perception.map.flatten(), perception.prune_radius_m),
                                   repeats)
        spec = env.perception
        boundary_s = _median_time(lambda: (outer_boundary(obs.cloud, spec.beams, spec.boundary_min_height,
                                                          spec.boundary_max_height),
                                           raw_slice(obs.cloud, spec.beams, spec.slice_max_elevation_deg)), repeats)
        step_s = _median_time(lambda: perception.step(obs), repeats)
        nodes = len(perception.step(obs).waypoints)
    return {"scene": args.scene, "rays": int(env.lidar.rays), "points": len(obs.cloud),
            "map_cells": int(np.prod(perception.map.shape)), "waypoint_nodes": nodes,
            "lidar_frame_s": round(lidar_s, 5), "occupancy_update_s": round(update_s, 5),
            "waypoints_s": round(waypoints_s, 5), "outer_boundary_s": round(boundary_s, 5),
            "step_s": round(step_s, 5), "step_over_budget": round(step_s / BUDGET_S, 3),
            "sim_step_s": round(step_s + lidar_s, 5), "sim_step_over_budget": round((step_s + lidar_s) / BUDGET_S, 3)}
