"""``python -m fprepro perceive``: perception (III-B) in a simulated world built from any floorplan.

The command is an evaluation harness: the world is built at the scale given on
the command line, which only the simulator and the evaluator
(:mod:`fprepro.eval.perception`) read; the perception code it runs never sees it.
"""
from __future__ import annotations

import json

from fprepro.floorplan.sources import SOURCE_HELP, open_floorplan
from fprepro.geometry import check_scale


def add_commands(sub) -> None:
    p = sub.add_parser("perceive", help="LiDAR perception in a cluttered pybullet world of a floorplan (paper III-B)",
                       description="Build a pybullet world from a floorplan image at a true scale, with seeded "
                                   "clutter the floorplan does not show; at N random free poses compare the "
                                   "outer boundary (III-B.2) and the raw LiDAR slice at sensor height with the "
                                   "floorplan's virtual scan at the true pose (IoU), and count the nodes of the "
                                   "egocentric waypoint subgraph (III-B.1).")
    p.add_argument("--floorplan", required=True, metavar="IMAGE",
                   help=SOURCE_HELP)
    p.add_argument("--meters-per-pixel", dest="sim_scale", required=True, type=float, metavar="S",
                   help="true scale of the world in metres per pixel (simulator and evaluator only)")
    p.add_argument("--poses", type=int, default=10, metavar="N", help="random free poses (default 10)")
    p.add_argument("--seed", type=int, default=0, metavar="K", help="seed of clutter, poses and noise (default 0)")
    p.add_argument("--clutter", type=float, default=None, metavar="D",
                   help="share of the free floor covered by clutter (default from environment/scenes.toml)")
    p.add_argument("--threshold", type=float, default=None, metavar="T",
                   help="grey level above which a pixel is free (default: Otsu)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_perceive)


def run_perceive(args) -> int:
    scale = check_scale(args.sim_scale)
    plan = open_floorplan(args.floorplan, args.threshold)
    from fprepro.eval.perception import evaluate_perception   # heavy: pybullet, the LiDAR; only when it runs
    report = evaluate_perception(plan, scale, args.poses, args.seed, args.clutter)
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"{report['floorplan']}: {report['clutter_pieces']} clutter pieces, {len(report['poses'])} poses")
    print(f"{'x_px':>8} {'y_px':>8} {'IoU outer':>10} {'IoU slice':>10} {'waypoints':>10}")
    for r in report["poses"]:
        print(f"{r['x_px']:8.1f} {r['y_px']:8.1f} {r['iou_outer_boundary']:10.3f} {r['iou_raw_slice']:10.3f} "
              f"{r['waypoint_nodes']:10d}")
    print(f"{'mean':>17} {report['mean_iou_outer_boundary']:10.3f} {report['mean_iou_raw_slice']:10.3f} "
          f"{report['mean_waypoint_nodes']:10.1f}")
    return 0
