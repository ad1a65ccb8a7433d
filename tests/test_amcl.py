"""Known-answer tests of the nav2-style AMCL baseline (paper IV-B.2, Table II: AMCL s = 1.0 / 0.5 / 2.0)."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.eval.trajectory import ate_rmse
from fprepro.floorplan.raycast import virtual_ranges
from fprepro.geometry import Pose2D, wrap_angle
from fprepro.localization.amcl import (Amcl, AmclConfig, LikelihoodField, beam_indices, best_cluster_mean,
                                       kld_count, kld_resample, kld_sample_limit, likelihood_field_weights,
                                       sample_motion_odometry)
from fprepro.scan import Scan

RES = 0.05              # true metres per pixel of the test room
MAX_RANGE_M = 10.0      # longer than the room's diagonal: every beam returns


def box_room(h=40, w=60):
    free = np.zeros((h, w), bool)
    free[10:30, 10:50] = True          # walls: rows < 10 or >= 30, cols < 10 or >= 50
    return free


def cluttered_room():
    """6 m x 8 m at 0.05 m/px, 3 px walls, four obstacles placed without symmetry."""
    free = np.zeros((120, 160), bool)
    free[3:117, 3:157] = True
    free[20:40, 30:62] = False
    free[75:95, 100:108] = False
    free[60:66, 130:157] = False
    free[95:117, 20:30] = False
    return free


def route(steps=40):
    """Metres: 20 steps of 0.1 m along +x, then 20 on an arc (0.07 rad per step)."""
    poses = [np.array([1.5, 3.0, 0.0])]
    for k in range(steps):
        x, y, t = poses[-1]
        t = t + (0.0 if k < 20 else 0.07)
        poses.append(np.array([x + 0.1 * np.cos(t), y + 0.1 * np.sin(t), t]))
    return np.array(poses)


def relative(a, b) -> Pose2D:
    """The odometry increment ``d`` with ``b ⊕ d = a``."""
    c, s = np.cos(b[2]), np.sin(b[2])
    dx, dy = a[0] - b[0], a[1] - b[1]
    return Pose2D(c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(a[2] - b[2])))


@pytest.fixture(scope="module")
def drive():
    """Perfect laser (exact rays on the plan, in metres) and exact odometry along :func:`route`."""
    free, truth = cluttered_room(), route()
    ranges = virtual_ranges(free, truth[:, :2] / RES, 360, MAX_RANGE_M / RES, headings=truth[:, 2]) * RES
    scans = [Scan(r, MAX_RANGE_M, "m") for r in ranges]
    odom = [relative(truth[k], truth[k - 1]) for k in range(1, len(truth))]
    return free, truth, scans, odom


# Exact odometry: less process noise than nav2's default 0.2 (the defaults run in test_filter_runs_with_nav2_defaults).
EXACT_ODOM = AmclConfig(alpha1=0.05, alpha2=0.05, alpha3=0.05, alpha4=0.05)
KNOWN_START_STD = (0.1, 0.1, 0.05)


def run_amcl(drive, s, config=EXACT_ODOM, seed=0, std=KNOWN_START_STD):
    """AMCL given the map at ``s`` x the true resolution; estimates back in true metres ``(n, 3)``."""
    free, truth, scans, odom = drive
    amcl = Amcl(free, s * RES, config, np.random.default_rng(seed))
    amcl.init_pose(Pose2D(truth[0, 0] * s, truth[0, 1] * s, truth[0, 2]), std)
    est = []
    for delta, scan in zip(odom, scans[1:]):
        amcl.update(delta, scan)
        e = amcl.estimate()
        est.append([e.x / s, e.y / s, e.theta])
    return np.array(est), amcl


# ---------------------------------------------------------------------------- motion model

def test_zero_noise_motion_reproduces_odometry():
    rng = np.random.default_rng(1)
    p = np.column_stack([rng.uniform(-5, 5, (50, 2)), rng.uniform(-np.pi, np.pi, 50)])
    delta = Pose2D(0.3, -0.12, 0.4)
    out = sample_motion_odometry(p, delta, (0, 0, 0, 0), rng)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    want = np.column_stack([p[:, 0] + c * 0.3 + s * 0.12, p[:, 1] + s * 0.3 - c * 0.12, wrap_angle(p[:, 2] + 0.4)])
    assert np.allclose(out, want, atol=1e-12)


def test_motion_sample_statistics_match_the_model():
    a1, a2, a3, a4 = 0.1, 0.05, 0.2, 0.01
    rot1, trans, rot2 = 0.3, 0.4, 0.2
    delta = Pose2D(trans * np.cos(rot1), trans * np.sin(rot1), rot1 + rot2)
    out = sample_motion_odometry(np.zeros((200_000, 3)), delta, (a1, a2, a3, a4), np.random.default_rng(2))
    # invert x = trans_h cos(rot1_h), y = trans_h sin(rot1_h); a negative trans_h shows as a bearing flipped by pi
    bearing = wrap_angle(np.arctan2(out[:, 1], out[:, 0]) - rot1)
    flip = np.abs(bearing) > np.pi / 2
    rot1_h = rot1 + wrap_angle(bearing + np.where(flip, np.pi, 0.0))
    trans_h = np.hypot(out[:, 0], out[:, 1]) * np.where(flip, -1.0, 1.0)
    rot2_h = wrap_angle(out[:, 2] - rot1_h)
    # std rot1 = sqrt(0.1*0.09 + 0.05*0.16) = 0.1304; trans = sqrt(0.2*0.16 + 0.01*(0.09 + 0.04)) = 0.1825;
    # rot2 = sqrt(0.1*0.04 + 0.05*0.16) = 0.1095
    for sample, mean, std in ((rot1_h, rot1, np.sqrt(a1 * rot1**2 + a2 * trans**2)),
                              (trans_h, trans, np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2))),
                              (rot2_h, rot2, np.sqrt(a1 * rot2**2 + a2 * trans**2))):
        assert sample.mean() == pytest.approx(mean, abs=0.002)
        assert sample.std() == pytest.approx(std, rel=0.01)


def test_in_place_rotation_has_no_bearing_and_symmetric_noise():
    # translation < 1 cm: rot1 = 0, so all of dtheta is rot2; backward motion (rot1 = pi) is as noisy as forward
    out = sample_motion_odometry(np.zeros((4, 3)), Pose2D(0.005, 0.004, 1.0), (0, 0, 0, 0), np.random.default_rng(0))
    assert np.allclose(out, [[np.hypot(0.005, 0.004), 0.0, 1.0]] * 4)
    fwd = sample_motion_odometry(np.zeros((50_000, 3)), Pose2D(0.5, 0, 0), (0, 0, 0.2, 0.2), np.random.default_rng(3))
    back = sample_motion_odometry(np.zeros((50_000, 3)), Pose2D(-0.5, 0, 0), (0, 0, 0.2, 0.2), np.random.default_rng(3))
    assert np.hypot(*back[:, :2].T).std() == pytest.approx(np.hypot(*fwd[:, :2].T).std(), rel=1e-9)


# ---------------------------------------------------------------------------- likelihood field

def test_likelihood_field_distances_in_a_box_room():
    field = LikelihoodField(box_room(), 0.1, max_dist=2.0)
    pts = np.array([[3.05, 2.05],    # cell (row 20, col 30): row 30 is 10 px away -> 1.0 m
                    [3.05, 1.05],    # row 10: row 9 next door -> 0.1 m
                    [1.05, 1.05],    # corner cell (10, 10): 0.1 m
                    [0.55, 0.55],    # cell (5, 5) inside the wall mass: the nearest face cell is (9, 9)
                    [-0.1, 1.0],     # off the map -> max
                    [6.0, 1.0],      # col 60 of a 60-wide map: off the map -> max
                    [np.nan, 1.0]])
    assert np.allclose(field.lookup(pts), [1.0, 0.1, 0.1, 0.4 * np.sqrt(2.0), 2.0, 2.0, 2.0])
    filled = LikelihoodField(box_room(), 0.1, max_dist=2.0, obstacles="filled")   # map_server on a black mass
    assert np.allclose(filled.lookup(pts), [1.0, 0.1, 0.1, 0.0, 2.0, 2.0, 2.0])
    assert field.lookup(pts.reshape(7, 1, 2)).shape == (7, 1)
    with pytest.raises(FpreproError, match="obstacles"):
        LikelihoodField(box_room(), 0.1, obstacles="walls")
    assert LikelihoodField(box_room(), 0.1, max_dist=0.5).lookup(pts[:1])[0] == 0.5


def test_weight_formula_on_a_hand_case():
    field = LikelihoodField(box_room(), 0.1, max_dist=2.0)
    ranges = np.full(8, 5.0)                                   # 8 beams, 45 deg apart; 5.0 = max range
    ranges[0], ranges[2], ranges[4] = 1.5, 0.9, 2.1
    scan = Scan(ranges, 5.0, "m")                              # beams 1, 3, 5, 6, 7: no return
    config = AmclConfig(max_beams=8)
    p = likelihood_field_weights(np.array([[3.05, 2.05, 0.0]]), scan, field, config)
    # beam 0 ends at (4.55, 2.05): col 45, 5 px from col 50 -> d = 0.5; beam 2 at (3.05, 2.95): row 29 -> d = 0.1;
    # beam 4 at (0.95, 2.05): col 9, a wall -> d = 0.  z_rand / range_max = 0.5 / 5 = 0.1
    # pz = 0.5 exp(-d^2 / 0.08) + 0.1 = 0.1219685, 0.5412485, 0.6
    # p = 1 + 0.1219685^3 + 0.5412485^3 + 0.6^3 = 1 + 0.0018144 + 0.1585587 + 0.216 = 1.3763731
    assert p[0] == pytest.approx(1.3763731, abs=1e-7)


def test_beam_subsampling_follows_nav2():
    assert beam_indices(360, 60).tolist() == list(range(0, 360, 6))     # step (360 - 1) // 59 = 6
    assert beam_indices(30, 60).tolist() == list(range(30))


# ---------------------------------------------------------------------------- KLD sampling and clusters

def test_kld_limit_and_count_by_hand():
    c = AmclConfig()
    # k = 100: b = 2/891 = 0.0022447, x = 1 - b + sqrt(b) * 0.99 = 1.0446595, n = ceil(99 / 0.1 * x^3) = ceil(1128.65)
    assert kld_sample_limit([1, 2, 100, 200], c).tolist() == [2000, 500, 1129, 2000]
    keys = np.zeros((2000, 3), np.int64)
    keys[:100, 0] = np.arange(100)              # 100 new bins first, then only repeats
    assert kld_count(keys, c) == 1130           # first count with count > limit(100) = 1129
    assert kld_count(np.zeros((2000, 3), np.int64), c) == 2000   # one bin: nav2 keeps max_particles


def test_resampling_draws_by_weight_or_from_the_recovery_poses():
    c = AmclConfig()
    particles = np.array([[0.0, 0.0, 0.0], [10.0, 10.0, 1.0]])
    out = kld_resample(particles, np.array([0.0, 1.0]), c, np.random.default_rng(0))
    assert np.array_equal(out, np.tile(particles[1], (2000, 1)))        # one bin: max_particles copies
    rand = lambda k: np.column_stack([np.full(k, -7.0), np.arange(k) * 0.5, np.zeros(k)])
    out = kld_resample(particles, np.array([0.5, 0.5]), c, np.random.default_rng(0), rand, w_diff=1.0)
    assert (out[:, 0] == -7.0).all() and 500 < len(out) <= 2000           # w_diff = 1: every draw is random


def test_best_cluster_is_the_heaviest_connected_bin_set():
    rng = np.random.default_rng(5)
    a = np.column_stack([rng.normal(1.0, 0.05, 300), rng.normal(1.0, 0.05, 300), rng.normal(3.1, 0.02, 300)])
    b = np.column_stack([rng.normal(5.0, 0.05, 200), rng.normal(5.0, 0.05, 200), np.zeros(200)])
    p = np.vstack([a, b])
    p[:, 2] = wrap_angle(p[:, 2])               # cluster a straddles +-pi: circular bins and mean
    est = best_cluster_mean(p, np.full(500, 1 / 500))
    assert np.hypot(est.x - 1.0, est.y - 1.0) < 0.02 and abs(wrap_angle(est.theta - 3.1)) < 0.01
    w = np.r_[np.full(300, 0.2 / 300), np.full(200, 0.8 / 200)]
    assert np.hypot(best_cluster_mean(p, w).x - 5.0, best_cluster_mean(p, w).y - 5.0) < 0.02


# ---------------------------------------------------------------------------- the filter

def test_correct_scale_tracks_within_10_cm(drive):
    truth = drive[1]
    est, amcl = run_amcl(drive, 1.0)
    err = np.hypot(*(est[:, :2] - truth[1:, :2]).T)
    assert err.max() < 0.1
    assert np.abs(wrap_angle(est[:, 2] - truth[1:, 2])).max() < 0.1
    assert AmclConfig().min_particles < amcl.count <= AmclConfig().max_particles


@pytest.mark.parametrize("s", [0.5, 2.0])
def test_wrong_scale_drifts_more(drive, s):
    truth = drive[1][1:]
    good = ate_rmse(run_amcl(drive, 1.0)[0], truth)
    bad = ate_rmse(run_amcl(drive, s)[0], truth)
    assert bad > 0.5 and bad > 5 * good


def test_filter_runs_with_nav2_defaults(drive):
    truth = drive[1][1:]
    est, amcl = run_amcl(drive, 1.0, AmclConfig(), std=None)    # alphas 0.2, start std 0.5 m, pi/12
    assert ate_rmse(est, truth) < 0.25
    assert 500 < amcl.count <= 2000


def test_same_seed_same_result(drive):
    e1, a1 = run_amcl(drive, 1.0, seed=7)
    e2, a2 = run_amcl(drive, 1.0, seed=7)
    assert np.array_equal(e1, e2) and np.array_equal(a1.particles, a2.particles)
    assert not np.array_equal(e1, run_amcl(drive, 1.0, seed=8)[0])


def test_updates_wait_for_motion_and_odometry_carries_the_pose(drive):
    free, truth, scans, _ = drive
    amcl = Amcl(free, RES, EXACT_ODOM, np.random.default_rng(0))
    start = Pose2D(*truth[0])
    amcl.init_pose(start, (0.0, 0.0, 0.0))
    assert amcl.estimate() == start and amcl.count == 2000
    assert amcl.update(Pose2D(0, 0, 0), scans[0])             # the first update after init is forced
    before, particles = amcl.estimate(), amcl.particles.copy()
    assert not amcl.update(Pose2D(0.2, 0.0, 0.0), scans[2])   # 0.2 m < update_min_d: nothing runs
    assert np.array_equal(amcl.particles, particles)
    now = amcl.estimate()                                     # last estimate ⊕ odometry since
    assert now.x == pytest.approx(before.x + 0.2 * np.cos(before.theta))
    assert now.y == pytest.approx(before.y + 0.2 * np.sin(before.theta))
    assert amcl.update(Pose2D(0.1, 0.0, 0.0), scans[3])       # 0.3 m along x in the odom frame: update


def test_global_init_and_kld_count(drive):
    free, truth, scans, odom = drive
    amcl = Amcl(free, RES, rng=np.random.default_rng(0))
    amcl.init_global()
    p = amcl.particles
    rows, cols = np.floor(p[:, 1] / RES).astype(int), np.floor(p[:, 0] / RES).astype(int)
    assert amcl.count == 2000 and free[rows, cols].all()
    for delta, scan in zip(odom[:6], scans[1:7]):
        amcl.update(delta, scan)
    assert 500 < amcl.count <= 2000
    assert amcl.weights.sum() == pytest.approx(1.0)


def test_recovery_injects_random_poses_after_a_kidnap(drive):
    free, truth, scans, odom = drive
    amcl = Amcl(free, RES, AmclConfig(recovery_alpha_slow=0.001, recovery_alpha_fast=0.1), np.random.default_rng(0))
    amcl.init_pose(Pose2D(*truth[0]), KNOWN_START_STD)
    for delta, scan in zip(odom[:12], scans[1:13]):
        amcl.update(delta, scan)
    injected = 0
    for _ in range(15):                                        # turn on the spot, seeing the route's far end
        amcl.update(Pose2D(0.0, 0.0, 0.25), scans[-1])
        far = np.hypot(*(amcl.particles[:, :2] - truth[12, :2]).T) > 1.0
        injected = max(injected, int(far.sum()))
    assert injected > 200                                      # w_fast fell below w_slow: uniform free poses drawn


@pytest.mark.parametrize("call", [
    lambda: Amcl(box_room(), 0.0),
    lambda: Amcl(box_room(), -0.05),
    lambda: Amcl(box_room(), float("nan")),
    lambda: Amcl(np.zeros((20, 20), bool), 0.05),
    lambda: Amcl(np.zeros((0, 0), bool), 0.05),
    lambda: AmclConfig(min_particles=3000),
    lambda: AmclConfig(sigma_hit=0.0),
])
def test_bad_input_is_refused(call):
    with pytest.raises(FpreproError):
        call()


def test_pixel_scans_and_uninitialised_filter_are_refused():
    amcl = Amcl(box_room(), 0.1)
    scan_m = Scan(np.full(8, 1.0), 5.0, "m")
    with pytest.raises(FpreproError, match="init_pose"):
        amcl.update(Pose2D(0, 0, 0), scan_m)
    amcl.init_pose(Pose2D(3.0, 2.0, 0.0))
    with pytest.raises(FpreproError, match="metres"):
        amcl.update(Pose2D(0, 0, 0), Scan(np.full(8, 10.0), 50.0, "px"))
