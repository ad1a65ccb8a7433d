"""Simulated-experience benchmark (paper IV): what a simulated frame and a closed-loop step cost.

On one scene (hm3d_1 by default), in one run, medians in milliseconds:

- ``lidar_ms``: one 28,800-ray VLP-16 frame on the default backend (``[lidar] backend``, Embree), and its
  peer ``lidar_reference_ms``: pybullet's ``rayTestBatch`` on the same triangles from the same ``--poses``
  free poses, alternated frame by frame; ``lidar_speedup`` is their ratio, ``lidar_rays_over_1mm`` the rays
  of ``lidar_rays_compared`` whose ranges differ by more than 1 mm (or hit on one backend only): rays that
  graze a triangle's edge, where Bullet's edge tolerance counts a hit just outside it;
- ``record_fps``: frames per second of a recording (the scripted driver on the scene's localization route,
  no robot side, not cached: world, route planning, then per frame LiDAR, outer boundary, raw slice, the
  robot's move), ``--record-frames`` long;
  ``record_realtime_factor`` is that over the LiDAR's 10 Hz;
- ``nav_step_ms``: one closed-loop step of Table III's "Ours (F + W Node)" (the paper's setting, true pose)
  on the scene's first navigation route: the simulator's frame and move plus the whole robot side
  (perception, ``H``'s update, weighted A* when it replans, MPPI); ``realtime_factor`` is the LiDAR period
  over it; ``nav_step_estimated_ms`` is the same step with the robot's own localization (III-C) as pose
  source, ``localization_ms`` the localizer's part of it.

Targets (issue "simulated experience ten times cheaper"): ``lidar_speedup`` >= 10, ``record_realtime_factor``
>= 20, ``nav_step_ms`` <= 20 (``realtime_factor`` >= 5).
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import pose_pixels_to_meters
from fprepro.memory import keep_freed_memory
from fprepro.sim.config import load_environment

TARGETS = {"lidar_speedup": (">=", 10.0), "record_realtime_factor": (">=", 20.0), "nav_step_ms": ("<=", 20.0),
           "realtime_factor": (">=", 5.0)}


def add_arguments(parser) -> None:
    parser.add_argument("--scene", default="hm3d_1", help="catalogue scene (default hm3d_1)")
    parser.add_argument("--frames", type=int, default=150,
                        help="frames recorded and closed-loop steps timed (default 150; the first 5 warm up)")
    parser.add_argument("--poses", type=int, default=50, help="free poses the two LiDAR backends cast from")
    parser.add_argument("--record-frames", type=int, default=600,
                        help="frames of the timed recording, set-up included (default 600, a minute of driving)")


def per_ray(cloud, spec) -> np.ndarray:
    """A frame's ranges by ray (ring-major), NaN where the ray returned nothing."""
    r = np.full(spec.rays, np.nan)
    r[cloud.ring.astype(np.int64) * spec.azimuth_steps + cloud.azimuth] = cloud.ranges
    return r


def lidar_frames(scene: str, poses: int) -> dict:
    """Both backends from the same seeded free poses, alternated: medians (ms) and the rays that differ."""
    # pybullet: loaded only when this benchmark runs
    from fprepro.sim.simulation import sample_free_poses, scene_simulation
    t = {"embree": [], "pybullet": []}
    compared = differ = 0
    with scene_simulation(scene) as sim:
        w, lidar, h = sim.world, sim.lidar, sim.env.robot.sensor_height
        default = sim.env.lidar.backend
        order = (default, "pybullet" if default == "embree" else "embree")
        for k, p in enumerate(sample_free_poses(w, sim.env.robot.radius, poses, np.random.default_rng(0))):
            pose = pose_pixels_to_meters(p, w.meters_per_pixel)
            clouds = {}
            for backend in order if k % 2 else order[::-1]:
                t0 = time.perf_counter()
                clouds[backend] = lidar.scan(w, pose, h, noise=False, backend=backend)
                t[backend].append((time.perf_counter() - t0) * 1000)
            ra, rb = (per_ray(clouds[b], lidar.spec) for b in ("embree", "pybullet"))
            same = (np.isnan(ra) & np.isnan(rb)) | (np.abs(ra - rb) <= 1e-3)
            compared, differ = compared + ra.size, differ + int((~same).sum())
    med = {k: float(np.median(v[1:])) for k, v in t.items()}
    return {"backend": default, "lidar_ms": med[default], "lidar_reference_ms": med["pybullet"],
            "lidar_embree_ms": med["embree"], "lidar_rays_compared": compared, "lidar_rays_over_1mm": differ}


def record_fps(scene: str, frames: int) -> float:
    # the evaluator and pybullet: loaded only when this benchmark runs
    from fprepro.eval.localization import scene_route
    from fprepro.eval.recording import record_route  # (as above)
    spec = replace(scene_route(scene, "full"), max_frames=frames)
    t0 = time.perf_counter()
    rec = record_route(spec, cache=False)
    return len(rec.robot) / (time.perf_counter() - t0)


def nav_steps(scene: str, frames: int, pose: str) -> tuple[float, int]:
    """Median closed-loop step (ms) of ours on the scene's first navigation route, and the steps timed."""
    # torch and pybullet: loaded only when this benchmark runs
    from fprepro.eval.navigation import run_episodes
    env = load_environment()
    stamps: list = []
    run_episodes(scene, "ours", list(env.scene(scene).nav_routes[:1]), 0, env, pose=pose, step_times=stamps)
    steps = np.diff(stamps)[5:frames + 5] * 1000
    return float(np.median(steps)), int(steps.size)


def run(args) -> dict:
    import torch  # only when this benchmark runs
    if args.frames < 20 or args.poses < 2 or args.record_frames < 20:
        raise FpreproError(f"--frames and --record-frames must be at least 20 and --poses at least 2, got "
                           f"{args.frames}, {args.record_frames}, {args.poses}")
    env = load_environment()
    if not env.scene(args.scene).nav_routes or len(env.scene(args.scene).route) < 2:
        raise FpreproError(f"scene {args.scene} needs a route and nav_routes in scenes.toml for this benchmark")
    torch.set_num_threads(2)
    keep_freed_memory()
    out = {"scene": args.scene, "frames": args.frames, "record_frames": args.record_frames, "poses": args.poses,
           **lidar_frames(args.scene, args.poses)}
    out["lidar_speedup"] = out["lidar_reference_ms"] / out["lidar_embree_ms"]
    out["record_fps"] = record_fps(args.scene, args.record_frames)
    out["record_realtime_factor"] = out["record_fps"] / env.lidar.rate_hz
    out["nav_step_ms"], out["nav_steps"] = nav_steps(args.scene, args.frames, "truth")
    out["realtime_factor"] = 1000.0 / env.lidar.rate_hz / out["nav_step_ms"]
    out["nav_step_estimated_ms"], _ = nav_steps(args.scene, args.frames, "estimated")
    out["localization_ms"] = out["nav_step_estimated_ms"] - out["nav_step_ms"]
    out = {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}
    for key, (op, target) in TARGETS.items():
        value = out[key]
        out[f"{key}_target"] = f"{op} {target:g}: " + ("met" if (value >= target if op == ">=" else value <= target)
                                                       else "not met")
    return out
