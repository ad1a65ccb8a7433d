"""The hierarchical floorplan graph ``H`` and its incremental augmentation (paper III-D, Table I, Fig. 8, Fig. 9).

``H`` is **one** networkx graph whose nodes carry ``layer`` = ``"floorplan"`` or ``"waypoint"``:

- the *floorplan layer* is the FTG (III-A) with its Table I attributes, node ids ``("f", n)``; these are
  places the plan promises but the robot has not verified;
- the *waypoint layer* starts empty and grows from the waypoint subgraphs perception builds in the
  robot's egocentric map (III-B.1), node ids ``("w", k)``, each with a ``count`` of the observations
  merged into it; these are places the robot has seen to be traversable;
- every waypoint node has one *interlayer edge* to its nearest floorplan node,
  ``E^l(v^w) = (v^w, argmin_{v^f} dist(v^w, v^f))``.

Every node has ``x``, ``y`` in **floorplan pixels**; every edge ``layer`` (floorplan, waypoint or
interlayer) and ``length`` (pixels); floorplan edges keep the FTG's GVD ``polyline`` (pixels).

Augmentation, per step (III-D.2, Fig. 9): the waypoint subgraph (odometry metres) is moved into the
floorplan frame with the similarity :func:`fprepro.geometry.odometry_to_floorplan` (the robot's pose and
scale); for each of its nodes the nearest waypoint node of ``H`` is found (``scipy.spatial.cKDTree``): at
least ``d_min`` away, the node is **added**; nearer, it is **merged** (running mean of the positions,
``count`` + 1).  The subgraph's edges are carried over between the nodes they map to, new and moved nodes
get their interlayer edge, and waypoint nodes on cells the egocentric map now holds occupied are
**removed**.  ``d_min`` is set in metres and converted with the same scale.

Beyond the paper (selectable, ``clearance_m``; 0 is the paper's rule): the planner's path joins the nodes
by straight lines, but a subgraph edge is a GVD curve whose chord can cut a corner through clutter, and a
floorplan edge can run through furniture the plan does not show.  With ``clearance_m > 0`` a waypoint
edge whose straight segment passes closer than ``clearance_m`` to a cell the egocentric map holds
occupied is removed too (the navigation agent passes the robot radius), and a floorplan or interlayer
edge whose segment runs through an occupied cell is marked ``blocked`` (kept, so the floorplan layer stays
connected, but the planner charges it ``w^f`` once more), so paths avoid segments the robot has seen
blocked.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from fprepro.clearance import distance_to_occupied
from fprepro.errors import FpreproError
from fprepro.geometry import Similarity2D
from fprepro.perception.occupancy import FlatMap

FLOORPLAN, WAYPOINT, INTERLAYER = "floorplan", "waypoint", "interlayer"


@dataclass
class AugmentResult:
    """What one augmentation step did (node ids of ``H``)."""

    added: list = field(default_factory=list)
    merged: list = field(default_factory=list)
    removed: list = field(default_factory=list)
    edges_added: int = 0
    edges_removed: int = 0


def _xy(g: nx.Graph, nodes) -> np.ndarray:
    return np.array([[g.nodes[n]["x"], g.nodes[n]["y"]] for n in nodes], float).reshape(-1, 2)


@dataclass
class HierarchicalGraph:
    """``H``: the floorplan layer (the FTG) and the waypoint layer, in floorplan pixels."""

    graph: nx.Graph = field(default_factory=nx.Graph)
    _next: int = 0

    @classmethod
    def from_ftg(cls, ftg: nx.Graph) -> "HierarchicalGraph":
        """The floorplan layer from an FTG (nodes with ``x``, ``y`` px; Table I attributes kept)."""
        if ftg.number_of_nodes() == 0:
            raise FpreproError("the FTG has no nodes: a hierarchical graph needs a floorplan layer")
        g = nx.Graph()
        for n, d in ftg.nodes(data=True):
            g.add_node(("f", n), **{**d, "layer": FLOORPLAN, "x": float(d["x"]), "y": float(d["y"])})
        for a, b, d in ftg.edges(data=True):
            length = float(np.hypot(ftg.nodes[a]["x"] - ftg.nodes[b]["x"], ftg.nodes[a]["y"] - ftg.nodes[b]["y"]))
            extra = {"polyline": np.asarray(d["polyline"], float)} if d.get("polyline") is not None else {}
            g.add_edge(("f", a), ("f", b), layer=FLOORPLAN, length=float(d.get("length", length)), **extra)
        return cls(g)

    # -- layers
    def nodes(self, layer: str) -> list:
        return [n for n, d in self.graph.nodes(data=True) if d["layer"] == layer]

    def layer_xy(self, layer: str) -> tuple[list, np.ndarray]:
        nodes = self.nodes(layer)
        return nodes, _xy(self.graph, nodes)

    def floorplan_layer(self) -> nx.Graph:
        """The floorplan layer alone (the F Node Only baseline plans on it)."""
        return self.graph.subgraph(self.nodes(FLOORPLAN)).copy()

    # -- edges
    def _link(self, a, b, layer: str) -> None:
        pa, pb = _xy(self.graph, [a, b])
        self.graph.add_edge(a, b, layer=layer, length=float(np.hypot(*(pa - pb))))

    def _interlayer(self, nodes: list) -> None:
        """(Re)connect waypoint ``nodes`` to their nearest floorplan node."""
        fnodes, fxy = self.layer_xy(FLOORPLAN)
        tree = cKDTree(fxy)
        for n in nodes:
            for m in [m for m in self.graph[n] if self.graph.edges[n, m]["layer"] == INTERLAYER]:
                self.graph.remove_edge(n, m)
            _, i = tree.query(_xy(self.graph, [n])[0])
            self._link(n, fnodes[int(i)], INTERLAYER)

    # -- III-D.2
    def augment(self, subgraph: nx.Graph, odom_to_fp: Similarity2D, d_min_m: float,
                flat: FlatMap | None = None, clearance_m: float = 0.0) -> AugmentResult:
        """One augmentation step with a waypoint subgraph in odometry metres (see the module docstring).

        ``odom_to_fp`` maps odometry metres to floorplan pixels (its scale is pixels per metre, so
        ``d_min_m`` becomes ``d_min_m * scale`` pixels); ``flat`` is the egocentric map of the same
        frame, whose occupied cells remove the waypoint nodes on them (and, with ``clearance_m`` > 0, the
        waypoint edges passing closer than that to them).
        """
        if not d_min_m > 0:
            raise FpreproError(f"d_min must be a positive distance in metres, got {d_min_m!r}")
        result = AugmentResult()
        snodes = list(subgraph.nodes)
        mapping = self._add_or_merge(snodes, odom_to_fp.apply(_xy(subgraph, snodes)),
                                     d_min_m * odom_to_fp.scale, result)
        for a, b in subgraph.edges:
            u, v = mapping[a], mapping[b]
            if u != v and not self.graph.has_edge(u, v):
                self._link(u, v, WAYPOINT)
                result.edges_added += 1
        for u, v in [(u, v) for u, v, d in self.graph.edges(data=True)
                     if d["layer"] == WAYPOINT and (u in result.merged or v in result.merged)]:
            self._link(u, v, WAYPOINT)                           # lengths follow the merged positions
        self._interlayer(sorted(set(result.added) | set(result.merged), key=str))
        if flat is not None:
            result.removed = self.remove_occupied(flat, odom_to_fp)
            if clearance_m > 0:
                result.edges_removed = self.remove_blocked_edges(flat, odom_to_fp, clearance_m)
        return result

    def _add_or_merge(self, snodes: list, sxy: np.ndarray, d_min_px: float, result: AugmentResult) -> dict:
        wnodes, wxy = self.layer_xy(WAYPOINT)
        tree = cKDTree(wxy) if len(wnodes) else None
        mapping: dict = {}
        new_xy: list[np.ndarray] = []
        new_ids: list = []
        for n, p in zip(snodes, sxy):
            best, dist = None, np.inf
            if tree is not None:
                d, i = tree.query(p)
                best, dist = wnodes[int(i)], float(d)
            if new_ids:                                          # nodes added earlier in this same step
                dn = np.hypot(*(np.array(new_xy) - p).T)
                j = int(np.argmin(dn))
                if dn[j] < dist:
                    best, dist = new_ids[j], float(dn[j])
            if best is not None and dist < d_min_px:
                self._merge(best, p)
                if best not in result.added and best not in result.merged:
                    result.merged.append(best)
                mapping[n] = best
            else:
                node = ("w", self._next)
                self._next += 1
                self.graph.add_node(node, layer=WAYPOINT, x=float(p[0]), y=float(p[1]), count=1)
                result.added.append(node)
                new_ids.append(node)
                new_xy.append(p)
                mapping[n] = node
        return mapping

    def _merge(self, node, p: np.ndarray) -> None:
        d = self.graph.nodes[node]
        c = d["count"]
        d["x"], d["y"] = float((d["x"] * c + p[0]) / (c + 1)), float((d["y"] * c + p[1]) / (c + 1))
        d["count"] = c + 1

    def remove_occupied(self, flat: FlatMap, odom_to_fp: Similarity2D) -> list:
        """Remove the waypoint nodes whose cell in the egocentric map ``flat`` is occupied now."""
        wnodes, wxy = self.layer_xy(WAYPOINT)
        if not wnodes:
            return []
        col, row = np.floor(flat.odom_to_cell(odom_to_fp.inverse().apply(wxy))).astype(int).T
        h, w = flat.state.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        hit = np.zeros(len(wnodes), bool)
        hit[inside] = flat.occupied[row[inside], col[inside]]
        gone = [n for n, k in zip(wnodes, hit) if k]
        self.graph.remove_nodes_from(gone)
        return gone

    def remove_blocked_edges(self, flat: FlatMap, odom_to_fp: Similarity2D, clearance_m: float,
                             spacing_cells: float = 0.5) -> int:
        """Remove the waypoint edges whose straight segment comes closer than ``clearance_m`` to a cell the
        egocentric map ``flat`` holds occupied, and mark ``blocked`` the floorplan and interlayer edges whose
        segment runs through an occupied cell (clearance under one cell: an obstacle on the line, not a narrow door; only
        the parts of a segment on the map are judged)."""
        edges = list(self.graph.edges)
        need = np.array([clearance_m if self.graph.edges[e]["layer"] == WAYPOINT else flat.cell for e in edges])
        if not edges or not flat.occupied.any():
            return 0
        clearance = distance_to_occupied(flat.occupied) * flat.cell
        a = flat.odom_to_cell(odom_to_fp.inverse().apply(_xy(self.graph, [u for u, _ in edges])))
        b = flat.odom_to_cell(odom_to_fp.inverse().apply(_xy(self.graph, [v for _, v in edges])))
        n = np.ceil(np.hypot(*(b - a).T) / spacing_cells).astype(int) + 1
        owner = np.repeat(np.arange(len(edges)), n)
        t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(np.maximum(n - 1, 1), n)
        col, row = np.floor(a[owner] + t[:, None] * (b - a)[owner]).astype(int).T
        h, w = clearance.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        close = np.zeros(len(edges), bool)
        o = owner[inside]
        close[o[clearance[row[inside], col[inside]] < need[o]]] = True
        blocked = [e for e, c in zip(edges, close) if c]
        self.graph.remove_edges_from([e for e in blocked if self.graph.edges[e]["layer"] == WAYPOINT])
        for e in blocked:
            if self.graph.has_edge(*e):
                self.graph.edges[e]["blocked"] = True        # kept (the plan's promise), at a cost: see the planner
        return len(blocked)
