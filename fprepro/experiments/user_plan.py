"""A user's floorplan as a one-off scene: the point goals it offers and its localization route (evaluator side).

``python -m fprepro run``, ``navigate --floorplan`` and the gallery (:mod:`fprepro.experiments.gallery`) all make a
scene of a plan the kit has no catalogue entry for, the same way:

- :func:`route_band` -- the geodesic length of its routes, 5-12 m as Table III's on a plan large enough,
  shrunk with a smaller one;
- :func:`plan_goals` -- up to ``N`` seeded chained point-goal routes between FTG nodes in that band, as
  many as the plan offers (:class:`GoalPlan` says how many of those asked and why fewer), none at all
  being bad input;
- :func:`localized_route` -- a seeded route through far-apart FTG nodes driven in the cluttered world at
  the true scale and localized with ours (III-C).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fprepro.errors import FpreproError
from fprepro.eval.localization import Episode, SceneSetup, replay_ours, setup_scene
from fprepro.eval.navigation import generated_routes
from fprepro.eval.recording import user_route_spec
from fprepro.sim.config import Environment, SceneSpec
from fprepro.sim.simulation import make_simulation

BAND_M = (5.0, 12.0)          # the routes' geodesic length on a plan large enough for it (Table III's routes)
BAND_FRACTION = 0.35          # a smaller plan: from this fraction of its free-space extent ...
BAND_FLOOR_M = 1.0            # ... but no shorter than this (2.5 goal tolerances), up to the extent itself
START_TRIES = 4               # first nodes tried before a plan is refused as offering no route


@dataclass(frozen=True)
class RouteBand:
    """The geodesic length of a run's routes, metres, from the plan's free-space extent at the true scale."""

    min_m: float
    max_m: float
    extent_m: float


def route_band(free: np.ndarray, meters_per_pixel: float) -> RouteBand:
    """``[min(5, 0.35 E), min(12, E)]`` metres, the lower end at least 1 m, with ``E`` the diagonal of the bounding
    box of the free pixels at ``meters_per_pixel``: 5-12 m on a plan 14.3 m across or more, shrunk with a
    smaller one (a 6 m flat: 2.1-6 m); empty (``min_m > max_m``) on a plan under 1 m across."""
    rows, cols = np.nonzero(free)
    if rows.size == 0:
        return RouteBand(BAND_FLOOR_M, 0.0, 0.0)
    extent = float(np.hypot(rows.max() - rows.min() + 1, cols.max() - cols.min() + 1)) * meters_per_pixel
    return RouteBand(max(BAND_FLOOR_M, min(BAND_M[0], BAND_FRACTION * extent)), min(BAND_M[1], extent), extent)


@dataclass
class GoalPlan:
    """The point-goal routes a run navigates (floorplan pixels), of the ``asked`` for, in ``band``."""

    routes: list
    asked: int
    band: RouteBand

    def note(self) -> str | None:
        if len(self.routes) == self.asked:
            return None
        return (f"{len(self.routes)} of the {self.asked} goals asked for: the plan offers no more chained routes of "
                f"{self.band.min_m:.1f}-{self.band.max_m:.1f} m (its free space spans {self.band.extent_m:.1f} m at "
                "this scale)")

    def summary(self) -> dict:
        return {"goals_asked": self.asked, "goals_run": len(self.routes), "goals_note": self.note(),
                "route_band_m": [round(self.band.min_m, 3), round(self.band.max_m, 3)]}


def plan_goals(floorplan: str, plan, graph, scale: float, seed: int, goals: int, env):
    """Up to ``goals`` seeded chained routes between nodes of ``graph`` (the FTG of ``plan``, read from
    ``floorplan``) in the plan's :func:`route_band`, as many as the plan offers: ``(scene name, GoalPlan,
    environment with the scene)``; no route at all is bad input."""
    band = route_band(plan.free, scale)
    clutter = replace(env.default_clutter, seed=int(seed))
    routes = []
    if band.min_m <= band.max_m:
        with make_simulation(plan, scale, None, clutter, seed, env) as sim:
            for route_seed in route_seeds(seed):
                routes = _most_routes(lambda k: generated_routes(sim, graph, k, route_seed, band.min_m, band.max_m,
                                                                 radius_m=env.robot.radius), goals)
                if routes:
                    break
    if not routes:
        raise FpreproError(f"{floorplan}: no route of {band.min_m:.1f}-{band.max_m:.1f} m the robot can drive at "
                           f"{scale:g} m/px (free space {band.extent_m:.1f} m across); check --meters-per-pixel, "
                           "or bring a plan whose rooms are joined by passages")
    name = f"user/{plan.name}"
    source = str(Path(floorplan).resolve()) if Path(floorplan).exists() else floorplan
    scene = SceneSpec(name, source, scale, clutter=clutter, nav_routes=tuple(routes))
    return name, GoalPlan(routes, goals, band), replace(env, scenes={**env.scenes, name: scene})


def route_seeds(seed: int) -> list[int]:
    """The route generator's seeds for run seed ``seed``: ``seed`` itself, then ``START_TRIES - 1`` more drawn from
    it, each a new first node (a start in a room with no node the band away gives no route at all)."""
    extra = np.random.SeedSequence([int(seed), 47]).generate_state(START_TRIES - 1)
    return [int(seed), *map(int, extra)]


def _most_routes(make, n: int) -> list:
    """The most routes ``make(k)`` gives for ``k <= n``; ``[]`` if none.  ``make(k)`` returns ``k`` routes or raises
    FpreproError when it finds fewer, and its ``k`` routes are the first ``k`` it gives for any larger ``k`` (one
    seeded sequence of candidates): so none if ``make(1)`` fails, all if ``make(n)`` succeeds, else upward from 2
    to the first ``k`` it cannot give."""
    found = _routes_or_none(make, 1)
    if not found or n == 1:
        return found or []
    every = _routes_or_none(make, n)
    if every:
        return every
    for k in range(2, n):
        more = _routes_or_none(make, k)
        if more is None:
            break
        found = more
    return found


def _routes_or_none(make, k: int) -> list | None:
    try:
        return make(k)
    except FpreproError:
        return None


def localized_setup(floorplan: str, scale: float, seed: int, frames: int, encoder, env: Environment) -> SceneSetup:
    """The recording of a seeded route through six far-apart reachable FTG nodes of the plan (``frames`` LiDAR
    frames) with the plan's prepared floorplan (which the plan's estimated-pose navigation reuses)."""
    return setup_scene(user_route_spec(floorplan, scale, seed, frames, env), encoder)


def localized_route(setup: SceneSetup, seed: int, encoder, starts: tuple[str, ...] = ("tracking",)) -> dict[str, Episode]:
    """Ours on the route of :func:`localized_setup`, once per start in ``starts``: from the noisy true start
    (``tracking``) or from none (``global``); every start replays the same recording and per-frame fits."""
    return {start: replay_ours(setup, encoder, seed, start=start) for start in starts}
