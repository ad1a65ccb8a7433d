"""The ``walls`` LiDAR backend (fprepro.sim.lidar_walls): known answers, and the same ranges as Embree's 3-D cast
on every ray of frames at the route places of the evaluation scenes."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D
from fprepro.sim.config import EXACT, floorplan_for, load_environment
from fprepro.sim.lidar import Lidar, world_caster
from fprepro.sim.world import ClutterPiece, build_world

S = 0.02                       # metres per pixel of the test room: 6 m x 4 m, the image border its wall
W_PX, H_PX = 300, 200
WALL_H = 2.5


def room(pieces=(), ceiling=True, wall_height=WALL_H):
    return build_world(Floorplan(np.ones((H_PX, W_PX), bool), "room"), S, wall_height=wall_height, ceiling=ceiling,
                       pieces=list(pieces))


def ray(elevation_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    e, a = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
    return np.array([[np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)]])


def cast(world, origin, direction) -> float:
    return float(world_caster(world, "walls").cast(np.array([origin], float), direction, 100.0)[0])


def test_a_frame_in_a_rectangular_room_has_the_analytic_ranges():
    """Every ray of a frame from (2.3, 1.7, 0.55) m heading 0.4 rad stops at the nearest of the four walls, the
    floor and the ceiling of the 6 x 4 x 2.5 m room: ``min`` over the faces of ``(face - origin) / d``."""
    env = load_environment()
    with room() as world:
        lidar = Lidar(env.lidar)
        pose = Pose2D(2.3, 1.7, 0.4)
        start, d = lidar.origins_and_directions(pose, 0.55)
        got = world_caster(world, "walls").cast(start, d, env.lidar.max_range, lidar.step)
        o, lo, hi = np.array([2.3, 1.7, 0.55]), np.zeros(3), np.array([W_PX * S, H_PX * S, WALL_H])
        with np.errstate(divide="ignore"):
            t = np.where(d > 0, (hi - o) / d, (lo - o) / d)
        expect = np.min(np.where(np.isfinite(t) & (t > 0), t, np.inf), axis=1)
        assert np.isfinite(got).all() and np.abs(got - expect).max() < 1e-9


def test_a_box_in_front_of_the_sensor():
    """A 0.8 m high box with its near face 1 m ahead of a sensor at (2, 2) m: the level ray stops at the face, a
    ray rising 15 degrees passes over it to the far wall, one falling 15 degrees from 1.2 m lands on its top."""
    box = ClutterPiece("table", False, 3.0, 1.5, 3.5, 2.5, 0.8)
    with room([box]) as world:
        c15 = np.cos(np.deg2rad(15))
        assert cast(world, (2, 2, 0.55), ray(-1)) == pytest.approx(1 / np.cos(np.deg2rad(1)), abs=1e-12)
        assert cast(world, (2, 2, 0.55), ray(13)) == pytest.approx(1 / np.cos(np.deg2rad(13)), abs=1e-12)
        assert cast(world, (2, 2, 0.55), ray(15)) == pytest.approx(4 / c15, abs=1e-12)     # over: x = 6 m wall
        top = 0.4 / np.tan(np.deg2rad(15))                                              # 1.49 m: x = 3.49 < 3.5
        assert cast(world, (2, 2, 1.2), ray(-15)) == pytest.approx(top / c15, abs=1e-12)
        assert cast(world, (2, 2, 0.55), ray(-1, 180)) == pytest.approx(2 / np.cos(np.deg2rad(1)), abs=1e-12)
        assert cast(world, (2, 2, 0.55), ray(90)) == pytest.approx(WALL_H - 0.55, abs=1e-12)   # the ceiling
        assert cast(world, (3.2, 2, 1.0), ray(-90)) == pytest.approx(0.2, abs=1e-12)           # the box top


def test_without_a_ceiling_a_rising_ray_passes_over_low_walls():
    with room(ceiling=False, wall_height=1.0) as world:
        # from (2, 2, 0.55): the x = 6 m wall is 4 m away; rising 5 degrees the ray is at 0.90 m there, 15: 1.62 m
        assert cast(world, (2, 2, 0.55), ray(5)) == pytest.approx(4 / np.cos(np.deg2rad(5)), abs=1e-12)
        assert np.isinf(cast(world, (2, 2, 0.55), ray(15)))
        assert np.isinf(cast(world, (2, 2, 0.55), ray(90)))
        assert cast(world, (2, 2, 0.55), ray(-90)) == pytest.approx(0.55, abs=1e-12)


def test_a_ray_from_outside_the_world_is_refused():
    with room() as world, pytest.raises(FpreproError, match="inside the world"):
        cast(world, (2, 2, WALL_H + 0.5), ray(-10))


def evaluation_worlds() -> list:
    return [pytest.param(name, asbuilt, id=f"{name}-{asbuilt}")
            for name in load_environment().evaluation_scenes for asbuilt in ("as-built", "exact")]


@pytest.mark.parametrize("scene,asbuilt", evaluation_worlds())
def test_walls_and_embree_give_the_same_range_on_every_ray(scene, asbuilt):
    """Frames at the scene's route places and navigation starts, in its default as-built world and in the exact
    extrusion, furniture included: every ray within 1 mm of Embree's 3-D cast, hits and misses alike; and a
    frame cast ray by ray (no shared columns) is the frame cast by columns (to float rounding)."""
    env = load_environment()
    sc = env.scene(scene)
    places = list(dict.fromkeys([*sc.route, *(r[0] for r in sc.nav_routes)]))
    with build_world(floorplan_for(sc), sc.true_meters_per_pixel, sc.clutter, sc.wall_height, sc.ceiling,
                     env.robot.radius, asbuilt=sc.asbuilt if asbuilt == "as-built" else EXACT) as world:
        assert world.clutter
        lidar = Lidar(env.lidar)
        walls, embree = world_caster(world, "walls"), world_caster(world, "embree")
        rays = hits = 0
        for k, (x, y) in enumerate(world.snap_to_free(places, env.robot.radius)):
            pose = world.frame.pose_to_world_m(Pose2D(x, y, 0.3 + 0.7 * k))
            start, d = lidar.origins_and_directions(pose, env.robot.sensor_height)
            tw = walls.cast(start, d, env.lidar.max_range, lidar.step)
            te = embree.cast(start, d, env.lidar.max_range)
            assert (np.isinf(tw) == np.isinf(te)).all()
            hit = np.isfinite(te)
            assert np.abs(tw[hit] - te[hit]).max() <= 1e-3
            if k == 0:
                one = walls.cast(start, d, env.lidar.max_range)          # the column's direction rounds apart
                assert (np.isinf(one) == np.isinf(tw)).all() and np.abs(one[hit] - tw[hit]).max() < 1e-9
            rays, hits = rays + tw.size, hits + int(hit.sum())
        assert rays == len(places) * env.lidar.rays and hits > 0.99 * rays      # a ceiling: nearly every ray returns
