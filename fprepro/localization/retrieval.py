"""Top-K floorplan-node retrieval by learned geometric features (paper III-C.1, IV-B.1, Fig. 10).

Every FTG node gets the attribute ``f_learn`` (Table I): the embedding of its
virtual scan.  A query scan (the robot's outer boundary, or a corrupted virtual
scan) is embedded the same way and the ``K`` nodes of highest cosine
similarity ``s = f_query . f_learn`` are returned with their scores.  Top-K
accuracy (Fig. 10(b)): a query is a hit when the node closest to the true
position is among the top ``K``.

Extension beyond the paper (the kit's default, ``region_samples`` > 0): a node
stands for its *region* -- the free cells closer to it than to any other node,
exactly the places whose queries count as hits for it -- so each node also
keeps ``f_region``, the embeddings of up to ``region_samples`` virtual scans
at farthest-point samples of its region (:func:`node_regions`; floorplan
pixels only, no scale), and a node's score is the maximum cosine similarity
over ``f_learn`` and ``f_region``.  ``region_samples=0`` is the paper's one
scan per node.

Any encoder can be plugged in: it must satisfy :class:`SceneEncoder` -- a
``dim`` attribute and ``embed_scans(scans) -> (n, dim)`` unit-norm float32
rows, whatever the scans' unit, scale and orientation.  :class:`TorchScanEncoder`
wraps the shipped network; :func:`load_encoder` loads it from ``data/`` and
checks its SHA-256.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, Sequence, runtime_checkable

import numpy as np
import torch

from fprepro.errors import FpreproError
from fprepro.paths import DATA
from fprepro.scan import Scan, scan_images

WEIGHTS = DATA / "encoder.pt"
CARD = DATA / "encoder_card.json"
REGION_SAMPLES = 32          # reference scans per node region (0: the paper's f_learn only)


@runtime_checkable
class SceneEncoder(Protocol):
    """What retrieval needs from an encoder."""

    dim: int

    def embed_scans(self, scans: Sequence[Scan]) -> np.ndarray:
        """Unit-norm embeddings ``(len(scans), dim)`` float32."""


class TorchScanEncoder:
    """A :class:`fprepro.localization.model.ScanEncoder` as a :class:`SceneEncoder`."""

    def __init__(self, model: torch.nn.Module, batch: int = 256):
        self.model = model
        self.size = int(model.config.size)
        self.dim = int(model.config.embedding)
        self.batch = batch

    def embed_images(self, images: np.ndarray) -> np.ndarray:
        was = self.model.training
        self.model.eval()
        out = []
        with torch.no_grad():
            for i in range(0, len(images), self.batch):
                x = torch.from_numpy(np.ascontiguousarray(images[i:i + self.batch], np.float32))[:, None]
                out.append(self.model(x).numpy())
        self.model.train(was)
        return np.concatenate(out) if out else np.zeros((0, self.dim), np.float32)

    def embed_scans(self, scans: Sequence[Scan]) -> np.ndarray:
        return self.embed_images(scan_images(list(scans), self.size))


def load_encoder(weights: Path | str = WEIGHTS, card: Path | str | None = None) -> TorchScanEncoder:
    """The shipped encoder: ``torch.load(weights_only=True)`` after checking the card's SHA-256."""
    from fprepro.localization.model import EncoderConfig, ScanEncoder
    from fprepro.localization.train import sha256
    weights = Path(weights)
    card = Path(card) if card is not None else weights.with_name(weights.stem + "_card.json")
    if not weights.exists():
        raise FpreproError(f"encoder weights {weights} are missing; train them with "
                           "'python -m fprepro train --profile full' (the kit never retrains silently)")
    if not card.exists():
        raise FpreproError(f"encoder card {card} is missing; it holds the config and SHA-256 of {weights.name}")
    info = json.loads(card.read_text())
    digest = sha256(weights)
    if digest != info.get("sha256"):
        raise FpreproError(f"encoder weights {weights} are corrupt: SHA-256 {digest[:12]}... does not match "
                           f"the card's {str(info.get('sha256'))[:12]}...; restore the file from git")
    try:
        state = torch.load(weights, map_location="cpu", weights_only=True)
        model = ScanEncoder(EncoderConfig.from_dict(info["encoder"]))
        model.load_state_dict(state)
    except Exception as err:  # a file that matches its hash but does not load is still a clear error
        raise FpreproError(f"encoder weights {weights} do not load: {err}") from err
    model.eval()
    return TorchScanEncoder(model)


# --------------------------------------------------------------------------- FTG node embeddings

def node_positions(graph) -> tuple[list, np.ndarray]:
    """Node ids and their ``(x, y)`` px of an FTG graph."""
    nodes = list(graph.nodes)
    xy = np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in nodes], float).reshape(-1, 2)
    return nodes, xy


def node_scans(free: np.ndarray, xy: np.ndarray, beams: int = 360) -> list[Scan]:
    """Virtual scans (heading 0) at node positions."""
    from fprepro.floorplan.raycast import virtual_scans
    return virtual_scans(free, xy, beams)


def node_regions(free: np.ndarray, node_xy: np.ndarray, samples: int, min_clearance_px: float = 2.0,
                 min_spacing_px: float = 1.0, stride: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Reference points of every node's region: ``(points (R, 2) px, owner node index (R,))``.

    A node's region is the free cells with clearance >= ``min_clearance_px`` closer (Euclidean) to it
    than to any other node.  Its references are up to ``samples`` farthest-point samples of the region,
    seeded by the node itself (which is not repeated), found for all nodes at once; sampling of a region
    stops when its farthest cell is within ``min_spacing_px`` of a chosen one.  Candidates are the cells
    on a grid of ``stride`` px (references need not be denser).  Deterministic.
    """
    from scipy.spatial import cKDTree
    from fprepro.floorplan.io import clearance
    node_xy = np.asarray(node_xy, float).reshape(-1, 2)
    grid = np.zeros(free.shape, bool)
    grid[::stride, ::stride] = True
    rows, cols = np.nonzero(grid & free & (clearance(free) >= min_clearance_px))
    if samples <= 0 or rows.size == 0 or len(node_xy) == 0:
        return np.zeros((0, 2)), np.zeros(0, int)
    pts = np.stack([cols + 0.5, rows + 0.5], axis=1)
    owner = cKDTree(node_xy).query(pts)[1]
    order = np.argsort(owner, kind="stable")
    pts, owner = pts[order], owner[order]
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    group = np.cumsum(np.r_[False, owner[1:] != owner[:-1]])          # region index of every cell
    d = np.linalg.norm(pts - node_xy[owner], axis=1)                   # distance to the nearest reference
    chosen = []
    for _ in range(samples):
        far = np.maximum.reduceat(d, starts)
        cand = np.flatnonzero((d == far[group]) & (d > min_spacing_px))
        if cand.size == 0:
            break
        first = cand[np.unique(group[cand], return_index=True)[1]]
        chosen.append(first)
        newest = np.full((len(starts), 2), np.nan)
        newest[group[first]] = pts[first]
        near = newest[group]
        upd = np.flatnonzero(np.isfinite(near[:, 0]))
        d[upd] = np.minimum(d[upd], np.hypot(*(pts[upd] - near[upd]).T))
    if not chosen:
        return np.zeros((0, 2)), np.zeros(0, int)
    idx = np.concatenate(chosen)
    idx = idx[np.argsort(owner[idx], kind="stable")]
    return pts[idx], owner[idx]


def add_node_embeddings(ftg, free: np.ndarray, encoder: SceneEncoder, beams: int = 360,
                        rotations: int = 1, region_samples: int = 0) -> np.ndarray:
    """Set ``f_learn`` on every FTG node (its virtual scan's embedding); return the ``(n, dim)`` matrix.

    ``rotations > 1``: ``f_learn`` is the normalised mean embedding of the node's virtual scan turned
    by ``rotations`` evenly spaced angles (a rotation-averaged descriptor; the query side is unchanged).
    ``region_samples > 0``: every node also gets ``f_region`` ``(m, dim)`` and ``region_xy`` ``(m, 2)`` px,
    the embeddings of virtual scans at :func:`node_regions` (``m <= region_samples``, possibly 0).
    """
    import networkx as nx
    graph = ftg if isinstance(ftg, nx.Graph) else ftg.graph
    nodes, xy = node_positions(graph)
    if not nodes:
        raise FpreproError("the FTG has no nodes to embed")
    scans = node_scans(free, xy, beams)
    emb = np.zeros((len(nodes), encoder.dim), np.float64)
    for k in range(max(1, int(rotations))):
        angle = 2 * np.pi * k / max(1, int(rotations))
        emb += encoder.embed_scans([s.rotated(angle) for s in scans] if k else scans)
    emb = (emb / np.linalg.norm(emb, axis=1, keepdims=True)).astype(np.float32)
    for n, e in zip(nodes, emb):
        graph.nodes[n]["f_learn"] = e
        graph.nodes[n].pop("f_region", None)
        graph.nodes[n].pop("region_xy", None)
    if region_samples > 0:
        ref_xy, owner = node_regions(free, xy, region_samples)
        ref = encoder.embed_scans(node_scans(free, ref_xy, beams)) if len(ref_xy) else np.zeros((0, encoder.dim))
        for i, n in enumerate(nodes):
            mine = owner == i
            graph.nodes[n]["f_region"] = np.asarray(ref[mine], np.float32).reshape(-1, encoder.dim)
            graph.nodes[n]["region_xy"] = ref_xy[mine].reshape(-1, 2)
    return emb


@dataclass(frozen=True)
class NodeIndex:
    """Node ids, positions and reference embeddings, ready for ranking.

    ``embeddings`` ``(R, dim)`` rows belong to node ``owner[r]`` (sorted; ``None``: row ``i`` is node ``i``).
    A node's score is the maximum cosine similarity over its rows.
    """

    nodes: list
    xy: np.ndarray
    embeddings: np.ndarray
    owner: np.ndarray | None = None

    @staticmethod
    def from_graph(graph) -> "NodeIndex":
        nodes, xy = node_positions(graph)
        missing = [n for n in nodes if "f_learn" not in graph.nodes[n]]
        if missing:
            raise FpreproError(f"{len(missing)} FTG nodes have no f_learn; call add_node_embeddings first")
        rows = [np.vstack([graph.nodes[n]["f_learn"][None], *([graph.nodes[n]["f_region"]]
                                                              if "f_region" in graph.nodes[n] else [])])
                for n in nodes]
        owner = np.repeat(np.arange(len(nodes)), [len(r) for r in rows])
        return NodeIndex(nodes, xy, np.concatenate(rows).astype(np.float32),
                         owner if len(owner) > len(nodes) else None)

    def scores(self, query: np.ndarray) -> np.ndarray:
        """``(n_queries, n_nodes)``: each node's best cosine similarity over its reference rows."""
        s = np.atleast_2d(query) @ self.embeddings.T
        if self.owner is None:
            return s
        starts = np.flatnonzero(np.r_[True, self.owner[1:] != self.owner[:-1]])
        return np.maximum.reduceat(s, starts, axis=1)

    def rank(self, query: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Indices (into ``nodes``) and scores of the top ``k`` nodes for each query row."""
        s = self.scores(query)
        k = s.shape[1] if k is None else min(k, s.shape[1])
        part = np.argpartition(-s, k - 1, axis=1)[:, :k] if k < s.shape[1] else np.tile(np.arange(s.shape[1]), (len(s), 1))
        ps = np.take_along_axis(s, part, 1)
        order = np.argsort(-ps, axis=1, kind="stable")
        idx = np.take_along_axis(part, order, 1)
        return idx, np.take_along_axis(s, idx, 1)


def retrieve(graph, query: Scan, encoder: SceneEncoder, k: int = 10) -> list[tuple[object, float]]:
    """The top-``k`` FTG nodes for one query scan, as ``(node, cosine score)`` best first."""
    index = NodeIndex.from_graph(graph)
    idx, score = index.rank(encoder.embed_scans([query]), k)
    return [(index.nodes[i], float(s)) for i, s in zip(idx[0], score[0])]


def topk_hits(index: NodeIndex, query_emb: np.ndarray, true_xy: np.ndarray, kmax: int = 20) -> np.ndarray:
    """``(n_queries, kmax)`` bool: the node closest to the true position is within the top ``K`` (K=1..kmax)."""
    d = np.linalg.norm(true_xy[:, None, :] - index.xy[None, :, :], axis=2)
    closest = np.argmin(d, axis=1)
    s = index.scores(query_emb)
    rank = (s > s[np.arange(len(s)), closest][:, None]).sum(1)        # 0 = best
    return rank[:, None] < np.arange(1, kmax + 1)[None, :]


# --------------------------------------------------------------------------- queries

def corrupted_queries(free: np.ndarray, n: int, seed: int, corruption=None, min_clearance_px: float = 2.0,
                      beams: int = 360) -> tuple[np.ndarray, list[Scan]]:
    """``n`` random free true positions and corrupted query scans there (rotation, scale 0.5-2, occlusion, crop)."""
    from fprepro.floorplan.io import clearance
    from fprepro.floorplan.raycast import virtual_ranges
    from fprepro.localization.dataset import CorruptionConfig, corrupt_ranges, sample_free_points
    rng = np.random.default_rng(seed)
    clear = clearance(free)
    xy = sample_free_points(free, n, rng, min_clearance_px, clear)
    max_range = float(np.hypot(*free.shape))
    r = virtual_ranges(free, xy, beams, max_range, clear)
    rc, hit, cmax = corrupt_ranges(r, max_range, rng, corruption or CorruptionConfig())
    return xy, [Scan(rc[i], float(cmax[i]), "px", 0.0, hit[i]) for i in range(n)]


def evaluate_retrieval(free: np.ndarray, graph, encoder: SceneEncoder, queries: int = 200, seed: int = 0,
                       kmax: int = 20, observations=None, rotations: int = 1,
                       region_samples: int = REGION_SAMPLES) -> dict:
    """Top-K accuracy (K = 1..kmax) on one plan. ``observations``: ``(true_xy, scans)``; default corrupted
    virtual scans.  Node embeddings are (re)computed with ``rotations`` and ``region_samples``
    (see :func:`add_node_embeddings`; 0 is the paper's one scan per node)."""
    add_node_embeddings(graph, free, encoder, rotations=rotations, region_samples=region_samples)
    index = NodeIndex.from_graph(graph)
    xy, scans = observations if observations is not None else corrupted_queries(free, queries, seed)
    hits = topk_hits(index, encoder.embed_scans(scans), np.asarray(xy, float), kmax)
    acc = hits.mean(0)
    return {"queries": int(len(scans)), "nodes": int(len(index.nodes)),
            "topk": [float(a) for a in acc], "top1": float(acc[0]), "top5": float(acc[min(4, kmax - 1)]),
            "top10": float(acc[min(9, kmax - 1)])}


# --------------------------------------------------------------------------- validation during training

def _farthest_points(xy: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    k = min(k, len(xy))
    chosen = [int(rng.integers(len(xy)))]
    d = np.linalg.norm(xy - xy[chosen[0]], axis=1)
    for _ in range(k - 1):
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(xy - xy[i], axis=1))
    return np.array(chosen)


def validation_metrics(encoder: TorchScanEncoder, plans, config, seed: int = 0, references: int = 80) -> dict:
    """On validation plans: cosine similarity of positive / negative pairs (clean vs corrupted view),
    their ROC AUC, and a retrieval proxy -- top-1/5/10 with ``references`` farthest-point scan
    positions standing in for nodes and the other scans as corrupted queries."""
    from fprepro.localization.dataset import corrupt_ranges, render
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
        ref = _farthest_points(p.xy, references, rng)
        qry = np.setdiff1d(np.arange(p.n), ref)
        index = NodeIndex(list(ref), p.xy[ref], clean[ref])
        hits.append(topk_hits(index, noisy[qry], p.xy[qry], 10))
    pos, neg, hits = np.concatenate(pos), np.concatenate(neg), np.concatenate(hits)
    return {"pos_mean": float(pos.mean()), "neg_mean": float(neg.mean()), "auc": roc_auc(pos, neg),
            "proxy_top1": float(hits[:, 0].mean()), "proxy_top5": float(hits[:, 4].mean()),
            "proxy_top10": float(hits[:, 9].mean())}


def roc_auc(pos: np.ndarray, neg: np.ndarray) -> float:
    """Probability that a random positive scores above a random negative (ties count half)."""
    if pos.size == 0 or neg.size == 0:
        return float("nan")
    allv = np.concatenate([pos, neg])
    from scipy.stats import rankdata
    ranks = rankdata(allv)
    return float((ranks[:pos.size].sum() - pos.size * (pos.size + 1) / 2) / (pos.size * neg.size))


# --------------------------------------------------------------------------- evaluation scenes (Fig. 10)

def evaluation_scene_metrics(encoder: SceneEncoder, scenes: Sequence[str] = ("hm3d_1", "hm3d_5", "hm3d_9"),
                             queries: int = 300, seed: int = 0, kmax: int = 20, progress: bool = False,
                             sources: Sequence[str] = ("world", "virtual"),
                             region_samples: Sequence[int] = (REGION_SAMPLES, 0)) -> dict:
    """Top-K curves (K = 1..kmax) on the evaluation scenes, for every observation source and node descriptor.

    ``world``: outer boundaries from the cluttered pybullet world at true poses
    (:func:`fprepro.eval.retrieval.world_observations`); ``virtual``:
    corrupted virtual scans at random free poses (:func:`corrupted_queries`).
    Keys ``"<source>"`` for the first of ``region_samples`` (the kit's default), ``"<source>_regionM"`` for
    the others (``M = 0``: the paper's one scan per node).
    """
    from tqdm.auto import tqdm
    from fprepro.floorplan.hm3d import load_hm3d
    from fprepro.floorplan.interpreter import interpret
    from fprepro.eval.retrieval import observation_source, world_observations
    out = {}
    for src in sources:
        if src == "world" and observation_source() != "world":
            continue
        res = {m: {} for m in region_samples}
        for i, name in enumerate(tqdm(scenes, desc=f"evaluation scenes ({src})", disable=not progress)):
            plan = load_hm3d(name)
            it = interpret(plan)
            obs = world_observations(name, queries, seed + i) if src == "world" else None
            for m in region_samples:
                res[m][name] = evaluate_retrieval(plan.free, it.graph, encoder, queries, seed + i, kmax, obs,
                                                  region_samples=m)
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
