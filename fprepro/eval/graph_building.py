"""Growing the hierarchical graph along a driven route (paper III-D, Fig. 8, Fig. 9), evaluator side.

The simulator's scripted driver takes the robot along a scene's declared route in the cluttered world;
robot-side perception (:class:`fprepro.perception.pipeline.Perception`) builds the egocentric map and, every
few frames, the waypoint subgraph.  The pose in the floorplan frame and the scale that move each subgraph
into the floorplan come from a *pose source*: here the evaluator's truth (the paper's setting for
Table III: ground-truth odometry, a privilege the robot is handed and labelled as such); the navigation
harness can pass the robot's own localization instead.  Each step's inputs are kept
(:class:`AugmentStep`), so the augmentation can be replayed with another ``d_min`` in milliseconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np

from fprepro.eval.recording import route_follower, route_start
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.sources import open_floorplan
from fprepro.geometry import Pose2D, Similarity2D, odometry_to_floorplan
from fprepro.graph.hierarchical import AugmentResult, HierarchicalGraph
from fprepro.paths import REPO
from fprepro.perception.occupancy import FlatMap
from fprepro.perception.pipeline import Perception
from fprepro.sim.config import Environment, load_environment
from fprepro.sim.simulation import make_simulation


@dataclass
class AugmentStep:
    """One augmentation's inputs: the waypoint subgraph (odometry m), odometry -> floorplan, the map."""

    subgraph: nx.Graph
    odom_to_fp: Similarity2D
    flat: FlatMap
    true_pose_px: Pose2D


@dataclass
class GraphRun:
    ftg: nx.Graph
    free: np.ndarray
    steps: list[AugmentStep]
    meters_per_pixel: float          # the truth, for the evaluator's figures

    def replay(self, d_min_m: float, steps: int | None = None) -> tuple[HierarchicalGraph, list[AugmentResult]]:
        """``H`` grown from the FTG by the first ``steps`` augmentation steps with ``d_min_m``."""
        h = HierarchicalGraph.from_ftg(self.ftg)
        results = [h.augment(s.subgraph, s.odom_to_fp, d_min_m, s.flat) for s in self.steps[:steps]]
        return h, results


def grow_along_route(scene: str, frames: int, every: int = 5, seed: int = 0,
                     env: Environment | None = None) -> GraphRun:
    """Drive ``scene``'s declared route for at most ``frames`` LiDAR frames; keep every ``every``-th
    frame's waypoint subgraph with the true odometry -> floorplan transform."""
    env = env or load_environment()
    sc = env.scene(scene)
    plan = open_floorplan(sc.source, base=REPO)
    mpp = sc.true_meters_per_pixel
    steps = []
    with make_simulation(plan, mpp, route_start(sc.route), sc.clutter, seed, env, sc.wall_height) as sim:
        follower = route_follower(sim, sc.route, env.robot.radius)
        perception = Perception.from_environment(env)
        perception.step(sim.observe(), waypoints=False)
        for k in range(frames):
            v, w, done = follower.command(sim.robot.pose)
            if done:
                break
            sim.command(v, w)
            result = perception.step(sim.observe(), waypoints=k % every == 0)
            if result.waypoints is None or len(result.waypoints) == 0:
                continue
            true = sim.robot.pose                               # world metres = floorplan pixels * mpp
            true_px = Pose2D(true.x / mpp, true.y / mpp, true.theta)
            steps.append(AugmentStep(result.waypoints.graph, odometry_to_floorplan(result.odom, true_px, 1.0 / mpp),
                                     result.flat, true_px))
    return GraphRun(interpret(plan).graph, plan.free, steps, mpp)
