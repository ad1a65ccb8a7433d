"""Floorplan Topology Graph extraction (paper III-A.1, Fig. 2b).

From the one-pixel GVD ``P_gvd`` (:mod:`fprepro.floorplan.gvd`):

    W(x)  = { y | y in N_4(x) and y in P_gvd }
    V^f   = { x | x in P_gvd and |W(x)| >= 3 }

Touching vertex pixels form one vertex (at the pixel of largest clearance).
Beyond the paper's criterion, the tips of dead-end branches (``|W(x)| = 1``)
are vertices too where they stand clear of walls (clearance at least
``max(3, prune_radius / 4)`` px; ``dead_ends=True``, the default): after spur
pruning, the GVD of a dead-end corridor or of a small room with one door ends
in such a tip, and without it that place would have no node and no scan.
Tips in room corners (clearance near 0) stay plain GVD pixels.
Edges ``E^f`` join vertices that a GVD branch connects: the branches are the
GVD pixels that are not vertices, ordered by a breadth-first (Dijkstra on unit
and diagonal steps) search from the vertex they leave, all branches at once
(scipy.sparse.csgraph).  Before that, dead-end spurs shorter than the pruning
radius are removed (:func:`fprepro.floorplan.gvd.prune_spurs`).  Each edge keeps its ``length`` in pixels and its
pixel ``polyline`` (simplified to 1 px; ``length`` is its Euclidean length).  A GVD piece with no junction (a loop, a lone corridor)
gets one vertex where its clearance is largest.  Finally, radius-based pruning
(as in [7]) sparsifies the graph: taking vertices by decreasing clearance, a
vertex within ``prune_radius`` of one already kept (and joined to it by a GVD
path no longer than twice the radius) is merged into it.

Node attributes: ``x``, ``y`` -- continuous floorplan coordinates of the node's
pixel centre (x = column + 0.5, y = row + 0.5), ``clearance`` in pixels.
Every node lies in free space.  Per free-space region, only the largest GVD
piece is kept (others are wall-roughness artefacts), so the FTG of a connected
free space is connected.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import networkx as nx
import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from fprepro.errors import FpreproError
from fprepro.floorplan.gvd import DistanceMap, brushfire_gvd, prune_spurs
from fprepro.stages import GVDMethod, check_ftg

EIGHT = np.ones((3, 3), bool)


@dataclass
class FTG:
    """The Floorplan Topology Graph and what it was read from.

    ``graph`` obeys the FTG contract (:func:`fprepro.stages.check_ftg`): nodes ``x``, ``y``,
    ``clearance`` (pixels); edges ``length`` (pixels) and ``polyline`` (``[[x, y], ...]`` pixels).
    Later stages add Table I attributes to the nodes (``f_learn``, SIFT keypoints and descriptors).
    """

    graph: nx.Graph
    gvd: np.ndarray            # (H, W) bool one-pixel GVD (largest piece per free region)
    distance: np.ndarray       # (H, W) clearance in pixels
    prune_radius: float

    def node_xy(self) -> np.ndarray:
        """``(N, 2)`` node coordinates (pixels) in ``graph.nodes`` order."""
        return np.array([[d["x"], d["y"]] for _, d in self.graph.nodes(data=True)], float).reshape(-1, 2)


def default_prune_radius(shape: tuple[int, int]) -> float:
    """3 % of the larger image side, at least 8 px."""
    return max(8.0, 0.03 * max(shape))


def main_gvd_pieces(gvd: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Keep, in each free-space region (4-connected), only its largest 4-connected GVD piece."""
    pieces, n = ndimage.label(gvd)          # 4-connected, like the GVD and the free regions
    if n == 0:
        return gvd
    regions = ndimage.label(free)[0]
    size = np.bincount(pieces.ravel(), minlength=n + 1)
    size[0] = 0
    pix = np.flatnonzero(pieces.ravel())
    region_of_piece = np.zeros(n + 1, np.int64)
    region_of_piece[pieces.ravel()[pix]] = regions.ravel()[pix]
    best = np.zeros(regions.max() + 1, np.int64)
    order = np.argsort(size[1:])          # ascending: the last write per region wins
    best[region_of_piece[1:][order]] = order + 1
    keep = np.zeros(n + 1, bool)
    keep[best[best > 0]] = True
    return keep[pieces]


def _pixel_graph(mask: np.ndarray):
    """Sparse 4-neighbour graph of the True pixels of ``mask`` (the GVD is 4-connected)."""
    h, w = mask.shape
    ids = -np.ones(mask.shape, np.int64)
    rr, cc = np.nonzero(mask)
    ids[rr, cc] = np.arange(rr.size)
    rows, cols, wts = [], [], []
    for dr, dc in ((0, 1), (1, 0)):
        r2, c2 = rr + dr, cc + dc
        ok = (r2 < h) & (c2 >= 0) & (c2 < w)
        a, r2, c2 = np.flatnonzero(ok), r2[ok], c2[ok]
        b = ids[r2, c2]
        m = b >= 0
        rows.append(a[m]); cols.append(b[m]); wts.append(np.full(m.sum(), np.hypot(dr, dc)))
    rows, cols, wts = map(np.concatenate, (rows, cols, wts))
    g = sparse.coo_matrix((wts, (rows, cols)), shape=(rr.size, rr.size)).tocsr()
    return g + g.T, rr, cc, ids


def _vertices(gvd: np.ndarray, distance: np.ndarray, tip_clearance: float | None):
    """Vertex label image: clusters of |W(x)| >= 3 pixels, of dead-end tips
    (|W(x)| = 1) whose clearance is at least ``tip_clearance`` (None: no tips),
    plus one vertex per piece that has neither (a loop)."""
    p = np.pad(gvd, 1)
    w4 = (p[:-2, 1:-1].astype(np.int8) + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:])
    vpix = gvd & (w4 >= 3)
    if tip_clearance is not None:
        vpix |= gvd & (w4 <= 1) & (distance >= tip_clearance)
    vlab, nv = ndimage.label(vpix, EIGHT)
    pieces, npieces = ndimage.label(gvd)
    has_vertex = np.zeros(npieces + 1, bool)
    has_vertex[pieces[vpix]] = True
    rr, cc = np.nonzero(gvd)
    lone = ~has_vertex[pieces[rr, cc]]
    if lone.any():                                  # the pixel of largest clearance of each such piece
        rr, cc = rr[lone], cc[lone]
        lab = pieces[rr, cc]
        order = np.lexsort((-distance[rr, cc], lab))
        first = order[np.r_[True, lab[order][1:] != lab[order][:-1]]]
        vlab[rr[first], cc[first]] = nv + 1 + np.arange(first.size)
        nv += first.size
    return vlab, nv


def _vertex_sites(vlab: np.ndarray, nv: int, distance: np.ndarray) -> np.ndarray:
    """``(nv, 2)`` (row, col) of each vertex cluster's pixel of largest clearance."""
    rr, cc = np.nonzero(vlab)
    lab = vlab[rr, cc]
    order = np.lexsort((-distance[rr, cc], lab))       # by label, then clearance descending
    first = np.ones(order.size, bool)
    first[1:] = lab[order][1:] != lab[order][:-1]
    sites = np.zeros((nv, 2), np.int64)
    sites[lab[order][first] - 1] = np.stack([rr[order][first], cc[order][first]], 1)
    return sites


def _branch_edges(gvd, vlab, nv):
    """Edges ``(u, v, rows, cols)`` along GVD branches between vertices (rows/cols: the branch pixels)."""
    g, rr, cc, ids = _pixel_graph(gvd)
    vert = vlab[rr, cc]                           # 0 for branch pixels
    coo = g.tocoo()
    i, j, wt = coo.row, coo.col, coo.data
    # branch-to-branch links form the branches; vertex-to-branch links are where they leave
    bb = (vert[i] == 0) & (vert[j] == 0)
    branch_graph = sparse.coo_matrix((wt[bb], (i[bb], j[bb])), shape=g.shape).tocsr()
    nb, blab = csgraph.connected_components(branch_graph, directed=False)
    vb = (vert[i] > 0) & (vert[j] == 0)
    touch_v, touch_p = vert[i[vb]], j[vb]
    edges = []
    if touch_p.size:
        branch = blab[touch_p]
        # one start pixel per branch: its first contact with a vertex
        order = np.lexsort((touch_v, branch))
        first = np.ones(order.size, bool)
        first[1:] = branch[order][1:] != branch[order][:-1]
        starts = touch_p[order][first]
        dist = csgraph.dijkstra(branch_graph, directed=False, indices=starts, min_only=True)
        by_branch = np.lexsort((dist, blab))             # pixels grouped by branch, each in path order
        bounds = np.searchsorted(blab[by_branch], np.arange(nb + 1))
        for b in np.unique(branch):
            sel = branch == b
            vs = np.unique(touch_v[sel])
            if vs.size < 2:
                continue                                  # a dead end or a loop onto one vertex
            members = by_branch[bounds[b]:bounds[b + 1]]
            start_v = touch_v[sel][np.argmin(dist[touch_p[sel]])]
            for v in vs:
                if v == start_v:
                    continue
                end = touch_p[sel][touch_v[sel] == v]
                far = end[np.argmax(dist[end])]
                path = members[dist[members] <= dist[far]]
                edges.append((int(start_v), int(v), rr[path], cc[path]))
    # vertex clusters that touch each other directly
    vv = (vert[i] > 0) & (vert[j] > 0) & (vert[i] < vert[j])
    for a, b in set(zip(vert[i[vv]].tolist(), vert[j[vv]].tolist())):
        edges.append((a, b, np.zeros(0, np.int64), np.zeros(0, np.int64)))
    return edges


def _build_graph(sites, distance, edges) -> nx.Graph:
    g = nx.Graph()
    for k, (r, c) in enumerate(sites, start=1):
        g.add_node(k, x=float(c) + 0.5, y=float(r) + 0.5, clearance=float(distance[r, c]))
    for u, v, pr, pc in edges:
        if u == v:
            continue
        ends = sites[[u - 1, v - 1]][:, ::-1] + 0.5
        pts = np.vstack([ends[:1], np.stack([pc, pr], 1) + 0.5, ends[1:]])
        poly = cv2.approxPolyDP(pts.astype(np.float32).reshape(-1, 1, 2), 1.0, False).reshape(-1, 2)
        length = float(np.hypot(*np.diff(poly, axis=0).T).sum())
        if g.has_edge(u, v) and g.edges[u, v]["length"] <= length:
            continue
        g.add_edge(u, v, length=length, polyline=poly.astype(float).round(2).tolist())
    return g


def _merge(g: nx.Graph, keep, drop) -> None:
    """Contract node ``drop`` into ``keep``: each of its edges now runs keep -> drop -> neighbour."""
    k = [g.nodes[keep]["x"], g.nodes[keep]["y"]]
    d = [g.nodes[drop]["x"], g.nodes[drop]["y"]]
    hop = float(np.hypot(k[0] - d[0], k[1] - d[1]))
    for nbr, data in list(g[drop].items()):
        if nbr == keep:
            continue
        length = data["length"] + hop
        if g.has_edge(keep, nbr) and g.edges[keep, nbr]["length"] <= length:
            continue
        poly = data["polyline"]
        if poly and np.hypot(*np.subtract(poly[-1], d)) < np.hypot(*np.subtract(poly[0], d)):
            poly = poly[::-1]                            # orient it to start at the dropped node
        g.add_edge(keep, nbr, length=length, polyline=[k] + poly)
    g.remove_node(drop)


def prune_by_radius(g: nx.Graph, radius: float) -> nx.Graph:
    """Radius-based pruning: merge vertices within ``radius`` into stronger kept ones."""
    order = sorted(g.nodes, key=lambda n: -g.nodes[n]["clearance"])
    kept: list = []
    kept_xy = np.zeros((0, 2))
    for n in order:
        if n not in g:
            continue
        xy = np.array([g.nodes[n]["x"], g.nodes[n]["y"]])
        close = np.hypot(*(kept_xy - xy).T) <= radius if kept else np.zeros(0, bool)
        near = [kept[i] for i in np.flatnonzero(close)]
        if near:
            reach = nx.single_source_dijkstra_path_length(g, n, cutoff=2 * radius, weight="length")
            joined = [k for k in near if k in reach]
            if joined:
                _merge(g, min(joined, key=reach.get), n)
                continue
        kept.append(n)
        kept_xy = np.vstack([kept_xy, xy])
    return nx.convert_node_labels_to_integers(g, ordering="sorted")


def extract_ftg(free: np.ndarray, prune_radius: float | None = None,
                distance_map: DistanceMap | None = None, dead_ends: bool = True,
                gvd: GVDMethod = brushfire_gvd) -> FTG:
    """The FTG of a free-space mask (pixels); see the module docstring.

    ``gvd`` is the GVD method (:class:`fprepro.stages.GVDMethod`): the kit's brushfire GVD by
    default; any function ``DistanceMap -> one-pixel 4-connected bool mask`` can replace it.
    """
    free = np.asarray(free, bool)
    radius = default_prune_radius(free.shape) if prune_radius is None else float(prune_radius)
    if not np.isfinite(radius) or radius < 0:
        raise FpreproError(f"prune radius must be a non-negative number of pixels, got {prune_radius}")
    dm = DistanceMap.from_free(free) if distance_map is None else distance_map
    distance = dm.distance
    pixels = np.asarray(gvd(dm), bool)
    if pixels.shape != free.shape:
        raise FpreproError(f"the GVD method returned a {pixels.shape} mask for a {free.shape} plan; "
                           "it must return one bool per floorplan pixel")
    pixels = prune_spurs(pixels & free, dm, radius)
    pixels = main_gvd_pieces(pixels, free)
    vlab, nv = _vertices(pixels, distance, max(3.0, 0.25 * radius) if dead_ends else None)
    sites = _vertex_sites(vlab, nv, distance)
    graph = _build_graph(sites, distance, _branch_edges(pixels, vlab, nv))
    if radius > 0:
        graph = prune_by_radius(graph, radius)
    return FTG(check_ftg(graph), pixels, distance, radius)
