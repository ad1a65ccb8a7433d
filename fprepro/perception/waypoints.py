"""Egocentric waypoint subgraph (paper III-B.1, Fig. 4b).

"Similar to the process in III-A.1, the subgraph is extracted from the GVD of
the 2D map ... we traversed over the subgraph and removed the isolated nodes by
determining the largest connected subgraph."

The flattened map's free cells (unknown counts as not free) go through the very
same GVD / graph extraction as the floorplan
(:func:`fprepro.floorplan.ftg.extract_ftg`); the largest connected component of
the graph is kept, ``G^w = (V^w, E^w)``, and node positions are turned from map
cells into metres in the odometry frame (``x = origin_x + cell * col``, the
map's own resolution -- no floorplan scale is involved).
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np

from fprepro.floorplan.ftg import extract_ftg
from fprepro.floorplan.gvd import brushfire_gvd
from fprepro.perception.occupancy import FlatMap
from fprepro.stages import GVDMethod


@dataclass(frozen=True)
class WaypointSubgraph:
    """``graph``: nodes with ``x``, ``y`` (odometry metres) and ``clearance`` (m); edges with ``length`` (m)."""

    graph: nx.Graph
    gvd: np.ndarray          # (rows, cols) bool GVD of the flattened map
    flat: FlatMap

    def node_xy(self) -> np.ndarray:
        return np.array([[d["x"], d["y"]] for _, d in self.graph.nodes(data=True)], float).reshape(-1, 2)

    def __len__(self) -> int:
        return self.graph.number_of_nodes()


def largest_component(g: nx.Graph, centre: tuple[float, float] | None = None) -> nx.Graph:
    """The largest connected subgraph (isolated nodes and small pieces removed).

    Largest means most nodes; ties go to the larger total edge length, then to
    the piece with a node nearest ``centre`` (the robot, at the map centre).
    """
    if g.number_of_nodes() == 0:
        return g.copy()

    def size(nodes):
        sub = g.subgraph(nodes)
        near = 0.0
        if centre is not None:
            near = -min(np.hypot(g.nodes[n]["x"] - centre[0], g.nodes[n]["y"] - centre[1]) for n in nodes)
        return (len(nodes), sum(d.get("length", 0.0) for *_, d in sub.edges(data=True)), near)

    keep = max(nx.connected_components(g), key=size)
    return g.subgraph(keep).copy()


def to_metres(g: nx.Graph, flat: FlatMap) -> nx.Graph:
    """A copy of a graph in map cells with positions, clearances and lengths in odometry metres."""
    out = nx.Graph()
    for n, d in g.nodes(data=True):
        x, y = flat.cell_to_odom(np.array([d["x"], d["y"]]))
        out.add_node(n, x=float(x), y=float(y), clearance=float(d.get("clearance", 0.0)) * flat.cell)
    for a, b, d in g.edges(data=True):
        out.add_edge(a, b, length=float(d.get("length", 0.0)) * flat.cell)
    return out


def waypoint_subgraph(flat: FlatMap, prune_radius_m: float = 0.8,
                      gvd: GVDMethod = brushfire_gvd) -> WaypointSubgraph:
    """The waypoint subgraph of a flattened egocentric map (``gvd``: the same GVD method as the floorplan's)."""
    free = flat.free
    if not free.any():
        return WaypointSubgraph(nx.Graph(), np.zeros_like(free), flat)
    ftg = extract_ftg(free, prune_radius=prune_radius_m / flat.cell, gvd=gvd)
    rows, cols = free.shape
    g = largest_component(ftg.graph, (cols / 2.0, rows / 2.0))
    return WaypointSubgraph(to_metres(g, flat), ftg.gvd, flat)
