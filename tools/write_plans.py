"""Write floorplan images the kit never trained on, for ``python -m fprepro eval-retrieval`` and friends.

    python tools/write_plans.py --out results/plans --generated 5000 5001 5002 --architectural 5003 5004 5005

``generated_N.png``: plans of :mod:`fprepro.floorplan.generator` (training uses seeds 1000-1029,
validation 2000-2001); ``architectural_N.png``: the same generator's plan drawn as an architect's
sheet by :mod:`fprepro.floorplan.drawing` (room names, door leaves and arcs, windows, dimensions).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from fprepro.floorplan.drawing import architectural_image
from fprepro.floorplan.generator import generated_plans
from fprepro.localization.dataset import DatasetConfig

TRAINING_SEEDS = set(DatasetConfig().train_seeds) | set(DatasetConfig().val_seeds)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/plans"))
    ap.add_argument("--generated", type=int, nargs="*", default=[5000, 5001, 5002])
    ap.add_argument("--architectural", type=int, nargs="*", default=[5003, 5004, 5005])
    args = ap.parse_args()
    used = sorted(TRAINING_SEEDS & set(args.generated + args.architectural))
    if used:
        ap.error(f"seeds {used} are training or validation plans; pick others")
    args.out.mkdir(parents=True, exist_ok=True)
    for plan in generated_plans(args.generated):
        cv2.imwrite(str(args.out / f"{plan.name}.png"), plan.image())
    for plan in generated_plans(args.architectural):
        seed = plan.meta["spec"]["seed"]
        cv2.imwrite(str(args.out / f"architectural_{seed}.png"), architectural_image(plan, seed))
    print(f"wrote {len(args.generated) + len(args.architectural)} plans to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
