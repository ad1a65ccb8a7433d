"""``python -m fprepro train``, ``eval-retrieval``, ``localize`` and ``table2`` (paper III-C, IV-B).

- ``train [--profile quick|full]``: the two training stages of III-C.1.  ``full``
  writes the shipped encoder ``data/encoder.pt`` and its card
  ``data/encoder_card.json`` (config, training-data hash, epoch times,
  validation and evaluation-scene metrics, SHA-256); ``quick`` trains a tiny
  model and writes it under ``results/encoders/`` (never over the shipped one).
- ``eval-retrieval --floorplan IMAGE``: FTG of any floorplan image with node
  embeddings from the shipped encoder, ``N`` random free poses, query scans
  there with a random rotation, a scale factor in [0.5, 2] and seeded
  furniture-like occlusions; prints top-1/5/10 accuracy.  ``--region-samples M``
  reference scans per node region (default 32; 0: the paper's one scan per node).
- ``localize ... --tum FILE``: the estimate as a TUM file, and the evaluator's true trajectory beside it as
  ``FILE.truth.tum`` (same stamps; both in the floorplan frame in metres), the pair ``evo_ape`` reads.
- ``table2``: Table II through the sweep runner (:mod:`fprepro.experiments.sweep`).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from fprepro.console import add_table_arguments, run_table_command
from fprepro.errors import FpreproError
from fprepro.eval.trajectory import write_tum
from fprepro.geometry import check_scale
from fprepro.floorplan.sources import SOURCE_HELP, add_world_arguments, check_world_arguments, open_floorplan
from fprepro.paths import DATA, results_dir

# The stage modules (torch, pybullet) load inside the commands, so that ``python -m fprepro --help`` and
# the other commands do not pay for them.


def add_commands(sub) -> None:
    p = sub.add_parser("train", help="train the scan encoder: autoencoder + InfoNCE (paper III-C.1)",
                       description="Train the modified ResNet-18 scan encoder: stage 1 autoencoder (L1), stage 2 "
                                   "InfoNCE fine-tuning on IoU-labelled scan pairs (IV-B.1). The full profile "
                                   "writes data/encoder.pt and data/encoder_card.json.")
    p.add_argument("--profile", choices=("quick", "full"), default="quick",
                   help="quick: tiny model, about a minute; full: the shipped encoder (default quick)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="folder for encoder.pt and encoder_card.json (default: data/ for full, "
                        "results/encoders/ for quick)")
    p.add_argument("--no-eval", action="store_true", help="skip the evaluation-scene metrics after training")
    p.set_defaults(func=run_train)
    e = sub.add_parser("eval-retrieval", help="top-K FTG node retrieval on a floorplan image (paper Fig. 10b)",
                       description="Build the FTG of IMAGE with f_learn node embeddings from the shipped encoder, "
                                   "make corrupted query scans (random rotation, scale 0.5-2, occlusions) at N "
                                   "random free poses and report top-1, top-5 and top-10 accuracy (hit: the node "
                                   "closest to the true position is among the top K by cosine similarity).")
    e.add_argument("--floorplan", required=True, metavar="IMAGE", help=SOURCE_HELP)
    e.add_argument("--queries", type=int, default=100, metavar="N", help="number of query poses (default 100)")
    e.add_argument("--seed", type=int, default=0, metavar="S", help="seed of poses and corruptions (default 0)")
    e.add_argument("--region-samples", type=int, default=None, metavar="M",
                   help="reference scans per node region, node score = best over them (default 32; "
                        "0: the paper's one virtual scan per node)")
    e.add_argument("--weights", default=None, metavar="PT", help="encoder weights (default data/encoder.pt)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=run_eval_retrieval)
    _localize_parser(sub)


def _localize_parser(sub) -> None:
    p = sub.add_parser("localize", help="localize on a recorded route: ours, AMCL or Li et al. (paper III-C, Table II)",
                       description="Record (or load from the cache) a route driven in the cluttered pybullet world, "
                                   "replay it with one localization method and report ATE / RPE against the truth. "
                                   "Ours is never told the scale; AMCL and Li et al. get --scale times the true one.")
    add_world_arguments(p, "catalogue scene with a declared route (hm3d_1, hm3d_5, hm3d_9)", "a seeded route is generated")
    p.add_argument("--method", choices=("ours", "amcl", "li"), default="ours")
    p.add_argument("--scale", type=float, default=None, metavar="F",
                   help="AMCL / Li: the map scale handed over, as a multiple of the true one (default 1.0)")
    p.add_argument("--start", choices=("tracking", "global"), default="tracking",
                   help="tracking: from the true first pose with small noise; global: no initial pose")
    p.add_argument("--kidnap-at", dest="kidnap_at", type=float, default=None, metavar="SECONDS",
                   help="teleport the robot ahead along its route at this time (recorded apart; the JSON gains "
                        "kidnap_frame and recovered_after_frames)")
    p.add_argument("--variant", choices=("kit", "paper", "kit-paper-boundary"), default="kit",
                   help="ours: kit (outlier floor + sensor resetting, robust outer boundary; default), the paper's "
                        "plain filter, or the kit's filter on the paper's outer boundary (max per angle)")
    p.add_argument("--recovery-alphas", dest="recovery", type=float, nargs=2, default=None,
                   metavar=("SLOW", "FAST"), help="AMCL / Li: recovery_alpha_slow and _fast (nav2 default 0 0)")
    p.add_argument("--seed", type=int, default=0, metavar="K")
    p.add_argument("--profile", choices=("quick", "full"), default="quick")
    p.add_argument("--tum", metavar="FILE", help="write the trajectory as TUM (timestamp tx ty tz qx qy qz qw) and "
                   "the evaluator's true trajectory beside it as FILE.truth.tum: same timestamps, both in the "
                   "floorplan frame in metres (x = column, y = row, times the true scale), so "
                   "evo_ape tum FILE.truth.tum FILE (no alignment) gives ate_m")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_localize)
    t = sub.add_parser("table2", help="Table II: ATE / RPE of every method on the evaluation scenes (paper IV-B.2)",
                       description="Replay the recorded evaluation routes with AMCL (s = 1.0, 0.5, 2.0), Li et al. "
                                   "(s = 0.5, 2.0) and ours; write results/tables/table2_PROFILE.{json,md}.")
    add_table_arguments(t)
    t.set_defaults(func=run_table2)


def _check_localize_args(args) -> None:
    if args.method == "ours" and args.scale is not None:
        raise FpreproError("--scale is for AMCL and Li et al.; ours is never told the scale")
    if args.scale is not None and not args.scale > 0:
        raise FpreproError(f"--scale must be a positive multiple of the true scale, got {args.scale}")
    check_world_arguments(args)
    if args.floorplan:
        check_scale(args.sim_scale)          # before the simulator loads: one line, nothing else printed
    if args.kidnap_at is not None and not args.kidnap_at > 0:
        raise FpreproError(f"--kidnap-at must be a positive time in seconds, got {args.kidnap_at}")
    if args.method == "ours" and args.recovery is not None:
        raise FpreproError("--recovery-alphas is for AMCL and Li et al.; ours has --variant")
    if args.recovery is not None and (min(args.recovery) < 0 or max(args.recovery) >= 1):
        raise FpreproError(f"--recovery-alphas must lie in [0, 1), got {args.recovery}")


def run_localize(args) -> int:
    from fprepro.sim.config import load_environment   # the scene catalogue: bad input is refused before torch loads
    _check_localize_args(args)
    env = load_environment()
    if args.scene:
        env.scene(args.scene)
    from fprepro.eval.localization import (PROFILE_FRAMES, run_method, scene_route,   # heavy: torch, pybullet
                                           setup_scene)
    from fprepro.eval.recording import user_route_spec
    from fprepro.localization.amcl import AmclConfig
    from fprepro.localization.encoder import load_encoder
    if args.scene:
        spec = scene_route(args.scene, args.profile, args.seed, env, kidnap_at_s=args.kidnap_at)
    else:
        spec = user_route_spec(args.floorplan, check_scale(args.sim_scale), args.seed, PROFILE_FRAMES[args.profile],
                               env, args.kidnap_at)
    encoder = load_encoder()
    setup = setup_scene(spec, encoder)
    slow, fast = args.recovery or (0.0, 0.0)
    ep = run_method(setup, args.method, args.scale if args.scale is not None else 1.0, encoder, args.seed, args.start,
                    args.variant, AmclConfig(recovery_alpha_slow=slow, recovery_alpha_fast=fast))
    out = ep.summary()
    if args.tum:
        write_tum_pair(ep, args.tum)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{spec.name}: {args.method}, {out['frames']} frames, {out['route_m']:.1f} m: ATE {out['ate_m']:.3f} m, "
              f"RPE {out['rpe_m']:.4f} m, final error {out['final_error_m']:.3f} m; scale {out['scale_estimate']} "
              f"m/px (true {out['scale_true']})")
        for key in ("recovered_after_frames", "converged_after_frames"):
            if key in out:
                print(f"{key.replace('_', ' ')}: {out[key]}")
    return 0


def truth_tum_path(tum) -> Path:
    """Where ``localize --tum FILE`` writes the true trajectory: ``FILE.truth.tum``."""
    return Path(f"{tum}.truth.tum")


def write_tum_pair(episode, tum) -> None:
    """The estimate at ``tum`` and the evaluator's truth beside it (:func:`truth_tum_path`), one stamp a row in
    both, in the floorplan frame in metres: the frame and poses the kit's ``ate_m`` and ``rpe_m`` compare."""
    episode.write_tum(tum)
    write_tum(truth_tum_path(tum), episode.rec.robot.stamps, episode.rec.truth.poses_m)


def run_table2(args) -> int:
    from fprepro.eval.localization import table2_markdown, write_table2   # heavy: torch, pybullet
    from fprepro.experiments.sweep import table2   # heavy: torch, pybullet, dask
    return run_table_command(args, table2, table2_markdown, write_table2)


def run_train(args) -> int:
    from fprepro.eval.retrieval import update_card_evaluation, validation_metrics   # heavy: torch, pybullet
    from fprepro.localization.train import profile_config, save_encoder, train
    config = profile_config(args.profile)
    out = Path(args.out) if args.out else (DATA if args.profile == "full" else results_dir("encoders"))
    tty = sys.stderr.isatty()
    t0 = time.time()
    result = train(config, progress=tty, log=lambda s: print(s, flush=True), validate=validation_metrics)
    seconds = time.time() - t0
    extra = {"profile": args.profile, "train_seconds": seconds}
    weights, card = out / "encoder.pt", out / "encoder_card.json"
    save_encoder(result, weights, card, extra)
    if not args.no_eval:
        update_card_evaluation(weights, card, progress=tty)
    print(f"trained the {args.profile} encoder in {seconds / 60:.1f} min "
          f"(epochs: {', '.join(f'{s:.0f}' for s in result.epoch_seconds)} s) -> {weights}")
    return 0


def run_eval_retrieval(args) -> int:
    from fprepro.eval.retrieval import evaluate_retrieval                    # heavy: torch, pybullet
    from fprepro.floorplan.interpreter import interpret
    from fprepro.localization.encoder import WEIGHTS, load_encoder
    from fprepro.localization.retrieval import REGION_SAMPLES
    if args.queries < 1:
        raise FpreproError(f"--queries must be at least 1, got {args.queries}")
    region = REGION_SAMPLES if args.region_samples is None else args.region_samples
    if region < 0:
        raise FpreproError(f"--region-samples must be 0 or more, got {region}")
    plan = open_floorplan(args.floorplan)
    encoder = load_encoder(args.weights or WEIGHTS)
    it = interpret(plan)
    if it.graph.number_of_nodes() == 0:
        raise FpreproError(f"{args.floorplan}: the plan gave no FTG nodes; check the image")
    r = evaluate_retrieval(plan.free, it.graph, encoder, args.queries, args.seed, kmax=20, region_samples=region)
    r = {"queries": r["queries"], "nodes": r["nodes"], "top1": r["top1"], "top5": r["top5"], "top10": r["top10"],
         "region_samples": region}
    if args.json:
        print(json.dumps(r))
    else:
        print(f"{plan.name}: {r['nodes']} FTG nodes, {r['queries']} queries: top-1 {r['top1']:.3f}, "
              f"top-5 {r['top5']:.3f}, top-10 {r['top10']:.3f}")
    return 0
