"""The declared world (paper IV, stand-in for Habitat + HM3D): ``environment/*.toml``.

``environment/robot.toml`` declares the robot (body radius, height, sensor mount
height), the VLP-16-like LiDAR, the odometry noise (Probabilistic Robotics,
``sample_motion_model_odometry``, alpha1..alpha4) and the robot-side perception
settings (III-B).  ``environment/scenes.toml`` is the scene catalogue: per scene
its floorplan source, true metres-per-pixel, wall height, clutter seed and
density, start poses, and the as-built error of the world against its drawing
(``[asbuilt]``, :class:`AsBuiltSpec`; beyond the paper, ``shared/DESIGN.md``
"The drawing is not the building").  Read with the standard library's ``tomllib``; every
number is typed and checked here, once.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.floorplan.sources import open_floorplan
from fprepro.geometry import Pose2D, check_scale
from fprepro.paths import ENVIRONMENT, REPO
from fprepro.navigation.mppi import MppiConfig
from fprepro.perception.boundary import BOUNDARY_ESTIMATORS
from fprepro.kernels import KERNELS
from fprepro.sensors import LIDAR_BACKENDS, LidarSpec, NavigationSpec, PerceptionSpec, RobotSpec


@dataclass(frozen=True)
class OdometryNoise:
    """alpha1..alpha4 of Probabilistic Robotics' odometry motion model (Table 5.6)."""

    alpha1: float = 0.05
    alpha2: float = 0.01
    alpha3: float = 0.05
    alpha4: float = 0.01


@dataclass(frozen=True)
class FurnitureKind:
    """One kind of clutter: footprint ``length`` x ``depth`` and ``height`` ranges (m)."""

    name: str
    tall: bool
    length: tuple[float, float]
    depth: tuple[float, float]
    height: tuple[float, float]
    against_wall: bool = True


@dataclass(frozen=True)
class ClutterSpec:
    """How much clutter, of which kinds, from which seed; ``keep_clear_px``: drawing points (pixels) no piece
    stands within ``keep_clear_m`` of (where a route starts, ends or passes: a goal is a place on open
    floor, never under a sofa; none by default); ``passage_margin_m``: the room to spare (m, per side) that the
    passages between the pieces keep, so that "every room stays reachable" holds for a robot that cannot
    graze the furniture (0: a passage one pixel wider than the robot is kept)."""

    seed: int = 0
    density: float = 0.06
    tall_fraction: float = 0.35
    wall_gap: float = 0.03
    attempts: int = 400
    kinds: tuple[FurnitureKind, ...] = ()
    keep_clear_px: tuple[tuple[float, float], ...] = ()
    keep_clear_m: float = 0.0
    passage_margin_m: float = 0.0     # every room stays reachable for a disc of the robot radius plus this


@dataclass(frozen=True)
class AsBuiltSpec:
    """How the simulated building differs from its drawing (:func:`fprepro.sim.world.as_built_free`).

    ``aspect_error`` (delta, a fraction): the world's x scale is ``s (1 + delta/2)`` and its y scale
    ``s (1 - delta/2)`` metres per pixel, ``s`` the scene's ``true_meters_per_pixel`` (their mean);
    ``wall_shift_m``: the standard deviation of a smooth seeded displacement of the walls (each
    component a Gaussian random field of correlation length ``wall_shift_length_m``, so a room side
    moves by about one offset and the next room by another); ``seed``: the field's seed.
    All zero: the world is the drawing extruded exactly.
    """

    aspect_error: float = 0.0
    wall_shift_m: float = 0.0
    wall_shift_length_m: float = 3.0
    seed: int = 0

    @property
    def exact(self) -> bool:
        return self.aspect_error == 0.0 and self.wall_shift_m == 0.0


EXACT = AsBuiltSpec()


@dataclass(frozen=True)
class SceneSpec:
    """One catalogue entry; ``true_meters_per_pixel`` is for the simulator and evaluator only."""

    name: str
    source: str
    true_meters_per_pixel: float
    wall_height: float = 2.6
    ceiling: bool = True
    clutter: ClutterSpec = field(default_factory=ClutterSpec)
    start_poses: tuple[Pose2D, ...] = ()   # floorplan pixels, radians
    route: tuple[tuple[float, float], ...] = ()   # places a localization route visits, floorplan pixels
    evaluation: bool = False
    paper_scene: int | None = None
    standin: str | None = None        # the paper's real-world column this scene stands in for (Table II)
    odometry_scale: float = 1.0       # multiplies the odometry noise alphas on this scene's routes
    nav_routes: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = ()   # Table III: (start, goal) px
    asbuilt: AsBuiltSpec = EXACT      # the building against its drawing (simulator and evaluator only)


@dataclass(frozen=True)
class Environment:
    """Everything ``environment/`` declares."""

    robot: RobotSpec
    lidar: LidarSpec
    odometry: OdometryNoise
    perception: PerceptionSpec
    scenes: dict[str, SceneSpec]
    default_clutter: ClutterSpec
    navigation: NavigationSpec = NavigationSpec()
    mppi: MppiConfig = MppiConfig()       # robot.toml [mppi]; robot_radius: the robot's + half a map cell

    def scene(self, name: str) -> SceneSpec:
        if name not in self.scenes:
            raise FpreproError(f"unknown scene {name!r}; the catalogue has {', '.join(sorted(self.scenes))}")
        return self.scenes[name]

    def with_asbuilt(self, aspect_error: float = 0.0, wall_shift_m: float = 0.0) -> "Environment":
        """Every scene's building at this as-built error (each keeps its seed and correlation length);
        the defaults, zero: the exact extrusion of every drawing, as before the as-built default."""
        scenes = {n: replace(s, asbuilt=check_asbuilt(replace(s.asbuilt, aspect_error=float(aspect_error),
                                                                wall_shift_m=float(wall_shift_m)), n))
                  for n, s in self.scenes.items()}
        return replace(self, scenes=scenes)

    @property
    def evaluation_scenes(self) -> list[str]:
        return [n for n, s in self.scenes.items() if s.evaluation]

    @property
    def standin_scenes(self) -> list[str]:
        """Simulated stand-ins for the paper's real-world routes (Table II's right-hand columns)."""
        return [n for n, s in self.scenes.items() if s.standin]


def _typed(cls, table: dict, where: str):
    """A dataclass from a TOML table: unknown keys refused, values cast to the field types."""
    names = {f.name: f for f in fields(cls)}
    unknown = set(table) - set(names)
    if unknown:
        raise FpreproError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(names)}")
    out = {}
    for k, v in table.items():
        t = names[k].type
        try:
            out[k] = int(v) if t == "int" else float(v) if t == "float" else bool(v) if t == "bool" else v
        except (TypeError, ValueError):
            raise FpreproError(f"{where}: {k} must be {t}, got {v!r}") from None
    return cls(**out)


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise FpreproError(f"{path}: missing; the kit declares its world in environment/*.toml") from None
    except tomllib.TOMLDecodeError as err:
        raise FpreproError(f"{path}: not valid TOML ({err})") from None


def _kinds(table: dict) -> tuple[FurnitureKind, ...]:
    kinds = []
    for name, k in table.items():
        kind = FurnitureKind(name, bool(k["tall"]), tuple(map(float, k["length"])), tuple(map(float, k["depth"])),
                             tuple(map(float, k["height"])), bool(k.get("against_wall", True)))
        kinds.append(kind)
    return tuple(kinds)


SCENE_KEYS = {"source", "true_meters_per_pixel", "wall_height", "ceiling", "clutter_seed", "clutter_density",
              "clutter_tall_fraction", "clutter_wall_gap", "clutter_attempts", "start_poses", "evaluation",
              "paper_scene", "route", "standin", "odometry_scale", "nav_routes", "asbuilt_seed"}


def _odometry_scale(value, where: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise FpreproError(f"{where}: odometry_scale must be a positive number, got {value!r}")
    return v


def check_asbuilt(a: AsBuiltSpec, where: str) -> AsBuiltSpec:
    """Refuse an as-built error outside what a drawing can be off by, with one line."""
    if not (np.isfinite(a.aspect_error) and 0.0 <= a.aspect_error < 0.5):
        raise FpreproError(f"{where}: aspect_error must be a fraction in [0, 0.5), got {a.aspect_error!r}")
    if not (np.isfinite(a.wall_shift_m) and 0.0 <= a.wall_shift_m <= 0.5):
        raise FpreproError(f"{where}: wall_shift_m must be in [0, 0.5] m, got {a.wall_shift_m!r}")
    if not (np.isfinite(a.wall_shift_length_m) and a.wall_shift_length_m > 0):
        raise FpreproError(f"{where}: wall_shift_length_m must be positive, got {a.wall_shift_length_m!r}")
    return a


def _scene(name: str, t: dict, defaults: dict, clutter: ClutterSpec, asbuilt: AsBuiltSpec) -> SceneSpec:
    where = f"scenes.toml [scenes.{name}]"
    unknown = set(t) - SCENE_KEYS
    if unknown:
        raise FpreproError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(SCENE_KEYS)}")
    for key in ("source", "true_meters_per_pixel"):
        if key not in t:
            raise FpreproError(f"{where}: missing {key}")
    merged = {**defaults, **t}
    c = replace(clutter, seed=int(merged.get("clutter_seed", 0)),
                density=float(merged.get("clutter_density", clutter.density)),
                tall_fraction=float(merged.get("clutter_tall_fraction", clutter.tall_fraction)),
                wall_gap=float(merged.get("clutter_wall_gap", clutter.wall_gap)),
                attempts=int(merged.get("clutter_attempts", clutter.attempts)))
    poses = tuple(Pose2D(float(p[0]), float(p[1]), float(np.deg2rad(p[2]))) for p in t.get("start_poses", []))
    route = tuple((float(x), float(y)) for x, y in t.get("route", []))
    nav = tuple(((float(a), float(b)), (float(c2), float(d))) for a, b, c2, d in t.get("nav_routes", []))
    return SceneSpec(name, str(t["source"]), check_scale(t["true_meters_per_pixel"]),
                     float(merged.get("wall_height", 2.6)), bool(merged.get("ceiling", True)), c, poses,
                     route, bool(t.get("evaluation", False)), t.get("paper_scene"), t.get("standin"),
                     _odometry_scale(t.get("odometry_scale", 1.0), where), nav,
                     replace(asbuilt, seed=int(t.get("asbuilt_seed", c.seed))))   # default: the clutter seed


def _mppi(r: dict, radius: float) -> MppiConfig:
    """robot.toml [mppi]; its collision radius is [robot] radius plus half an egocentric-map cell (the map
    measures clearance between cell centres, so a true gap can be up to half a cell narrower than it
    reads; an agent measuring on the map's surface sub-cells takes half a sub-cell instead,
    ``PlannerOptions.surface_clearance``), never a second copy of the radius."""
    table = dict(r.get("mppi", {}))
    if "robot_radius" in table:
        raise FpreproError("robot.toml [mppi]: robot_radius is [robot] radius; remove it from [mppi]")
    return _typed(MppiConfig, {**table, "robot_radius": radius}, "robot.toml [mppi]")


def load_environment(root: Path | str = ENVIRONMENT) -> Environment:
    """Read ``robot.toml`` and ``scenes.toml`` from ``root``."""
    root = Path(root)
    r = _read(root / "robot.toml")
    s = _read(root / "scenes.toml")
    defaults = dict(s.get("defaults", {}))
    kinds = _kinds(s.get("clutter", {}).get("kinds", {}))
    clutter = ClutterSpec(density=float(defaults.get("clutter_density", 0.06)),
                          tall_fraction=float(defaults.get("clutter_tall_fraction", 0.35)),
                          wall_gap=float(defaults.get("clutter_wall_gap", 0.03)),
                          attempts=int(defaults.get("clutter_attempts", 400)), kinds=kinds)
    asbuilt = check_asbuilt(_typed(AsBuiltSpec, s.get("asbuilt", {}), "scenes.toml [asbuilt]"), "scenes.toml [asbuilt]")
    scenes = {n: _scene(n, t, defaults, clutter, asbuilt) for n, t in s.get("scenes", {}).items()}
    env = Environment(_typed(RobotSpec, r.get("robot", {}), "robot.toml [robot]"),
                      _typed(LidarSpec, r.get("lidar", {}), "robot.toml [lidar]"),
                      _typed(OdometryNoise, r.get("odometry", {}), "robot.toml [odometry]"),
                      _typed(PerceptionSpec, r.get("perception", {}), "robot.toml [perception]"),
                      scenes, clutter, _typed(NavigationSpec, r.get("navigation", {}), "robot.toml [navigation]"),
                      _mppi(r, float(r.get("robot", {}).get("radius", RobotSpec().radius))
                            + 0.5 * float(r.get("perception", {}).get("cell", PerceptionSpec().cell))))
    check_environment(env)
    return env


def check_environment(env: Environment) -> None:
    """Refuse inconsistent numbers with one line each."""
    r, l = env.robot, env.lidar
    if not 0 < r.sensor_height <= r.height + 0.2 or r.radius <= 0 or not 0 < r.max_step < r.radius:
        raise FpreproError(f"robot.toml: inconsistent robot {r}")
    if l.rings < 1 or l.azimuth_steps < 8 or l.max_range <= l.min_range or l.range_noise_sigma < 0:
        raise FpreproError(f"robot.toml: inconsistent lidar {l}")
    if l.backend not in LIDAR_BACKENDS:
        raise FpreproError(f"robot.toml [lidar] backend = {l.backend!r}; use one of {', '.join(LIDAR_BACKENDS)}")
    check_boundary(env.perception, l)
    if env.perception.kernel not in KERNELS:
        raise FpreproError(f"robot.toml [perception] kernel = {env.perception.kernel!r}; use one of {', '.join(KERNELS)}")
    if not env.perception.occupied_decay >= 0:
        raise FpreproError(f"robot.toml [perception] occupied_decay = {env.perception.occupied_decay}; use 0 (off) or "
                           "a positive number of log-odds per frame")
    if not (isinstance(env.perception.surface_subcells, int) and env.perception.surface_subcells >= 1):
        raise FpreproError(f"robot.toml [perception] surface_subcells = {env.perception.surface_subcells!r}; use a whole "
                           "number >= 1 (1: off)")
    if not env.default_clutter.kinds:
        raise FpreproError("scenes.toml: no [clutter.kinds.*] declared")
    n = env.navigation
    if not 0 < n.stop_distance <= n.goal_tolerance or n.d_min <= 0 or n.floorplan_weight < 1 or n.replan_period <= 0:
        raise FpreproError(f"robot.toml [navigation]: inconsistent {n} (0 < stop_distance <= goal_tolerance, "
                           "d_min > 0, floorplan_weight >= 1, replan_period > 0)")


def check_boundary(p: PerceptionSpec, lidar: LidarSpec) -> None:
    """robot.toml [perception] boundary_estimator: a known one; the far-median's window must hold the wall's
    own returns, at least 3 x the range noise above their median (fprepro/perception/boundary.py)."""
    if p.boundary_estimator not in BOUNDARY_ESTIMATORS:
        raise FpreproError(f"robot.toml [perception] boundary_estimator = {p.boundary_estimator!r}; use one of "
                           f"{', '.join(BOUNDARY_ESTIMATORS)}")
    if p.boundary_estimator == "far-median" and not p.boundary_far_window >= 3 * lidar.range_noise_sigma:
        raise FpreproError(f"robot.toml [perception] boundary_far_window = {p.boundary_far_window} m is under 3 x "
                           f"[lidar] range_noise_sigma ({lidar.range_noise_sigma} m); widen it to at least "
                           f"{3 * lidar.range_noise_sigma:g} m")
    if not p.boundary_far_window > 0:
        raise FpreproError(f"robot.toml [perception] boundary_far_window must be positive, got {p.boundary_far_window}")


def floorplan_for(scene: SceneSpec) -> Floorplan:
    """The :class:`fprepro.floorplan.io.Floorplan` a scene's ``source`` names (paths relative to the repository)."""
    return open_floorplan(scene.source, base=REPO)
