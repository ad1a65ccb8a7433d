"""A VLP-16-like spinning 3D LiDAR in the simulated world (paper IV: Velodyne VLP-16).

``rings`` beams from ``elevation_min`` to ``elevation_max`` (16 from -15 to +15
degrees) at ``azimuth_steps`` azimuths per turn (1800: 0.2 degrees), one full
turn per frame.  Rays start at the sensor (the robot's body is no surface of
the world) and returns nearer than ``min_range`` are dropped, the sensor's blind
zone: a wall nearer than that gives no return, never one from behind it (rays
that once started ``min_range`` out jumped the wall of a narrow passage and saw
the inside of the building's solid parts; traced on hm3d_5).  Misses are
removed; Gaussian range noise ``sigma`` is added along the ray, drawn the same
way whichever backend cast the frame.  Points come back in the sensor frame
with their ring index.

Three backends answer "where does this ray stop" (``[lidar] backend`` in
``environment/robot.toml``); pybullet keeps the world, its bodies and the robot's
contact model either way:

- ``walls`` (default): the world cast the way it is built (:mod:`fprepro.sim.lidar_walls`): one exact grid
  traversal per azimuth on the building's free mask (``World.free``) gives every ring's wall range, the floor
  and ceiling in closed form, a numba slab test for the furniture boxes whose azimuth interval the ray falls in;
  built once per world.  The rings of one azimuth share their horizontal cast (``columns``: the frame's
  azimuth indices).
- ``embree``: Intel Embree through ``embreex``, on one triangle mesh of
  every surface of the world (walls, clutter, floor, ceiling: ``World.mesh``), built
  once per world; all rays of a frame in one call, numpy in and out.
- ``pybullet``: ``rayTestBatch`` on the world's bodies, the reference.  Rays go as
  numpy arrays in chunks below ``MAX_RAY_INTERSECTION_BATCH_SIZE`` (pybullet
  silently returns nothing for an oversized batch), each chunk checked to return
  one result per ray.

They give the same ranges to well under a millimetre (``tests/test_lidar_walls.py``: walls and Embree on every
ray of frames at the evaluation scenes' route places; ``tests/test_sim_world.py``: Embree and pybullet;
``python -m fprepro bench sim`` times all three side by side).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pybullet as pb
from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D
from fprepro.sensors import LIDAR_BACKENDS, LidarSpec, PointCloud
from fprepro.sim.world import concave_mesh_body, new_client

MAX_BATCH = pb.MAX_RAY_INTERSECTION_BATCH_SIZE - 1
BACKENDS = LIDAR_BACKENDS


def ray_directions(spec: LidarSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit directions ``(rings*steps, 3)`` in the sensor frame, ring and azimuth indices (ring-major)."""
    el = spec.elevations()
    az = 2 * np.pi * np.arange(spec.azimuth_steps) / spec.azimuth_steps
    e, a = np.meshgrid(el, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
    ring, step = np.meshgrid(np.arange(spec.rings), np.arange(spec.azimuth_steps), indexing="ij")
    return d, ring.ravel().astype(np.int16), step.ravel().astype(np.int16)


def cast_batch(client, start: np.ndarray, end: np.ndarray, threads: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Hit fractions and body ids of rays ``start -> end`` (N, 3); fraction 1 and id -1 for misses."""
    n = start.shape[0]
    frac = np.empty(n)
    body = np.empty(n, np.int64)
    chunks = int(np.ceil(n / MAX_BATCH)) or 1
    for idx in np.array_split(np.arange(n), chunks):
        if not idx.size:
            continue
        a, b = idx[0], idx[-1] + 1
        res = client.rayTestBatch(start[a:b], end[a:b], numThreads=threads)
        assert len(res) == b - a, f"rayTestBatch returned {len(res)} results for {b - a} rays"
        frac[a:b] = np.fromiter((r[2] for r in res), float, b - a)
        body[a:b] = np.fromiter((r[0] for r in res), np.int64, b - a)
    return frac, body


class RayCaster(Protocol):
    """Where rays stop in one world."""

    def cast(self, origins: np.ndarray, directions: np.ndarray, length: float,
             columns: np.ndarray | None = None) -> np.ndarray:
        """Distance ``(N,)`` along each unit ray ``origins + t * directions`` (N, 3) to its first hit within
        ``length`` metres; ``inf`` for a miss.  ``columns`` (N,), optional: rays of one index share their origin
        and azimuth (a LiDAR's rings); a caster may use that, the answer is the same."""


class BulletCaster:
    """pybullet's ``rayTestBatch`` on the world's triangles (the reference backend).

    The rays go to a DIRECT client of their own holding one concave triangle mesh of ``World.mesh``, the
    very triangles Embree gets: pybullet's primitive boxes (the clutter, the floor and ceiling slabs) answer
    rays about 1.3 mm outside their faces (Bullet's convex ray cast works with a collision margin), which
    becomes metres on a ray grazing a table top."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray, threads: int = 2):
        self.threads = threads
        self.client = new_client()
        concave_mesh_body(self.client, vertices, triangles)

    def cast(self, origins: np.ndarray, directions: np.ndarray, length: float,
             columns: np.ndarray | None = None) -> np.ndarray:
        frac, body = cast_batch(self.client, origins, origins + length * directions, self.threads)
        return np.where(body >= 0, frac * length, np.inf)

    def close(self) -> None:
        try:
            self.client.disconnect()
        except pb.error:
            pass


class EmbreeCaster:
    """Embree (``embreex``) on one triangle mesh of the world, built once."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray):
        from embreex import rtcore_scene        # the ray engine: only where this backend is used
        from embreex.mesh_construction import TriangleMesh
        self.scene = rtcore_scene.EmbreeScene(robust=True)       # watertight: no ray slips through a seam
        self.mesh = TriangleMesh(self.scene, np.ascontiguousarray(vertices, np.float32),
                                 np.ascontiguousarray(triangles, np.int32))

    def cast(self, origins: np.ndarray, directions: np.ndarray, length: float,
             columns: np.ndarray | None = None) -> np.ndarray:
        limit = np.float32(length)
        t = self.scene.run(np.ascontiguousarray(origins, np.float32), np.ascontiguousarray(directions, np.float32),
                           dists=np.full(origins.shape[0], limit), query="DISTANCE")   # tfar, written in place
        return np.where(t < limit, t.astype(np.float64), np.inf)       # a miss keeps its limit


def world_caster(world, backend: str, threads: int = 2) -> RayCaster:
    """A :class:`fprepro.sim.world.World`'s caster of ``backend``, built on first use and kept in
    ``world.casters`` (closed with the world)."""
    if backend not in world.casters:
        world.casters[backend] = make_caster(backend, world, threads)
    return world.casters[backend]


def make_caster(backend: str, world, threads: int = 2) -> RayCaster:
    """The ray caster of ``backend`` (:data:`BACKENDS`) for a :class:`fprepro.sim.world.World` (``threads``:
    rayTestBatch's, for the pybullet backend)."""
    if backend == "walls":
        from fprepro.sim.lidar_walls import WallsCaster     # numba: only where this backend is used
        return WallsCaster(world)
    if backend == "embree":
        return EmbreeCaster(*world.mesh)
    if backend == "pybullet":
        return BulletCaster(*world.mesh, threads=threads)
    raise FpreproError(f"unknown LiDAR backend {backend!r}; robot.toml [lidar] backend is one of {', '.join(BACKENDS)}")


@dataclass
class Lidar:
    """A spinning LiDAR; ``scan(world, pose, height)`` casts one frame."""

    spec: LidarSpec
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    directions: np.ndarray = field(init=False)
    ring: np.ndarray = field(init=False)
    step: np.ndarray = field(init=False)

    def __post_init__(self):
        self.directions, self.ring, self.step = ray_directions(self.spec)

    @property
    def rays(self) -> int:
        return int(self.directions.shape[0])

    def rotated(self, pose: Pose2D) -> np.ndarray:
        """The ray directions ``(N, 3)`` in the world for a sensor heading ``pose.theta``."""
        c, s = np.cos(pose.theta), np.sin(pose.theta)
        return self.directions @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])

    def origins_and_directions(self, pose: Pose2D, height: float) -> tuple[np.ndarray, np.ndarray]:
        """Start points (the sensor) and unit directions ``(N, 3)`` in the world of every ray from a sensor at
        ``pose``, ``height``."""
        d = self.rotated(pose)
        return np.repeat(np.array([[pose.x, pose.y, height]]), d.shape[0], axis=0), d

    def world_rays(self, pose: Pose2D, height: float) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points ``(N, 3)`` in the world of every ray from a sensor at ``pose``, ``height``."""
        start, d = self.origins_and_directions(pose, height)
        return start, start + self.spec.max_range * d

    def scan(self, world, pose: Pose2D, height: float, noise: bool = True, backend: str | None = None) -> PointCloud:
        """One frame from a sensor at world ``pose`` (metres) and ``height`` above the floor of a
        :class:`~fprepro.sim.world.World`, cast by ``backend`` (default ``[lidar] backend``)."""
        start, d = self.origins_and_directions(pose, height)
        caster = world_caster(world, backend or self.spec.backend, self.spec.threads)
        t = caster.cast(start, d, self.spec.max_range, self.step)
        hit = np.flatnonzero(np.isfinite(t) & (t >= self.spec.min_range))
        r = t.take(hit)
        if noise and self.spec.range_noise_sigma > 0:
            r = r + self.rng.normal(0.0, self.spec.range_noise_sigma, r.size)
        pts = (self.directions.take(hit, axis=0) * r[:, None]).astype(np.float32)
        return PointCloud(pts, self.ring.take(hit), self.step.take(hit), self.spec.elevations(),
                          self.spec.azimuth_steps, float(height), float(self.spec.max_range))
