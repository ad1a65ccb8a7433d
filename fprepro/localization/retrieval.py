"""Top-K floorplan-node retrieval by learned geometric features (paper III-C.1, Fig. 10).

Every FTG node gets the attribute ``f_learn`` (Table I): the embedding of its
virtual scan.  A query scan (the robot's outer boundary) is embedded the same
way and the ``K`` nodes of highest cosine similarity ``s = f_query . f_learn``
are returned with their scores.

Extension beyond the paper (the kit's default, ``region_samples`` > 0): a node
stands for its *region* -- the free cells closer to it than to any other node,
exactly the places whose queries count as hits for it in Fig. 10(b) -- so each
node also keeps ``f_region``, the embeddings of up to ``region_samples`` virtual
scans at farthest-point samples of its region (:func:`node_regions`; floorplan
pixels only, no scale), and a node's score is the maximum cosine similarity
over ``f_learn`` and ``f_region``.  ``region_samples=0`` is the paper's one
scan per node.

Any encoder can be plugged in: it must satisfy :class:`fprepro.stages.SceneEncoder`
(``dim`` and ``embed_scans``).  The shipped one is
:func:`fprepro.localization.encoder.load_encoder`.  Everything here is robot
side: no true pose, no true scale; top-K accuracy against the truth is the
evaluator's (:mod:`fprepro.eval.retrieval`).
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from fprepro.errors import FpreproError
from fprepro.floorplan.io import clearance
from fprepro.floorplan.raycast import virtual_scans
from fprepro.scan import Scan
from fprepro.stages import SceneEncoder, check_ftg

REGION_SAMPLES = 32          # reference scans per node region (0: the paper's f_learn only)


# --------------------------------------------------------------------------- FTG node embeddings

def node_positions(graph) -> tuple[list, np.ndarray]:
    """Node ids and their ``(x, y)`` px of an FTG graph."""
    nodes = list(graph.nodes)
    xy = np.array([[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in nodes], float).reshape(-1, 2)
    return nodes, xy


def node_scans(free: np.ndarray, xy: np.ndarray, beams: int = 360, clearance_px: np.ndarray | None = None) -> list[Scan]:
    """Virtual scans (heading 0) at node positions (``clearance_px``: ``clearance(free)``, if at hand)."""
    return virtual_scans(free, xy, beams, clearance=clearance_px)


def farthest_points(pts: np.ndarray, group: np.ndarray, seeds: np.ndarray, samples: int,
                    min_spacing: float = 0.0) -> np.ndarray:
    """Farthest-point sampling in every group at once: indices into ``pts`` of up to ``samples`` per group.

    ``pts`` ``(P, 2)`` sorted by ``group`` (``0..G-1``, every group non-empty), ``seeds`` ``(G, 2)`` the
    point each group's sampling starts from (not itself returned).  Each round adds, in every group, its
    point farthest from the chosen ones (first on ties); a group stops when that distance is not above
    ``min_spacing``.  Result sorted by group, in the order chosen.  Deterministic, vectorised over groups.
    """
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    d = np.linalg.norm(pts - seeds[group], axis=1)                 # distance to the nearest chosen point
    chosen = []
    for _ in range(samples):
        far = np.maximum.reduceat(d, starts)
        cand = np.flatnonzero((d == far[group]) & (d > min_spacing))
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
        return np.zeros(0, int)
    idx = np.concatenate(chosen)
    return idx[np.argsort(group[idx], kind="stable")]


def node_regions(free: np.ndarray, node_xy: np.ndarray, samples: int, min_clearance_px: float = 2.0,
                 min_spacing_px: float = 1.0, stride: int = 2,
                 clearance_px: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Reference points of every node's region: ``(points (R, 2) px, owner node index (R,))``.

    A node's region is the free cells with clearance >= ``min_clearance_px`` closer (Euclidean) to it
    than to any other node.  Its references are up to ``samples`` farthest-point samples of the region
    (:func:`farthest_points`), seeded by the node itself (which is not repeated); sampling of a region
    stops when its farthest cell is within ``min_spacing_px`` of a chosen one.  Candidates are the cells
    on a grid of ``stride`` px (references need not be denser).  Deterministic.  ``clearance_px``:
    ``clearance(free)``, if the caller has it.
    """
    node_xy = np.asarray(node_xy, float).reshape(-1, 2)
    grid = np.zeros(free.shape, bool)
    grid[::stride, ::stride] = True
    clr = clearance(free) if clearance_px is None else clearance_px
    rows, cols = np.nonzero(grid & free & (clr >= min_clearance_px))
    if samples <= 0 or rows.size == 0 or len(node_xy) == 0:
        return np.zeros((0, 2)), np.zeros(0, int)
    pts = np.stack([cols + 0.5, rows + 0.5], axis=1)
    owner = cKDTree(node_xy).query(pts)[1]
    order = np.argsort(owner, kind="stable")
    pts, owner = pts[order], owner[order]
    group = np.cumsum(np.r_[False, owner[1:] != owner[:-1]])          # region index of every cell
    first_of_group = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    idx = farthest_points(pts, group, node_xy[owner[first_of_group]], samples, min_spacing_px)
    if idx.size == 0:
        return np.zeros((0, 2)), np.zeros(0, int)
    return pts[idx], owner[idx]


def add_node_embeddings(ftg, free: np.ndarray, encoder: SceneEncoder, beams: int = 360,
                        rotations: int = 1, region_samples: int = 0) -> np.ndarray:
    """Set ``f_learn`` on every FTG node (its virtual scan's embedding); return the ``(n, dim)`` matrix.

    ``rotations > 1``: ``f_learn`` is the normalised mean embedding of the node's virtual scan turned
    by ``rotations`` evenly spaced angles (a rotation-averaged descriptor; the query side is unchanged).
    ``region_samples > 0``: every node also gets ``f_region`` ``(m, dim)`` and ``region_xy`` ``(m, 2)`` px,
    the embeddings of virtual scans at :func:`node_regions` (``m <= region_samples``, possibly 0).
    The virtual scans themselves are kept as ``virtual_scans``: ``{"xy": (1 + m, 2) px, "scans": [...]}``,
    the node's own (heading 0) first, then its region references', so
    :func:`~fprepro.localization.sift_pose.add_sift_features` need not cast the same rays again.
    """
    graph = check_ftg(ftg if isinstance(ftg, nx.Graph) else ftg.graph)
    nodes, xy = node_positions(graph)
    if not nodes:
        raise FpreproError("the FTG has no nodes to embed")
    clr = clearance(free)
    scans = node_scans(free, xy, beams, clr)
    emb = np.zeros((len(nodes), encoder.dim), np.float64)
    for k in range(max(1, int(rotations))):
        angle = 2 * np.pi * k / max(1, int(rotations))
        emb += encoder.embed_scans([s.rotated(angle) for s in scans] if k else scans)
    emb = (emb / np.linalg.norm(emb, axis=1, keepdims=True)).astype(np.float32)
    for n, e, p, scan in zip(nodes, emb, xy, scans):
        graph.nodes[n].update(f_learn=e, virtual_scans={"xy": p[None].copy(), "scans": [scan]})
        graph.nodes[n].pop("f_region", None)
        graph.nodes[n].pop("region_xy", None)
    if region_samples > 0:
        ref_xy, owner = node_regions(free, xy, region_samples, clearance_px=clr)
        ref_scans = node_scans(free, ref_xy, beams, clr) if len(ref_xy) else []
        ref = encoder.embed_scans(ref_scans) if len(ref_xy) else np.zeros((0, encoder.dim))
        for i, n in enumerate(nodes):
            mine = np.flatnonzero(owner == i)
            d = graph.nodes[n]
            d.update(f_region=np.asarray(ref[mine], np.float32).reshape(-1, encoder.dim),
                     region_xy=ref_xy[mine].reshape(-1, 2))
            d["virtual_scans"] = {"xy": np.vstack([d["virtual_scans"]["xy"], d["region_xy"]]),
                                  "scans": d["virtual_scans"]["scans"] + [ref_scans[j] for j in mine]}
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

    def _starts(self) -> np.ndarray:
        return np.flatnonzero(np.r_[True, self.owner[1:] != self.owner[:-1]])

    def scores(self, query: np.ndarray) -> np.ndarray:
        """``(n_queries, n_nodes)``: each node's best cosine similarity over its reference rows."""
        s = np.atleast_2d(query) @ self.embeddings.T
        return s if self.owner is None else np.maximum.reduceat(s, self._starts(), axis=1)

    def top_references(self, query: np.ndarray, k: int) -> list[tuple]:
        """``(node, score, reference)`` of the top ``k`` nodes for one query: ``reference`` is the node's
        best-scoring row (None: its own scan ``f_learn``; r: its region reference r)."""
        raw = np.atleast_2d(query)[:1] @ self.embeddings.T
        if self.owner is None:
            idx, score = self._top(raw, k)
            return [(self.nodes[i], float(c), None) for i, c in zip(idx[0], score[0])]
        starts = self._starts()
        idx, score = self._top(np.maximum.reduceat(raw, starts, axis=1), k)
        ends = np.r_[starts[1:], raw.shape[1]]
        best = [int(np.argmax(raw[0, starts[i]:ends[i]])) for i in idx[0]]
        return [(self.nodes[i], float(c), b - 1 if b else None) for i, c, b in zip(idx[0], score[0], best)]

    def rank(self, query: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Indices (into ``nodes``) and scores of the top ``k`` nodes for each query row."""
        return self._top(self.scores(query), k)

    @staticmethod
    def _top(s: np.ndarray, k: int | None) -> tuple[np.ndarray, np.ndarray]:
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
