"""The paper's claims judged with their spread (fprepro.experiments.claims): a tie within one std is a tie."""
from fprepro.experiments import claims
from fprepro.experiments.claims import Cell, best_of, ordering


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


ROUTE = {"success": True, "path_m": 9.0, "shortest_m": 8.0, "spl": 0.89, "time_s": 30.0}


def _table3(sr: dict, std: float, seeds: int = 3, routes: int = 8, profile: str = "full") -> dict:
    rows = {r: {"average": {"sr": v, "spl": v, "spl_first": v, "sr_std": std, "spl_std": std, "spl_first_std": std},
                "hm3d_1": {"routes": [dict(ROUTE) for _ in range(routes)]}}
            for r, v in sr.items()}
    return {"profile": profile, "seeds": seeds, "scenes": ["hm3d_1"], "rows": rows}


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
    t3["rows"]["Ours" + claims.PAPER]["hm3d_1"]["routes"][1] = {"success": False, "path_m": 6.35, "shortest_m": 10.82,
                                                                "spl": 0.0, "time_s": 85.0}
    every = next(c for c in claims.table3_claims(t3) if "every goal" in c.paper)
    assert every.verdict == "fails" and not every.asserted
    assert every.reason == "first seed: missed hm3d_1 route 2 (6.3 m driven of 10.8 m, stopped at 85 s)"


def test_a_first_look_too_small_for_a_verdict_says_so_instead_of_judging():
    sr = {claims.SLAM: 0.5, claims.GRID: 0.5, claims.F_NODE: 0.5, claims.OURS_NAV: 0.5}
    quick = claims.table3_claims(_table3(sr, 0.0, seeds=1, routes=2, profile="quick"))
    assert quick and all(c.verdict == "not judged" and not c.holds for c in quick)
    assert quick[0].reason == ("not judged at quick size: 2 routes per scene, 1 seed; it needs 8 routes per scene, "
                               "3 seeds (the full profile judges it)")
    assert "not judged" in claims._verdicts(quick) and "FAILS" not in claims._verdicts(quick).upper().replace(
        "NOT JUDGED", "")
    full = claims.table3_claims(_table3(sr | {claims.F_NODE: 0.2}, 0.0))
    assert all(c.judged for c in full)
    assert next(c for c in full if "lowest SR" in c.paper).verdict == "holds"


def _table2(ate: dict, seeds: int) -> dict:
    rows = {r: {"average": {"ate_m": v, "ate_std": 0.0}, "hm3d_1": {"ate_m": v}} for r, v in ate.items()}
    return {"profile": "quick" if seeds == 1 else "full", "seeds": seeds, "scenes": ["hm3d_1"], "rows": rows}


def test_table2s_wide_orderings_are_judged_at_one_seed_and_its_close_ones_are_not():
    ate = {claims.AMCL["1.0"]: 0.3, claims.AMCL["0.5"]: 2.0, claims.AMCL["2.0"]: 3.0, claims.LI["0.5"]: 1.5,
           claims.LI["2.0"]: 2.5, claims.OURS_KIT: 0.2, claims.OURS_PAPER: 0.25, claims.DIAGNOSTIC: 0.1}
    one = {c.paper: c for c in claims.table2_claims(_table2(ate, 1))}
    assert [c.verdict for c in one.values() if c.asserted] == ["holds", "holds"]
    assert {c.verdict for c in one.values() if not c.asserted} == {"not judged"}
    three = claims.table2_claims(_table2(ate, 3))
    assert all(c.judged for c in three)
