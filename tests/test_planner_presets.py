"""The paper's planner and the kit's extensions of it (paper III-E, IV-C; ``PlannerOptions``): on a toy
FTG whose edge is a GVD curve round an obstacle, the paper's preset joins the nodes by the straight
segment through the obstacle, the kit's follows the curve; every switch changes what it names."""
from dataclasses import replace

import networkx as nx
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.eval.navigation import TABLE3_ROWS, paper_routes, table3_row
from fprepro.geometry import Pose2D
from fprepro.navigation.agent import PLANNER_PRESETS, RECOVERY_V, NavigationAgent, PlannerOptions, planner_options
from fprepro.perception.occupancy import FREE, FlatMap
from fprepro.perception.pipeline import PerceptionResult
from fprepro.scan import Scan
from fprepro.sensors import NavigationSpec
from fprepro.sim.config import load_environment

PAPER, KIT = PLANNER_PRESETS["paper"], PLANNER_PRESETS["kit"]


def _room() -> tuple[nx.Graph, np.ndarray]:
    """Two nodes 40 px apart with a block between them; their FTG edge's polyline goes round below it."""
    free = np.ones((40, 60), bool)
    free[4:17, 24:37] = False                            # the block, rows 4-16, columns 24-36
    g = nx.Graph()
    g.add_node(0, x=10.0, y=10.0)
    g.add_node(1, x=50.0, y=10.0)
    g.add_edge(0, 1, polyline=np.array([[10, 10], [15, 22], [20, 25], [30, 26], [40, 25], [45, 22], [50, 10]], float))
    return g, free


def _agent(options: PlannerOptions, g: nx.Graph | None = None, method: str = "fp-nodes") -> NavigationAgent:
    g = g if g is not None else _room()[0]
    return NavigationAgent(method, g, np.ones((40, 60), bool), NavigationSpec(), 0.2, (0.05, 0.6), options=options)


def _on_free(path: np.ndarray, free: np.ndarray) -> bool:
    seg = np.concatenate([a + np.linspace(0, 1, 100)[:, None] * (b - a) for a, b in zip(path[:-1], path[1:])])
    return bool(free[seg[:, 1].astype(int), seg[:, 0].astype(int)].all())


def test_the_paper_plans_the_straight_edge_through_the_obstacle_and_the_kit_follows_the_gvd():
    g, free = _room()
    goal = np.array([50.0, 10.0])
    straight, layers = _agent(PAPER, g)._graph_plan(Pose2D(10.0, 10.0, 0.0), goal)
    np.testing.assert_allclose(straight, [[10, 10], [50, 10], [50, 10]])
    assert layers == ["floorplan", "floorplan"] and not _on_free(straight, free)     # it crosses the block
    curved, layers = _agent(KIT, g)._graph_plan(Pose2D(10.0, 10.0, 0.0), goal)
    assert len(curved) > 3 and None in layers and _on_free(curved, free)
    only_polylines_off, _ = _agent(replace(KIT, follow_gvd_polylines=False), g)._graph_plan(Pose2D(10, 10, 0), goal)
    np.testing.assert_allclose(only_polylines_off, straight)


def _two_ways() -> nx.Graph:
    """Two near-equal ways from node a to node d: over b (20.10 px) or over c (20.14 px)."""
    g = nx.Graph()
    for n, (x, y) in {"a": (0, 0), "b": (10, 1), "c": (10, -1.2), "d": (20, 0)}.items():
        g.add_node(n, x=float(x), y=float(y))
    g.add_edges_from([("a", "b"), ("b", "d"), ("a", "c"), ("c", "d")])
    return g


@pytest.mark.parametrize("hysteresis, expected", [(True, "acd"), (False, "abd")])
def test_hysteresis_keeps_a_nearly_as_cheap_current_path_only_when_on(hysteresis, expected):
    agent = _agent(replace(PAPER, hysteresis=hysteresis), _two_ways())
    agent._node_ids = [("f", n) for n in "acd"]         # the path driven so far (H's ids of the FTG's nodes)
    agent._graph_plan(Pose2D(0.0, 0.0, 0.0), np.array([20.0, 0.0]))
    assert agent._node_ids == [("f", n) for n in expected]


def _frame(odom: Pose2D) -> PerceptionResult:
    """A real (empty) perception result: all-free egocentric map round the robot, no waypoints."""
    scan = Scan(np.full(8, 5.0), 10.0, "m")
    flat = FlatMap(np.full((60, 60), FREE, np.uint8), (odom.x - 3.0, odom.y - 3.0), 0.1)
    return PerceptionResult(scan, scan, None, flat, odom)


@pytest.mark.parametrize("options, arrives", [(PAPER, True), (KIT, False)])
def test_the_robot_stops_at_the_goal_tolerance_in_the_paper_and_at_stop_distance_in_the_kit(options, arrives):
    """0.3 m from the goal: inside the success radius (0.4 m), outside the kit's stop distance (0.25 m)."""
    agent = _agent(options)
    here = Pose2D(10.0, 10.0, 0.0)                     # 1 px per metre: floorplan frame = odometry frame
    _, _, arrived = agent.step(0.0, _frame(here), None, here, 1.0, np.array([10.3, 10.0]))
    assert arrived is arrives


@pytest.mark.parametrize("stall_recovery", [True, False])
def test_the_stall_recovery_backs_up_only_when_on(stall_recovery):
    """A robot that does not move (its odometry stays put) for 5 s: the kit backs up once, the paper never."""
    agent = _agent(replace(PAPER, stall_recovery=stall_recovery))
    here = Pose2D(10.0, 10.0, 0.0)
    commands = [agent.step(0.1 * k, _frame(here), None, here, 1.0, np.array([50.0, 10.0]))[0] for k in range(50)]
    assert (agent.recoveries == 1) is stall_recovery and (RECOVERY_V in commands) is stall_recovery


def test_presets_and_their_one_environment_switch():
    off_in_both = {"progress_on_path"}                  # measured not to help (fprepro/navigation/agent.py)
    assert all(getattr(KIT, f) for f in PlannerOptions.__dataclass_fields__ if f not in off_in_both)
    assert not any(getattr(PAPER, f) for f in PlannerOptions.__dataclass_fields__)
    assert not any(getattr(KIT, f) for f in off_in_both)
    nav = replace(NavigationSpec(), prune_blocked_edges=False)
    assert planner_options("kit", nav).prune_blocked_edges is False and planner_options("paper", nav) == PAPER
    with pytest.raises(FpreproError, match="unknown planner preset"):
        planner_options("ros")
    agent = NavigationAgent.for_environment("ours", _room()[0], np.ones((40, 60), bool), load_environment(),
                                            preset="paper")
    assert agent.options == PAPER


def test_table3_has_each_method_in_the_paper_and_the_kit_variant():
    labels = [r.label for r in TABLE3_ROWS]
    assert len(set(labels)) == len(labels)
    for method in ("slam", "fp-grid", "fp-nodes", "ours"):
        truth = {r.preset for r in TABLE3_ROWS if r.method == method and r.pose == "truth"}
        assert truth == {"paper", "kit"}, method
    assert table3_row("F Node Only (paper)").paper == "F Node Only"
    with pytest.raises(FpreproError, match="no Table III row"):
        table3_row("RRT*")


def test_the_paper_route_set_has_eight_chained_routes_per_evaluation_scene():
    env = load_environment()
    for scene in env.evaluation_scenes:
        routes = paper_routes(scene)
        assert len(routes) == 8 and all(a[1] == b[0] for a, b in zip(routes[:-1], routes[1:])), scene
        assert routes != list(env.scene(scene).nav_routes)


def test_a_paper_row_of_table3_is_compared_with_the_papers_row_of_its_method():
    from fprepro.eval.navigation import table3_markdown
    from fprepro.experiments.sweep import table3_from_rows
    rows = [{"experiment": "table3", "profile": "quick", "scene": "hm3d_1", "row": label, "seed_index": 0,
             "seed": 1, "route": i, "success": ok, "spl": 0.5 * ok, "path_m": 8.0, "shortest_m": 4.0, "time_s": 9.0}
            for label in ("F Node Only (paper)", "Ours, estimated pose") for i, ok in enumerate((True, False))]
    table = table3_from_rows(rows)
    assert table["preset"]["F Node Only (paper)"] == "paper" and table["rows"]["F Node Only (paper)"]["hm3d_1"]["sr"] == 0.5
    lines = {line.split(" | ")[0]: line for line in table3_markdown(table).splitlines() if line.startswith("| ")}
    assert "| 0.50 (0.25) | 0.25 (0.22) | 0.50 (0.00)" in lines["| F Node Only (paper)"]   # the paper's scene 9
    assert "(" not in lines["| Ours, estimated pose"]                                    # beyond the paper


@pytest.mark.parametrize("local_detour", [True, False])
def test_the_kit_detours_round_a_cabinet_on_the_path_and_the_paper_drives_at_it(local_detour):
    """A cabinet (0.5 m x 2 m) across the path 1.5 m ahead in the egocentric map: with ``local_detour`` the path MPPI
    follows keeps the robot radius clear of it; without, it is the global path, straight through."""
    from fprepro.navigation.mppi import ObstacleField
    from fprepro.perception.occupancy import OCCUPIED
    agent = _agent(replace(PAPER, local_detour=local_detour))
    agent.path_odom = np.array([[0.0, 0.0], [6.0, 0.0]])
    state = np.full((60, 100), FREE, np.uint8)          # 10 m x 6 m, origin (-2, -3), 0.1 m cells
    state[20:41, 35:40] = OCCUPIED                      # x 1.5-2.0 m, y -1.0-1.1 m
    field = ObstacleField(state == OCCUPIED, (-2.0, -3.0), 0.1)
    path = agent._ahead(0.0, np.array([0.0, 0.0]), field, state == FREE)
    dense = np.concatenate([a + np.linspace(0, 1, 30)[:, None] * (b - a) for a, b in zip(path[:-1], path[1:])])
    assert bool(field.distance(dense).min() >= agent.robot_radius_m) is local_detour
    np.testing.assert_allclose(path[-1], [6.0, 0.0])


@pytest.mark.parametrize("pose_gate", [True, False])
def test_the_pose_gate_holds_a_one_frame_jump_of_the_pose_source_and_takes_one_that_persists(pose_gate):
    """The pose source says the robot is 1 m off for one frame, then back: with ``pose_gate`` the map from
    odometry to the floorplan never moves; a jump that persists is taken after ``POSE_JUMP_FRAMES`` frames."""
    from fprepro.navigation.agent import POSE_JUMP_FRAMES
    agent = _agent(replace(PAPER, pose_gate=pose_gate))
    odom, goal = Pose2D(10.0, 10.0, 0.0), np.array([50.0, 10.0])
    seen = []
    for pose in [odom, Pose2D(11.0, 10.0, 0.0), odom] + [Pose2D(11.0, 10.0, 0.0)] * (POSE_JUMP_FRAMES + 1):
        agent.step(0.0, _frame(odom), None, pose, 1.0, goal)
        seen.append(agent._to_fp.apply(np.array([[odom.x, odom.y]]))[0, 0] if pose_gate else None)
    if pose_gate:
        assert seen[:POSE_JUMP_FRAMES + 3] == [10.0] * (POSE_JUMP_FRAMES + 3) and seen[-1] == pytest.approx(11.0)
    else:
        assert agent._to_fp is None                    # the paper's agent takes every frame's pose as it comes


@pytest.mark.parametrize("preset, subcells, radius", [("kit", 2, 0.225), ("paper", 2, 0.25), ("kit", 1, 0.25)])
def test_surface_clearance_takes_half_a_sub_cell_as_mppis_margin_only_in_the_kit_with_sub_cells(preset, subcells,
                                                                                                radius):
    env = load_environment()
    env = replace(env, perception=replace(env.perception, surface_subcells=subcells))
    agent = NavigationAgent.for_environment("ours", _room()[0], np.ones((40, 60), bool), env, preset=preset)
    assert agent.options.surface_clearance == (preset == "kit")
    assert agent.mppi.config.robot_radius == pytest.approx(radius)     # the robot's 0.2 m + half the cell measured on
