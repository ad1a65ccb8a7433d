"""Navigation metrics and harness contracts (paper IV-C): SPL by hand, the geodesic, the agent's methods."""
import networkx as nx
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.eval.navigation import EstimatedPoseTrace, RouteResult, metrics, spl, string_pulled
from fprepro.navigation.agent import NavigationAgent
from fprepro.sim.config import load_environment
from helpers import cli_main, run_cli


def route(success, path, shortest):
    return RouteResult(success, path, shortest, 10.0, success * shortest / max(path, shortest), np.zeros((0, 2)))


def test_spl_of_a_hand_made_episode_set():
    rs = [route(True, 10.0, 8.0), route(False, 3.0, 6.0), route(True, 5.0, 5.0), route(True, 4.0, 5.0)]
    # (8/10 + 0 + 1 + 5/5 [driven shorter than the geodesic: capped at 1]) / 4
    assert spl(rs) == pytest.approx((0.8 + 0.0 + 1.0 + 1.0) / 4)
    m = metrics(rs)
    assert m["sr"] == 0.75 and m["spl_first"] == pytest.approx(0.8) and len(m["routes"]) == 4


def test_a_routes_summary_has_its_turning_its_recoveries_and_with_the_estimated_pose_its_largest_error():
    r = RouteResult(True, 5.0, 4.0, 10.0, 0.8, np.zeros((0, 2)), turn_deg_per_frame=2.34567, recoveries=2)
    assert r.summary()["turn_deg_per_frame"] == 2.346 and r.summary()["recoveries"] == 2
    assert "pose_error_max_m" not in r.summary()                       # the true pose: no trace
    r.estimated = EstimatedPoseTrace(np.zeros((3, 3)), np.array([np.nan, 0.12, 0.31]))   # NaN: no scale yet
    assert r.summary()["pose_error_max_m"] == 0.31
    assert EstimatedPoseTrace(np.zeros((1, 3)), np.array([np.nan])).max_error_m is None


def test_string_pulling_recovers_the_straight_line_and_keeps_out_of_walls():
    free = np.ones((60, 60), bool)
    stairs = np.array([[0.5 + k, 0.5 + min(k, 30)] for k in range(51)])    # an 8-connected staircase
    pulled = string_pulled(stairs, free)
    assert np.hypot(*np.diff(pulled, axis=0).T).sum() == pytest.approx(np.hypot(50, 30))
    free[:, 25] = False                                 # a wall with a gap at rows 40-44
    free[40:45, 25] = True
    around = np.array([[5.5, 5.5]] + [[5.5 + k, 5.5 + 37 * k / 20] for k in range(1, 21)]
                      + [[25.5 + k, 42.5 - 37 * k / 20] for k in range(1, 21)])
    p = string_pulled(around, free)
    assert len(p) >= 3                                  # it cannot cut through the wall
    seg = np.concatenate([a + np.linspace(0, 1, 200)[:, None] * (b - a) for a, b in zip(p[:-1], p[1:])])
    assert free[seg[:, 1].astype(int), seg[:, 0].astype(int)].all()


def test_agent_refuses_an_unknown_method():
    g = nx.Graph()
    g.add_node(0, x=1.0, y=1.0)
    with pytest.raises(FpreproError, match="unknown navigation method"):
        NavigationAgent.for_environment("teleport", g, np.ones((5, 5), bool), load_environment())


def test_navigate_cli_refuses_bad_input_with_one_line():
    for bad in (["--scene", "nope"], ["--scene", "hm3d_1", "--pose", "guessed"], ["--scene", "hm3d_1", "--routes", "0"],
                ["--floorplan", "hm3d_1"]):
        p = cli_main("navigate", *bad)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, (bad, p.stderr)


def _agent():
    g = nx.Graph()
    g.add_node(0, x=1.0, y=1.0)
    return NavigationAgent.for_environment("ours", g, np.ones((5, 5), bool), load_environment())


def test_the_path_for_mppi_starts_ahead_of_the_robot_not_at_a_node_behind_it():
    from fprepro.navigation.mppi import ObstacleField
    agent = _agent()
    # two nodes 5 cm apart 0.5 m behind the robot (an interlayer pair), then the path goes on ahead
    agent.path_odom = np.array([[13.44, 5.41], [13.46, 5.36], [11.54, 5.10], [10.65, 5.25]])
    xy = np.array([12.93, 5.30])
    out = agent.path_ahead(xy, ObstacleField.empty())
    np.testing.assert_allclose(out, [xy, [11.54, 5.10], [10.65, 5.25]])
    # a wall between the robot and the point ahead: the path goes on from the robot's foot point on the
    # segment, never back to the segment's start behind the robot
    occ = np.zeros((40, 40), bool)
    occ[:, 24] = True                                   # x in [12.2, 12.3) on 0.05 m cells from (11.0, 4.5)
    field = ObstacleField(occ, (11.0, 4.5), 0.05)
    out = agent.path_ahead(xy, field)
    a, b = np.array([13.46, 5.36]), np.array([11.54, 5.10])
    assert np.cross(b - a, out[1] - a) == pytest.approx(0.0, abs=1e-9)          # on the segment
    assert np.hypot(*(out[1] - xy)) < np.hypot(*(a - xy)) and out[1][0] < xy[0] + 0.01   # ahead of its start
    np.testing.assert_allclose(out[2:], [[11.54, 5.10], [10.65, 5.25]])


@pytest.mark.parametrize("progress_on_path", [True, False])
def test_on_a_spur_of_h_the_path_for_mppi_goes_on_from_the_way_ahead_only_with_progress_on_path(progress_on_path):
    """Traced on hm3d_9 (estimated pose): the path runs from a node by the robot out to the node it started
    at, 0.9 m behind it, and back past it (segment 0 passes 3.7 cm from the robot, segment 1 5.0 cm)."""
    from dataclasses import replace

    from fprepro.navigation.mppi import ObstacleField
    agent = _agent()
    agent.options = replace(agent.options, progress_on_path=progress_on_path)
    agent.path_odom = np.array([[581.4, 333.2], [602.1, 341.7], [568.8, 327.3], [540.0, 330.0]]) * 0.04
    xy = np.array([585.3, 335.8]) * 0.04
    out = agent.path_ahead(xy, ObstacleField.empty())
    expected = agent.path_odom[2:] if progress_on_path else agent.path_odom[1:]      # ahead, or back to the spur's end
    np.testing.assert_allclose(out, np.vstack([xy, expected]))


def test_an_agent_without_a_scale_estimate_turns_on_the_spot():
    from fprepro.geometry import Pose2D
    agent = _agent()
    v, w, arrived = agent.step(0.0, None, None, Pose2D(0.0, 0.0, 0.0), None, np.array([3.0, 3.0]))
    assert v == 0.0 and w != 0.0 and not arrived


def test_the_same_seed_gives_the_same_episode_byte_for_byte():
    # a small generated plan in its seeded cluttered world (the closed loop as on hm3d_1, a third of the drive)
    args = ("navigate", "--floorplan", "generated:3", "--meters-per-pixel", "0.03", "--method", "ours", "--routes", "1",
            "--seed", "3", "--json")
    a, b = run_cli(*args), run_cli(*args)
    assert a.returncode == 0, a.stderr
    assert a.stdout == b.stdout and '"success": true' in a.stdout, (a.stdout, b.stdout)
