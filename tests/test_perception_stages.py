"""Known-answer tests of perception (paper III-B): egocentric map, waypoints, outer boundary."""
from pathlib import Path

import numpy as np
import pytest
from helpers import cli_main, run_cli

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan
from fprepro.geometry import Pose2D
from fprepro.perception.boundary import outer_boundary, raw_slice
from fprepro.perception.occupancy import FREE, OCCUPIED, UNKNOWN, EgocentricMap, FlatMap, shifted
from fprepro.perception.pipeline import Perception
from fprepro.perception.waypoints import waypoint_subgraph
from fprepro.scan import Scan, scan_image
from fprepro.sensors import PerceptionSpec, PointCloud
from fprepro.sim.config import load_environment
from fprepro.sim.lidar import Lidar
from fprepro.sim.world import ClutterPiece, build_world

SPEC = PerceptionSpec(cell=0.1, size_xy=8.0, size_z=2.0)


def cloud_of(points_sensor, sensor_height=0.55):
    p = np.asarray(points_sensor, np.float32)
    return PointCloud(p, np.zeros(len(p), np.int16), np.zeros(len(p), np.int16), np.zeros(1), 1800,
                      sensor_height, 100.0)


def wall_points(x_wall, odom: Pose2D, sensor_height=0.55):
    """Points on the plane x = x_wall (odometry frame), y in [-1, 1], z in [0.15, 0.55], in the sensor frame."""
    y, z = np.meshgrid(np.linspace(-1, 1, 41), np.linspace(0.15, 0.55, 9))
    w = np.stack([np.full(y.size, x_wall), y.ravel(), z.ravel()], 1)
    c, s = np.cos(odom.theta), np.sin(odom.theta)
    d = w[:, :2] - [odom.x, odom.y]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], w[:, 2] - sensor_height], 1)


def occupied_x(m: EgocentricMap):
    """Odometry x (cell centres) of the occupied columns of the flattened map."""
    f = m.flatten()
    rows, cols = np.nonzero(f.occupied)
    return f.cell_to_odom(np.stack([cols + 0.5, rows + 0.5], 1))[:, 0]


def test_map_marks_free_along_rays_and_occupied_at_the_end_clamped():
    m = EgocentricMap(SPEC, (0.1, 0.6))
    odom = Pose2D(0.0, 0.0, 0.0)
    for _ in range(20):
        m.update(cloud_of(wall_points(2.05, odom)), odom)
    f = m.flatten()
    assert np.allclose(occupied_x(m), 2.05)
    row = int(np.floor((0.0 - f.origin[1]) / f.cell))
    col_wall = int(np.floor((2.05 - f.origin[0]) / f.cell))
    assert (f.state[row, col_wall - 15:col_wall] == FREE).all()      # between sensor and wall
    assert (f.state[row, col_wall + 1:] == UNKNOWN).all()            # behind the wall
    assert m.log_odds.max() == pytest.approx(SPEC.log_odds_max)
    assert m.log_odds.min() == pytest.approx(SPEC.log_odds_min)


def test_wall_cell_keeps_its_world_position_when_the_map_shifts():
    m = EgocentricMap(SPEC, (0.1, 0.6))
    a = Pose2D(0.0, 0.0, 0.0)
    m.update(cloud_of(wall_points(2.05, a)), a)
    before = occupied_x(m)
    b = Pose2D(0.73, 0.41, 0.5)                    # 7 and 4 cells: the data shifts
    shift = m.recentre(np.array([b.x, b.y]))
    assert tuple(shift) == (7, 4)
    assert np.allclose(occupied_x(m), before)     # same odometry position after the shift
    assert (m.log_odds[-7:] == 0).all() and (m.log_odds[:, -4:] == 0).all()   # new border unknown
    m.update(cloud_of(wall_points(2.05, b)), b)   # seen again from the new pose: the same cells
    assert np.allclose(np.unique(occupied_x(m)), 2.05)


@pytest.mark.parametrize("decay", [0.0, 0.1])
def test_a_wall_no_longer_seen_fades_only_with_the_occupied_decay_and_the_free_space_stays(decay):
    """Seen 20 frames, then a frame with nothing: the wall's cells are saturated (3.5) and, with a decay of
    0.1 a frame, unknown after 36 empty frames, still occupied without; the free cells keep their log-odds."""
    m = EgocentricMap(SPEC, (0.1, 0.6), decay)
    odom = Pose2D(0.0, 0.0, 0.0)
    for _ in range(20):
        m.update(cloud_of(wall_points(2.05, odom)), odom)
    free_before = m.log_odds[m.log_odds < 0].copy()
    for _ in range(int(round(SPEC.log_odds_max / 0.1)) + 1):     # 35 frames and one for float32 rounding
        m.update(cloud_of(np.zeros((0, 3))), odom)
    assert (len(occupied_x(m)) == 0) is (decay > 0)
    assert np.array_equal(m.log_odds[m.log_odds < 0], free_before)
    kept = EgocentricMap(SPEC, (0.1, 0.6), decay)            # a wall seen every frame stays saturated
    for _ in range(60):
        kept.update(cloud_of(wall_points(2.05, odom)), odom)
    assert np.allclose(occupied_x(kept), 2.05) and kept.log_odds.max() == pytest.approx(SPEC.log_odds_max)


def test_perception_fades_occupied_cells_only_with_noisy_odometry():
    from dataclasses import replace
    env = load_environment()
    env = replace(env, perception=replace(env.perception, occupied_decay=0.1))
    assert Perception.from_environment(env).map.occupied_decay == 0.0
    assert Perception.from_environment(env, noisy_odometry=True).map.occupied_decay == 0.1
    with pytest.raises(FpreproError, match="occupied_decay must be >= 0"):
        EgocentricMap(SPEC, (0.1, 0.6), -0.1)


def test_shift_moves_data_by_whole_cells():
    g = np.arange(5 * 4 * 2, dtype=np.float32).reshape(5, 4, 2)
    s = shifted(g, 2, -1)
    assert (s[:3, 1:] == g[2:, :3]).all() and (s[3:] == 0).all() and (s[:, :1] == 0).all()


def blocks_flat():
    """A free 7 m x 5 m hall with four blocks: a 3 x 3 grid of GVD junctions, and an isolated patch."""
    state = np.full((60, 80), OCCUPIED, np.uint8)
    state[5:55, 5:75] = FREE
    for r, c in ((15, 15), (15, 45), (35, 15), (35, 45)):
        state[r:r + 10, c:c + 20] = OCCUPIED
    state[1:4, 1:4] = FREE                        # an isolated patch, cut off by a wall
    return FlatMap(state, (-4.0, -3.0), 0.1)      # cell (40, 30) is at (0, 0) m


def test_waypoint_subgraph_is_the_largest_connected_part_in_metres():
    import networkx as nx
    wp = waypoint_subgraph(blocks_flat(), prune_radius_m=0.8)
    g = wp.graph
    assert nx.is_connected(g) and g.number_of_nodes() >= 9 and g.number_of_edges() >= 12
    xy = wp.node_xy()
    assert np.hypot(*xy[np.argmin(np.hypot(xy[:, 0], xy[:, 1]))]) < 0.15    # the centre junction at (0, 0) m
    assert (xy[:, 0] > -3.5).all() and (xy[:, 1] > -2.5).all()             # nothing from the patch
    assert (np.abs(xy[:, 0]) < 3.5).all() and (np.abs(xy[:, 1]) < 2.5).all()  # all inside the hall
    lengths = [d["length"] for *_, d in g.edges(data=True)]
    assert all(1.0 < l < 4.0 for l in lengths)    # junction spacing 2.0-3.0 m, in metres


def test_ties_between_pieces_go_to_the_robot_side():
    state = np.full((40, 40), OCCUPIED, np.uint8)
    state[2:8, 2:8] = FREE                        # a patch in a corner
    state[17:23, 17:23] = FREE                    # the same patch at the robot (centre)
    wp = waypoint_subgraph(FlatMap(state, (-2.0, -2.0), 0.1))
    assert len(wp) == 1 and np.hypot(*wp.node_xy()[0]) < 0.2


def test_waypoints_use_the_floorplan_gvd_code():
    import fprepro.perception.waypoints as w
    from fprepro.floorplan import ftg
    assert w.extract_ftg is ftg.extract_ftg


def room_with_table_and_shelf(table_height=0.8):
    """An 8 m x 6 m room; a low table 1.5 m ahead (+x) of the robot, a tall shelf 3.3 m behind (-x)."""
    plan = Floorplan(np.ones((300, 400), bool), "room")
    table = ClutterPiece("table", False, 5.5, 2.5, 6.3, 3.5, table_height)
    shelf = ClutterPiece("shelf", True, 0.3, 2.4, 0.7, 3.6, 1.9)
    return build_world(plan, 0.02, wall_height=2.6, pieces=[table, shelf])


def test_outer_boundary_sees_over_a_low_table_but_not_past_a_tall_shelf():
    env = load_environment()
    with room_with_table_and_shelf() as world:
        cloud = Lidar(env.lidar).scan(world, Pose2D(4.0, 3.0, 0.0), env.robot.sensor_height, noise=False)
    ob = outer_boundary(cloud, 360, env.perception.boundary_min_height, env.perception.boundary_max_height)
    rs = raw_slice(cloud, 360, env.perception.slice_max_elevation_deg)
    assert isinstance(ob, Scan) and ob.unit == "m" and ob.beams == 360 and ob.hit.all()
    assert ob.ranges[0] == pytest.approx(4.0, abs=0.03)      # the wall at x = 8 m behind the table
    assert rs.ranges[0] == pytest.approx(1.5, abs=0.03)      # the slice stops at the table
    assert ob.ranges[180] == pytest.approx(3.3, abs=0.03)    # the shelf front at x = 0.7 m, not the wall
    assert ob.ranges[90] == pytest.approx(3.0, abs=0.03)     # side wall
    assert scan_image(ob).image.shape == (128, 128)


def test_outer_boundary_leaves_out_ground_returns():
    pts = [[5.0, 0.0, -0.55], [1.0, 0.0, -0.2]]              # a floor return 5 m out, a wall at 1 m
    ob = outer_boundary(cloud_of(pts), 360, 0.15, 2.2)
    assert ob.hit[0] and ob.ranges[0] == pytest.approx(1.0) and ob.hit.sum() == 1
    assert ob.ranges[180] == pytest.approx(1.0)              # empty bins take interpolated ranges


def test_no_scale_in_robot_side_code():
    root = Path(__file__).resolve().parent.parent / "fprepro" / "perception"
    for f in root.glob("*.py"):
        text = f.read_text()
        assert "meters_per_pixel" not in text and "true_scale" not in text, f.name


def test_perception_step_on_a_simulated_frame():
    env = load_environment()
    from fprepro.sim.simulation import make_simulation
    plan = Floorplan(np.ones((300, 400), bool), "room")
    with make_simulation(plan, 0.02, Pose2D(200, 150, 0), env=env, pieces=[]) as sim:
        per = Perception.from_environment(env)
        res = per.step(sim.observe())
        sim.command(0.5, 0.0)
        res2 = per.step(sim.observe())
    assert res.outer_boundary.ranges.min() == pytest.approx(3.0, abs=0.1)
    assert len(res2.waypoints) >= 1 and res2.odom.x > 0.03
    assert res2.flat.free.sum() > 1000


def test_perceive_cli_json_and_bad_arguments(tmp_path):
    import cv2
    img = np.full((150, 200), 255, np.uint8)
    cv2.rectangle(img, (0, 0), (199, 149), 0, 3)
    cv2.line(img, (100, 0), (100, 100), 0, 3)
    path = tmp_path / "flat.png"
    cv2.imwrite(str(path), img)
    p = run_cli("perceive", "--floorplan", path, "--meters-per-pixel", "0.04", "--poses", "2", "--json")
    assert p.returncode == 0, p.stderr
    import json
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert {"poses", "mean_iou_outer_boundary", "mean_iou_raw_slice", "mean_waypoint_nodes"} <= set(r)
    assert len(r["poses"]) == 2 and 0 < r["mean_iou_outer_boundary"] <= 1
    for bad in (["--meters-per-pixel", "0"], ["--meters-per-pixel", "-1"]):
        p = cli_main("perceive", "--floorplan", path, *bad)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    (tmp_path / "x.png").write_text("not an image")
    p = cli_main("perceive", "--floorplan", tmp_path / "x.png", "--meters-per-pixel", "0.03")
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1


def test_bench_reports_its_keys():
    p = run_cli("bench", "perception", "--repeats", "1", "--json")
    assert p.returncode == 0, p.stderr
    import json
    r = json.loads(p.stdout.strip().splitlines()[-1])
    assert {"rays", "lidar_frame_s", "occupancy_update_s", "waypoints_s", "outer_boundary_s", "step_s"} <= set(r)
    assert r["rays"] == 28_800


def test_a_negative_occupied_decay_in_robot_toml_is_refused_with_one_line(tmp_path):
    from fprepro.paths import ENVIRONMENT
    for name in ("robot.toml", "scenes.toml", "nav_routes_paper.toml"):
        if (ENVIRONMENT / name).exists():
            (tmp_path / name).write_text((ENVIRONMENT / name).read_text())
    robot = tmp_path / "robot.toml"
    robot.write_text(robot.read_text().replace("occupied_decay = 0.0", "occupied_decay = -0.1"))
    with pytest.raises(FpreproError, match=r"occupied_decay = -0.1; use 0 \(off\)"):
        load_environment(tmp_path)


def corridor_points(y_walls, odom: Pose2D, sensor_height=0.55):
    """Points on the planes y = each of ``y_walls`` (odometry frame), x in [-2, 2], z in [0.15, 0.55], sensor frame."""
    x, z = np.meshgrid(np.linspace(-2, 2, 161), np.linspace(0.15, 0.55, 9))
    w = np.concatenate([np.stack([x.ravel(), np.full(x.size, yw), z.ravel()], 1) for yw in y_walls])
    c, s = np.cos(odom.theta), np.sin(odom.theta)
    d = w[:, :2] - [odom.x, odom.y]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], w[:, 2] - sensor_height], 1)


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_surface_subcells_read_a_narrow_corridor_as_passable_where_map_cells_read_a_collision(kernel):
    """A 0.58 m corridor (walls at y = +-0.29 m, 0.09 m beyond the 0.2 m robot radius): between 0.1 m cell
    centres the robot's clearance reads 0.20 m, under MPPI's collision radius for that map (0.25 m); on
    0.05 m surface sub-cells it reads 0.25 m, over that map's radius (0.225 m)."""
    from fprepro.navigation.mppi import ObstacleField
    env = load_environment()
    readings = {}
    for k in (1, 2):
        m = EgocentricMap(PerceptionSpec(cell=0.1, size_xy=8.0, size_z=2.0, kernel=kernel, surface_subcells=k),
                          (0.1, 0.6))
        for x in np.linspace(-0.5, 0.5, 11):                   # driven along the corridor: the map shifts
            odom = Pose2D(float(x), 0.0, 0.0)
            m.update(cloud_of(corridor_points((0.29, -0.29), odom)), odom)
        occupied, origin, cell, _ = m.flatten().obstacle_grid(np.zeros(2))
        readings[k] = float(ObstacleField(occupied, origin, cell).distance(np.array([[0.0, 0.0]]))[0])
        assert cell == pytest.approx(0.1 / k)
        assert (readings[k] > env.robot.radius + 0.5 * cell) == (k == 2)     # MPPI's collision radius on this map
    assert readings[1] == pytest.approx(0.20) and readings[2] == pytest.approx(0.25)


def test_surface_marks_keep_their_place_when_the_map_shifts_and_go_with_a_column_no_longer_occupied():
    spec = PerceptionSpec(cell=0.1, size_xy=8.0, size_z=2.0, surface_subcells=2)
    m = EgocentricMap(spec, (0.1, 0.6), occupied_decay=0.5)
    a = Pose2D(0.0, 0.0, 0.0)
    m.update(cloud_of(wall_points(2.07, a)), a)               # the wall in the far half of cell [2.0, 2.1)

    def surface_x(f, half_width=0.4):
        """x of the occupied sub-cells' centres within ``half_width`` of y = 0."""
        occupied, origin, cell, _ = f.obstacle_grid(np.array([0.73, 0.0]))
        rows, cols = np.nonzero(occupied)
        near = np.abs(origin[1] + (rows + 0.5) * cell) < half_width
        return np.unique(np.round(origin[0] + (cols[near] + 0.5) * cell, 3))
    assert list(surface_x(m.flatten())) == [2.075]
    b = Pose2D(0.73, 0.0, 0.0)
    assert tuple(m.recentre(np.array([b.x, b.y]))) == (7, 0)
    assert list(surface_x(m.flatten())) == [2.075]
    for _ in range(3):                                        # the wall gone: its cells fade to unknown
        m.update(cloud_of(wall_points(3.04, b)), b)
    assert list(surface_x(m.flatten())) == [3.025]
    m.update(cloud_of(wall_points(2.02, b)), b)               # back in the near half of the same column
    assert list(surface_x(m.flatten())) == [2.025, 3.025]


def test_surface_subcells_below_one_are_refused():
    with pytest.raises(FpreproError, match="surface_subcells"):
        EgocentricMap(PerceptionSpec(cell=0.1, size_xy=8.0, size_z=2.0, surface_subcells=0), (0.1, 0.6))
