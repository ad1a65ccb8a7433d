"""Known-answer tests of the simulated world, the LiDAR and the robot (paper IV)."""
import numpy as np
import pybullet as pb
import pytest
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D
from fprepro.geometry import compose_pose
from fprepro.sensors import LidarSpec
from fprepro.sim.config import OdometryNoise, floorplan_for, load_environment
from fprepro.sim.driver import PathFollower
from fprepro.sim.lidar import BACKENDS, MAX_BATCH, Lidar, cast_batch, world_caster
from fprepro.sim.robot import Robot, sample_odometry
from fprepro.sim.simulation import make_simulation, scene_simulation
from fprepro.sim.world import ClutterPiece, build_world, configuration_space, place_clutter, wall_segments

S = 0.02                       # metres per pixel of the test rooms
W_PX, H_PX = 300, 200          # a 6 m x 4 m room; the image border is its wall
WALL_H = 2.5


def box_room(pieces=(), ceiling=True):
    plan = Floorplan(np.ones((H_PX, W_PX), bool), "box")
    return build_world(plan, S, wall_height=WALL_H, ceiling=ceiling, pieces=list(pieces))


def analytic_ranges(origin, dirs, lo, hi):
    """Distance from ``origin`` inside the box ``[lo, hi]`` to its faces along ``dirs``."""
    with np.errstate(divide="ignore"):
        t = np.where(dirs > 0, (hi - origin) / dirs, (lo - origin) / dirs)
    return np.min(np.where(np.isfinite(t) & (t > 0), t, np.inf), axis=1)


def test_wall_segments_merge_runs():
    free = np.ones((5, 7), bool)
    free[2, 1:6] = False                      # a 5-pixel bar
    seg = wall_segments(free)
    inner = seg[(seg[:, 0] > 0) & (seg[:, 0] < 7) & (seg[:, 1] > 0) & (seg[:, 1] < 5)
                & (seg[:, 2] < 7) & (seg[:, 3] < 5)]
    lengths = sorted(np.hypot(inner[:, 2] - inner[:, 0], inner[:, 3] - inner[:, 1]))
    assert lengths == [1, 1, 5, 5]            # 4 faces, not 12 per-pixel edges
    assert len(seg) == 4 + 4                  # plus the image border, one face per side


@pytest.mark.parametrize("backend", BACKENDS)
def test_lidar_box_room_matches_analytic_ranges(backend):
    env = load_environment()
    with box_room() as world:
        lidar = Lidar(env.lidar)
        pose = Pose2D(2.3, 1.7, 0.4)
        cloud = lidar.scan(world, pose, 0.55, noise=False, backend=backend)
        assert len(cloud) == env.lidar.rays == 28_800          # a sealed room: every ray returns
        c, s = np.cos(pose.theta), np.sin(pose.theta)
        d = lidar.directions @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
        expect = analytic_ranges(np.array([pose.x, pose.y, 0.55]), d, np.zeros(3),
                                 np.array([W_PX * S, H_PX * S, WALL_H]))
        got = np.linalg.norm(cloud.points, axis=1)
        assert np.abs(got - expect[cloud.ring.astype(int) * env.lidar.azimuth_steps + cloud.azimuth]).max() < 0.01
        assert set(np.unique(cloud.ring)) == set(range(16))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_wall_inside_the_blind_zone_gives_no_return_and_hides_what_is_behind_it(backend):
    """The sensor 0.25 m from a wall, nearer than ``min_range`` (0.30 m), beside a solid block: no return from
    beyond the wall (the solid part of the plan) and none nearer than ``min_range``."""
    env = load_environment()
    free = np.ones((H_PX, W_PX), bool)
    free[:, 150:] = False                                # the plan's solid half: x >= 3 m
    with build_world(Floorplan(free, "half"), S, wall_height=WALL_H, pieces=[]) as world:
        pose = Pose2D(3.0 - 0.25, 2.0, 0.0)
        cloud = Lidar(env.lidar).scan(world, pose, 0.55, noise=False, backend=backend)
        x = pose.x + cloud.points[:, 0]
        assert x.max() <= 3.0 + 1e-6 and np.linalg.norm(cloud.points, axis=1).min() >= env.lidar.min_range
        assert len(cloud) < env.lidar.rays                 # the wall's nearest stretch is in the blind zone


def test_full_frame_gives_one_result_per_ray_in_chunks():
    env = load_environment()
    with box_room() as world:
        lidar = Lidar(env.lidar)
        start, end = lidar.world_rays(Pose2D(3, 2, 0), 0.55)
        assert start.shape[0] == 28_800 > MAX_BATCH
        frac, body = cast_batch(world.client, start, end)
        assert frac.shape == (28_800,) and (body >= 0).all()
        assert MAX_BATCH < pb.MAX_RAY_INTERSECTION_BATCH_SIZE


def _edge_distance(points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Distance (m) of each point to the nearest triangle edge of a mesh."""
    a = vertices[triangles].reshape(-1, 3)
    b = vertices[np.roll(triangles, -1, axis=1)].reshape(-1, 3)
    ab = b - a
    t = np.clip(np.einsum("pek,ek->pe", points[:, None] - a[None], ab) / np.einsum("ek,ek->e", ab, ab), 0, 1)
    return np.linalg.norm(points[:, None] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)


@pytest.mark.parametrize("scene", load_environment().evaluation_scenes)
def test_embree_and_pybullet_give_the_same_ranges(scene):
    """Both LiDAR backends on every ray of frames at the places of the scene's route (clutter included):
    ranges within 1 mm, hits and misses alike.  The only rays allowed to differ are the ones that pass
    within 1 mm of a triangle's edge (a wall's corner, a table's rim), where pybullet's ray test counts
    a hit just outside the triangle (Bullet's edge tolerance, 1e-4 of the triangle's size) and Embree, exact,
    lets the ray by."""
    env = load_environment()
    sc = env.scene(scene)
    with scene_simulation(scene) as sim:
        lidar = sim.lidar
        length = env.lidar.max_range
        rays = grazing = 0
        for x, y in sim.world.snap_to_free(sc.route, env.robot.radius):
            pose = sim.world.frame.pose_to_world_m(Pose2D(x, y, 0.3))       # the place in the as-built world
            start, _ = lidar.world_rays(pose, env.robot.sensor_height)
            d = lidar.rotated(pose)
            te = world_caster(sim.world, "embree").cast(start, d, length)
            tb = world_caster(sim.world, "pybullet").cast(start, d, length)
            same = (np.isinf(te) & np.isinf(tb)) | (np.abs(te - tb) <= 1e-3)
            rays += te.size
            if not same.all():
                bad = np.flatnonzero(~same)
                near = np.where(np.isfinite(tb[bad]), tb[bad], te[bad])
                hit = start[bad] + near[:, None] * d[bad]
                assert (_edge_distance(hit, *sim.world.mesh) < 1e-3).all(), "a ray differs away from any edge"
                grazing += bad.size
        assert rays == len(sc.route) * env.lidar.rays
        assert grazing <= 1e-3 * rays


def test_range_noise_has_the_configured_sigma():
    spec = LidarSpec(range_noise_sigma=0.03, azimuth_steps=360)
    with box_room() as world:
        lidar = Lidar(spec, np.random.default_rng(1))
        clean = np.linalg.norm(lidar.scan(world, Pose2D(3, 2, 0), 0.55, noise=False).points, axis=1)
        noisy = np.linalg.norm(lidar.scan(world, Pose2D(3, 2, 0), 0.55).points, axis=1)
        assert abs(np.std(noisy - clean) - 0.03) < 0.003


def test_robot_cannot_pass_through_a_wall():
    free = np.ones((H_PX, W_PX), bool)
    free[:, 150] = False                      # a 2 cm thin wall across the room at x = 3.00-3.02 m
    env = load_environment()
    with build_world(Floorplan(free, "wall"), S, wall_height=WALL_H, pieces=[]) as world:
        robot = Robot(world, env.robot, Pose2D(2.0, 2.0, 0.0), OdometryNoise(0, 0, 0, 0))
        results = [robot.move(1.0, 0.0, 0.1) for _ in range(30)]
        assert results[-1].collided and results[-1].completed == 0
        assert 3.0 - env.robot.radius - env.robot.max_step <= robot.pose.x <= 3.0 - env.robot.radius + 1e-9
        robot.pose = Pose2D(2.0, 2.0, 0.0)
        robot.move(20.0, 0.0, 1.0)            # one 20 m command: sub-stepped, no tunnelling
        assert robot.pose.x <= 3.0 - env.robot.radius + 1e-9


def test_robot_stops_at_clutter():
    env = load_environment()
    table = ClutterPiece("table", False, 4.0, 1.5, 5.0, 2.5, 0.75)
    with box_room([table]) as world:
        robot = Robot(world, env.robot, Pose2D(2.0, 2.0, 0.0), OdometryNoise(0, 0, 0, 0))
        for _ in range(40):
            robot.move(1.0, 0.0, 0.1)
        assert 4.0 - env.robot.radius - env.robot.max_step <= robot.pose.x <= 4.0 - env.robot.radius + 1e-9  # touching at most


def test_a_start_under_furniture_moves_beside_it_and_a_start_in_a_wall_is_refused():
    """The discrepancy sweep's denser clutter covered a route's first place on an exact drawing (stop 24)."""
    plan = Floorplan(np.ones((H_PX, W_PX), bool), "box")
    table = ClutterPiece("table", False, 1.5, 1.5, 2.5, 2.5, 0.75)           # over the start at (2 m, 2 m)
    with make_simulation(plan, S, Pose2D(100.0, 100.0, 0.3), pieces=[table]) as sim:
        p = sim.ground_truth().pose
        x, y, th = p.x, p.y, p.theta
        r = load_environment().robot.radius
        assert not sim.robot.collides(sim.robot.pose) and th == pytest.approx(0.3)
        assert not (1.5 - r < x < 2.5 + r and 1.5 - r < y < 2.5 + r)        # beside the table ...
        assert np.hypot(x - 2.0, y - 2.0) <= 0.5 + r + 2 * S                 # ... at the nearest side
    with pytest.raises(FpreproError, match="in the floorplan"):
        make_simulation(plan, S, Pose2D(3.0, 100.0, 0.0), pieces=[table])   # 6 cm from the drawing's wall


def test_robot_slides_along_a_wall_at_a_glancing_contact_and_stops_head_on():
    env = load_environment()
    r = env.robot.radius
    table = ClutterPiece("table", False, 4.0, 0.5, 5.0, 3.5, 0.75)     # its face at x = 4.0 m
    with box_room([table]) as world:
        robot = Robot(world, env.robot, Pose2D(3.0, 2.0, np.deg2rad(30.0)), OdometryNoise(0, 0, 0, 0))
        while not robot.move(0.5, 0.0, 0.1).collided:      # 30 degrees off the face's normal
            pass
        y_contact = robot.pose.y
        for _ in range(20):                                # 1 m asked for: it slides along the face
            robot.move(0.5, 0.0, 0.1)
        assert 4.0 - r - env.robot.max_step <= robot.pose.x <= 4.0 - r + 1e-9
        assert robot.pose.y > y_contact + 0.2, (y_contact, robot.pose)
        robot.pose = Pose2D(3.0, 2.0, 0.0)
        for _ in range(40):                                # head on: every projection still points into it
            robot.move(0.5, 0.0, 0.1)
        assert abs(robot.pose.y - 2.0) < 0.05, robot.pose
        robot.move(0.5, 1.0, 1.0)                          # blocked, but the turn is still made on the spot
        assert robot.pose.theta == pytest.approx(1.0, abs=1e-6)


def test_odometry_without_noise_is_exact_and_with_noise_is_seeded():
    env = load_environment()
    with box_room() as world:
        robot = Robot(world, env.robot, Pose2D(1.0, 1.0, 0.3), OdometryNoise(0, 0, 0, 0))
        robot.move(0.5, 0.4, 1.0)
        inc = robot.take_odometry()
        est = compose_pose(Pose2D(1.0, 1.0, 0.3), inc.delta)
        assert np.allclose(est.as_array(), robot.pose.as_array(), atol=1e-9)
    true = Pose2D(0.5, 0.05, 0.2)
    a = [sample_odometry(true, env.odometry, np.random.default_rng(3)) for _ in range(2)]
    assert a[0] == a[1] and a[0] != true
    many = np.array([sample_odometry(true, env.odometry, np.random.default_rng(k)).as_array() for k in range(400)])
    assert np.allclose(many.mean(0), true.as_array(), atol=0.02)


@pytest.mark.parametrize("step", [Pose2D(-0.05, 0.0, 0.0), Pose2D(-0.05, 0.002, 0.01), Pose2D(-0.04, -0.003, -0.05),
                                  Pose2D(0.02, 0.035, 0.0)])
def test_a_step_backwards_has_the_heading_noise_of_the_step_forwards(step):
    """Probabilistic Robotics' model with rot1 = atan2(dy, dx): a step backwards has rot1 and rot2 near +-pi, a
    slide sideways (the last case) rot1 = -rot2 = 60 degrees.
    Its heading noise must be that of the mirrored step forwards (``(-dx, -dy)``, the same turn; about 0.01 rad
    for 5 cm at the kit's alphas), not sqrt(alpha1) * pi = 0.7 rad (the simulator's before, traced on hm3d_1)."""
    env = load_environment()
    def headings(p):
        many = np.array([sample_odometry(p, env.odometry, np.random.default_rng(k)).as_array() for k in range(400)])
        return np.angle(np.exp(1j * (many[:, 2] - p.theta))), many
    back, many = headings(step)
    ahead, _ = headings(Pose2D(-step.x, -step.y, step.theta))
    assert np.std(back) < 1.3 * np.std(ahead) and np.std(back) < 0.1       # 0.7 before
    if step.theta == 0.0:                     # no turn: only the translation's share (alpha2), 0.3 rad before
        assert np.std(back) < 1.3 * np.sqrt(2 * load_environment().odometry.alpha2) * np.hypot(step.x, step.y)
    assert np.allclose(many[:, :2].mean(0), [step.x, step.y], atol=0.005)


def test_clutter_keeps_every_room_reachable_and_is_seeded():
    env = load_environment()
    scene = env.scene("gen_3")
    plan = floorplan_for(scene)
    s = scene.true_meters_per_pixel
    pieces = place_clutter(plan.free, s, env.robot.radius, scene.clutter)
    again = place_clutter(plan.free, s, env.robot.radius, scene.clutter)
    assert pieces == again and len(pieces) >= 5
    assert {p.tall for p in pieces} == {True, False}
    for p in pieces:
        assert (1.6 <= p.height <= 2.0) if p.tall else (0.4 <= p.height <= 0.9)
    from fprepro.sim.world import clutter_mask
    r = env.robot.radius / s
    before = ndimage.label(configuration_space(plan.free, r))[1]
    after = ndimage.label(configuration_space(plan.free & ~clutter_mask(pieces, s, plan.shape), r))[1]
    assert after == before
    area = sum(p.area for p in pieces) / (plan.free.sum() * s * s)
    assert scene.clutter.density <= area < scene.clutter.density + 0.05


def test_catalogue_declares_the_evaluation_scenes_and_vlp16():
    env = load_environment()
    assert {env.scene(n).paper_scene for n in env.evaluation_scenes} == {9, 48, 569}
    assert env.evaluation_scenes == ["hm3d_1", "hm3d_5", "hm3d_9"]
    l = env.lidar
    assert (l.rings, l.azimuth_steps, l.rate_hz, l.max_range) == (16, 1800, 10.0, 100.0)
    assert np.allclose(np.rad2deg(l.elevations())[[0, -1]], [-15, 15])
    assert sum(not s.evaluation for s in env.scenes.values()) >= 3


@pytest.mark.parametrize("name", ["hm3d_1", "hm3d_5", "hm3d_9"])
def test_catalogue_start_poses_are_free(name):
    env = load_environment()
    for k in range(len(env.scene(name).start_poses)):
        with scene_simulation(name, start_index=k, env=env) as sim:
            assert not sim.robot.collides(sim.robot.pose)
            assert sim.world.clutter


def test_catalogue_refuses_unknown_keys(tmp_path):
    from fprepro.paths import ENVIRONMENT
    (tmp_path / "robot.toml").write_text((ENVIRONMENT / "robot.toml").read_text())
    text = (ENVIRONMENT / "scenes.toml").read_text().replace("clutter_seed = 101", "clutter_sed = 101")
    (tmp_path / "scenes.toml").write_text(text)
    with pytest.raises(FpreproError, match="clutter_sed"):
        load_environment(tmp_path)


def test_the_driver_reaches_a_dead_end_the_route_visits_before_it_turns_back():
    """A route out to a dead end and back the same way, its tip point doubled (where one leg ends and the
    next starts).  Pure pursuit aims at the first point a lookahead away; short of the tip that point is on
    the way back, so the driver used to turn round a lookahead short of the place it was sent to (and, with
    its position jittering about that distance, turn on the spot there for minutes: generated:5001)."""
    out = np.c_[np.zeros(13), np.arange(13) * 0.25]
    path = np.vstack([out, out[-1:], out[::-1]])
    follower = PathFollower(path, lookahead=0.35)
    pose, nearest = Pose2D(0.0, 0.0, np.pi / 2), np.inf
    for _ in range(400):
        v, w, done = follower.command(pose)
        if done:
            break
        pose = Pose2D(pose.x + 0.1 * v * np.cos(pose.theta), pose.y + 0.1 * v * np.sin(pose.theta), pose.theta + 0.1 * w)
        nearest = min(nearest, float(np.hypot(pose.x - out[-1, 0], pose.y - out[-1, 1])))
    assert done, "the driver should come back to the route's end"
    assert nearest < 0.15, f"the driver turned back {nearest:.2f} m short of the dead end"


def test_the_driver_is_done_at_a_route_end_whose_last_point_is_doubled():
    """The last leg of a route ending on a point that is also the one before it (stop 25: on hm3d_5's full
    route in the empty exact world the driver turned on the spot at the route's end for 1800 frames, until
    the recording's frame limit)."""
    path = np.array([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.0]])
    follower = PathFollower(path, lookahead=0.35)
    pose = Pose2D(0.0, 0.0, 0.0)
    for _ in range(100):
        v, w, done = follower.command(pose)
        if done:
            break
        pose = Pose2D(pose.x + 0.1 * v * np.cos(pose.theta), pose.y + 0.1 * v * np.sin(pose.theta), pose.theta + 0.1 * w)
    assert done and np.hypot(pose.x - 1.0, pose.y) < 0.15
