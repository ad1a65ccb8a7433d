"""A VLP-16-like spinning 3D LiDAR in the pybullet world (paper IV: Velodyne VLP-16).

``rings`` beams from ``elevation_min`` to ``elevation_max`` (16 from -15 to +15
degrees) at ``azimuth_steps`` azimuths per turn (1800: 0.2 degrees), one full
turn per frame.  All rays of a frame go through ``rayTestBatch`` as numpy
arrays, in chunks below ``MAX_RAY_INTERSECTION_BATCH_SIZE`` (pybullet silently
returns nothing for an oversized batch), and each chunk is checked to return
one result per ray.  Rays start ``min_range`` out of the sensor (clear of the
robot's own body); misses are removed; Gaussian range noise ``sigma`` is added
along the ray.  Points come back in the sensor frame with their ring index.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from fprepro.geometry import Pose2D
from fprepro.sensors import LidarSpec, PointCloud

MAX_BATCH = pb.MAX_RAY_INTERSECTION_BATCH_SIZE - 1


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


@dataclass
class Lidar:
    """A spinning LiDAR; ``scan(client, pose, height)`` casts one frame."""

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

    def world_rays(self, pose: Pose2D, height: float) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points ``(N, 3)`` in the world of every ray from a sensor at ``pose``, ``height``."""
        c, s = np.cos(pose.theta), np.sin(pose.theta)
        d = self.directions @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        o = np.array([pose.x, pose.y, height])
        return o + self.spec.min_range * d, o + self.spec.max_range * d

    def scan(self, client, pose: Pose2D, height: float, noise: bool = True) -> PointCloud:
        """One frame from a sensor at world ``pose`` (metres) and ``height`` above the floor."""
        start, end = self.world_rays(pose, height)
        frac, body = cast_batch(client, start, end, self.spec.threads)
        hit = body >= 0
        r = self.spec.min_range + frac[hit] * (self.spec.max_range - self.spec.min_range)
        if noise and self.spec.range_noise_sigma > 0:
            r = r + self.rng.normal(0.0, self.spec.range_noise_sigma, r.size)
        pts = (self.directions[hit] * r[:, None]).astype(np.float32)
        return PointCloud(pts, self.ring[hit], self.step[hit], self.spec.elevations(),
                          self.spec.azimuth_steps, float(height), float(self.spec.max_range))
