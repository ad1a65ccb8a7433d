"""Retrieval benchmark (paper III-C.1): embed one query and rank every FTG node; training throughput.

Reports the median milliseconds to render one query scan image, embed it with
the shipped encoder and rank all nodes of an evaluation scene by cosine
similarity (``encode_rank_ms``; target <= 20 ms on 2 cores), beside a peer that
ranks the same nodes without learning -- the scan IoU of the query against each
node's virtual scan, both centred at the origin (``peer_iou_rank_ms``) -- and
the stage-2 training throughput in images per second (``train_images_per_s``,
rendering and corruption included).
"""
from __future__ import annotations

import time

import numpy as np


def add_arguments(parser) -> None:
    parser.add_argument("--scene", default="hm3d_1", help="evaluation scene whose FTG nodes are ranked (default hm3d_1)")
    parser.add_argument("--repeats", type=int, default=50, help="timed queries (default 50)")
    parser.add_argument("--train-steps", type=int, default=4, help="timed training steps (default 4)")


def run(args) -> dict:
    # heavy (torch, pybullet): loaded only when this benchmark runs, not whenever the CLI builds its parser
    import torch

    from fprepro.eval.retrieval import corrupted_queries
    from fprepro.floorplan.hm3d import load_hm3d
    from fprepro.floorplan.interpreter import interpret
    from fprepro.geometry import Pose2D
    from fprepro.localization.dataset import build_dataset
    from fprepro.localization.encoder import load_encoder
    from fprepro.localization.model import ScanEncoder
    from fprepro.localization.retrieval import REGION_SAMPLES, NodeIndex, add_node_embeddings
    from fprepro.localization.train import PairSampler, contrastive_step, profile_config
    from fprepro.scan import scan_iou
    torch.set_num_threads(2)
    enc = load_encoder()
    plan = load_hm3d(args.scene)
    it = interpret(plan)
    add_node_embeddings(it.graph, plan.free, enc, region_samples=REGION_SAMPLES)
    index = NodeIndex.from_graph(it.graph)
    _, queries = corrupted_queries(plan.free, args.repeats + 5, seed=0)
    times = []
    for q in queries:
        t = time.perf_counter()
        index.rank(enc.embed_scans([q]), 10)
        times.append(time.perf_counter() - t)
    node_scans = it.scans()
    origin = Pose2D(0.0, 0.0, 0.0)
    peer = []
    for q in queries[:max(3, args.repeats // 10)]:
        unit = q.scaled(1.0, "px")
        t = time.perf_counter()
        s = [scan_iou(unit.scaled(float(np.median(n.ranges) / max(np.median(unit.ranges), 1e-9))), origin, n, origin)
             for n in node_scans]
        np.argsort(s)[::-1][:10]
        peer.append(time.perf_counter() - t)
    # training throughput: stage-2 steps of the full profile on a small dataset
    cfg = profile_config("full")
    small = build_dataset(profile_config("quick").dataset, progress=False)
    rng = np.random.default_rng(0)
    model = ScanEncoder(cfg.encoder)
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    sampler = PairSampler(small.train, cfg, rng)
    contrastive_step(model, opt, sampler, cfg.tau)                               # warm-up
    t, seen = time.perf_counter(), 0
    for _ in range(args.train_steps):
        seen += contrastive_step(model, opt, sampler, cfg.tau)[1]
    ips = seen / (time.perf_counter() - t)
    med = float(np.median(times[5:]) * 1000)
    peer_ms = float(np.median(peer) * 1000)
    return {"scene": args.scene, "nodes": len(index.nodes),
            "references": int(len(index.embeddings)), "encode_rank_ms": round(med, 3),
            "peer_iou_rank_ms": round(peer_ms, 3), "peer_over_ours": round(peer_ms / med, 2),
            "train_images_per_s": round(ips, 1)}
