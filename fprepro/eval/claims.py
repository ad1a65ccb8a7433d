"""The paper's claims about Table II and Table III, checked on the kit's tables (paper IV-B.2, IV-C).

Each :class:`Claim` says what the paper claims, whether the kit's table bears it out, and the kit's
numbers behind the verdict; :func:`discussion` writes the notebook's discussion from the tables alone, so
no number in it is typed by hand.  ``asserted`` marks the claims notebook 09 asserts: those the kit is
built to reproduce.  The others are reported, held or not, with the reason where the kit knows it.
"""
from __future__ import annotations

from dataclasses import dataclass

AMCL = {s: f"AMCL (s={s})" for s in ("1.0", "0.5", "2.0")}
LI = {s: f"Li et al. (s={s})" for s in ("0.5", "2.0")}
OURS_KIT = "Ours (kit: outlier floor + sensor resetting)"
OURS_PAPER = "Ours (paper's filter)"
DIAGNOSTIC = "AMCL (s=1.0), clutter-free laser [diagnostic]"
OURS_NAV, F_NODE, GRID, SLAM = "Ours (F + W Node)", "F Node Only", "Floorplan Grid", "SLAM"


@dataclass(frozen=True)
class Claim:
    table: str
    paper: str          # what the paper claims
    holds: bool         # whether the kit's table bears it out
    kit: str            # the kit's numbers behind the verdict
    asserted: bool      # notebook 09 asserts it


def _ate(t2: dict) -> dict:
    return {row: v["average"]["ate_m"] for row, v in t2["rows"].items()}


def table2_claims(t2: dict) -> list[Claim]:
    a = _ate(t2)
    wrong = min(a[AMCL["0.5"]], a[AMCL["2.0"]])
    best = min((r for r in a if r != DIAGNOSTIC), key=a.get)
    return [
        Claim("II", "AMCL with the true scale (s=1.0) has the lowest ATE of all rows", best == AMCL["1.0"],
              f"lowest: {best} {a[best]:.3f} m; AMCL (s=1.0) {a[AMCL['1.0']]:.3f} m", False),
        Claim("II", "AMCL is best at the true scale: s=1.0 beats s=0.5 and s=2.0", a[AMCL["1.0"]] < wrong,
              f"s=1.0 {a[AMCL['1.0']]:.3f} m; s=0.5 {a[AMCL['0.5']]:.3f} m; s=2.0 {a[AMCL['2.0']]:.3f} m", True),
        Claim("II", "ours, never told the scale, beats AMCL on a wrongly scaled map (s=0.5, 2.0)",
              max(a[OURS_KIT], a[OURS_PAPER]) < wrong,
              f"ours {a[OURS_PAPER]:.3f} m (paper's filter), {a[OURS_KIT]:.3f} m (kit's); scaleless AMCL at best "
              f"{wrong:.3f} m", True),
        Claim("II", "Li et al.'s junction resets improve on AMCL at the same wrong scale",
              all(a[LI[s]] < a[AMCL[s]] for s in LI),
              "; ".join(f"s={s}: Li {a[LI[s]]:.3f} m, AMCL {a[AMCL[s]]:.3f} m" for s in LI), False),
        Claim("II", "ours beats Li et al.", a[OURS_PAPER] < min(a[LI[s]] for s in LI),
              f"ours {a[OURS_PAPER]:.3f} m; Li et al. at best {min(a[LI[s]] for s in LI):.3f} m", False),
    ]


def _nav(t3: dict, key: str) -> dict:
    return {row: v["average"][key] for row, v in t3["rows"].items()}


def table3_claims(t3: dict) -> list[Claim]:
    sr, spl, first = _nav(t3, "sr"), _nav(t3, "spl"), _nav(t3, "spl_first")
    paper_rows = (SLAM, GRID, F_NODE, OURS_NAV)
    return [
        Claim("III", "ours (F + W Node) reaches every goal: SR 1.00", sr[OURS_NAV] == 1.0, f"SR {sr[OURS_NAV]:.2f}", True),
        # reported, not asserted: it held at one seed of the full profile only as a three-way tie at 0.96, and
        # at three seeds SLAM (0.96) falls below F Node Only (0.97): every graph method of the kit follows the
        # GVD polylines between nodes, and the kit keeps only routes drivable with room to spare, the routes
        # where a floorplan-only planner fails in the paper (the fidelity issue's paper variants test this)
        Claim("III", "F Node Only has the lowest SR", sr[F_NODE] <= min(sr[r] for r in paper_rows),
              ", ".join(f"{r} {sr[r]:.2f}" for r in paper_rows), False),
        Claim("III", "ours has the highest SPL", spl[OURS_NAV] >= max(spl[r] for r in paper_rows),
              ", ".join(f"{r} {spl[r]:.2f}" for r in paper_rows), False),
        Claim("III", "SLAM's first route is less efficient than ours (SPL_first)", first[SLAM] < first[OURS_NAV],
              f"SLAM {first[SLAM]:.2f}, ours {first[OURS_NAV]:.2f}", False),
    ]


def _verdicts(claims: list[Claim]) -> str:
    return "\n".join(f"- {'holds' if c.holds else '**does not hold**'}: {c.paper} ({c.kit})" for c in claims)


def discussion(t2: dict, t3: dict, paper2: dict, paper3: dict) -> str:
    """A short discussion of both tables as Markdown; every number comes from the tables passed in."""
    a = _ate(t2)
    p2 = {row: v.get("average", {}).get("ate_m") for row, v in paper2["rows"].items()}
    sr, spl = _nav(t3, "sr"), _nav(t3, "spl")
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
        f"Ours reaches {sr[OURS_NAV]:.0%} of the goals with SPL {spl[OURS_NAV]:.2f} (paper: "
        f"{p3[OURS_NAV]['sr']:.2f} / {p3[OURS_NAV]['spl']:.2f}); F Node Only {sr[F_NODE]:.0%} with SPL "
        f"{spl[F_NODE]:.2f} (paper: {p3[F_NODE]['sr']:.2f} / {p3[F_NODE]['spl']:.2f}); the grid baselines "
        f"{sr[SLAM]:.0%} (SLAM) and {sr[GRID]:.0%} (Floorplan Grid). With its own localization instead of the "
        f"true pose, ours reaches {sr['Ours, estimated pose']:.0%}.",
        "The paper's claims, checked on these tables:\n\n" + _verdicts(table2_claims(t2) + table3_claims(t3)),
    ]
    return "\n\n".join(parts)
