"""The evaluator's side of retrieval (paper IV-B.1, Fig. 10): queries at true poses, top-K against the truth.

Everything here knows where a query really was, so it lives with the
evaluator, never on the robot side:

- :func:`world_observations` -- what the robot would see: the outer boundary
  (:func:`fprepro.perception.boundary.outer_boundary`, metres, sensor frame)
  of a LiDAR frame taken in the cluttered pybullet world of a catalogue scene
  at seeded free poses with random headings, with those true positions;
- :func:`corrupted_queries` -- corrupted virtual scans at random free
  positions (rotation, scale 0.5-2, occlusion, crop), with the positions;
- :func:`topk_hits` / :func:`evaluate_retrieval` -- Fig. 10(b): a query is a
  hit at K when the node closest to its true position is among the top K;
- :func:`world_pair_similarities` -- Fig. 10(a) with world observations;
- :func:`validation_metrics` -- the training's validation on held-out plans;
- :func:`evaluation_scene_metrics` / :func:`update_card_evaluation` -- the
  encoder card's evaluation-scene curves.

The encoder sees the scans alone, at an unknown scale and heading.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.stats import rankdata
from tqdm.auto import tqdm

from fprepro.floorplan.hm3d import load_hm3d
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.io import clearance
from fprepro.floorplan.raycast import default_max_range, virtual_ranges
from fprepro.geometry import pose_pixels_to_meters
from fprepro.localization.dataset import (CorruptionConfig, DatasetConfig, EVALUATION_SCENES, corrupt_ranges,
                                          render, sample_free_points, scans_at)
from fprepro.localization.encoder import TorchScanEncoder, load_encoder
from fprepro.localization.retrieval import REGION_SAMPLES, NodeIndex, add_node_embeddings, farthest_points
from fprepro.perception.boundary import outer_boundary
from fprepro.scan import Scan
from fprepro.sim.config import load_environment
from fprepro.sim.simulation import sample_free_poses, scene_simulation
from fprepro.stages import SceneEncoder


# --------------------------------------------------------------------------- queries at true poses

def world_observations(scene: str, n: int, seed: int = 0, beams: int = 360,
                       progress: bool = False) -> tuple[np.ndarray, list[Scan]]:
    """``(true_xy (n, 2) px, outer-boundary scans)`` at ``n`` seeded free poses of a catalogue scene."""
    env = load_environment()
    rng = np.random.default_rng(seed)
    xy, scans = [], []
    with scene_simulation(scene, seed=seed, env=env) as sim:
        s = sim.world.meters_per_pixel
        for pose in tqdm(sample_free_poses(sim.world, env.robot.radius, n, rng), desc=f"{scene} observations",
                         disable=not progress, leave=False):
            sim.teleport(pose_m := pose_pixels_to_meters(pose, s))          # world grid -> world metres
            cloud = sim.observe().cloud
            pp = env.perception
            scans.append(outer_boundary(cloud, beams, pp.boundary_min_height, pp.boundary_max_height,
                                        pp.boundary_estimator, pp.boundary_far_window))
            xy.append(tuple(sim.world.frame.to_floorplan_px(pose_m.xy)))   # the true position in the drawing
    return np.array(xy, float), scans


def corrupted_queries(free: np.ndarray, n: int, seed: int, corruption: CorruptionConfig | None = None,
                      min_clearance_px: float = 2.0, beams: int = 360) -> tuple[np.ndarray, list[Scan]]:
    """``n`` random free true positions and corrupted query scans there (rotation, scale 0.5-2, occlusion, crop)."""
    rng = np.random.default_rng(seed)
    clear = clearance(free)
    xy = sample_free_points(free, n, rng, min_clearance_px, clear)
    max_range = default_max_range(free.shape)
    r = virtual_ranges(free, xy, beams, max_range, clear)
    rc, hit, cmax = corrupt_ranges(r, max_range, rng, corruption or CorruptionConfig())
    return xy, [Scan(rc[i], float(cmax[i]), "px", 0.0, hit[i]) for i in range(n)]


# --------------------------------------------------------------------------- Fig. 10(b)

def topk_hits(index: NodeIndex, query_emb: np.ndarray, true_xy: np.ndarray, kmax: int = 20) -> np.ndarray:
    """``(n_queries, kmax)`` bool: the node closest to the true position is within the top ``K`` (K=1..kmax)."""
    d = np.linalg.norm(true_xy[:, None, :] - index.xy[None, :, :], axis=2)
    closest = np.argmin(d, axis=1)
    s = index.scores(query_emb)
    rank = (s > s[np.arange(len(s)), closest][:, None]).sum(1)        # 0 = best
    return rank[:, None] < np.arange(1, kmax + 1)[None, :]


def evaluate_retrieval(free: np.ndarray, graph, encoder: SceneEncoder, queries: int = 200, seed: int = 0,
                       kmax: int = 20, observations=None, rotations: int = 1,
                       region_samples: int = REGION_SAMPLES) -> dict:
    """Top-K accuracy (K = 1..kmax) on one plan. ``observations``: ``(true_xy, scans)``; default corrupted
    virtual scans.  Node embeddings are (re)computed with ``rotations`` and ``region_samples``
    (see :func:`fprepro.localization.retrieval.add_node_embeddings`; 0 is the paper's one scan per node)."""
    add_node_embeddings(graph, free, encoder, rotations=rotations, region_samples=region_samples)
    index = NodeIndex.from_graph(graph)
    xy, scans = observations if observations is not None else corrupted_queries(free, queries, seed)
    hits = topk_hits(index, encoder.embed_scans(scans), np.asarray(xy, float), kmax)
    acc = hits.mean(0)
    return {"queries": int(len(scans)), "nodes": int(len(index.nodes)),
            "topk": [float(a) for a in acc], "top1": float(acc[0]), "top5": float(acc[min(4, kmax - 1)]),
            "top10": float(acc[min(9, kmax - 1)])}


# --------------------------------------------------------------------------- Fig. 10(a)

def roc_auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """Probability that a random positive scores above a random negative (ties count half)."""
    if pos.size == 0 or neg.size == 0:
        return float("nan")
    ranks = rankdata(np.concatenate([pos, neg]))
    return float((ranks[:pos.size].sum() - pos.size * (pos.size + 1) / 2) / (pos.size * neg.size))


def world_pair_similarities(plan, true_xy: np.ndarray, observations: list[Scan], encoder: SceneEncoder,
                            config: DatasetConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Fig. 10(a) with realistic observations: cosine similarities of positive and negative pairs.

    A pair ``(i, j)`` is the clean virtual scan at true position ``i`` (what a floorplan node
    would hold there) against the world observation taken at true position ``j``; its label is the
    IoU of the virtual scans at ``i`` and ``j`` in the plan frame (IV-B.1 thresholds, as in training).
    Returns ``(positive similarities, negative similarities)``; ``i = j`` pairs count as positives.
    """
    config = config or DatasetConfig()
    ps = scans_at(plan, true_xy, config)
    labels = ps.labels(config)
    nodes = encoder.embed_scans([Scan(r, ps.max_range, "px") for r in ps.ranges])
    sim = nodes @ encoder.embed_scans(observations).T
    return sim[labels == 1], sim[labels == 0]


# --------------------------------------------------------------------------- validation during training

def validation_metrics(encoder: TorchScanEncoder, plans, config, seed: int = 0, references: int = 80) -> dict:
    """On validation plans: cosine similarity of positive / negative pairs (clean vs corrupted view),
    their ROC AUC, and a retrieval proxy -- top-1/5/10 with ``references`` farthest-point scan
    positions standing in for nodes and the other scans as corrupted queries.

    Pass it to :func:`fprepro.localization.train.train` as ``validate`` (the command line does)."""
    rng = np.random.default_rng(seed + 7)
    size = encoder.size
    pos, neg, hits = [], [], []
    for p in plans:
        clean = encoder.embed_images(render(p.ranges, p.max_range, None, size))
        r, hit, cmax = corrupt_ranges(p.ranges, p.max_range, rng, config.corruption)
        noisy = encoder.embed_images(render(r, cmax, hit, size))
        lab = p.labels(config.dataset)
        s = clean @ noisy.T
        pos.append(s[lab == 1])
        neg.append(s[lab == 0])
        first = int(rng.integers(p.n))
        more = farthest_points(p.xy, np.zeros(p.n, int), p.xy[[first]], min(references, p.n) - 1)
        ref = np.r_[first, more]
        qry = np.setdiff1d(np.arange(p.n), ref)
        index = NodeIndex(list(ref), p.xy[ref], clean[ref])
        hits.append(topk_hits(index, noisy[qry], p.xy[qry], 10))
    pos, neg, hits = np.concatenate(pos), np.concatenate(neg), np.concatenate(hits)
    return {"pos_mean": float(pos.mean()), "neg_mean": float(neg.mean()), "auc": roc_auc(pos, neg),
            "proxy_top1": float(hits[:, 0].mean()), "proxy_top5": float(hits[:, 4].mean()),
            "proxy_top10": float(hits[:, 9].mean())}


# --------------------------------------------------------------------------- evaluation scenes (Fig. 10)

def scene_retrieval(name: str, encoder: SceneEncoder, observations, region_samples: Sequence[int] = (REGION_SAMPLES, 0),
                    queries: int = 300, seed: int = 0, kmax: int = 20) -> dict[int, dict]:
    """:func:`evaluate_retrieval` on one evaluation scene for each node descriptor (``region_samples``)."""
    plan = load_hm3d(name)
    graph = interpret(plan).graph
    return {m: evaluate_retrieval(plan.free, graph, encoder, queries, seed, kmax, observations, region_samples=m)
            for m in region_samples}


def evaluation_scene_metrics(encoder: SceneEncoder, scenes: Sequence[str] = EVALUATION_SCENES,
                             queries: int = 300, seed: int = 0, kmax: int = 20, progress: bool = False,
                             sources: Sequence[str] = ("world", "virtual"),
                             region_samples: Sequence[int] = (REGION_SAMPLES, 0)) -> dict:
    """Top-K curves (K = 1..kmax) on the evaluation scenes, for every observation source and node descriptor.

    ``world``: outer boundaries from the cluttered pybullet world at true poses
    (:func:`world_observations`); ``virtual``: corrupted virtual scans at random free poses
    (:func:`corrupted_queries`).  Keys ``"<source>"`` for the first of ``region_samples`` (the kit's
    default), ``"<source>_regionM"`` for the others (``M = 0``: the paper's one scan per node).
    """
    out = {}
    for src in sources:
        res = {m: {} for m in region_samples}
        for i, name in enumerate(tqdm(scenes, desc=f"evaluation scenes ({src})", disable=not progress)):
            obs = world_observations(name, queries, seed + i) if src == "world" else None
            for m, r in scene_retrieval(name, encoder, obs, region_samples, queries, seed + i, kmax).items():
                res[m][name] = r
        for j, m in enumerate(region_samples):
            res[m]["mean_top10"] = float(np.mean([res[m][n]["top10"] for n in scenes]))
            res[m]["region_samples"] = int(m)
            out[src if j == 0 else f"{src}_region{m}"] = res[m]
    out["observations"] = {"world": "outer boundaries (perception) of LiDAR frames in the cluttered pybullet "
                                    "world at seeded free poses, random headings",
                           "virtual": "virtual scans at random free poses with rotation, scale 0.5-2, "
                                      "furniture-like occlusions, crops",
                           "region": "region_samples reference scans per node region (0: one scan per node, "
                                     "the paper's f_learn)"}
    return out


def update_card_evaluation(weights: Path, card: Path, progress: bool = False) -> dict:
    """Load the encoder at ``weights`` (hash-checked) and write its evaluation-scene metrics into ``card``."""
    info = json.loads(Path(card).read_text())
    info["evaluation"] = evaluation_scene_metrics(load_encoder(weights, card), progress=progress)
    Path(card).write_text(json.dumps(info, indent=1) + "\n")
    return info["evaluation"]
