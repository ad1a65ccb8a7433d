"""Print the navigation routes of each evaluation scene (and the quick profile's scene).

Routes come from :func:`fprepro.eval.navigation.generated_routes` with the scene's clutter seed, in the
scene's cluttered world: 8 chained routes between FTG nodes, geodesic 5-12 m.

- default (the kit's route set): drivable with 0.15 m to spare at most 1.15x the geodesic; prints the
  ``nav_routes`` line of each scene (paste into environment/scenes.toml);
- ``--paper`` (the paper's draw, IV-C, Table III's default): every goal of that length the robot reaches, no
  room-to-spare filter, no detour limit; prints environment/nav_routes_paper.toml
  (``> environment/nav_routes_paper.toml``).  "Reaches" counts a passage as open when it is at least the
  robot's width plus two egocentric-map cells wide: MPPI's collision radius is the robot's plus half a cell,
  and a wall's occupied cell centre can lie up to half a cell into the passage on each side.
"""
from __future__ import annotations

import argparse
import sys

from fprepro.eval.navigation import PROFILE_SCENES, generated_routes
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.sources import open_floorplan
from fprepro.paths import REPO
from fprepro.sim.config import load_environment
from fprepro.sim.simulation import make_simulation


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*")
    parser.add_argument("--paper", action="store_true", help="the paper's draw: no room-to-spare filter")
    args = parser.parse_args(argv)
    env = load_environment()
    scenes = args.scenes or list(dict.fromkeys(list(PROFILE_SCENES["quick"]) + list(env.evaluation_scenes)))
    if args.paper:
        print("# Table III's routes drawn the paper's way (IV-C): 8 chained routes per scene between FTG nodes the\n"
              "# robot reaches (passages at least its width plus two 0.1 m map cells), geodesic 5-12 m on the true\n"
              "# free space with clutter, no room-to-spare filter, no detour limit;\n"
              "# [start x, start y, goal x, goal y] in floorplan pixels.  Written by tools/write_nav_routes.py --paper\n"
              "# (seed: the scene's clutter seed).")
    for name in scenes:
        sc = env.scene(name)
        plan = open_floorplan(sc.source, base=REPO)
        with make_simulation(plan, sc.true_meters_per_pixel, None, sc.clutter, sc.clutter.seed, env,
                             sc.wall_height) as sim:
            draw = dict(margin_m=env.perception.cell, detour_limit=None) if args.paper else {}
            routes = generated_routes(sim, interpret(plan).graph, 8, sc.clutter.seed, radius_m=env.robot.radius,
                                      **draw)
        flat = [[round(a), round(b), round(c), round(d)] for (a, b), (c, d) in routes]
        print(f"\n[{name}]\nnav_routes = {flat}" if args.paper else f"{name}: nav_routes = {flat}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
