"""Equivalence tests of the compiled perception kernels (fprepro/perception/kernels.py) and their numpy
references (robot.toml [perception] kernel = "numpy"): the same egocentric map (III-B.1), bit for bit,
and the same outer boundary (III-B.2), over a drive of real LiDAR frames in a simulated world."""
from dataclasses import replace

import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D
from fprepro.perception import kernels
from fprepro.perception.boundary import far_cluster_median, outer_boundary_of, raw_slice
from fprepro.perception.occupancy import EgocentricMap, clip_to_box, to_odom
from fprepro.perception.pipeline import Perception
from fprepro.sim.config import load_environment
from fprepro.sim.lidar import Lidar
from fprepro.sim.world import ClutterPiece, build_world

# a drive through a 10 m x 8 m room with a dividing wall: forward, turning, a jump of several cells
DRIVE = [Pose2D(2.0, 2.0, 0.0), Pose2D(2.04, 2.01, 0.1), Pose2D(2.3, 2.1, 0.3), Pose2D(2.75, 2.4, 0.8),
         Pose2D(3.1, 3.0, 1.4), Pose2D(3.12, 3.02, 1.45), Pose2D(3.9, 4.6, 2.5), Pose2D(4.5, 5.2, -2.8),
         Pose2D(6.2, 5.9, -1.0), Pose2D(7.4, 6.1, 0.2)]


def divided_room():
    """10 m x 8 m (0.02 m/px), a wall at x = 5 m with a 1 m door, a low table and a tall shelf."""
    free = np.ones((400, 500), bool)
    free[:150, 248:252] = False
    free[200:, 248:252] = False
    pieces = [ClutterPiece("table", False, 3.5, 1.0, 4.3, 1.8, 0.8), ClutterPiece("shelf", True, 7.0, 6.8, 8.2, 7.3, 1.9)]
    return build_world(Floorplan(free, "divided"), 0.02, wall_height=2.6, pieces=pieces)


@pytest.fixture(scope="module")
def frames():
    env = load_environment()
    lidar = Lidar(env.lidar, np.random.default_rng(7))
    with divided_room() as world:
        return [lidar.scan(world, pose, env.robot.sensor_height, noise=True) for pose in DRIVE]


def maps(spec, decay=0.0):
    band = (0.1, 0.6)
    return (EgocentricMap(replace(spec, kernel="numba"), band, decay),
            EgocentricMap(replace(spec, kernel="numpy"), band, decay))


@pytest.mark.parametrize("size_xy, decay, subcells", [(4.0, 0.0, 1), (16.0, 0.0, 1), (4.0, 0.1, 1), (16.0, 0.0, 2),
                                                      (4.0, 0.1, 2)])
def test_compiled_map_equals_the_numpy_map_bit_for_bit_over_a_drive(frames, size_xy, decay, subcells):
    """Each frame: the same cells hit and passed, log-odds arrays equal exactly (float32), flattened maps
    (and their surface sub-cells) equal; ceiling returns lie above the map's 2 m, the 4 m map leaves most
    returns outside in x and y too, and the drive recentres the map."""
    spec = replace(load_environment().perception, size_xy=size_xy, surface_subcells=subcells)
    compiled, reference = maps(spec, decay)
    outside_xy = above = shifted = 0
    for cloud, odom in zip(frames, DRIVE):
        shift = compiled.recentre(np.array([odom.x, odom.y]))
        assert np.array_equal(shift, reference.recentre(np.array([odom.x, odom.y])))
        shifted += bool(np.any(shift))
        pts = to_odom(cloud, odom)
        sensor = np.array([odom.x, odom.y, cloud.sensor_height])
        g = compiled.to_grid(pts)
        outside_xy += int(np.count_nonzero((g[:, :2] < 0).any(axis=1) | (g[:, :2] >= compiled.shape[0]).any(axis=1)))
        above += int(np.count_nonzero(g[:, 2] >= compiled.shape[2]))
        hit_c, free_c = compiled.frame_cells(sensor, pts)
        hit_r, free_r = reference.frame_cells(sensor, pts)
        assert np.array_equal(np.sort(hit_c), np.unique(hit_r)) and len(hit_c) > 100
        assert np.array_equal(np.sort(free_c), free_r) and len(free_c) > 1000
        assert not compiled._mark.any()                   # the flags are clear again for the next frame
        compiled.update(cloud, odom)
        reference.update(cloud, odom)
        assert np.array_equal(compiled.log_odds, reference.log_odds)
        a, b = compiled.flatten(), reference.flatten()
        assert np.array_equal(a.state, b.state) and a.origin == b.origin
        if subcells > 1:
            assert np.array_equal(a.marks, b.marks) and np.array_equal(compiled.marks, reference.marks)
            assert a.marks.sum() >= (a.state == 2).sum() // 2          # most occupied cells carry marks
    assert shifted >= 5
    assert above > 1000 and (outside_xy > 10_000 if size_xy == 4.0 else True)
    assert (compiled.log_odds > 0).sum() > 500 and (compiled.log_odds < 0).sum() > 5000


def test_compiled_ray_samples_equal_the_numpy_ones_sample_by_sample(frames):
    """Every sample of every ray (the cell of each ``ray_step``, in order), not only their union."""
    spec = replace(load_environment().perception, size_xy=8.0)
    m = EgocentricMap(replace(spec, kernel="numpy"), (0.1, 0.6))
    out = np.empty(4096, np.int64)
    for cloud, odom in list(zip(frames, DRIVE))[::3]:
        m.recentre(np.array([odom.x, odom.y]))
        gs = m.to_grid(np.array([[odom.x, odom.y, cloud.sensor_height]]))[0]
        box = np.array(m.shape, float)
        ends = clip_to_box(gs, m.to_grid(to_odom(cloud, odom)), np.full(3, 1e-6), box - 1e-6)
        targets = np.unique(m.flat_index(ends))                 # the frame's distinct end cells
        centres = np.stack(np.unravel_index(targets, m.shape), axis=1) + 0.5
        ny, nz = m.shape[1], m.shape[2]
        compiled = np.concatenate([out[:kernels._ray_samples(t, gs, ny, nz, np.float32(spec.ray_step), out)].copy()
                                   for t in targets])
        reference = m.ray_samples(gs, centres)
        assert compiled.size > 100_000 and np.array_equal(compiled, reference)


def test_compiled_outer_boundary_and_raw_slice_equal_the_numpy_ones(frames):
    spec = load_environment().perception
    for cloud in frames:
        a = outer_boundary_of(cloud, replace(spec, kernel="numba"))
        b = outer_boundary_of(cloud, replace(spec, kernel="numpy"))
        assert np.array_equal(a.ranges, b.ranges) and np.array_equal(a.hit, b.hit) and a.hit.sum() > 300
        a, b = (raw_slice(cloud, spec.beams, spec.slice_max_elevation_deg, k) for k in ("numba", "numpy"))
        assert np.array_equal(a.ranges, b.ranges) and np.array_equal(a.hit, b.hit) and a.hit.sum() > 300


def test_compiled_far_cluster_median_equals_the_numpy_one_with_empty_groups_and_ties():
    rng = np.random.default_rng(3)
    groups = rng.integers(0, 50, 2000)
    groups = groups[groups % 7 != 3]                      # some groups empty
    values = np.round(rng.uniform(0.0, 2.0, groups.size), 2)   # ties
    a = kernels.far_cluster_median(values, groups.astype(np.int64), 50, 0.12)
    b = far_cluster_median(values, groups, 50, 0.12)
    assert np.array_equal(a, b, equal_nan=True) and np.isnan(a[3::7]).all() and np.isfinite(a).sum() == 43
    assert kernels.far_cluster_median(np.array([1.0, 1.1, 3.0, 2.95, 2.9]), np.zeros(5, np.int64), 1, 0.12)[0] \
        == 2.95                                           # the median of the far cluster 2.9, 2.95, 3.0


def test_perception_runs_the_numba_kernels_by_default_and_the_numpy_reference_when_told():
    env = load_environment()
    assert env.perception.kernel == "numba" and Perception.from_environment(env).map.compiled
    assert not Perception(replace(env.perception, kernel="numpy"), env.robot).map.compiled
    with pytest.raises(FpreproError, match="unknown perception kernel 'fortran'"):
        EgocentricMap(replace(env.perception, kernel="fortran"), (0.1, 0.6))


def test_an_unknown_kernel_in_robot_toml_is_refused_with_one_line(tmp_path):
    from fprepro.paths import ENVIRONMENT
    for name in ("robot.toml", "scenes.toml", "nav_routes_paper.toml"):
        if (ENVIRONMENT / name).exists():
            (tmp_path / name).write_text((ENVIRONMENT / name).read_text())
    robot = tmp_path / "robot.toml"
    robot.write_text(robot.read_text().replace('kernel = "numba"', 'kernel = "cuda"'))
    with pytest.raises(FpreproError, match=r"kernel = 'cuda'; use one of numba, numpy"):
        load_environment(tmp_path)


def test_a_sensor_outside_the_map_is_refused():
    spec = replace(load_environment().perception, size_z=0.5)
    for m in maps(spec):
        with pytest.raises(FpreproError, match="outside the egocentric map"):
            m.frame_cells(np.array([0.0, 0.0, 0.55]), np.array([[1.0, 0.0, 0.3]]))


@pytest.mark.parametrize("extent_m", [20.0, 6.0])
def test_compiled_slam_grid_equals_the_numpy_one_bit_for_bit_over_a_drive(frames, extent_m):
    """The SLAM baseline's grid (fprepro/navigation/grid.py, the agent's 0.1 m cells and band): the rays walked
    compiled (:func:`mark_rays`) hit and pass the same cells as the numpy samples, frame by frame, and the
    log-odds are equal; the 6 m grid clips most rays at its edge."""
    from fprepro.navigation.grid import OccupancyGrid2D
    n, origin = int(round(extent_m / 0.1)), (5.0 - extent_m / 2, 4.0 - extent_m / 2)
    compiled = OccupancyGrid2D((n, n), origin, 0.1, kernel="numba")
    reference = OccupancyGrid2D((n, n), origin, 0.1, kernel="numpy")
    clipped = 0
    for cloud, odom in zip(frames, DRIVE):
        p = to_odom(cloud, odom)
        band = p[(p[:, 2] >= 0.1) & (p[:, 2] <= 0.6), :2]
        sensor = np.array([odom.x, odom.y])
        hit_c, passed_c = compiled.scan_cells(sensor, band)
        hit_r, passed_r = reference.scan_cells(sensor, band)
        assert np.array_equal(hit_c, hit_r) and np.array_equal(passed_c, passed_r) and len(passed_c) > 500
        clipped += int(np.count_nonzero(~np.all((compiled.to_grid(band) >= 0) & (compiled.to_grid(band) < n), axis=1)))
        compiled.update(sensor, band)
        reference.update(sensor, band)
        assert np.array_equal(compiled.log_odds, reference.log_odds)
    assert (clipped > 1000) == (extent_m < 10) and compiled.occupied.sum() > 100
    with pytest.raises(FpreproError, match="kernel"):
        OccupancyGrid2D((n, n), origin, 0.1, kernel="fortran")
