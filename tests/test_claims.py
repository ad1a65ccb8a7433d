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
