"""Known-answer tests of the as-built world (``shared/DESIGN.md`` "The drawing is not the building"):
the drawing -> world map, the perturbed building, and the evaluator's truth in the drawing's pixels."""
import re
from dataclasses import replace

import numpy as np
import pytest
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import FloorplanToWorld, Pose2D, pixels_to_meters
from fprepro.sim.config import EXACT, AsBuiltSpec, floorplan_for, load_environment
from fprepro.sim.lidar import Lidar
from fprepro.sim.simulation import make_simulation
from fprepro.sim.world import (FLOOR_THICKNESS, as_built_free, box_mesh, build_world, merged_mesh, place_clutter,
                               wall_displacement, wall_mesh, wall_segments)

S = 0.02                       # metres per pixel (the mean scale)
W_PX, H_PX = 300, 200          # a 6 m x 4 m room in the drawing; the image border is its wall


def test_transform_round_trips_points_and_poses():
    f = FloorplanToWorld.with_aspect_error(0.03, 0.08)
    assert f.sx == pytest.approx(0.03 * 1.04) and f.sy == pytest.approx(0.03 * 0.96)
    assert f.mean_scale == pytest.approx(0.03) and f.aspect_error == pytest.approx(0.08)
    rng = np.random.default_rng(0)
    px = rng.uniform(0, 500, (50, 2))
    np.testing.assert_allclose(f.to_floorplan_px(f.to_world_m(px)), px, rtol=0, atol=1e-9)
    poses = np.c_[px, rng.uniform(-np.pi, np.pi, 50)]
    back = f.poses_to_floorplan_px(f.poses_to_world_m(poses))
    np.testing.assert_allclose(back[:, :2], poses[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back[:, 2] - poses[:, 2]))), 0, atol=1e-9)
    # a heading is a direction: the world heading points where the drawing's direction lands
    p = Pose2D(100.0, 50.0, 0.7)
    ahead = f.to_world_m(p.xy + [np.cos(p.theta), np.sin(p.theta)]) - f.to_world_m(p.xy)
    assert f.pose_to_world_m(p).theta == pytest.approx(np.arctan2(ahead[1], ahead[0]))
    exact = FloorplanToWorld.with_aspect_error(0.03, 0.0)
    np.testing.assert_array_equal(exact.to_world_m(px), pixels_to_meters(px, 0.03))   # the old conversion, bit for bit
    assert exact.pose_to_world_m(p).theta == p.theta
    with pytest.raises(FpreproError, match="aspect-ratio error"):
        FloorplanToWorld.with_aspect_error(0.03, 1.5)


def test_zero_perturbation_is_the_exact_extrusion_bit_for_bit():
    """With zero as-built error the world's free mask, clutter and ray mesh are the drawing's own, computed
    here the way the kit built worlds before the as-built perturbation existed."""
    env = load_environment()
    sc = env.scene("hm3d_1")
    plan, s = floorplan_for(sc), sc.true_meters_per_pixel
    with build_world(plan, s, sc.clutter, sc.wall_height, robot_radius=env.robot.radius, asbuilt=EXACT) as world:
        assert world.free is plan.free or np.array_equal(world.free, plan.free)
        pieces = place_clutter(plan.free, s, env.robot.radius, sc.clutter)
        assert world.clutter == pieces
        verts, tris = wall_mesh(pixels_to_meters(wall_segments(plan.free).reshape(-1, 2), s).reshape(-1, 4),
                                sc.wall_height)
        w, h = plan.shape[1] * s, plan.shape[0] * s
        slabs = [((-1, -1, -FLOOR_THICKNESS), (w + 1, h + 1, 0)),
                 ((-1, -1, sc.wall_height), (w + 1, h + 1, sc.wall_height + FLOOR_THICKNESS))]
        boxes = slabs + [((p.x0, p.y0, 0), (p.x1, p.y1, p.height)) for p in pieces]
        old = merged_mesh((verts, tris), box_mesh(np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes])))
        np.testing.assert_array_equal(world.mesh[0], old[0])
        np.testing.assert_array_equal(world.mesh[1], old[1])
        assert world.frame == FloorplanToWorld(s, s)
    zero_seeded = AsBuiltSpec(0.0, 0.0, 5.0, seed=9)            # zero error with any seed: the same world
    assert np.array_equal(as_built_free(plan.free, s, zero_seeded)[0], plan.free)


@pytest.mark.parametrize("delta", [0.1, 0.04])
def test_box_room_with_aspect_error_gives_the_stretched_rooms_ranges(delta):
    env = load_environment()
    plan = Floorplan(np.ones((H_PX, W_PX), bool), "box")
    spec = AsBuiltSpec(aspect_error=delta)
    with build_world(plan, S, wall_height=2.5, pieces=[], asbuilt=spec) as world:
        hi = np.array([W_PX * S * (1 + delta / 2), H_PX * S * (1 - delta / 2), 2.5])
        assert world.extent == pytest.approx(tuple(hi[:2]), abs=S)
        lidar = Lidar(env.lidar)
        pose = Pose2D(2.3, 1.7, 0.4)
        cloud = lidar.scan(world, pose, 0.55, noise=False)
        c, s = np.cos(pose.theta), np.sin(pose.theta)
        d = lidar.directions @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        o = np.array([pose.x, pose.y, 0.55])
        with np.errstate(divide="ignore"):
            t = np.where(d > 0, (hi - o) / d, (0 - o) / d)
        expect = np.min(np.where(np.isfinite(t) & (t > 0), t, np.inf), axis=1)
        got = np.linalg.norm(cloud.points, axis=1)
        err = np.abs(got - expect[cloud.ring.astype(int) * env.lidar.azimuth_steps + cloud.azimuth])
        assert len(cloud) == env.lidar.rays and err.max() < 0.01
        # the unstretched room is wrong by up to the stretch: the test can tell the two apart
        flat = np.array([W_PX * S, H_PX * S, 2.5])
        with np.errstate(divide="ignore"):
            t0 = np.where(d > 0, (flat - o) / d, (0 - o) / d)
        wrong = np.min(np.where(np.isfinite(t0) & (t0 > 0), t0, np.inf), axis=1)
        assert np.abs(got - wrong[cloud.ring.astype(int) * env.lidar.azimuth_steps + cloud.azimuth]).max() > delta


def test_evaluator_truth_of_a_known_world_point_lands_on_its_drawing_pixel():
    """A pillar drawn at pixels (150..153, 80..83) stands, in a world with 6 % aspect error and shifted walls,
    where the world puts it; the evaluator's map sends the pillar's world centre back onto the drawn pillar,
    and the robot's true pose beside it onto the drawing pixel beside it."""
    free = np.ones((H_PX, W_PX), bool)
    free[80:84, 150:154] = False
    env = load_environment()
    spec = AsBuiltSpec(aspect_error=0.06, wall_shift_m=0.01, wall_shift_length_m=3.0, seed=4)
    with make_simulation(Floorplan(free, "pillar"), S, Pose2D(60.0, 40.0, 0.5), env=env, pieces=[], asbuilt=spec) as sim:
        world = sim.world
        labels, _ = ndimage.label(~world.free)
        border = set(np.r_[labels[0], labels[-1], labels[:, 0], labels[:, -1]].tolist())
        rows, cols = np.nonzero((labels > 0) & ~np.isin(labels, list(border)))    # the pillar: not the border walls
        centre_m = (np.array([cols.mean(), rows.mean()]) + 0.5) * world.meters_per_pixel
        np.testing.assert_allclose(world.frame.to_floorplan_px(centre_m), [152.0, 82.0], atol=1.0)
        np.testing.assert_allclose(centre_m, [152.0 * S * 1.03, 82.0 * S * 0.97], atol=0.03)
        truth = sim.ground_truth()
        assert truth.meters_per_pixel == pytest.approx(S)          # the mean scale
        np.testing.assert_allclose([truth.pose_px.x, truth.pose_px.y, truth.pose_px.theta], [60.0, 40.0, 0.5], atol=1e-9)
        assert truth.pose.x == pytest.approx(60.0 * S * 1.03) and truth.pose.y == pytest.approx(40.0 * S * 0.97)


def test_wall_displacement_is_seeded_smooth_and_of_the_declared_size():
    spec = AsBuiltSpec(0.0, 0.05, 3.0, seed=3)
    d = wall_displacement((600, 800), 0.025, spec)
    np.testing.assert_array_equal(d, wall_displacement((600, 800), 0.025, spec))
    assert not np.array_equal(d, wall_displacement((600, 800), 0.025, replace(spec, seed=4)))
    assert 0.03 < d.std() < 0.07
    step = np.abs(np.diff(d, axis=2)).max()                      # smooth: well under a millimetre per 2.5 cm cell
    assert step < 0.002
    free = np.ones((H_PX, W_PX), bool)
    free[:, 150] = False                                         # one wall down the middle
    a, _ = as_built_free(free, S, replace(spec, wall_shift_m=0.06))
    b, _ = as_built_free(free, S, replace(spec, wall_shift_m=0.06))
    np.testing.assert_array_equal(a, b)
    moved = [np.flatnonzero(~a[r, 5:-5]).mean() + 5 - 150 for r in range(10, H_PX - 10, 20)]
    assert max(abs(m) for m in moved) >= 1.0                     # the wall moved by at least a cell somewhere


def test_catalogue_refuses_a_bad_as_built_error(tmp_path):
    from fprepro.paths import ENVIRONMENT
    (tmp_path / "robot.toml").write_text((ENVIRONMENT / "robot.toml").read_text())
    text = (ENVIRONMENT / "scenes.toml").read_text()
    default = re.search(r"^aspect_error = [0-9.]+", text, re.M)
    assert default, "scenes.toml [asbuilt] declares aspect_error"
    (tmp_path / "scenes.toml").write_text(text.replace(default.group(0), "aspect_error = 0.9"))
    with pytest.raises(FpreproError, match="aspect_error"):
        load_environment(tmp_path)
    (tmp_path / "scenes.toml").write_text(text.replace(default.group(0), "aspect_error = 0.02"))
    env = load_environment(tmp_path)
    assert all(not sc.asbuilt.exact for sc in env.scenes.values())
    assert env.scene("hm3d_1").asbuilt.seed == env.scene("hm3d_1").clutter.seed


def test_with_asbuilt_sets_every_scene_and_zero_gives_the_exact_extrusion():
    env = load_environment()
    exact, off = env.with_asbuilt(0.0, 0.0), env.with_asbuilt(0.05, 0.06)
    for name, sc in env.scenes.items():
        assert exact.scene(name).asbuilt.exact and exact.scene(name).asbuilt.seed == sc.asbuilt.seed
        assert (off.scene(name).asbuilt.aspect_error, off.scene(name).asbuilt.wall_shift_m) == (0.05, 0.06)
        assert off.scene(name).clutter == sc.clutter and off.scene(name).route == sc.route
    with pytest.raises(FpreproError, match="aspect_error"):
        env.with_asbuilt(0.7)


def test_furniture_is_carried_into_the_building_with_its_room():
    """The as-built world's furniture is the drawing's (the exact world's), each piece moved by the affine
    map and the local wall shift, its size kept; none inside a wall."""
    env = load_environment()
    sc = env.scene("hm3d_5")
    plan, s = floorplan_for(sc), sc.true_meters_per_pixel
    spec = AsBuiltSpec(0.05, 0.06, 3.0, seed=2)
    exact = place_clutter(plan.free, s, env.robot.radius, sc.clutter)
    with build_world(plan, s, sc.clutter, robot_radius=env.robot.radius, asbuilt=spec) as world:
        carried = world.clutter
        assert len(carried) >= 0.7 * len(exact) and len(exact) >= 5
        by_kind = {(p.kind, round(p.x1 - p.x0, 9), round(p.y1 - p.y0, 9), p.height): p for p in exact}
        for q in carried:
            p = by_kind[(q.kind, round(q.x1 - q.x0, 9), round(q.y1 - q.y0, 9), q.height)]   # same piece, same size
            want = world.frame.to_world_m(np.array(p.centre) / s)
            assert np.hypot(*(np.array(q.centre) - want)) < 4 * spec.wall_shift_m      # moved with the building
            rows, cols = slice(int(q.y0 / s), int(np.ceil(q.y1 / s))), slice(int(q.x0 / s), int(np.ceil(q.x1 / s)))
            assert world.free[rows, cols].all()                                         # in the building, not a wall


def test_the_driver_moves_a_blocked_start_or_goal_to_the_nearest_free_cell():
    from fprepro.sim.driver import route
    free = np.ones((H_PX, W_PX), bool)
    free[:, 140:160] = False                                   # a 0.4 m wall across the room ...
    free[90:130, 140:160] = True                               # ... with a 0.8 m door
    with build_world(Floorplan(free, "door"), S, pieces=[]) as world:
        path = route(world, (1.0, 1.0), (2.9, 1.0), 0.2)        # the goal inside the wall, 0.1 m from its face
        assert 2.5 < path[-1][0] < 2.62 and path[-1][1] == pytest.approx(1.0, abs=0.05)
        with pytest.raises(FpreproError, match="no collision-free route"):
            route(world, (1.0, 0.5), (3.0, 0.5), 0.2, snap_m=0.05)   # 0.2 m inside the wall: too far to snap


def corridor(along_x: bool) -> Floorplan:
    """A 10 m x 1 m corridor (walls 3 px) in the drawing, along x or along y."""
    free = np.zeros((60, 520), bool)
    free[5:55, 10:510] = True
    return Floorplan(free if along_x else free.T.copy(), "corridor")


@pytest.mark.parametrize("along_x", [True, False])
def test_the_building_scale_along_a_corridor_is_its_cross_axis_scale(along_x):
    """Seen from inside a corridor, almost every beam ends on a side wall, so the scale the building shows
    is the one across the corridor: ``sy`` for a corridor along x, ``sx`` along y (delta 10 %: 5 % each
    way of the mean); the exact building shows the mean scale."""
    from fprepro.eval.recording import building_scale_along
    plan = corridor(along_x)
    t = np.linspace(1.0, 9.0, 9)
    xy = np.c_[t, np.full_like(t, 0.6)] if along_x else np.c_[np.full_like(t, 0.6), t]
    poses = np.c_[xy, np.linspace(-3, 3, 9)]
    exact = building_scale_along(plan, EXACT, S, poses, 30.0)
    assert exact == pytest.approx(S, rel=0.003)
    frame = FloorplanToWorld.with_aspect_error(S, 0.10)
    built = building_scale_along(plan, AsBuiltSpec(aspect_error=0.10), S, poses, 30.0)
    assert built == pytest.approx(frame.sy if along_x else frame.sx, rel=0.01)
