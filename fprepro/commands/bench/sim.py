"""Simulated-experience benchmark (paper IV): what a simulated frame and a closed-loop step cost.

On one scene (hm3d_1 by default), in one run, medians in milliseconds:

- ``lidar_ms``: one 28,800-ray VLP-16 frame on the default backend (``[lidar] backend``, walls), and its
  peers ``lidar_reference_ms``: pybullet's ``rayTestBatch`` on the world's triangles, and ``lidar_embree_ms``:
  Embree on them, from the same ``--poses`` free poses, the order turning frame by frame; ``lidar_speedup``
  is reference over default (``lidar_speedup_embree``: Embree over default), ``lidar_rays_over_1mm``
  (``_embree``) the rays of ``lidar_rays_compared`` whose ranges differ between the default and pybullet
  (Embree) by more than 1 mm or hit on one only: rays that graze a triangle's edge, where Bullet's edge
  tolerance counts a hit just outside it (Embree's float32 rays and vertices: within a micrometre of one);
- ``record_fps``: frames per second of a recording (the scripted driver on the scene's localization route,
  no robot side, not cached: world, route planning, then per frame LiDAR, outer boundary, raw slice, the
  robot's move), ``--record-frames`` long;
  ``record_realtime_factor`` is that over the LiDAR's 10 Hz;
- ``nav_step_ms``: one closed-loop step of Table III's "Ours (F + W Node)" (the paper's setting, true pose)
  on the scene's first navigation route: the simulator's frame and move plus the whole robot side
  (perception, ``H``'s update, weighted A* when it replans, MPPI); ``realtime_factor`` is the LiDAR period
  over it; ``nav_step_estimated_ms`` is the same step with the robot's own localization (III-C) as pose
  source (``realtime_factor_estimated`` the LiDAR period over it), ``localization_ms`` the localizer's part;
- ``perception_ms``: the robot-side perception step (III-B, ``Perception.step``, the waypoint subgraph every
  ``WAYPOINT_EVERY``-th frame as in the closed loop) on ``--frames`` simulator frames of the scripted driver on
  the scene's localization route, by the numba kernels; ``perception_reference_ms`` the same frames by the
  numpy reference (``[perception] kernel = "numpy"``), ``perception_without_subcells_ms`` by the numba kernels
  without the surface sub-cells (``surface_subcells = 1``, the paper's cells), the three alternated frame by frame.

Targets (issue 30): ``lidar_speedup`` >= 25, ``realtime_factor`` >= 10, ``realtime_factor_estimated`` >= 6,
``record_realtime_factor`` >= 30.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import pose_pixels_to_meters
from fprepro.memory import keep_freed_memory
from fprepro.sim.config import load_environment

TARGETS = {"lidar_speedup": (">=", 25.0), "record_realtime_factor": (">=", 30.0), "realtime_factor": (">=", 10.0),
           "realtime_factor_estimated": (">=", 6.0)}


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
    """Every backend from the same seeded free poses, the order turning frame by frame: medians (ms) and the
    rays where the default differs from pybullet and from Embree."""
    # pybullet: loaded only when this benchmark runs
    from fprepro.sim.lidar import BACKENDS
    from fprepro.sim.simulation import sample_free_poses, scene_simulation
    t = {b: [] for b in BACKENDS}
    compared, differ = 0, {b: 0 for b in BACKENDS}
    with scene_simulation(scene) as sim:
        w, lidar, h = sim.world, sim.lidar, sim.env.robot.sensor_height
        default = sim.env.lidar.backend
        for k, p in enumerate(sample_free_poses(w, sim.env.robot.radius, poses, np.random.default_rng(0))):
            pose = pose_pixels_to_meters(p, w.meters_per_pixel)
            clouds = {}
            for backend in BACKENDS[k % len(BACKENDS):] + BACKENDS[:k % len(BACKENDS)]:
                t0 = time.perf_counter()
                clouds[backend] = lidar.scan(w, pose, h, noise=False, backend=backend)
                t[backend].append((time.perf_counter() - t0) * 1000)
            ra = per_ray(clouds[default], lidar.spec)
            for b in BACKENDS:
                rb = per_ray(clouds[b], lidar.spec)
                differ[b] += int((~((np.isnan(ra) & np.isnan(rb)) | (np.abs(ra - rb) <= 1e-3))).sum())
            compared += ra.size
    med = {k: float(np.median(v[1:])) for k, v in t.items()}
    return {"backend": default, "lidar_ms": med[default], "lidar_reference_ms": med["pybullet"],
            "lidar_embree_ms": med["embree"], "lidar_rays_compared": compared, "lidar_rays_over_1mm": differ["pybullet"],
            "lidar_rays_over_1mm_embree": differ["embree"]}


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


def perception_ms(scene: str, frames: int) -> dict:
    """Median robot-side perception step (ms) on the driver's frames along the scene's route, by the numba
    kernels, by the numpy reference and by the kernels without surface sub-cells (each frame through all,
    the order turning)."""
    from fprepro.eval.navigation import WAYPOINT_EVERY  # (pybullet: as above)
    from fprepro.eval.recording import route_follower
    from fprepro.perception.pipeline import Perception
    from fprepro.sim.simulation import scene_simulation
    env = load_environment()
    p = env.perception
    specs = {"perception_ms": p, "perception_reference_ms": replace(p, kernel="numpy"),
             "perception_without_subcells_ms": replace(p, surface_subcells=1)}
    times = {key: [] for key in specs}
    with scene_simulation(scene, env=env) as sim:
        perception = {key: Perception(spec, env.robot) for key, spec in specs.items()}
        follower, blocked = route_follower(sim, env.scene(scene).route, env.robot.radius), False
        for k in range(frames + 5):
            v, w, done = follower.command(sim.robot.pose)
            if done:
                break
            blocked = sim.command(0.0 if blocked else v, w).collided
            obs = sim.observe()
            for key in list(specs)[::1 if k % 2 else -1]:
                t0 = time.perf_counter()
                perception[key].step(obs, waypoints=k % WAYPOINT_EVERY == 0)
                times[key].append((time.perf_counter() - t0) * 1000)
    return {key: float(np.median(t[5:])) for key, t in times.items()}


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
    out["lidar_speedup"] = out["lidar_reference_ms"] / out["lidar_ms"]
    out["lidar_speedup_embree"] = out["lidar_embree_ms"] / out["lidar_ms"]
    out.update(perception_ms(args.scene, args.frames))
    out["record_fps"] = record_fps(args.scene, args.record_frames)
    out["record_realtime_factor"] = out["record_fps"] / env.lidar.rate_hz
    out["nav_step_ms"], out["nav_steps"] = nav_steps(args.scene, args.frames, "truth")
    out["realtime_factor"] = 1000.0 / env.lidar.rate_hz / out["nav_step_ms"]
    out["nav_step_estimated_ms"], _ = nav_steps(args.scene, args.frames, "estimated")
    out["realtime_factor_estimated"] = 1000.0 / env.lidar.rate_hz / out["nav_step_estimated_ms"]
    out["localization_ms"] = out["nav_step_estimated_ms"] - out["nav_step_ms"]
    out = {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}
    for key, (op, target) in TARGETS.items():
        value = out[key]
        out[f"{key}_target"] = f"{op} {target:g}: " + ("met" if (value >= target if op == ">=" else value <= target)
                                                       else "not met")
    return out
