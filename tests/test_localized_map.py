"""The egocentric map in the frame the robot believes it is in (kit, beyond the paper's III-B;
fprepro/perception/pipeline.py, map_frame): known answers in a driven room with a drifting odometry."""
from dataclasses import replace

import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, Similarity2D
from fprepro.perception.occupancy import OCCUPIED
from fprepro.perception.pipeline import JUMP_FRAMES, LocalizedFrame, Perception
from fprepro.sensors import Observation, OdometryIncrement
from fprepro.sim.config import load_environment
from test_scan_matching import ROOM, cloud_at

TO_FP = Similarity2D(20.0, 0.3, (100.0, 50.0))     # the floorplan the estimates are in: world m -> px


def drive(map_frame: str, frames=150, noise=(0.03, 0.005), seed=0, turn_error=0.05):
    """Circle in the room (3 cm and 0.03 rad a frame); the odometry reports ``turn_error`` more turn (5 %:
    13 degrees off at the end).  The estimate handed to perception: the true pose with seeded noise, in floorplan px."""
    env = load_environment()
    p = Perception(replace(env.perception, size_xy=12.0), env.robot, noisy_odometry=True, map_frame=map_frame)
    rng = np.random.default_rng(seed)
    true = Pose2D(0.0, 0.0, 0.0)
    for _ in range(frames):
        c, s = np.cos(true.theta), np.sin(true.theta)
        true = Pose2D(true.x + 0.03 * c, true.y + 0.03 * s, true.theta + 0.03)
        result = p.step(Observation(cloud_at(true), OdometryIncrement(Pose2D(0.03, 0.0, 0.03 * (1 + turn_error))), 0.0),
                        waypoints=False)
        e = rng.normal(0.0, noise[0], 2)
        p.localize(TO_FP.apply_pose(Pose2D(true.x + e[0], true.y + e[1], true.theta + rng.normal(0.0, noise[1]))),
                   TO_FP.scale)
    return result.flat


def wall_thickness(flat) -> np.ndarray:
    """Occupied cells across the room's right wall (x = 2.95 m), per row away from the corners."""
    x = flat.origin[0] + (np.arange(flat.state.shape[1]) + 0.5) * flat.cell
    y = flat.origin[1] + (np.arange(flat.state.shape[0]) + 0.5) * flat.cell
    rows = (y > ROOM[2] + 0.5) & (y < ROOM[3] - 0.5)
    near = np.abs(x - ROOM[1]) < 0.8
    return (flat.state[np.ix_(rows, near)] == OCCUPIED).sum(axis=1)


def test_a_drifting_odometry_keeps_walls_one_cell_thick_in_the_localized_frame_and_smears_in_the_papers():
    """One cell thick, the room's four walls are its perimeter in cells, 2 (50 + 38) = 176 (what the true
    odometry gives exactly); the localized frame lags the drift by ~1.6 degrees (0.0015 rad a frame at a gain
    of 0.05), a second cell here and there; the paper's frame on this odometry smears them 2.6 times over."""
    perimeter = 2 * round((ROOM[1] - ROOM[0]) / 0.1 + (ROOM[3] - ROOM[2]) / 0.1)
    localized, paper = drive("localized"), drive("odometry")
    thickness = wall_thickness(localized)
    assert np.median(thickness) == 1 and thickness.max() <= 2
    assert (localized.state == OCCUPIED).sum() < 1.5 * perimeter
    assert (paper.state == OCCUPIED).sum() > 2.0 * perimeter        # the paper's III-B on this odometry: smeared


def feed(frame: LocalizedFrame, poses_px, odom=Pose2D(0.0, 0.0, 0.0)):
    return [frame.update(odom, p, 20.0) for p in poses_px]


def test_a_one_frame_pose_jump_is_held_and_a_persistent_one_is_taken_whole():
    here, off = Pose2D(100.0, 50.0, 0.3), Pose2D(130.0, 50.0, 0.3)      # 1.5 m apart at 20 px/m
    frame = LocalizedFrame()
    first = feed(frame, [here] * 3)[-1]
    held = feed(frame, [off])[0]
    assert held == first and frame.held == 1
    assert feed(frame, [here])[0] == first and frame.held == 0       # sprang back: nothing moved
    taken = feed(frame, [off] * (JUMP_FRAMES + 1))
    assert all(c == first for c in taken[:-1])
    moved = 1.5 * np.array([np.cos(-0.3), np.sin(-0.3)])        # 30 px along the plan's x, in L (turned by -0.3)
    assert taken[-1].apply(np.zeros((1, 2)))[0] == pytest.approx(moved, abs=1e-9)       # relocalized: whole


def test_a_small_offset_is_taken_a_share_per_frame():
    frame = LocalizedFrame(gain=0.25)
    feed(frame, [Pose2D(100.0, 50.0, 0.0)])
    c = feed(frame, [Pose2D(102.0, 50.0, 0.0)])[0]                     # 0.1 m off: a quarter of it
    assert c.apply(np.zeros((1, 2)))[0] == pytest.approx([0.025, 0.0], abs=1e-9)


def test_the_papers_frame_is_the_default_and_the_localized_one_needs_a_noisy_odometry():
    env = load_environment()
    assert env.navigation.map_frame == "odometry" and Perception.from_environment(env, True).frame is None
    localized = replace(env, navigation=replace(env.navigation, map_frame="localized"))
    assert Perception.from_environment(localized, noisy_odometry=False).frame is None    # true odometry: as given
    assert Perception.from_environment(localized, noisy_odometry=True).frame is not None
    with pytest.raises(FpreproError, match="unknown map_frame 'map'"):
        Perception(env.perception, env.robot, map_frame="map")
