"""The evaluator's view of perception (paper III-B.2 against III-A.2): outer boundary vs floorplan.

The outer boundary (metres, sensor frame) is compared with the floorplan's
virtual scan (:func:`fprepro.floorplan.raycast.virtual_scans`) cast from the
robot's *true* pose, converted to the floorplan frame with the *true* scale,
its beams turned with the true heading so that beam ``i`` of both scans points
the same way, and its ranges turned back into metres with the true scale.
Both scans then share the sensor's XY position, heading, beam layout and unit,
and :func:`fprepro.scan.scan_iou` compares their free areas.  The floorplan
shows walls only, and the world's walls are the floorplan's obstacles at the
true scale, so a perfect outer boundary scores near 1; what the clutter hides
and the angle binning cost it is what the IoU measures.  Only the simulator and
the evaluator may do this: the true scale is ground truth.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan, clearance
from fprepro.floorplan.raycast import virtual_scans
from fprepro.geometry import Pose2D, check_scale, pose_pixels_to_meters
from fprepro.perception.pipeline import Perception
from fprepro.scan import Scan, scan_iou
from fprepro.sim.config import floorplan_for, load_environment
from fprepro.sim.driver import pure_pursuit
from fprepro.sim.observation import GroundTruth
from fprepro.sim.simulation import make_simulation, sample_free_poses

ORIGIN = Pose2D(0.0, 0.0, 0.0)


def floorplan_scan_at_truth(plan: Floorplan, truth: GroundTruth, beams: int, clearance=None) -> Scan:
    """The floorplan's virtual scan at the true pose, in metres, in the sensor's heading frame."""
    px = truth.pose_px
    scan = virtual_scans(plan.free, np.array([[px.x, px.y]]), beams, clearance=clearance,
                         headings=np.array([px.theta]))[0]
    return scan.scaled(truth.meters_per_pixel, "m")


def building_scan_at_truth(world, pose_m: Pose2D, beams: int) -> Scan:
    """The building's own virtual scan at the true pose (world metres), in metres: its walls on the world
    grid (``World.free``, no furniture), the beams turned with the true heading.  Where the walls really
    are; in an as-built world the drawing's scan (:func:`floorplan_scan_at_truth`) is off by the as-built
    error, so an estimator's bias against the walls is measured against this one."""
    building = Floorplan(world.free, world.plan.name)   # the world grid: cells of meters_per_pixel metres
    return floorplan_scan_at_truth(building, GroundTruth(pose_m, world.meters_per_pixel, world.plan.name), beams)


def iou_with_floorplan(scan_m: Scan, plan: Floorplan, truth: GroundTruth, clearance=None) -> float:
    """IoU of a robot scan (metres, sensor frame) with the floorplan's virtual scan at the true pose."""
    return scan_iou(scan_m, ORIGIN, floorplan_scan_at_truth(plan, truth, scan_m.beams, clearance), ORIGIN)


def evaluate_perception(plan: Floorplan, meters_per_pixel: float, poses: int = 10, seed: int = 0,
                        clutter_density: float | None = None, env=None) -> dict:
    """Build a cluttered world of ``plan`` at its true scale, perceive at ``poses`` seeded free poses.

    Clutter comes from the catalogue's defaults, seeded by ``seed``.  Per pose:
    the IoU of the outer boundary and of the raw slice with the floorplan's
    virtual scan at the true pose, and the size of the waypoint subgraph of a
    fresh egocentric map after that one frame.
    """
    env = env or load_environment()
    clutter = replace(env.default_clutter, seed=int(seed))
    if clutter_density is not None:
        if not 0 <= clutter_density < 1:
            raise FpreproError(f"--clutter must be a share of the floor in [0, 1), got {clutter_density}")
        clutter = replace(clutter, density=float(clutter_density))
    return _evaluate(plan, meters_per_pixel, clutter, poses, seed, env)


def evaluate_scene(name: str, poses: int = 10, seed: int = 0, env=None) -> dict:
    """:func:`evaluate_perception` on a catalogue scene: its scale, wall height and seeded clutter."""
    env = env or load_environment()
    scene = env.scene(name)
    report = _evaluate(floorplan_for(scene), scene.true_meters_per_pixel, scene.clutter, poses, seed, env,
                       scene.wall_height, scene.ceiling)
    return {"scene": name, "paper_scene": scene.paper_scene, **report}


def _evaluate(plan, meters_per_pixel, clutter, poses, seed, env, wall_height=2.6, ceiling=True) -> dict:
    s = check_scale(meters_per_pixel)
    if poses < 1:
        raise FpreproError(f"--poses must be at least 1, got {poses}")
    rng = np.random.default_rng(seed)
    cl = clearance(plan.free)
    rows = []
    with make_simulation(plan, s, None, clutter, seed, env, wall_height, ceiling) as sim:
        for pose in sample_free_poses(sim.world, env.robot.radius, poses, rng):
            sim.teleport(pose_pixels_to_meters(pose, s))
            obs = sim.observe()
            result = Perception.from_environment(env).step(obs)
            truth = sim.ground_truth()
            rows.append({"x_px": round(pose.x, 1), "y_px": round(pose.y, 1), "theta": round(pose.theta, 4),
                         "iou_outer_boundary": round(iou_with_floorplan(result.outer_boundary, plan, truth, cl), 4),
                         "iou_raw_slice": round(iou_with_floorplan(result.raw_slice, plan, truth, cl), 4),
                         "waypoint_nodes": len(result.waypoints), "points": len(obs.cloud)})
        pieces = len(sim.world.clutter)
    mean = lambda k: round(float(np.mean([r[k] for r in rows])), 4)
    return {"floorplan": plan.name, "clutter_pieces": pieces, "poses": rows,
            "mean_iou_outer_boundary": mean("iou_outer_boundary"), "mean_iou_raw_slice": mean("iou_raw_slice"),
            "mean_waypoint_nodes": mean("waypoint_nodes")}


@dataclass
class RouteRun:
    """A drive along a route: per frame the robot's perception and, every few frames, the evaluator's IoUs."""

    results: list
    true_poses: list
    clouds: list             # the point clouds of the scored frames (if kept)
    iou_frames: list
    iou_outer_boundary: list
    iou_raw_slice: list

    @property
    def mean_iou_outer_boundary(self) -> float:
        return float(np.mean(self.iou_outer_boundary))

    @property
    def mean_iou_raw_slice(self) -> float:
        return float(np.mean(self.iou_raw_slice))


def drive_route(sim, perception, path: np.ndarray, max_frames: int, every: int = 5,
                keep_clouds: bool = False) -> RouteRun:
    """Drive ``sim``'s robot along ``path`` (world metres) with pure pursuit, one LiDAR period per frame;
    ``perception`` steps on each observation; the outer boundary and raw slice are scored every ``every`` frames
    (and, with ``keep_clouds``, those frames' point clouds are kept for figures)."""
    cl = clearance(sim.world.plan.free)
    run = RouteRun([], [], [], [], [], [])
    for k in range(max_frames):
        v, w, done = pure_pursuit(sim.robot.pose, path)
        if done:
            break
        sim.command(v, w)
        obs = sim.observe()
        result = perception.step(obs)
        run.results.append(result)
        run.true_poses.append(sim.robot.pose)
        if k % every == 0:
            if keep_clouds:
                run.clouds.append(obs.cloud)
            truth = sim.ground_truth()
            run.iou_frames.append(k)
            run.iou_outer_boundary.append(iou_with_floorplan(result.outer_boundary, sim.world.plan, truth, cl))
            run.iou_raw_slice.append(iou_with_floorplan(result.raw_slice, sim.world.plan, truth, cl))
    return run
