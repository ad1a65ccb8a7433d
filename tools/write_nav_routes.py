"""Print the ``nav_routes`` line of each evaluation scene (paste into environment/scenes.toml).

Routes come from :func:`fprepro.eval.navigation.generated_routes` with the scene's clutter seed, in the
scene's cluttered world: 8 chained routes, geodesic 5-12 m, drivable with room to spare.
"""
from __future__ import annotations

import sys

from fprepro.eval.navigation import generated_routes
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.sources import open_floorplan
from fprepro.paths import REPO
from fprepro.sim.config import load_environment
from fprepro.sim.simulation import make_simulation


def main(scenes: list[str]) -> int:
    env = load_environment()
    for name in scenes or env.evaluation_scenes:
        sc = env.scene(name)
        plan = open_floorplan(sc.source, base=REPO)
        with make_simulation(plan, sc.true_meters_per_pixel, None, sc.clutter, sc.clutter.seed, env,
                             sc.wall_height) as sim:
            routes = generated_routes(sim, interpret(plan).graph, 8, sc.clutter.seed, radius_m=env.robot.radius)
        flat = [[round(a), round(b), round(c), round(d)] for (a, b), (c, d) in routes]
        print(f"{name}: nav_routes = {flat}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
