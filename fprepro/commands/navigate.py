"""``python -m fprepro navigate`` and ``python -m fprepro table3`` (paper III-E, IV-C, Table III)."""
from __future__ import annotations

import json

from fprepro.console import add_table_arguments, run_table_command
from fprepro.errors import FpreproError
from fprepro.floorplan.sources import add_world_arguments, check_world_arguments

METHOD_NAMES = ("ours", "slam", "fp-grid", "fp-nodes")


def add_commands(sub) -> None:
    p = sub.add_parser("navigate", help="point-goal navigation in the cluttered world: ours or a baseline (Table III)",
                       description="Run a scene's point-goal routes in sequence (the map persists between routes) "
                                   "with one method and report SR, SPL and SPL_first.")
    add_world_arguments(p, "catalogue scene with declared nav_routes (hm3d_1, hm3d_5, hm3d_9)", "seeded routes are generated")
    p.add_argument("--method", choices=METHOD_NAMES, default="ours")
    p.add_argument("--pose", choices=("truth", "estimated"), default="truth",
                   help="truth: ground-truth odometry handed to the robot, as in the paper (default); "
                        "estimated: the robot's own localization and scale estimate (III-C)")
    p.add_argument("--routes", type=int, default=None, metavar="N", help="routes to run (default: the profile's)")
    p.add_argument("--route-set", dest="route_set", choices=("paper", "kit"), default="paper",
                   help="a scene's routes: drawn the paper's way (default, Table III's) or the kit's, drivable "
                        "with 0.15 m to spare")
    p.add_argument("--planner", choices=("kit", "paper"), default="kit",
                   help="the planner's extensions: the kit's (default) or none, as the paper describes it")
    p.add_argument("--seed", type=int, default=0, metavar="K")
    p.add_argument("--profile", choices=("quick", "full"), default="quick")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_navigate)
    t = sub.add_parser("table3", help="Table III: SR / SPL / SPL_first of ours and the baselines (paper IV-C)",
                       description="Run every method on the evaluation scenes' routes; write "
                                   "results/tables/table3_PROFILE.{json,md}.")
    add_table_arguments(t)
    t.set_defaults(func=run_table3)


def run_navigate(args) -> int:
    if args.routes is not None and args.routes < 1:
        raise FpreproError(f"--routes must be at least 1, got {args.routes}")
    check_world_arguments(args)
    from fprepro.sim.config import load_environment   # the scene catalogue: bad input is refused before pybullet loads
    env = load_environment()
    if args.scene:
        env.scene(args.scene)
    # heavy (pybullet): loaded only when the command runs
    from fprepro.eval.navigation import PROFILE_ROUTES, metrics, run_episodes, scene_routes
    from fprepro.experiments.user_plan import plan_goals
    from fprepro.floorplan.interpreter import interpret
    from fprepro.floorplan.sources import open_floorplan
    from fprepro.geometry import check_scale
    n = args.routes or PROFILE_ROUTES[args.profile]
    if args.scene:
        routes = scene_routes(args.scene, "full", env, args.route_set)[:n]
        scene = args.scene
    else:
        plan = open_floorplan(args.floorplan)
        scene, goals, env = plan_goals(args.floorplan, plan, interpret(plan).graph, check_scale(args.sim_scale),
                                       args.seed, n, env)
        routes = goals.routes
    out = {"method": args.method, "pose": args.pose, "planner": args.planner,
           **metrics(run_episodes(scene, args.method, routes, args.seed, env, pose=args.pose, preset=args.planner))}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{scene}: {args.method}, {len(routes)} routes: SR {out['sr']:.2f}, SPL {out['spl']:.2f}, "
              f"SPL_first {out['spl_first']:.2f}")
    return 0


def run_table3(args) -> int:
    from fprepro.eval.navigation import table3_markdown, write_table3   # heavy: pybullet
    from fprepro.experiments.sweep import table3   # heavy: pybullet, dask
    return run_table_command(args, table3, table3_markdown, write_table3)
