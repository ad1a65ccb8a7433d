"""``python -m fprepro gallery``: the whole pipeline on plans the kit was not tuned on (:mod:`fprepro.experiments.gallery`).

``gallery [--profile quick|full] [--plans NAME ...] [--seed K] [--workers W] [--scheduler ADDRESS] [--json]``
runs one row per plan (FTG before/after the clean-up, the share of FTG edges through the drawing's walls,
retrieval top-10, ATE, RPE, scale error, global-start
frames, SR and SPL with the true and with the estimated pose, wall time) as Dask tasks, and writes
``results/tables/gallery_PROFILE.json`` and ``.md`` (shown in ``results/index.html``); ``--json`` prints the
table as one JSON line, else the Markdown table.
"""
from __future__ import annotations

import json
import time

from fprepro.errors import FpreproError
from fprepro.timing import cores


def add_commands(sub) -> None:
    p = sub.add_parser("gallery", help="the pipeline on plans the kit was not tuned on: one row per plan",
                       description="Architect's sheets, CAD line drawings and HM3D maps that are not evaluation "
                                   "scenes, at several "
                                   "true scales: FTG, retrieval, localization, navigation with the true and the "
                                   "estimated pose, one Dask task per plan.")
    p.add_argument("--profile", choices=("quick", "full"), default="quick",
                   help="quick: two plans, short routes; full: sixteen plans (four of them CAD line drawings)")
    p.add_argument("--plans", nargs="+", default=None, metavar="NAME",
                   help="only these gallery plans (e.g. architectural_5003 hm3d_4)")
    p.add_argument("--seed", type=int, default=0, metavar="K")
    p.add_argument("--workers", type=int, default=cores(), metavar="W", help="LocalCluster worker processes (default: "
                   f"one per core, {cores()} here); "
                   "1 runs the plans in this process")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing cluster, e.g. tcp://host:8786")
    p.add_argument("--json", action="store_true", help="print the table as one JSON line")
    p.set_defaults(func=run_gallery_command)


def run_gallery_command(args) -> int:
    if args.workers < 1:
        raise FpreproError(f"--workers must be at least 1, got {args.workers}")
    # the whole stack (torch, pybullet, dask): loaded only when the command runs
    from fprepro.experiments import gallery
    from fprepro.paths import results_dir
    plans = gallery.gallery_plans(args.profile, args.plans)
    t0 = time.time()
    rows = gallery.run_gallery(plans, args.profile, args.seed, args.workers, args.scheduler,
                               progress=None if args.json else print)
    table = gallery.gallery_table(rows, args.profile, args.seed)
    table["seconds"] = round(time.time() - t0, 1)
    js, md = gallery.write_gallery(table, results_dir("tables"))
    print(json.dumps(table) if args.json else gallery.gallery_markdown(table) + f"\n\nwritten: {js}, {md}")
    return 0
