"""Localization benchmark (paper III-C, Table II): per-frame cost of ours against AMCL on recorded frames.

Replays the first ``--frames`` frames of a scene's recorded route (quick profile, hm3d_1 by default) and
reports medians in milliseconds per LiDAR frame:

- ``ours_step_ms``: the whole robot-side step of :class:`fprepro.localization.localizer.ScalelessLocalizer`
  -- embed the outer boundary and rank the FTG nodes (III-C.1), SIFT + RANSAC + IoU test on the top-K
  nodes' references (III-C.2), the particle filter (III-C.3); split into ``encode_rank_ms``,
  ``sift_ms`` and ``filter_ms``;
- ``amcl_step_ms``: the peer, nav2's AMCL (:mod:`fprepro.localization.amcl`) on the raw slice, per frame
  (it runs a filter update only every 0.25 m or 0.2 rad, so most frames cost little), and
  ``amcl_update_ms``, the median over the frames where it did update.

Target: ``ours_step_ms`` <= 33 ms on 2 cores, three times real time at the LiDAR's 10 Hz.
"""
from __future__ import annotations

import time

import numpy as np

TARGET_MS = 33.0


def add_arguments(parser) -> None:
    parser.add_argument("--scene", default="hm3d_1", help="evaluation scene whose recorded frames are replayed")
    parser.add_argument("--frames", type=int, default=120, help="frames timed (default 120; the first 5 warm up)")


def run(args) -> dict:
    # heavy (torch, pybullet): loaded only when this benchmark runs, not whenever the CLI builds its parser
    import torch

    from fprepro.errors import FpreproError
    from fprepro.eval.localization import scene_route, setup_scene, start_pose_m
    from fprepro.geometry import Pose2D
    from fprepro.localization.amcl import Amcl
    from fprepro.localization.encoder import load_encoder
    from fprepro.localization.localizer import ScalelessLocalizer
    if args.frames < 10:
        raise FpreproError(f"--frames must be at least 10, got {args.frames}")
    torch.set_num_threads(2)
    encoder = load_encoder()
    setup = setup_scene(scene_route(args.scene, "quick"), encoder)
    rec = setup.rec
    n = min(args.frames, len(rec.robot))
    s = rec.truth.meters_per_pixel
    p = start_pose_m(rec, 0)
    loc = ScalelessLocalizer(setup.prepared, encoder, np.random.default_rng(0))
    loc.start_tracking(Pose2D(p.x / s, p.y / s, p.theta))
    parts = {"encode_rank": [], "sift": [], "filter": [], "step": []}
    for i in range(n):
        t0 = time.perf_counter()
        outer = rec.robot.outer_scan(i)
        refs = loc.retrieve(outer)
        t1 = time.perf_counter()
        hyps = loc.fit(outer, refs)
        t2 = time.perf_counter()
        loc.filter_step(hyps, rec.robot.increment(i), outer)
        t3 = time.perf_counter()
        for k, v in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t3 - t0)):
            parts[k].append(v * 1000)
    amcl = Amcl(setup.plan.free, s, rng=np.random.default_rng(0))
    amcl.init_pose(p)
    per_frame, per_update = [], []
    for i in range(n):
        t0 = time.perf_counter()
        ran = amcl.update(rec.robot.increment(i).delta, rec.robot.slice_scan(i))
        amcl.estimate()
        dt = (time.perf_counter() - t0) * 1000
        per_frame.append(dt)
        if ran:
            per_update.append(dt)
    med = {k: float(np.median(v[5:])) for k, v in parts.items()}
    amcl_ms = float(np.median(per_frame[5:]))
    return {"scene": args.scene, "frames": n - 5, "ours_step_ms": round(med["step"], 2),
            "encode_rank_ms": round(med["encode_rank"], 2), "sift_ms": round(med["sift"], 2),
            "filter_ms": round(med["filter"], 2), "amcl_step_ms": round(amcl_ms, 3),
            "amcl_update_ms": round(float(np.median(per_update)), 2) if per_update else None,
            "ours_over_amcl_update": round(med["step"] / float(np.median(per_update)), 2) if per_update else None,
            "target_ms": TARGET_MS, "target_met": bool(med["step"] <= TARGET_MS)}
