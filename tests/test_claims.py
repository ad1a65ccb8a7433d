"""The paper's claims judged with their spread (fprepro.eval.claims): a tie within one std is a tie."""
from fprepro.eval import claims
from fprepro.eval.claims import Cell, best_of, ordering


def test_an_ordering_holds_only_beyond_the_larger_std():
    assert ordering(Cell(0.10, 0.01), Cell(0.20, 0.02), lower_is_better=True) == "holds"
    assert ordering(Cell(0.10, 0.05), Cell(0.12, 0.01), lower_is_better=True) == "tie"
    assert ordering(Cell(0.30, 0.01), Cell(0.20, 0.01), lower_is_better=True) == "fails"
    assert ordering(Cell(0.97), Cell(0.96), lower_is_better=False) == "holds"     # one seed: no spread
    assert ordering(Cell(0.96), Cell(0.96), lower_is_better=False) == "tie"


def test_best_of_is_the_worst_pairwise_verdict():
    cells = {"a": Cell(0.9, 0.01), "b": Cell(0.8, 0.01), "c": Cell(0.89, 0.02)}
    assert best_of("a", cells, lower_is_better=False) == "tie"
    assert best_of("b", cells, lower_is_better=False) == "fails"
    assert best_of("a", {"a": cells["a"], "b": cells["b"]}, lower_is_better=False) == "holds"


def _table3(sr: dict, std: float) -> dict:
    rows = {r: {"average": {"sr": v, "spl": v, "spl_first": v, "sr_std": std, "spl_std": std, "spl_first_std": std}}
            for r, v in sr.items()}
    return {"profile": "full", "seeds": 3, "scenes": ["hm3d_1"], "rows": rows}


def test_a_three_way_tie_is_reported_as_a_tie_not_as_holding():
    sr = {claims.SLAM: 0.96, claims.GRID: 0.96, claims.F_NODE: 0.95, claims.OURS_NAV: 1.0}
    lowest = next(c for c in claims.table3_claims(_table3(sr, 0.03)) if "lowest SR" in c.paper)
    assert lowest.verdict == "tie" and not lowest.holds
    lowest = next(c for c in claims.table3_claims(_table3(sr | {claims.F_NODE: 0.5}, 0.03)) if "lowest SR" in c.paper)
    assert lowest.verdict == "holds"
    assert "0.500 ± 0.030" in lowest.kit


def test_a_missed_goal_is_reported_with_where_the_robot_gave_up():
    sr = {claims.SLAM + claims.PAPER: 1.0, claims.GRID + claims.PAPER: 1.0, claims.F_NODE + claims.PAPER: 1.0,
          "Ours" + claims.PAPER: 0.5}
    t3 = _table3(sr, 0.0)
    t3["rows"]["Ours" + claims.PAPER]["hm3d_1"] = {"routes": [
        {"success": True, "path_m": 9.0, "shortest_m": 8.0, "spl": 0.89, "time_s": 30.0},
        {"success": False, "path_m": 6.35, "shortest_m": 10.82, "spl": 0.0, "time_s": 85.0}]}
    every = next(c for c in claims.table3_claims(t3) if "every goal" in c.paper)
    assert every.verdict == "fails" and not every.asserted
    assert every.reason == "first seed: missed hm3d_1 route 2 (6.3 m driven of 10.8 m, stopped at 85 s)"
