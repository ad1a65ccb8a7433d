"""``python -m fprepro run``: the whole pipeline on a floorplan the user brings (paper III-A to III-E).

``run --floorplan IMAGE --meters-per-pixel S [--goals N] [--seed K] --out DIR``:

1. the Floorplan Interpreter builds the FTG (III-A);
2. a cluttered pybullet world is built from the plan at the true scale ``S`` -- the simulator's and the
   evaluator's only; the robot is never told it;
3. up to ``N`` seeded point goals are planned between FTG nodes, their geodesic length in the plan's band
   (5-12 m, shrunk for a small plan; :mod:`fprepro.experiments.user_plan`); fewer than ``N`` routes are run as
   found and said so, none at all is refused (exit 2) before anything is driven;
4. a seeded route through far-apart FTG nodes is driven and localized with ours (III-B, III-C): ATE, RPE
   and the robot's scale estimate;
5. the goals are navigated with ours and the robot's own localization (III-D, III-E): SR, SPL;
6. ``DIR/summary.json`` (``nodes``, ``ate_m``, ``rpe_m``, ``scale_estimate``, ``scale_true``, ``sr``,
   ``spl``, ``goals_asked``, ``goals_run``, ``goals_note``, ``route_band_m``) and ``DIR/report.html`` with its
   figures.

Everything is written to a temporary folder beside ``DIR`` and moved into place at the end, so a run that
fails (bad input: exit 2 with one line) leaves nothing half-written.
"""
from __future__ import annotations

import html
import json
import shutil
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

from fprepro.errors import FpreproError
from fprepro.floorplan.sources import add_reader_argument, open_floorplan, reader_source
from fprepro.geometry import check_scale


def add_commands(sub) -> None:
    p = sub.add_parser("run", help="the whole pipeline on your own floorplan: FTG, world, localization, navigation",
                       description="Interpret a floorplan image, build a cluttered world from it at the true scale "
                                   "(never told to the robot), drive and localize a route, navigate N goals with "
                                   "the robot's own localization; write DIR/report.html and DIR/summary.json.")
    p.add_argument("--floorplan", required=True, metavar="IMAGE", help="a floorplan image (free space light)")
    p.add_argument("--meters-per-pixel", dest="sim_scale", type=float, required=True, metavar="S",
                   help="true scale of the plan (simulator and evaluator only)")
    p.add_argument("--no-cleanup", dest="cleanup", action="store_false",
                   help="use the image as it is (default: the interpreter's clean-up for real plans)")
    add_reader_argument(p)
    p.add_argument("--goals", type=int, default=2, metavar="N",
                   help="point goals navigated (default 2); a plan with fewer routes of the band's length runs "
                        "those it has and says so (summary.json goals_run, goals_note)")
    p.add_argument("--seed", type=int, default=0, metavar="K")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created; must not hold a run)")
    p.set_defaults(func=run_pipeline)


def run_pipeline(args) -> int:
    scale = check_scale(args.sim_scale)
    if args.goals < 1:
        raise FpreproError(f"--goals must be at least 1, got {args.goals}")
    out = Path(args.out)
    if (out / "summary.json").exists():
        raise FpreproError(f"{out} already holds a run (summary.json); choose another --out or remove it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".fprepro-run-", dir=out.parent))
    try:
        source = reader_source(args.floorplan, args.cleanup, args.reader)
        summary = _run(source, scale, args.goals, args.seed, tmp)
        out.mkdir(exist_ok=True)
        for f in tmp.iterdir():
            shutil.move(str(f), str(out / f.name))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(json.dumps(summary))
    return 0


def _run(floorplan: str, scale: float, goals: int, seed: int, folder: Path) -> dict:
    from fprepro.floorplan.interpreter import interpret   # the GVD's stack: loaded only when the command runs
    plan = open_floorplan(floorplan)          # a plan that cannot be read is refused before the simulator loads
    it = interpret(plan)
    if it.graph.number_of_nodes() < 2:
        raise FpreproError(f"{floorplan}: the plan gave {it.graph.number_of_nodes()} FTG node(s); a robot needs "
                           "a plan with rooms and passages")
    # the whole stack (torch, pybullet, matplotlib): loaded only when the command runs
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fprepro.eval import figures as lf
    from fprepro.eval.localization import PROFILE_FRAMES
    from fprepro.eval.navigation import metrics, run_episodes
    from fprepro.experiments.user_plan import localized_route, localized_setup, plan_goals
    from fprepro.floorplan.figures import draw_ftg
    from fprepro.localization.encoder import load_encoder
    from fprepro.navigation.figures import draw_episodes
    from fprepro.sim.config import load_environment
    env = load_environment()
    name, goal_plan, nav_env = plan_goals(floorplan, plan, it.graph, scale, seed, goals, env)
    if goal_plan.note():
        print(f"note: {goal_plan.note()}", file=sys.stderr, flush=True)
    fig, ax = plt.subplots(figsize=(8, 7))
    draw_ftg(ax, it)
    fig.savefig(folder / "ftg.png", dpi=90)
    plt.close(fig)
    encoder = load_encoder()
    setup = localized_setup(floorplan, scale, seed, PROFILE_FRAMES["quick"], encoder, env)
    ep = localized_route(setup, seed, encoder)["tracking"]
    loc = ep.summary()
    lf.draw_trajectories(plan.free, {"ours": ep}, "route driven and localized").savefig(folder / "localization.png", dpi=90)
    lf.draw_scale_tracks({"ours": ep}).savefig(folder / "scale.png", dpi=90)
    plt.close("all")
    routes = goal_plan.routes
    results = run_episodes(name, "ours", routes, seed, nav_env, pose="estimated", encoder=encoder,
                           prepared=setup.prepared)       # the plan prepared once, for both
    nav = metrics(results)
    fig, ax = plt.subplots(figsize=(8, 7))
    draw_episodes(ax, plan.free, {f"goal {i + 1}: {'reached' if r.success else 'missed'}": r.trajectory_px
                                  for i, r in enumerate(results)}, routes[0][0], routes[-1][1])
    fig.savefig(folder / "navigation.png", dpi=90)
    plt.close(fig)
    worst = max(range(len(results)), key=lambda i: (not results[i].success, results[i].estimated.max_error_m or 0.0))
    lf.draw_estimated_pose_route(plan.free, results[worst], *routes[worst], f"goal {worst + 1}").savefig(
        folder / "estimated_pose.png", dpi=80)
    plt.close("all")
    summary = {"floorplan": str(floorplan), "nodes": it.graph.number_of_nodes(), "ate_m": loc["ate_m"],
               "rpe_m": loc["rpe_m"], "scale_estimate": loc["scale_estimate"], "scale_true": scale,
               "sr": nav["sr"], "spl": nav["spl"], **goal_plan.summary(), "routes": nav["routes"],
               "cleanup": None if plan.meta.get("cleanup") is None else asdict(plan.meta["cleanup"])}
    (folder / "summary.json").write_text(json.dumps(summary, indent=1))
    (folder / "report.html").write_text(_report(summary), encoding="utf-8")
    return {k: v for k, v in summary.items() if k != "routes"}


def _report(s: dict) -> str:
    rows = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>"
                   for k, v in s.items() if k != "routes")
    figs = "".join(f"<figure><img src='{f}.png' alt='{f}'><figcaption>{c}</figcaption></figure>" for f, c in (
        ("ftg", "the Floorplan Topology Graph (III-A)"), ("localization", "the route, true and estimated (III-C)"),
        ("scale", "the robot's scale estimate against the truth"), ("navigation", "the goals navigated (III-E)"),
        ("estimated_pose", "the worst goal: true and estimated trajectories, pose error, the egocentric map at its worst frame")))
    return ("<!doctype html><html><head><meta charset='utf-8'><title>fprepro run</title><style>"
            "body{font-family:sans-serif;max-width:1300px;margin:2em auto}td,th{border:1px solid #bbb;padding:3px 8px;"
            "text-align:left}table{border-collapse:collapse}img{max-width:620px}figure{display:inline-block}</style>"
            f"</head><body><h1>fprepro on {html.escape(s['floorplan'])}</h1><p>The robot was never told the scale "
            f"(true {s['scale_true']} m/px; its estimate {s['scale_estimate']}).</p><table>{rows}</table>{figs}"
            "</body></html>")
