"""Hierarchical graph and weighted A* (paper III-D, III-E): known answers on hand-made graphs."""
import networkx as nx
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, Similarity2D, odometry_to_floorplan
from fprepro.graph.hierarchical import FLOORPLAN, INTERLAYER, WAYPOINT, HierarchicalGraph
from fprepro.navigation.planner import WeightedGraphPlanner
from fprepro.perception.occupancy import OCCUPIED, UNKNOWN, FlatMap

PPM = 20.0                                        # floorplan pixels per metre of these tests
IDENTITY = Similarity2D(PPM, 0.0, (0.0, 0.0))     # odometry metres -> pixels, no rotation or offset


def ftg():
    g = nx.Graph()
    g.add_node("a", x=0.0, y=0.0)
    g.add_node("b", x=100.0, y=0.0)
    g.add_node("c", x=100.0, y=100.0)
    g.add_edges_from([("a", "b"), ("b", "c")])
    return g


def subgraph(points_m, edges):
    g = nx.Graph()
    for i, (x, y) in enumerate(points_m):
        g.add_node(i, x=float(x), y=float(y))
    g.add_edges_from(edges)
    return g


def test_odometry_to_floorplan_maps_the_robot_onto_its_floorplan_pose():
    odom, fp = Pose2D(1.0, 2.0, 0.5), Pose2D(300.0, 40.0, 2.0)
    t = odometry_to_floorplan(odom, fp, PPM)
    assert np.allclose(t.apply_pose(odom).as_array(), fp.as_array())
    # one metre ahead of the robot in odometry is PPM pixels ahead of it on the floorplan
    ahead = t.apply(np.array([[1.0 + np.cos(0.5), 2.0 + np.sin(0.5)]]))[0]
    assert np.allclose(ahead, [300.0 + PPM * np.cos(2.0), 40.0 + PPM * np.sin(2.0)])
    with pytest.raises(FpreproError):
        odometry_to_floorplan(odom, fp, 0.0)


def test_add_versus_merge_at_d_min():
    h = HierarchicalGraph.from_ftg(ftg())
    r1 = h.augment(subgraph([(1.0, 0.0), (2.0, 0.0)], [(0, 1)]), IDENTITY, d_min_m=0.5)
    assert len(r1.added) == 2 and not r1.merged and r1.edges_added == 1
    # 0.4 m from the first node (< d_min 0.5 m = 10 px): merged, running mean; 0.6 m from both: added
    r2 = h.augment(subgraph([(1.4, 0.0), (2.0, 0.6)], []), IDENTITY, d_min_m=0.5)
    assert r2.merged == [r1.added[0]] and len(r2.added) == 1
    d = h.graph.nodes[r1.added[0]]
    assert d["count"] == 2 and d["x"] == pytest.approx(PPM * 1.2) and d["y"] == pytest.approx(0.0)
    assert len(h.nodes(WAYPOINT)) == 3 and len(h.nodes(FLOORPLAN)) == 3
    # the merged node's waypoint edge follows its new position
    assert h.graph.edges[r1.added[0], r1.added[1]]["length"] == pytest.approx(PPM * 0.8)
    with pytest.raises(FpreproError):
        h.augment(subgraph([(0.0, 0.0)], []), IDENTITY, d_min_m=0.0)


def test_interlayer_edge_goes_to_the_nearest_floorplan_node():
    h = HierarchicalGraph.from_ftg(ftg())
    r = h.augment(subgraph([(4.6, 4.0)], []), IDENTITY, d_min_m=0.5)       # (92, 80) px: nearest is c
    w = r.added[0]
    inter = [m for m in h.graph[w] if h.graph.edges[w, m]["layer"] == INTERLAYER]
    assert inter == [("f", "c")]


def test_a_waypoint_on_an_occupied_cell_is_removed():
    h = HierarchicalGraph.from_ftg(ftg())
    r = h.augment(subgraph([(1.0, 1.0), (3.0, 1.0)], [(0, 1)]), IDENTITY, d_min_m=0.5)
    state = np.full((40, 40), UNKNOWN, np.uint8)
    flat = FlatMap(state, (0.0, 0.0), 0.1)                  # odometry metres [0, 4) x [0, 4), 0.1 m cells
    state[10, 30] = OCCUPIED                                # the cell of (3.0, 1.0) m
    gone = h.augment(subgraph([], []), IDENTITY, 0.5, flat).removed
    assert gone == [r.added[1]] and r.added[0] in h.graph and r.added[1] not in h.graph


def test_weighted_astar_prefers_waypoints_up_to_w_f_times_longer():
    def graph(detour):
        g = nx.Graph()
        g.add_node("s", x=0.0, y=0.0, layer=WAYPOINT)
        g.add_node("f", x=50.0, y=0.0, layer=FLOORPLAN)
        g.add_node("t", x=100.0, y=0.0, layer=WAYPOINT)
        g.add_node("w", x=50.0, y=detour, layer=WAYPOINT)
        g.add_edges_from([("s", "f"), ("f", "t"), ("s", "w"), ("w", "t")])
        return g
    # entering f costs 50 * w_f and its heuristic is 50 * w_f too: f is queued at 100 * w_f = 1000 px;
    # the waypoint way reaches t at 2 * hypot(50, detour): taken while that is below 1000, i.e. a
    # waypoint path up to w_f = 10 times the 100 px straight line
    near = WeightedGraphPlanner(graph(450.0), floorplan_weight=10.0)      # via w: 906 px, 9.1x longer
    assert near.node_path((0, 0), (100, 0)) == ["s", "w", "t"]
    far = WeightedGraphPlanner(graph(520.0), floorplan_weight=10.0)       # via w: 1045 px, 10.4x longer
    assert far.node_path((0, 0), (100, 0)) == ["s", "f", "t"]
    flat = WeightedGraphPlanner(graph(450.0), floorplan_weight=1.0)       # unweighted: the shorter way
    assert flat.node_path((0, 0), (100, 0)) == ["s", "f", "t"]
    path = near.plan(np.array([1.0, 1.0]), np.array([99.0, 0.0]))
    assert path.shape == (5, 2) and np.allclose(path[0], [1, 1]) and np.allclose(path[-1], [99, 0])


def test_planner_reports_unreachable_and_bad_weights():
    g = nx.Graph()
    g.add_node(1, x=0.0, y=0.0, layer=WAYPOINT)
    g.add_node(2, x=10.0, y=0.0, layer=WAYPOINT)
    assert WeightedGraphPlanner(g).plan(np.zeros(2), np.array([10.0, 0.0])) is None
    with pytest.raises(FpreproError):
        WeightedGraphPlanner(g, floorplan_weight=0.5)
    with pytest.raises(FpreproError):
        HierarchicalGraph.from_ftg(nx.Graph())


def test_edges_the_egocentric_map_shows_blocked_are_removed_or_marked():
    # floorplan a (0, 0) - b (100, 0) px runs along y = 0 m; waypoints (1, 1) - (3, 1) m run along y = 1 m
    h = HierarchicalGraph.from_ftg(ftg())
    r = h.augment(subgraph([(1.0, 1.0), (3.0, 1.0)], [(0, 1)]), IDENTITY, d_min_m=0.5)
    w0, w1 = r.added
    state = np.full((40, 80), UNKNOWN, np.uint8)
    flat = FlatMap(state, (-0.5, -1.0), 0.1)                # odometry metres [-0.5, 7.5) x [-1, 3)
    state[21, 25] = OCCUPIED                                # (2.05, 1.15) m: 0.15 m from the waypoint edge
    # the paper's rule (clearance 0): no node on that cell, nothing removed
    assert h.augment(subgraph([], []), IDENTITY, 0.5, flat).edges_removed == 0 and h.graph.has_edge(w0, w1)
    # the kit's rule with the robot radius 0.2 m: the waypoint edge passes too close and goes
    out = h.augment(subgraph([], []), IDENTITY, 0.5, flat, clearance_m=0.2)
    assert out.edges_removed == 1 and not h.graph.has_edge(w0, w1) and w0 in h.graph and w1 in h.graph
    # a floorplan edge is only marked, and only when it runs through an occupied cell
    state[10, 45] = OCCUPIED                                # (4.05, 0.05) m: the cell the edge a-b (y = 0) runs through
    h.augment(subgraph([], []), IDENTITY, 0.5, flat, clearance_m=0.2)
    assert h.graph.edges[("f", "a"), ("f", "b")].get("blocked") is True
    assert not h.graph.edges[("f", "b"), ("f", "c")].get("blocked")


def test_a_blocked_edge_costs_w_f_times_more():
    g = nx.Graph()
    for n, x, y in (("s", 0, 0), ("t", 100, 0), ("w", 50, 30)):
        g.add_node(n, x=float(x), y=float(y), layer=WAYPOINT)
    g.add_edges_from([("s", "t"), ("s", "w"), ("w", "t")])
    planner = WeightedGraphPlanner(g, 10.0)
    assert planner.node_path((0, 0), (100, 0)) == ["s", "t"]
    assert planner.path_cost(np.zeros(2), ["s", "t"]) == pytest.approx(100.0)
    g.edges["s", "t"]["blocked"] = True                      # 1000 now; the detour costs 2 * hypot(50, 30) = 116.6
    assert planner.path_cost(np.zeros(2), ["s", "t"]) == pytest.approx(1000.0)
    assert planner.node_path((0, 0), (100, 0)) == ["s", "w", "t"]
    assert planner.path_cost(np.zeros(2), ["s", "x"]) == np.inf
