"""Global planning on the hierarchical graph: weighted A* (paper III-E).

"The start and goal nodes are the nearest nodes to the robot and the goal; A* search finds the path on
``H`` with the Euclidean distance as cost and heuristic, both multiplied by a large constant ``w^f`` when
the node entered is a floorplan node" -- so a path over waypoint nodes, which the robot has seen to be
traversable, is preferred to one over floorplan nodes unless it is more than about ``w^f`` times longer
(with the heuristic weighted as well, a floorplan node is queued at ``w^f`` times its straight-line cost to
the goal, so a waypoint path up to ``w^f`` times the direct distance wins; ``tests/test_hierarchical_graph.py``
works this out on a hand-made graph).  The heuristic is then not admissible: this is the paper's choice.

:class:`WeightedGraphPlanner` is a :class:`fprepro.stages.GlobalPlanner` (``plan(start_xy, goal_xy)``
in floorplan pixels).  On the floorplan layer alone (:meth:`HierarchicalGraph.floorplan_layer`) it is the
*F Node Only* baseline of Table III.  An edge marked ``blocked`` (seen through an obstacle,
:meth:`HierarchicalGraph.remove_blocked_edges`) costs ``w^f`` times more.  Where ``H`` is not connected (edges the robot saw blocked were
removed), ``within_goal_component=True`` takes as start the nearest node of the goal node's component, so
a stray piece of the waypoint layer near the robot does not leave it without a path (the agent asks for
this when the paper's nearest-node start finds none).  networkx's ``astar_path`` takes the callable weight and heuristic
as they are.
"""
from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.spatial import cKDTree

from fprepro.errors import FpreproError
from fprepro.graph.hierarchical import FLOORPLAN
from fprepro.sensors import NavigationSpec

FLOORPLAN_WEIGHT = NavigationSpec.floorplan_weight     # w^f (environment/robot.toml [navigation])


@dataclass
class WeightedGraphPlanner:
    """Weighted A* over a graph with ``x``, ``y`` (px) and ``layer`` on every node."""

    graph: nx.Graph
    floorplan_weight: float = FLOORPLAN_WEIGHT

    def __post_init__(self):
        if self.graph.number_of_nodes() == 0:
            raise FpreproError("the planning graph has no nodes")
        if not self.floorplan_weight >= 1.0:
            raise FpreproError(f"the floorplan-node weight w^f must be at least 1, got {self.floorplan_weight!r}")
        self._nodes = list(self.graph.nodes)
        self._xy = np.array([[self.graph.nodes[n]["x"], self.graph.nodes[n]["y"]] for n in self._nodes], float)
        self._tree = cKDTree(self._xy)

    def _w(self, node) -> float:
        return self.floorplan_weight if self.graph.nodes[node]["layer"] == FLOORPLAN else 1.0

    def nearest(self, xy: np.ndarray, within: set | None = None):
        """The node nearest ``xy`` (px); with ``within``, the nearest of those nodes."""
        if within is None or len(within) == len(self._nodes):
            return self._nodes[int(self._tree.query(np.asarray(xy, float))[1])]
        idx = [i for i, n in enumerate(self._nodes) if n in within]
        return self._nodes[idx[int(np.argmin(np.hypot(*(self._xy[idx] - np.asarray(xy, float)).T)))]]

    def node_path(self, start_xy: np.ndarray, goal_xy: np.ndarray, within_goal_component: bool = False) -> list | None:
        """The A* node sequence between the nodes nearest ``start_xy`` and ``goal_xy`` (None: unreachable).
        With ``within_goal_component`` the start is the nearest node connected to the goal's node."""
        g, t = self.graph, self.nearest(goal_xy)
        s = self.nearest(start_xy, within=nx.node_connected_component(g, t) if within_goal_component else None)
        goal = np.array([g.nodes[t]["x"], g.nodes[t]["y"]])

        def cost(u, v, d):
            return self._edge_cost(u, v, d)

        def heuristic(n, _):
            return float(np.hypot(g.nodes[n]["x"] - goal[0], g.nodes[n]["y"] - goal[1])) * self._w(n)

        try:
            return nx.astar_path(g, s, t, heuristic=heuristic, weight=cost)
        except nx.NetworkXNoPath:
            return None

    def _edge_cost(self, u, v, d: dict) -> float:
        g = self.graph
        blocked = self.floorplan_weight if d.get("blocked") else 1.0
        return float(np.hypot(g.nodes[u]["x"] - g.nodes[v]["x"], g.nodes[u]["y"] - g.nodes[v]["y"])) * self._w(v) * blocked

    def path_cost(self, start_xy: np.ndarray, nodes: list) -> float:
        """The A* cost of driving from ``start_xy`` (px) to ``nodes[0]`` and along ``nodes`` (inf when a node
        or an edge is no longer in the graph)."""
        g = self.graph
        if not nodes or any(n not in g for n in nodes):
            return np.inf
        first = np.hypot(g.nodes[nodes[0]]["x"] - start_xy[0], g.nodes[nodes[0]]["y"] - start_xy[1]) * self._w(nodes[0])
        total = float(first)
        for u, v in zip(nodes[:-1], nodes[1:]):
            if not g.has_edge(u, v):
                return np.inf
            total += self._edge_cost(u, v, g.edges[u, v])
        return total

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """Waypoints ``(n, 2)`` in floorplan pixels: the start, the A* nodes, the goal (None: unreachable)."""
        nodes = self.node_path(start_xy, goal_xy)
        if nodes is None:
            return None
        xy = np.array([[self.graph.nodes[n]["x"], self.graph.nodes[n]["y"]] for n in nodes], float)
        return np.vstack([np.asarray(start_xy, float)[None], xy, np.asarray(goal_xy, float)[None]])
