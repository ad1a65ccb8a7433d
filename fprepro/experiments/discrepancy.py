"""The floorplan-discrepancy sweep (beyond the paper; it tests the paper's motivation, I and IV):
how localization and navigation degrade as the building departs from its drawing.

Two axes, swept one at a time through a centre (a cross, not a grid; :func:`design_points`):

- **clutter density** -- the share of the free floor covered by furniture the drawing does not show
  (:data:`CLUTTER_DENSITIES`), with an exact drawing;
- **as-built error** -- the drawing's X:Y ratio off by ``delta`` (:data:`ASBUILT_LEVELS`: 0, 2, 5, 10 %)
  plus a smooth wall displacement growing with it (:func:`fprepro.sim.world.as_built_free`), without
  furniture.  The paper assumes "the X:Y aspect ratio of the floorplan is close to the ratio in a real
  environment": ours fits a similarity (one scale, III-C.2), which cannot absorb an aspect-ratio error.

Rows: localization (:data:`LOCALIZATION_ROWS`, on the recording of each world: AMCL handed the mean scale,
Li et al. with it, ours with the paper's and the kit's filter -- the names of Table II) and navigation
(:data:`NAVIGATION_ROWS`, from :data:`fprepro.eval.navigation.TABLE3_ROWS` with the ground-truth pose: the
four methods in the paper's setting -- the paper's planners -- and ours in the kit's).  Each (scene, seed,
world) has its own seeded clutter and wall shifts (seeded by the episode's seed); the sweep's furniture keeps
clear of the routes' places (:func:`route_places`) and leaves passages ``PASSAGE_MARGIN_M`` wider per side
than the robot, so that a goal is always drivable to (without the margin, a passage one pixel wider than the
robot counted as reachable, and every planner timed out there alike).  The quick profile is
CI-sized: two values per axis, one scene, one seed, one short route per navigation episode.

The sweep's **design** (which worlds: the axis values, and which scenes) is the profile's unless chosen
apart from it (``sweep --design full``): the quick profile's routes through the full design's worlds is a
three-seed sweep that the full ``reproduce`` runs in notebook 09 (about 17 min of its 20 on 2 cores, 648 tasks,
in the full run of docs/results.md); the full profile's routes through them take several hours on one
machine (about 3x a quick route's cost per world), the job for a Dask cluster of your own (README).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from fprepro.errors import FpreproError
from fprepro.eval.localization import TABLE2_ROWS
from fprepro.eval.navigation import TABLE3_ROWS, paper_routes, scene_routes
from fprepro.sim.config import AsBuiltSpec, Environment

CLUTTER_DENSITIES = (0.0, 0.03, 0.06, 0.10, 0.15)
ASBUILT_LEVELS = ((0.0, 0.0), (0.02, 0.03), (0.05, 0.06), (0.10, 0.10))   # (aspect-ratio error, wall shift std m)
QUICK_CLUTTER = (0.0, 0.10)
QUICK_ASBUILT = ((0.0, 0.0), (0.10, 0.10))
PROFILE_SCENES = {"quick": ("hm3d_1",), "full": None}          # None: every evaluation scene
PROFILE_NAV_ROUTES = {"quick": 1, "full": 2}                   # routes per navigation episode (chained)
# (row, method, scale handed over, ours' filter variant): Table II's names
LOCALIZATION_ROWS = tuple((r[0], r[1], r[2], r[3]) for r in TABLE2_ROWS if r[0] in
                          ("AMCL (s=1.0)", "Ours (paper's filter)", "Ours (kit: outlier floor + sensor resetting)")) \
    + (("Li et al. (s=1.0)", "li", 1.0, None),)
NAVIGATION_ROWS = tuple(r for r in TABLE3_ROWS
                        if r.pose == "truth" and (r.preset == "paper" or r.label == "Ours (F + W Node)"))
KEEP_CLEAR_M = 0.75     # no furniture within this of a place a route starts, ends or visits (a goal on open floor)
PASSAGE_MARGIN_M = 0.10  # passages between the pieces keep this much room per side beyond the robot's radius
FAIL_ATE_M = 1.0        # a localization method has stopped working once its ATE exceeds this (an assumption)
FAIL_SR = 0.5           # a navigation method has stopped working once its SR falls below this (an assumption)


DESIGNS = ("quick", "full")


def check_design(design: str) -> str:
    if design not in DESIGNS:
        raise FpreproError(f"unknown discrepancy design {design!r}; use one of {', '.join(DESIGNS)}")
    return design


def design_points(design: str) -> list[tuple[float, float, float]]:
    """``(clutter density, aspect error, wall shift m)`` of every world of a design (``quick`` or ``full``,
    by default the profile's): the clutter axis with an exact drawing, then the as-built axis without
    furniture (the shared centre once)."""
    clutter = QUICK_CLUTTER if check_design(design) == "quick" else CLUTTER_DENSITIES
    levels = QUICK_ASBUILT if design == "quick" else ASBUILT_LEVELS
    points = [(float(c), 0.0, 0.0) for c in clutter] + [(0.0, float(a), float(w)) for a, w in levels]
    return list(dict.fromkeys(points))


def scene_env(env: Environment, scene: str, point: tuple[float, float, float], seed: int) -> Environment:
    """``env`` with ``scene``'s world at a design point: its clutter density and as-built error, both
    seeded by ``seed``."""
    clutter, aspect, shift = point
    sc = env.scene(scene)
    world = replace(sc, clutter=replace(sc.clutter, density=clutter, seed=int(seed), keep_clear_px=route_places(env, scene),
                                        keep_clear_m=KEEP_CLEAR_M, passage_margin_m=PASSAGE_MARGIN_M),
                    asbuilt=AsBuiltSpec(aspect, shift, sc.asbuilt.wall_shift_length_m, int(seed)))
    return replace(env, scenes={**env.scenes, scene: world})


def route_places(env: Environment, scene: str) -> tuple[tuple[float, float], ...]:
    """Where the sweep's routes of ``scene`` start, end or pass (drawing pixels): the localization route's
    places and the navigation routes' starts and goals, in every profile.  The scene's own furniture
    (Table II and III) is placed around them; the sweep's furniture, seeded anew per world, keeps
    ``KEEP_CLEAR_M`` away from them, so a goal never lies under a piece."""
    nav = paper_routes(scene)[:max(PROFILE_NAV_ROUTES.values())] + scene_routes(scene, "quick", env)
    points = [tuple(p) for p in env.scene(scene).route] + [tuple(p) for r in nav for p in r]
    return tuple((float(x), float(y)) for x, y in dict.fromkeys(points))


def achieved_clutter(env: Environment, table: dict, seeds: list[int]) -> dict:
    """Per swept clutter density: the share of the free floor the placer covered (mean and std over the
    table's scenes and ``seeds``; evaluator side).  Below the density asked for where no further piece fits
    without cutting off a room (:func:`fprepro.sim.world.place_clutter`)."""
    from fprepro.floorplan.sources import open_floorplan    # evaluator side: the drawing and the placer
    from fprepro.paths import REPO
    from fprepro.sim.world import place_clutter
    levels = sorted({c for axes in table["localization"].values() for c in
                     (p["value"] for p in axes.get("clutter", []))} - {0.0})
    plans = {scene: open_floorplan(env.scene(scene).source, base=REPO) for scene in table["scenes"]}
    out = {}
    for c in levels:
        shares = []
        for scene, plan in plans.items():
            for seed in seeds:
                sc = scene_env(env, scene, (c, 0.0, 0.0), seed).scene(scene)
                s = sc.true_meters_per_pixel
                pieces = place_clutter(plan.free, s, env.robot.radius, sc.clutter)
                shares.append(sum(p.area for p in pieces) / (plan.free.sum() * s * s))
        out[c] = (float(np.mean(shares)), float(np.std(shares)))
    return out


def is_navigation_row(row: str) -> bool:
    return any(r[0] == row for r in NAVIGATION_ROWS)


def localization_row(row: str) -> tuple:
    try:
        return next(r for r in LOCALIZATION_ROWS if r[0] == row)
    except StopIteration:
        raise FpreproError(f"no localization row {row!r} in the discrepancy sweep; its rows: "
                           f"{[r[0] for r in LOCALIZATION_ROWS]}") from None


# ------------------------------------------------------------------------------------------ table


def _axis_of(r: dict) -> list[tuple[str, float]]:
    """The axes a tidy row lies on, with its value there (the centre lies on both)."""
    out = []
    if r["aspect_error"] == 0.0 and r["wall_shift_m"] == 0.0:
        out.append(("clutter", r["clutter"]))
    if r["clutter"] == 0.0:
        out.append(("asbuilt", r["aspect_error"]))
    return out


def std_key(metric: str) -> str:
    """The key of a metric's std over seeds (``ate_m`` -> ``ate_std``, as in Table II; ``sr`` -> ``sr_std``)."""
    return metric.removesuffix("_m") + "_std"


def _curve(rows: list[dict], keys: tuple[str, ...]) -> list[dict]:
    """Per axis value: the mean over scenes of each seed, then mean and std over seeds."""
    out = []
    for v in sorted({x["value"] for x in rows}):
        at = [x for x in rows if x["value"] == v]
        per_seed = {}
        for x in at:
            per_seed.setdefault(x["seed_index"], {}).setdefault(x["scene"], []).append(x)
        cell = {"value": v}
        for k in keys:
            seeds = [np.mean([np.mean([float(e[k]) for e in eps]) for eps in scenes.values()])
                     for scenes in per_seed.values()]
            cell[k], cell[std_key(k)] = float(np.mean(seeds)), float(np.std(seeds))
        out.append(cell)
    return out


def discrepancy_from_rows(rows: list[dict]) -> dict:
    """The sweep's table from tidy rows: per row and axis, the metric at each value (mean and std over
    seeds of the mean over scenes): ATE for localization, SR and SPL for navigation."""
    rows = [r for r in rows if r["experiment"] == "discrepancy"]
    if not rows:
        raise FpreproError("no episodes of experiment discrepancy")
    walls = {r["aspect_error"]: r["wall_shift_m"] for r in rows if r["clutter"] == 0.0}
    table = {"profile": rows[0]["profile"], "seeds": len({r["seed_index"] for r in rows}),
             "scenes": list(dict.fromkeys(r["scene"] for r in rows)),
             "wall_shift_m": {repr(a): w for a, w in sorted(walls.items())},
             "fail_ate_m": FAIL_ATE_M, "fail_sr": FAIL_SR, "localization": {}, "navigation": {},
             "note": "clutter axis: exact drawing; as-built axis (aspect-ratio error, with the wall shift of "
                     "wall_shift_m): no furniture; ATE in metres (world frame), SR and SPL per route"}
    for name, group, keys in (("localization", LOCALIZATION_ROWS, ("ate_m",)),
                              ("navigation", NAVIGATION_ROWS, ("sr", "spl"))):
        for row in [g[0] for g in group]:
            mine = [r for r in rows if r["row"] == row]
            if not mine:
                continue
            by_axis = {}
            for r in mine:
                for axis, v in _axis_of(r):
                    sr = None if r["success"] is None else float(bool(r["success"]))
                    by_axis.setdefault(axis, []).append({**r, "value": v, "sr": sr})
            table[name][row] = {axis: _curve(v, keys) for axis, v in by_axis.items()}
    return table


# ------------------------------------------------------------------------------------------ findings


def _first_failure(curve: list[dict], key: str, fails) -> float | None:
    return next((c["value"] for c in curve if fails(c[key])), None)


def stops_working(table: dict) -> dict:
    """Per row and axis: the smallest swept value at which the row has stopped working (ATE above
    ``FAIL_ATE_M``, SR below ``FAIL_SR``), or None when it works over the whole axis."""
    out = {}
    for row, axes in table["localization"].items():
        out[row] = {a: _first_failure(c, "ate_m", lambda x: x > table["fail_ate_m"]) for a, c in axes.items()}
    for row, axes in table["navigation"].items():
        out[row] = {a: _first_failure(c, "sr", lambda x: x < table["fail_sr"]) for a, c in axes.items()}
    return out


def best_localization_row(table: dict) -> dict:
    """Per axis and value: the localization row with the lowest ATE."""
    out: dict = {}
    for row, axes in table["localization"].items():
        for axis, curve in axes.items():
            for c in curve:
                best = out.setdefault(axis, {}).get(c["value"])
                if best is None or c["ate_m"] < best[1]:
                    out[axis][c["value"]] = (row, c["ate_m"])
    return out


def similarity_tolerance(table: dict, row: str, factor: float = 2.0) -> dict:
    """How much aspect-ratio error a one-scale fit (``row``, ours) tolerates: the largest swept error at
    which its ATE is still below ``FAIL_ATE_M`` and within ``factor`` x its ATE on the exact drawing."""
    curve = table["localization"][row]["asbuilt"]
    base = curve[0]["ate_m"]
    ok = [c for c in curve if c["ate_m"] <= min(table["fail_ate_m"], factor * base)]
    last = max((c["value"] for c in ok), default=None)
    return {"row": row, "ate_exact_m": base, "tolerated": last, "factor": factor,
            "ate_by_error": {c["value"]: c["ate_m"] for c in curve}}


def _axis_text(axis: str, v) -> str:
    return f"clutter {v:g}" if axis == "clutter" else f"aspect error {100 * v:g} %"


MIN_AXIS_POINTS = 3     # sweep points per axis a finding needs: between two points no threshold is located


def fewest_axis_points(table: dict) -> int:
    """The fewest worlds any row of ``table`` has on an axis (the exact empty world counted on both)."""
    counts = [len(curves[axis]) for group in ("localization", "navigation") for curves in table[group].values()
              for axis in curves]
    return min(counts, default=0)


def not_judged(table: dict) -> str | None:
    """Why ``table`` is too small for findings (fewer than :data:`MIN_AXIS_POINTS` worlds on an axis), or None."""
    fewest = fewest_axis_points(table)
    if fewest >= MIN_AXIS_POINTS:
        return None
    design = table.get("design", table["profile"])
    full = len(CLUTTER_DENSITIES), len(ASBUILT_LEVELS)
    return (f"Not judged at {design} size: {fewest} worlds per axis, {table['seeds']} seed(s); where a method stops "
            f"working and what a one-scale fit tolerates need {MIN_AXIS_POINTS} or more per axis (the full design, "
            f"{min(full)}+ per axis, judges it: `reproduce --profile full`). The measured values are in the figure.")


def findings(table: dict) -> list[str]:
    """The sweep's answers, written from its numbers only (Markdown bullet lines); one line saying so where
    the design is too small to bear them (:func:`not_judged`)."""
    why = not_judged(table)
    if why is not None:
        return [f"- {why}"]
    lines = []
    for row, axes in stops_working(table).items():
        parts = [f"{a}: " + ("works over the whole axis" if v is None else f"stops at {_axis_text(a, v)}")
                 for a, v in axes.items()]
        lines.append(f"- **{row}** — " + "; ".join(parts) + ".")
    best = best_localization_row(table)
    amcl = [f"{_axis_text(a, v)}" for a, vals in best.items() for v, (row, _) in vals.items() if row == "AMCL (s=1.0)"]
    lines.append("- AMCL at the true (mean) scale is the best localization row " +
                 (f"at {', '.join(amcl)}" if amcl else "nowhere in this sweep") + " (the paper: everywhere in Table II).")
    for row in [r for r in table["localization"] if r.startswith("Ours")]:
        t = similarity_tolerance(table, row)
        by = ", ".join(f"{100 * e:g} %: {a:.2f} m" for e, a in t["ate_by_error"].items())
        tol = "none of the swept errors" if t["tolerated"] is None else f"{100 * t['tolerated']:g} %"
        lines.append(f"- {row}, a similarity (one scale) fit, tolerates {tol} aspect-ratio error (ATE below "
                     f"{table['fail_ate_m']:g} m and within {t['factor']:g}x its {t['ate_exact_m']:.2f} m on the exact "
                     f"drawing; ATE by error: {by}).")
    return lines


# ------------------------------------------------------------------------------------------ figure


def draw_discrepancy(table: dict):
    """ATE, SR and SPL against each axis, one line per row, error bars: std over seeds."""
    import matplotlib.pyplot as plt     # only when a figure is drawn
    axes_names = [a for a in ("clutter", "asbuilt")
                  if any(a in v for v in list(table["localization"].values()) + list(table["navigation"].values()))]
    fig, axs = plt.subplots(len(axes_names), 3, figsize=(15, 4.2 * len(axes_names)), squeeze=False)
    for i, axis in enumerate(axes_names):
        panels = ((table["localization"], "ate_m", "ATE (m)"), (table["navigation"], "sr", "SR"),
                  (table["navigation"], "spl", "SPL"))
        for ax, (group, key, label) in zip(axs[i], panels):
            for row, curves in group.items():
                c = curves.get(axis, [])
                x = [100 * p["value"] if axis == "asbuilt" else p["value"] for p in c]
                ax.errorbar(x, [p[key] for p in c], yerr=[p[std_key(key)] for p in c], marker="o", capsize=3,
                            label=row)
            ax.set_xlabel("clutter density asked (share of the free floor; achieved_clutter: placed)" if axis == "clutter" else
                          "aspect-ratio error (%), with wall shifts")
            ax.set_ylabel(label)
            if key == "ate_m":
                ax.axhline(table["fail_ate_m"], color="grey", ls=":", lw=1)
            else:
                ax.set_ylim(-0.05, 1.05)
            ax.legend(fontsize=7)
    design = table.get("design", table["profile"])
    fig.suptitle(f"Floorplan discrepancy ({table['profile']} profile's routes, {design} design: "
                 f"{len(design_points(design))} worlds, {table['seeds']} seed(s), "
                 f"{', '.join(table['scenes'])})")
    fig.tight_layout()
    return fig
