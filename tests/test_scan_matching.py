"""Scan-to-map matching of the odometry pose (kit, beyond the paper; fprepro/perception/scan_matching.py)."""
from dataclasses import replace

import numpy as np
import pytest

from fprepro.geometry import Pose2D
from fprepro.perception.occupancy import EgocentricMap, FlatMap
from fprepro.perception.pipeline import Perception
from fprepro.perception.scan_matching import ScanMatchSettings, band_points, match_to_map, rigid_fit
from fprepro.sensors import Observation, OdometryIncrement, PerceptionSpec, PointCloud
from fprepro.sim.config import load_environment

SPEC = PerceptionSpec(cell=0.1, size_xy=8.0, size_z=2.0)
WHOLE = ScanMatchSettings(max_shift_m=0.25, max_turn_rad=0.1, gain=1.0)    # the match itself, a wide gate
ROOM = (-2.05, 2.95, -1.55, 2.25)          # an asymmetric room: x0, x1, y0, y1 (odometry frame, m)


def room_walls(step=0.02):
    """Points on the room's four walls, in 2D (odometry frame)."""
    x0, x1, y0, y1 = ROOM
    xs, ys = np.arange(x0, x1, step), np.arange(y0, y1, step)
    return np.concatenate([np.c_[xs, np.full_like(xs, y0)], np.c_[xs, np.full_like(xs, y1)],
                           np.c_[np.full_like(ys, x0), ys], np.c_[np.full_like(ys, x1), ys]])


def to_sensor(xy, pose: Pose2D):
    c, s = np.cos(pose.theta), np.sin(pose.theta)
    d = xy - [pose.x, pose.y]
    return np.c_[c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]]


def cloud_at(pose: Pose2D, sensor_height=0.55):
    """The room's walls at heights 0.2-0.5 m, seen from ``pose`` (sensor frame)."""
    w = room_walls()
    pts = np.concatenate([np.c_[to_sensor(w, pose), np.full(len(w), z - sensor_height)] for z in (0.2, 0.35, 0.5)])
    p = pts.astype(np.float32)
    return PointCloud(p, np.zeros(len(p), np.int16), np.zeros(len(p), np.int16), np.zeros(1), 1800,
                      sensor_height, 100.0)


def room_map(at: Pose2D = Pose2D(0.0, 0.0, 0.0)) -> FlatMap:
    m = EgocentricMap(SPEC, (0.1, 0.6))
    for _ in range(3):
        m.update(cloud_at(at), at)
    return m.flatten()


def test_the_rigid_fit_recovers_a_known_motion():
    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, (40, 2))
    c, s = np.cos(0.3), np.sin(0.3)
    theta, t = rigid_fit(a, a @ np.array([[c, s], [-s, c]]) + [0.4, -1.2])
    assert theta == pytest.approx(0.3) and np.allclose(t, [0.4, -1.2])


@pytest.mark.parametrize("error", [(0.12, -0.08, 0.05), (-0.05, 0.1, -0.06), (0.0, 0.0, 0.0)])
def test_a_frame_is_matched_back_onto_the_map_from_an_odometry_pose_that_is_off(error):
    """The map of the room taken at the origin; the next frame taken at ``true``, predicted ``error`` away:
    the match lands within 3 cm and 0.5 degrees of the truth (the map's cells are 10 cm)."""
    flat, true = room_map(), Pose2D(0.3, 0.2, 0.4)
    predicted = Pose2D(true.x + error[0], true.y + error[1], true.theta + error[2])
    xy = band_points(cloud_at(true).points, 0.55, (0.1, 0.6), SPEC.cell)
    m = match_to_map(flat, xy, predicted, WHOLE)
    assert m.matched and m.inlier_fraction > 0.9
    assert np.hypot(m.pose.x - true.x, m.pose.y - true.y) < 0.03
    assert abs(m.pose.theta - true.theta) < np.radians(0.5)


def test_no_match_where_the_frame_or_the_map_holds_too_little_or_the_correction_is_not_believable():
    flat, true = room_map(), Pose2D(0.3, 0.2, 0.4)
    xy = band_points(cloud_at(true).points, 0.55, (0.1, 0.6), SPEC.cell)
    empty = FlatMap(np.zeros_like(flat.state), flat.origin, flat.cell)
    assert match_to_map(empty, xy, true) == type(match_to_map(empty, xy, true))(true, False, 0.0)
    assert not match_to_map(flat, xy[:10], true).matched
    off = Pose2D(true.x + 0.12, true.y - 0.08, true.theta + 0.05)
    assert match_to_map(flat, xy, off, WHOLE).matched
    assert not match_to_map(flat, xy, off).matched                  # the default gate: 3 cm after no motion...
    assert match_to_map(flat, xy, off, since_match=(0.5, 0.2)).matched      # ... wider after 0.5 m and 0.2 rad
    assert match_to_map(flat, xy, off, replace(WHOLE, max_shift_m=0.05)).pose == off      # too far to believe
    assert match_to_map(flat, xy, off, replace(WHOLE, max_turn_rad=0.02)).pose == off


def test_the_default_takes_a_share_of_the_correction():
    flat, true = room_map(), Pose2D(0.3, 0.2, 0.4)
    xy = band_points(cloud_at(true).points, 0.55, (0.1, 0.6), SPEC.cell)
    off = Pose2D(true.x + 0.02, true.y, true.theta + 0.01)
    whole, share = match_to_map(flat, xy, off, WHOLE), match_to_map(flat, xy, off)
    g = ScanMatchSettings().gain
    assert share.matched and 0 < g < 1
    assert share.pose.x - off.x == pytest.approx(g * (whole.pose.x - off.x), abs=1e-9)
    assert share.pose.theta - off.theta == pytest.approx(g * (whole.pose.theta - off.theta), abs=1e-9)


def test_band_points_keeps_the_robot_band_thinned_to_one_per_cell():
    p = np.array([[1.0, 0.0, -0.5], [1.01, 0.02, -0.4], [1.03, 0.05, -0.3], [2.0, 0.0, -0.4],
                  [3.0, 0.0, 0.9]])                      # z from the sensor at 0.55 m: ground, 3 in band, ceiling
    xy = band_points(p, 0.55, (0.1, 0.6), 0.1)
    assert np.allclose(xy, [[1.01, 0.02], [2.0, 0.0]])


def drive(scan_matching: bool, noisy: bool, frames=40):
    """Drive 2 cm forward and turn 0.02 rad per frame in the room; the odometry reports 20 % more turn."""
    env = load_environment()
    env = replace(env, perception=replace(env.perception, scan_matching=scan_matching))
    p = Perception.from_environment(env, noisy_odometry=noisy)
    true = Pose2D(0.0, 0.0, 0.0)
    for _ in range(frames):
        step = OdometryIncrement(Pose2D(0.02, 0.0, 0.02 * 1.2))
        c, s = np.cos(true.theta), np.sin(true.theta)
        true = Pose2D(true.x + 0.02 * c, true.y + 0.02 * s, true.theta + 0.02)
        p.step(Observation(cloud_at(true), step, 0.0), waypoints=False)
    return p, true


def test_perception_matches_only_when_on_and_told_its_odometry_is_noisy():
    """40 frames with a heading error of 0.004 rad each: 9 degrees off by the odometry, under 1.5 with matching
    (at a gain g the error settles near 0.004 (1 - g) / g rad)."""
    off, true = drive(scan_matching=True, noisy=False)
    assert off.matched_frames == 0 and abs(off.odom.theta - true.theta) == pytest.approx(0.16, abs=1e-6)
    on, true = drive(scan_matching=True, noisy=True)
    assert on.matched_frames >= 35 and abs(on.odom.theta - true.theta) < np.radians(1.5)
    assert np.hypot(on.odom.x - true.x, on.odom.y - true.y) < 0.05
    paper, true = drive(scan_matching=False, noisy=True)           # the paper's III-B: the odometry as given
    assert paper.matched_frames == 0 and abs(paper.odom.theta - true.theta) == pytest.approx(0.16, abs=1e-6)
    assert not load_environment().perception.scan_matching        # off by default: the odometry as given
