"""The floorplan-discrepancy sweep (fprepro.experiments.discrepancy, beyond the paper): its tasks, its table and
its answers, from hand-made tidy rows with known values; and one real localization episode of it."""
from dataclasses import replace

import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.experiments import discrepancy as dq
from fprepro.experiments import sweep
from fprepro.eval.navigation import TABLE3_ROWS


def test_design_is_a_cross_through_the_exact_empty_world():
    full, quick = dq.design_points("full"), dq.design_points("quick")
    assert len(full) == len(dq.CLUTTER_DENSITIES) + len(dq.ASBUILT_LEVELS) - 1 == len(set(full))
    assert (0.0, 0.0, 0.0) in full and all(c == 0.0 or (a, w) == (0.0, 0.0) for c, a, w in full)
    assert {a for _, a, _ in full} == {0.0, 0.02, 0.05, 0.10}
    assert len(quick) == 3 and {c for c, _, _ in quick} == {0.0, 0.10} and {a for _, a, _ in quick} == {0.0, 0.10}


def test_tasks_cover_every_row_world_and_seed():
    tasks = sweep.make_tasks("discrepancy", "full", seeds=3)
    env = sweep.load_environment()
    rows = [r[0] for r in dq.LOCALIZATION_ROWS + dq.NAVIGATION_ROWS]
    assert len(tasks) == 3 * len(env.evaluation_scenes) * len(dq.design_points("full")) * len(rows)
    assert len({t.label() for t in tasks}) == len(tasks)
    # the four methods in the paper's setting and the kit's ours, all with the true pose
    assert [r.label for r in dq.NAVIGATION_ROWS] == [r.label for r in TABLE3_ROWS if r.pose == "truth" and
                                                      r.preset == "paper"] + ["Ours (F + W Node)"]
    assert {t.row for t in tasks if t.navigation} == {r[0] for r in dq.NAVIGATION_ROWS}
    assert "AMCL (s=1.0)" in rows and "Ours (paper's filter)" in rows and "Li et al. (s=1.0)" in rows
    quick = sweep.make_tasks("discrepancy", "quick")
    assert {t.scene for t in quick} == {"hm3d_1"} and {t.seed_index for t in quick} == {0}
    assert len(quick) == 3 * len(rows)
    with pytest.raises(FpreproError, match="no localization row"):
        dq.localization_row("SLAM")


def test_the_full_design_on_the_quick_routes_is_a_run_of_its_own():
    env = sweep.load_environment()
    tasks = sweep.make_tasks("discrepancy", "quick", seeds=3, design="full")
    rows = dq.LOCALIZATION_ROWS + dq.NAVIGATION_ROWS
    assert len(tasks) == 3 * len(env.evaluation_scenes) * len(dq.design_points("full")) * len(rows)
    assert {t.profile for t in tasks} == {"quick"} and {t.discrepancy for t in tasks} == set(dq.design_points("full"))
    nav = next(t for t in tasks if t.navigation)
    assert sweep._task_routes(nav, env) == sweep.scene_routes(nav.scene, "quick", env)[:dq.PROFILE_NAV_ROUTES["quick"]]
    own = sweep.run_csv("discrepancy", "quick", 3, design="full")
    assert own != sweep.run_csv("discrepancy", "quick", 3) == sweep.run_csv("discrepancy", "quick", 3, design="quick")
    assert "full-design" in own.name
    with pytest.raises(FpreproError, match="discrepancy sweep's"):
        sweep.make_tasks("table2", "quick", design="full")
    with pytest.raises(FpreproError, match="unknown discrepancy design"):
        sweep.make_tasks("discrepancy", "quick", design="medium")


def test_the_sweeps_furniture_keeps_clear_of_every_route_place():
    """Found in the sweep: hm3d_1's first navigation goal lay under a piece of furniture at every clutter
    density of seed index 0, so every planner that aims at the goal timed out."""
    from scipy import ndimage
    from fprepro.floorplan.sources import open_floorplan
    from fprepro.paths import REPO
    from fprepro.sim.world import clutter_mask, place_clutter
    env = sweep.load_environment()
    seed = sweep.episode_seeds(1)[0]
    sc = dq.scene_env(env, "hm3d_1", (0.10, 0.0, 0.0), seed).scene("hm3d_1")
    places = np.array(dq.route_places(env, "hm3d_1"))
    assert sc.clutter.keep_clear_m == dq.KEEP_CLEAR_M and len(places) == len(sc.clutter.keep_clear_px) >= 8
    assert tuple(dq.paper_routes("hm3d_1")[0][1]) in sc.clutter.keep_clear_px
    plan = open_floorplan(sc.source, base=REPO)
    s = sc.true_meters_per_pixel
    def clearance_at_places(spec):
        pieces = place_clutter(plan.free, s, env.robot.radius, spec)
        d = ndimage.distance_transform_edt(~clutter_mask(pieces, s, plan.free.shape)) * s
        return pieces, d[places[:, 1].astype(int), places[:, 0].astype(int)]
    pieces, d = clearance_at_places(sc.clutter)
    assert pieces and d.min() >= dq.KEEP_CLEAR_M - s, d
    # the first route stays drivable with room to spare: start and goal in one part of the configuration
    # space of the robot's radius plus the passage margin (without it, hm3d_9's first route at this seed is
    # reachable only through a gap one pixel wider than the robot, and every planner timed out)
    for scene in ("hm3d_1", "hm3d_9"):
        w = dq.scene_env(env, scene, (0.10, 0.0, 0.0), seed).scene(scene)
        p9 = open_floorplan(w.source, base=REPO)
        s9 = w.true_meters_per_pixel
        for spec, drivable in ((w.clutter, True), (replace(w.clutter, passage_margin_m=0.0), scene == "hm3d_1")):
            free = p9.free & ~clutter_mask(place_clutter(p9.free, s9, env.robot.radius, spec), s9, p9.free.shape)
            parts, _ = ndimage.label(ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1] * s9
                                     > env.robot.radius + dq.PASSAGE_MARGIN_M)
            (x0, y0), (x1, y1) = dq.paper_routes(scene)[0]
            assert (parts[int(y0), int(x0)] == parts[int(y1), int(x1)] != 0) == drivable, (scene, spec.passage_margin_m)
    free_for_all = replace(sc.clutter, keep_clear_px=())
    _, d_any = clearance_at_places(free_for_all)
    assert d_any.min() < dq.KEEP_CLEAR_M                    # without it, a piece stands on a route place
    # no places to keep clear: the placement of every other world is unchanged
    assert place_clutter(plan.free, s, env.robot.radius, replace(sc.clutter, keep_clear_px=(), keep_clear_m=0.0)) == \
        place_clutter(plan.free, s, env.robot.radius, free_for_all)


def test_scene_env_changes_only_that_scenes_world():
    env = sweep.load_environment()
    e = dq.scene_env(env, "hm3d_1", (0.1, 0.05, 0.06), seed=42)
    sc, old = e.scene("hm3d_1"), env.scene("hm3d_1")
    assert (sc.clutter.density, sc.clutter.seed) == (0.1, 42)
    assert (sc.asbuilt.aspect_error, sc.asbuilt.wall_shift_m, sc.asbuilt.seed) == (0.05, 0.06, 42)
    assert sc.source == old.source and sc.route == old.route and e.scene("hm3d_5") == env.scene("hm3d_5")


def _row(row, clutter, aspect, seed_index, **kw):
    return sweep._tidy({"experiment": "discrepancy", "profile": "full", "scene": kw.pop("scene", "hm3d_1"),
                        "row": row, "seed_index": seed_index, "seed": seed_index, "clutter": clutter,
                        "aspect_error": aspect, "wall_shift_m": aspect, **kw})


def test_table_and_answers_from_known_rows():
    amcl, ours = "AMCL (s=1.0)", "Ours (kit: outlier floor + sensor resetting)"
    rows = []
    for i in range(2):
        for c, a, ate_amcl, ate_ours in ((0.0, 0.0, 0.1, 0.2), (0.05, 0.0, 0.5, 0.3), (0.1, 0.0, 0.8 + i, 0.3),
                                         (0.0, 0.05, 0.2, 0.3), (0.0, 0.10, 0.3, 2.0)):
            rows += [_row(amcl, c, a, i, ate_m=ate_amcl), _row(ours, c, a, i, ate_m=ate_ours)]
        for c, a, ok in ((0.0, 0.0, (True, True)), (0.05, 0.0, (True, True)), (0.1, 0.0, (True, False)),
                         (0.0, 0.05, (True, True)),
                         (0.0, 0.10, (False, False))):
            rows += [_row("SLAM (paper)", c, a, i, route=k, success=s, spl=0.8 * s) for k, s in enumerate(ok)]
    t = dq.discrepancy_from_rows(rows)
    cl = {p["value"]: p for p in t["localization"][amcl]["clutter"]}
    assert cl[0.1]["ate_m"] == pytest.approx(1.3) and cl[0.1]["ate_std"] == pytest.approx(0.5)
    assert [p["value"] for p in t["localization"][ours]["asbuilt"]] == [0.0, 0.05, 0.10]
    slam = {p["value"]: p for p in t["navigation"]["SLAM (paper)"]["clutter"]}
    assert slam[0.1]["sr"] == 0.5 and slam[0.1]["spl"] == pytest.approx(0.4) and slam[0.0]["sr_std"] == 0
    stop = dq.stops_working(t)
    assert stop[amcl] == {"clutter": 0.1, "asbuilt": None} and stop[ours] == {"clutter": None, "asbuilt": 0.1}
    assert stop["SLAM (paper)"] == {"clutter": None, "asbuilt": 0.1}
    best = dq.best_localization_row(t)
    assert best["asbuilt"][0.05][0] == amcl and best["clutter"][0.1][0] == ours
    tol = dq.similarity_tolerance(t, ours)
    assert tol["tolerated"] == 0.05 and tol["ate_exact_m"] == pytest.approx(0.2)
    text = "\n".join(dq.findings(t))
    assert "stops at aspect error 10 %" in text and "tolerates 5 % aspect-ratio error" in text
    assert "AMCL at the true (mean) scale is the best localization row at clutter 0, aspect error 0 %" in text
    two = dq.discrepancy_from_rows([r for r in rows if r["clutter"] != 0.05])     # two worlds on the clutter axis
    assert dq.findings(two) == [f"- {dq.not_judged(two)}"] and "Not judged at" in dq.not_judged(two)
    assert dq.not_judged(two).startswith("Not judged at full size: 2 worlds per axis, 2 seed(s);")


def test_a_real_discrepancy_episode_runs_in_its_as_built_world():
    """One localization replay on a stretched, cluttered-free world: its tidy row names the world, and the
    recording's truth carries the world's aspect-ratio error."""
    cache = sweep.SetupCache()
    seed = sweep.episode_seeds(1)[0]                        # the quick sweep's: its recording is in the cache
    task = sweep.EpisodeTask("discrepancy", "quick", "hm3d_1", "AMCL (s=1.0)", 0, seed, None, (0.0, 0.10, 0.10))
    rows, payload = sweep.run_task(task, cache)
    assert payload is None and len(rows) == 1
    r = rows[0]
    assert (r["clutter"], r["aspect_error"], r["wall_shift_m"]) == (0.0, 0.10, 0.10)
    assert np.isfinite(r["ate_m"]) and r["frames"] > 100
    setup = cache.setup(*sweep._setup_key(task))
    assert setup.rec.truth.frame.aspect_error == pytest.approx(0.10)
    assert setup.rec.truth.meters_per_pixel == pytest.approx(setup.rec.truth.frame.mean_scale)


def test_achieved_clutter_is_what_the_placer_covered():
    env = sweep.load_environment()
    table = {"scenes": ["hm3d_1"], "localization": {"AMCL (s=1.0)": {"clutter": [{"value": 0.0}, {"value": 0.03}],
                                                                      "asbuilt": [{"value": 0.0}]}}}
    got = dq.achieved_clutter(env, table, sweep.episode_seeds(2))
    assert set(got) == {0.03}
    placed, spread = got[0.03]
    assert 0.03 <= placed < 0.045 and spread >= 0.0      # pieces are added until the share reaches the density
