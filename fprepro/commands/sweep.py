"""``python -m fprepro sweep``: an experiment's episodes as independent tasks on Dask (:mod:`fprepro.experiments.sweep`).

``sweep --experiment table2|table3|scale|kidnap|discrepancy [--profile quick|full] [--seeds N] [--root-seed R]
[--scenes SCENE ...] [--design quick|full] [--scheduler ADDRESS] [--workers W] [--out FILE]`` writes the tidy CSV (one row per episode) to ``FILE``
(default ``results/sweeps/EXPERIMENT_PROFILE_seedsN_rootR.csv``), the table computed from it beside it as
JSON, and for ``scale`` and ``kidnap`` its figure under ``results/figures/``.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from fprepro.errors import FpreproError
from fprepro.timing import cores
from fprepro.experiments.experiment_names import EXPERIMENTS


def add_commands(sub) -> None:
    p = sub.add_parser("sweep", help="run an experiment's episodes as independent tasks on Dask (tidy CSV)",
                       description="Every episode (scene, route, method, seed, parameter) of the experiment is one "
                                   "dask.distributed task, on a LocalCluster (one BLAS thread per worker) or on the "
                                   "cluster at --scheduler; seeds from numpy.random.SeedSequence(root).spawn(N).")
    p.add_argument("--experiment", required=True, choices=EXPERIMENTS)
    p.add_argument("--profile", choices=("quick", "full"), default="quick")
    p.add_argument("--seeds", type=int, default=1, metavar="N")
    p.add_argument("--root-seed", dest="root", type=int, default=0, metavar="R")
    p.add_argument("--scenes", nargs="+", default=None, metavar="SCENE",
                   help="only these catalogue scenes (default: the experiment's; the file name says which)")
    p.add_argument("--rows", nargs="+", default=None, metavar="ROW",
                   help="only these rows of the table, by label, e.g. 'Ours, estimated pose' (an unknown one exits 2)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing cluster, e.g. tcp://host:8786")
    p.add_argument("--workers", type=int, default=cores(), metavar="W", help="LocalCluster worker processes (default: "
                   f"one per core, {cores()} here); "
                   "1 runs the episodes in this process")
    p.add_argument("--design", choices=("quick", "full"), default=None,
                   help="discrepancy only: its worlds and scenes (default: the profile's); "
                        "--profile quick --design full: the full design on the quick routes")
    p.add_argument("--out", default=None, metavar="FILE", help="the tidy CSV (its table goes beside it as .json)")
    p.set_defaults(func=run_sweep)


def run_sweep(args) -> int:
    if args.seeds < 1:
        raise FpreproError(f"--seeds must be at least 1, got {args.seeds}")
    if args.workers < 1:
        raise FpreproError(f"--workers must be at least 1, got {args.workers}")
    if args.out is not None and Path(args.out).suffix != ".csv":
        raise FpreproError(f"--out must name a .csv file, got {args.out}")
    if args.design is not None and args.experiment != "discrepancy":
        raise FpreproError(f"--design is the discrepancy sweep's (its worlds); {args.experiment} has none")
    from fprepro.experiments import sweep   # heavy: torch, pybullet, dask
    t0 = time.time()
    table, rows = sweep.run_experiment(args.experiment, args.profile, args.seeds, args.root, args.scenes, args.workers,
                                       args.scheduler, progress=True, out=args.out, rows=args.rows,
                                       design=args.design)
    table["seconds"] = round(time.time() - t0, 1)
    table["workers"] = "scheduler " + args.scheduler if args.scheduler else args.workers
    csv_path = Path(args.out) if args.out else sweep.run_csv(args.experiment, args.profile, args.seeds, args.root,
                                                             rows=args.rows, design=args.design, scenes=args.scenes)
    csv_path.with_suffix(".json").write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    figure = sweep.write_figure(args.experiment, table)
    print(f"{args.experiment}: {len(rows)} episode rows in {table['seconds']:.0f} s "
          f"({table['workers']} worker(s)) -> {csv_path} and {csv_path.with_suffix('.json')}"
          + (f"; figure {figure}" if figure else ""))
    return 0
