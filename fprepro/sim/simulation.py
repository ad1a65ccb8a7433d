"""One simulated run: world + robot + LiDAR, split into what the robot sees and the truth (paper IV).

:class:`Simulation` is the only door between the two sides: ``command`` drives
the robot, ``observe`` returns an :class:`~fprepro.sensors.Observation`
(point cloud in the sensor frame, odometry increment) for the robot side, and
``ground_truth`` returns the true pose and scale for the evaluator only.

Poses handed in (``start``) are in the drawing's pixels and go into the world through the world's
:class:`~fprepro.geometry.FloorplanToWorld` (``World.frame``); :func:`sample_free_poses` samples the
building itself, so its poses are on the world grid (cells of ``meters_per_pixel`` metres).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D, check_scale, pose_pixels_to_meters
from fprepro.memory import keep_freed_memory
from fprepro.sim.config import EXACT, AsBuiltSpec, ClutterSpec, Environment, SceneSpec, floorplan_for, load_environment
from fprepro.sim.lidar import Lidar
from fprepro.sensors import Observation
from fprepro.sim.observation import GroundTruth
from fprepro.sim.robot import MoveResult, Robot
from fprepro.sim.world import World, build_world, configuration_space


@dataclass
class Simulation:
    """A robot with a LiDAR in a world; seeded."""

    world: World
    robot: Robot
    lidar: Lidar
    env: Environment
    time: float = 0.0

    @property
    def period(self) -> float:
        return 1.0 / self.env.lidar.rate_hz

    def command(self, v: float, omega: float, dt: float | None = None) -> MoveResult:
        """Drive ``(v, omega)`` (m/s, rad/s) for ``dt`` seconds (default: one LiDAR period)."""
        dt = self.period if dt is None else float(dt)
        self.time += dt
        return self.robot.move(float(v), float(omega), dt)

    def observe(self, noise: bool = True) -> Observation:
        """The robot's view: a LiDAR frame at the current pose and the odometry since the last call."""
        cloud = self.lidar.scan(self.world, self.robot.pose, self.env.robot.sensor_height, noise)
        return Observation(cloud, self.robot.take_odometry(), self.time)

    def ground_truth(self) -> GroundTruth:
        """For the evaluator only: true pose (world metres), true (mean) metres-per-pixel, drawing -> world."""
        return GroundTruth(self.robot.pose, self.world.meters_per_pixel, self.world.plan.name, self.world.frame)

    def teleport(self, pose: Pose2D) -> None:
        """Put the robot at a world pose (metres) without odometry; refused inside an obstacle."""
        if self.robot.collides(pose):
            raise FpreproError(f"pose ({pose.x:.2f}, {pose.y:.2f}) m collides with the world")
        self.robot.pose = pose
        self.robot.take_odometry()

    def close(self) -> None:
        self.world.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def make_simulation(plan: Floorplan, meters_per_pixel: float, start: Pose2D | None = None,
                    clutter: ClutterSpec | None = None, seed: int = 0, env: Environment | None = None,
                    wall_height: float = 2.6, ceiling: bool = True, pieces=None,
                    asbuilt: AsBuiltSpec = EXACT) -> Simulation:
    """A simulation of ``plan``'s as-built building (``asbuilt``; default the exact extrusion) at true scale;
    ``start`` in drawing pixels (default: a seeded free pose of the building)."""
    env = env or load_environment()
    s = check_scale(meters_per_pixel)
    keep_freed_memory()                  # every frame allocates and frees the same temporaries (fprepro.memory)
    world = build_world(plan, s, clutter, wall_height, ceiling, env.robot.radius, pieces, asbuilt)
    rng = np.random.default_rng(seed)
    if start is None:
        start = sample_free_poses(world, env.robot.radius, 1, rng)[0]
        start_m = pose_pixels_to_meters(start, s)                  # world grid -> world metres
    else:
        start = start_in_building(world, start, env.robot.radius)
        start_m = world.frame.pose_to_world_m(start)
    robot = Robot(world, env.robot, start_m, env.odometry, np.random.default_rng(rng.integers(2**32)))
    sim = Simulation(world, robot, Lidar(env.lidar, np.random.default_rng(rng.integers(2**32))), env)
    if robot.collides(robot.pose):
        sim.close()
        raise FpreproError(f"start pose ({start.x:.0f}, {start.y:.0f}) px is inside an obstacle or too near one")
    return sim


def start_in_building(world: World, start: Pose2D, radius: float) -> Pose2D:
    """A start pose given in the drawing (pixels), where the robot stands in the building.

    A pose the drawing itself shows blocked (in a wall, too near one, off the image) is the caller's
    mistake: refused.  A pose the drawing shows free but the building blocks (furniture the drawing does
    not show, an as-built wall) is moved to the nearest place the robot fits (:meth:`World.snap_to_free`),
    as every route point is: the caller cannot know where the simulator put its furniture."""
    s = world.meters_per_pixel
    free = np.asarray(world.plan.free, bool)
    x, y = int(np.floor(start.x)), int(np.floor(start.y))
    inside = 0 <= x < free.shape[1] and 0 <= y < free.shape[0]
    if not inside or not configuration_space(free, radius / s)[y, x]:
        raise FpreproError(f"start pose ({start.x:.0f}, {start.y:.0f}) px is inside an obstacle or too near one "
                           f"in the floorplan (the robot's radius is {radius:g} m); pick a pose on free floor")
    return Pose2D(*world.snap_to_free([start.xy], radius)[0], start.theta)


def scene_simulation(name: str, start_index: int = 0, seed: int = 0, env: Environment | None = None,
                     clutter_density: float | None = None) -> Simulation:
    """A simulation of a catalogue scene (its as-built building) from one of its start poses (a sampled one
    if it has none)."""
    env = env or load_environment()
    scene: SceneSpec = env.scene(name)
    clutter = scene.clutter if clutter_density is None else \
        ClutterSpec(**{**scene.clutter.__dict__, "density": float(clutter_density)})
    start = scene.start_poses[start_index] if start_index < len(scene.start_poses) else None
    return make_simulation(floorplan_for(scene), scene.true_meters_per_pixel, start, clutter, seed, env,
                           scene.wall_height, scene.ceiling, asbuilt=scene.asbuilt)


def sample_free_poses(world: World, radius: float, n: int, rng: np.random.Generator,
                      margin: float = 0.05) -> list[Pose2D]:
    """``n`` seeded poses on the world grid (cells of ``meters_per_pixel`` m; the drawing's pixels for an exact
    extrusion) in the largest reachable part of the building's free space with clutter."""
    s = world.meters_per_pixel
    cs = configuration_space(world.free_with_clutter(), (radius + margin) / s)
    labels, k = ndimage.label(cs)
    if k == 0:
        raise FpreproError(f"{world.plan.name}: no free space wide enough for a robot of radius {radius} m")
    biggest = 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    cells = np.flatnonzero(labels == biggest)
    pick = cells[rng.choice(cells.size, size=n, replace=cells.size < n)]
    rows, cols = np.unravel_index(pick, labels.shape)
    th = rng.uniform(-np.pi, np.pi, n)
    return [Pose2D(float(c + 0.5), float(r + 0.5), float(t)) for r, c, t in zip(rows, cols, th)]
