"""Navigation metrics and harness contracts (paper IV-C): SPL by hand, the geodesic, the agent's methods."""
import networkx as nx
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.eval.navigation import RouteResult, metrics, spl, string_pulled
from fprepro.navigation.agent import NavigationAgent
from fprepro.sim.config import load_environment
from helpers import run_cli


def route(success, path, shortest):
    return RouteResult(success, path, shortest, 10.0, success * shortest / max(path, shortest), np.zeros((0, 2)))


def test_spl_of_a_hand_made_episode_set():
    rs = [route(True, 10.0, 8.0), route(False, 3.0, 6.0), route(True, 5.0, 5.0), route(True, 4.0, 5.0)]
    # (8/10 + 0 + 1 + 5/5 [driven shorter than the geodesic: capped at 1]) / 4
    assert spl(rs) == pytest.approx((0.8 + 0.0 + 1.0 + 1.0) / 4)
    m = metrics(rs)
    assert m["sr"] == 0.75 and m["spl_first"] == pytest.approx(0.8) and len(m["routes"]) == 4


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
    for bad in (["--scene", "nope"], ["--scene", "hm3d_1", "--pose", "estimated"], ["--scene", "hm3d_1", "--routes", "0"],
                ["--floorplan", "hm3d_1"]):
        p = run_cli("navigate", *bad)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, (bad, p.stderr)
