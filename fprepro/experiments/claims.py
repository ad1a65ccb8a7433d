"""The paper's claims about Table II and Table III, checked on the kit's tables (paper IV-B.2, IV-C).

Each :class:`Claim` says what the paper claims, the kit's verdict -- ``holds``, ``tie`` or ``fails`` -- and
the kit's numbers behind it; :func:`discussion` writes the notebook's discussion from the tables alone, so
no number in it is typed by hand.  ``asserted`` marks the claims notebook 09 asserts: those the kit is
built to reproduce.  The others are reported, whichever way they fall.

An ordering is judged with its spread (:func:`ordering`): every table cell is a mean over seeds with its
std, and "a beats b" holds only when a is better by more than the larger of the two stds; a difference
within it is a tie, not a win.  With one seed the stds are zero and only equal values tie.

A verdict needs a table big enough to bear it (:class:`Size`): each claim states the size it needs
(:data:`NEEDS`), and on a smaller table -- the quick profile's first look: few routes, one seed -- its verdict
is ``not judged`` with the sizes said ("not judged at quick size: 1 route, 1 seed; the full profile judges
it"), never a HOLDS or FAILS that two routes cannot bear.  The orderings of Table II's asserted claims differ
by a factor of several on every scene, so one seed on every evaluation scene bears them; the close orderings
need a spread over seeds, and Table III's success rates need the paper's eight routes per scene.
"""
from __future__ import annotations

from dataclasses import dataclass

VERDICTS = ("holds", "tie", "fails", "not judged")   # worst last

AMCL = {s: f"AMCL (s={s})" for s in ("1.0", "0.5", "2.0")}
LI = {s: f"Li et al. (s={s})" for s in ("0.5", "2.0")}
OURS_KIT = "Ours (kit: outlier floor + sensor resetting)"
OURS_PAPER = "Ours (paper's filter)"
DIAGNOSTIC = "AMCL (s=1.0), clutter-free laser [diagnostic]"
OURS_NAV, F_NODE, GRID, SLAM = "Ours (F + W Node)", "F Node Only", "Floorplan Grid", "SLAM"
PAPER = " (paper)"
# Table III's two planner families: the paper's planners as the paper describes them, and the kit's
NAV_FAMILIES = {"the paper's planners": (SLAM + PAPER, GRID + PAPER, F_NODE + PAPER, "Ours" + PAPER),
                "the kit's planners": (SLAM, GRID, F_NODE, OURS_NAV)}


@dataclass(frozen=True)
class Cell:
    """One table cell: the mean over seeds and its std."""
    mean: float
    std: float = 0.0

    def __str__(self) -> str:
        return f"{self.mean:.3f}" + (f" ± {self.std:.3f}" if self.std > 0 else "")


@dataclass(frozen=True)
class Size:
    """How much a table holds: seeds, and routes per scene (Table III; 0 for Table II's recordings)."""
    seeds: int
    routes: int = 0

    def covers(self, need: "Size") -> bool:
        return self.seeds >= need.seeds and self.routes >= need.routes

    def words(self) -> str:
        parts = ([f"{self.routes} route{'s' * (self.routes != 1)} per scene"] if self.routes else []) + \
            [f"{self.seeds} seed{'s' * (self.seeds != 1)}"]
        return ", ".join(parts)


CLOSE, WIDE = "close", "wide"
NEEDS = {("II", WIDE): Size(1), ("II", CLOSE): Size(3), ("III", CLOSE): Size(3, 8)}   # what a verdict needs


def table_size(table: dict) -> Size:
    """The size of a Table II or Table III dict: its seeds and its fewest routes on a scene."""
    routes = [len(v.get("routes", [])) for row in table["rows"].values() for sc, v in row.items()
              if sc != "average" and isinstance(v, dict) and "routes" in v]
    return Size(int(table.get("seeds", 1)), min(routes) if routes else 0)


def judged(verdict: str, table: dict, need: Size) -> tuple[str, str]:
    """``verdict`` if ``table`` is as big as ``need``, else ``not judged`` and why (the reason's text)."""
    size = table_size(table)
    if size.covers(need):
        return verdict, ""
    return "not judged", (f"not judged at {table.get('profile', 'this')} size: {size.words()}; it needs "
                          f"{need.words()} (the full profile judges it)")


@dataclass(frozen=True)
class Claim:
    table: str
    paper: str          # what the paper claims
    verdict: str        # holds | tie | fails (:data:`VERDICTS`)
    kit: str            # the kit's numbers behind the verdict
    asserted: bool      # notebook 09 asserts it (a tie does not pass an asserted claim)
    reason: str = ""    # where it does not hold: the measured reason, from the tables passed in

    @property
    def holds(self) -> bool:
        return self.verdict == "holds"

    @property
    def judged(self) -> bool:
        return self.verdict != "not judged"


def sized(claim: Claim, table: dict, kind: str) -> Claim:
    """``claim`` with its verdict withheld where ``table`` is smaller than claims of ``kind`` need (:data:`NEEDS`)."""
    verdict, why = judged(claim.verdict, table, NEEDS[claim.table, kind])
    return claim if not why else Claim(claim.table, claim.paper, verdict, claim.kit, claim.asserted, why)


def ordering(better: Cell, worse: Cell, lower_is_better: bool) -> str:
    """``holds`` when ``better`` beats ``worse`` by more than the larger std of the two, ``tie`` when the
    difference is within it, ``fails`` otherwise."""
    margin = (worse.mean - better.mean) if lower_is_better else (better.mean - worse.mean)
    spread = max(better.std, worse.std)
    if abs(margin) <= spread or margin == 0:
        return "tie"
    return "holds" if margin > 0 else "fails"


def best_of(row: str, cells: dict, lower_is_better: bool) -> str:
    """``row`` against every other row of ``cells``: the worst of its pairwise orderings."""
    verdicts = [ordering(cells[row], cells[r], lower_is_better) for r in cells if r != row]
    return max(verdicts, key=VERDICTS.index) if verdicts else "holds"


def _cells(table: dict, key: str) -> dict:
    return {row: Cell(v["average"][key], v["average"].get(key.replace("_m", "") + "_std", 0.0))
            for row, v in table["rows"].items()}


def _ate(t2: dict) -> dict:
    return _cells(t2, "ate_m")


def _amcl_reason(a: dict, best: str, discrepancy: dict | None) -> str:
    """Why AMCL at the true scale is not the best row, from the diagnostic row and the discrepancy sweep."""
    text = (f"with a laser that sees no furniture (the diagnostic row) AMCL reaches {a[DIAGNOSTIC]} m against "
            f"{a[AMCL['1.0']]} m on the raw slice, so the furniture the floorplan does not show costs it "
            f"{a[AMCL['1.0']].mean - a[DIAGNOSTIC].mean:.3f} m")
    text += ("; and even the furniture-free laser is " + ("not " if a[DIAGNOSTIC].mean > a[best].mean else "")
             + f"below {best} ({a[best]} m)")
    if discrepancy is not None:
        # the discrepancy sweep's answers: loaded only when its table is passed in
        from fprepro.experiments.discrepancy import best_localization_row
        where = [f"{axis} {v}" for axis, vals in best_localization_row(discrepancy).items()
                 for v, (row, _) in vals.items() if row == AMCL["1.0"]]
        text += ("; in the floorplan-discrepancy sweep AMCL at the true scale is the best row "
                 + (f"at {', '.join(where)}" if where else "at no swept clutter density or as-built error"))
    return text


def table2_claims(t2: dict, discrepancy: dict | None = None) -> list[Claim]:
    """Table II's claims; ``discrepancy``: the floorplan-discrepancy sweep's table, for the reasons."""
    a = _ate(t2)
    wrong = min((a[AMCL["0.5"]], a[AMCL["2.0"]]), key=lambda c: c.mean)
    rows = {r: c for r, c in a.items() if r != DIAGNOSTIC}
    best = min(rows, key=lambda r: rows[r].mean)
    ours = max((a[OURS_KIT], a[OURS_PAPER]), key=lambda c: c.mean)
    li_best = min((a[LI[s]] for s in LI), key=lambda c: c.mean)
    li_vs_amcl = [ordering(a[LI[s]], a[AMCL[s]], True) for s in LI]
    claims = [
        (CLOSE, Claim("II", "AMCL with the true scale (s=1.0) has the lowest ATE of all rows",
                      best_of(AMCL["1.0"], rows, True), f"lowest: {best} {a[best]} m; AMCL (s=1.0) {a[AMCL['1.0']]} m",
                      False, _amcl_reason(a, best, discrepancy))),
        (WIDE, Claim("II", "AMCL is best at the true scale: s=1.0 beats s=0.5 and s=2.0",
                     ordering(a[AMCL["1.0"]], wrong, True),
                     f"s=1.0 {a[AMCL['1.0']]} m; s=0.5 {a[AMCL['0.5']]} m; s=2.0 {a[AMCL['2.0']]} m", True)),
        (WIDE, Claim("II", "ours, never told the scale, beats AMCL on a wrongly scaled map (s=0.5, 2.0)",
                     ordering(ours, wrong, True),
                     f"ours {a[OURS_PAPER]} m (paper's filter), {a[OURS_KIT]} m (kit's); scaleless AMCL at best "
                     f"{wrong} m", True)),
        (CLOSE, Claim("II", "Li et al.'s junction resets improve on AMCL at the same wrong scale",
                      max(li_vs_amcl, key=VERDICTS.index),
                      "; ".join(f"s={s}: Li {a[LI[s]]} m, AMCL {a[AMCL[s]]} m" for s in LI), False)),
        (CLOSE, Claim("II", "ours beats Li et al.", ordering(a[OURS_PAPER], li_best, True),
                      f"ours {a[OURS_PAPER]} m; Li et al. at best {li_best} m", False)),
    ]
    return [sized(c, t2, kind) for kind, c in claims]


def table3_claims(t3: dict) -> list[Claim]:
    """Table III's claims, once per planner family (:data:`NAV_FAMILIES`), all reported, none asserted: on the
    routes drawn the paper's way even the paper's ours misses goals where furniture the floorplan does not
    show closes the way it plans (the claim's reason lists them)."""
    sr, spl, first = _cells(t3, "sr"), _cells(t3, "spl"), _cells(t3, "spl_first")
    out = []
    for family, rows in NAV_FAMILIES.items():
        if not all(r in sr for r in rows):
            continue
        slam, _, fnode, ours = rows

        def listed(cells: dict) -> str:
            return ", ".join(f"{r} {cells[r]}" for r in rows)

        out += [
            Claim("III", f"ours reaches every goal: SR 1.00 ({family})", "holds" if sr[ours].mean == 1.0 else "fails",
                  f"{ours}: SR {sr[ours]}", False, failed_routes(t3, ours)),
            Claim("III", f"F Node Only has the lowest SR ({family})", best_of(fnode, {r: sr[r] for r in rows}, True),
                  listed(sr), False),
            Claim("III", f"ours has the highest SPL ({family})", best_of(ours, {r: spl[r] for r in rows}, False),
                  listed(spl), False),
            Claim("III", f"SLAM's first route is less efficient than ours, SPL_first ({family})",
                  ordering(first[ours], first[slam], False), f"{slam} {first[slam]}, {ours} {first[ours]}", False),
        ]
    return [sized(c, t3, CLOSE) for c in out]


def failed_routes(t3: dict, row: str) -> str:
    """The routes ``row`` did not reach in the first seed, per scene: where and when it gave up (from the
    table's per-route results)."""
    parts = [f"{sc} route {i + 1} ({r['path_m']:.1f} m driven of {r['shortest_m']:.1f} m, stopped at {r['time_s']:.0f} s)"
             for sc in t3["scenes"] for i, r in enumerate(t3["rows"][row].get(sc, {}).get("routes", []))
             if not r["success"]]
    return ("first seed: missed " + "; ".join(parts)) if parts else ""


def _verdicts(claims: list[Claim]) -> str:
    label = {"holds": "holds", "tie": "**tie** (within one std)", "fails": "**fails**", "not judged": "not judged"}
    return "\n".join(f"- {label[c.verdict]}: {c.paper} ({c.kit})"
                      + ((f". Measured reason: {c.reason}" if c.judged else f" -- {c.reason}")
                         if c.reason and not c.holds else "") for c in claims)


def discussion(t2: dict, t3: dict, paper2: dict, paper3: dict) -> str:
    """A short discussion of both tables as Markdown; every number comes from the tables passed in."""
    a = {row: c.mean for row, c in _ate(t2).items()}
    p2 = {row: v.get("average", {}).get("ate_m") for row, v in paper2["rows"].items()}
    sr, spl = ({row: c.mean for row, c in _cells(t3, k).items()} for k in ("sr", "spl"))
    p3 = {row: v["average"] for row, v in paper3["rows"].items()}
    worst = max(a[AMCL["0.5"]], a[AMCL["2.0"]])
    parts = [
        f"**Table II** ({t2['profile']} profile, {t2['seeds']} seed(s), evaluation scenes {', '.join(t2['scenes'])}). "
        f"Ours with the paper's filter has an average ATE of {a[OURS_PAPER]:.3f} m (paper: {p2['Ours']:.3f} m) and "
        f"with the kit's filter {a[OURS_KIT]:.3f} m, without ever being told the scale. AMCL with the true scale "
        f"reaches {a[AMCL['1.0']]:.3f} m (paper: {p2[AMCL['1.0']]:.3f} m); on a map scaled by 0.5 or 2.0 its ATE "
        f"grows to {a[AMCL['0.5']]:.3f} m and {a[AMCL['2.0']]:.3f} m, up to {worst / a[OURS_PAPER]:.0f} times ours.",
        f"The same AMCL with a laser that sees no furniture (the diagnostic row) reaches {a[DIAGNOSTIC]:.3f} m, "
        f"{a[AMCL['1.0']] / a[DIAGNOSTIC]:.1f} times lower than with the raw slice: the furniture the floorplan "
        "does not show costs AMCL most of its accuracy in the kit's cluttered worlds.",
        f"**Table III** ({t3['profile']} profile, {t3['seeds']} seed(s), scenes {', '.join(t3['scenes'])}). "
        + " ".join(f"With {family}, ours reaches {sr[rows[3]]:.0%} of the goals with SPL {spl[rows[3]]:.2f} (paper: "
                 f"{p3[OURS_NAV]['sr']:.2f} / {p3[OURS_NAV]['spl']:.2f}), F Node Only {sr[rows[2]]:.0%} with SPL "
                 f"{spl[rows[2]]:.2f} (paper: {p3[F_NODE]['sr']:.2f} / {p3[F_NODE]['spl']:.2f}), the grid baselines "
                 f"{sr[rows[0]]:.0%} (SLAM) and {sr[rows[1]]:.0%} (Floorplan Grid)."
                 for family, rows in NAV_FAMILIES.items() if all(r in sr for r in rows))
        + f" With its own localization instead of the true pose, the kit's ours reaches {sr['Ours, estimated pose']:.0%}.",
        "The paper's claims, checked on these tables:\n\n" + _verdicts(table2_claims(t2) + table3_claims(t3)),
    ]
    return "\n\n".join(parts)
