"""MPPI local planner (paper III-E / IV-C): unicycle rollouts by hand, reaching a goal, avoiding a box,
seeded determinism and the config's one-line errors."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.navigation.mppi import OFF_GRID_DISTANCE, Mppi, MppiConfig, ObstacleField, rollout, smoothed

CELL = 0.05


def simulate(mppi, path, obstacles, goal, steps, tol):
    """Drive the unicycle with the planner's commands (dt = config.dt) from (0, 0, 0); the poses (n, 3)."""
    dt = mppi.config.dt
    pose = np.zeros(3)
    poses = [pose.copy()]
    for _ in range(steps):
        v, w = mppi.command(pose, path, obstacles)
        pose = pose + np.array([v * np.cos(pose[2]) * dt, v * np.sin(pose[2]) * dt, w * dt])
        poses.append(pose.copy())
        if np.hypot(*(pose[:2] - goal)) < tol:
            break
    return np.array(poses)


def box_field():
    """A 0.6 m x 0.6 m box centred on (2, 0), on 5 cm cells covering [-1, 5] x [-2, 2]."""
    xs = -1.0 + CELL * (np.arange(120) + 0.5)
    ys = -2.0 + CELL * (np.arange(80) + 0.5)
    x, y = np.meshgrid(xs, ys)                      # rows = y, columns = x
    return ObstacleField((np.abs(x - 2.0) < 0.3) & (np.abs(y) < 0.3), origin=(-1.0, -2.0), cell=CELL)


def test_rollout_straight_line_by_hand():
    controls = np.tile([0.5, 0.0], (2, 4, 1))      # two samples, 4 steps of v = 0.5 m/s, omega = 0
    states = rollout((1.0, 2.0, np.pi / 2), controls, 0.1)
    assert states.shape == (2, 5, 3)
    np.testing.assert_allclose(states[0, :, 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(states[0, :, 1], [2.0, 2.05, 2.1, 2.15, 2.2])
    np.testing.assert_allclose(states[0, :, 2], np.pi / 2)


def test_rollout_constant_turn_by_hand():
    controls = np.array([[[1.0, np.pi / 2]] * 3])  # v = 1 m/s, omega = pi/2 rad/s, dt = 1 s
    states = rollout((0.0, 0.0, 0.0), controls, 1.0)[0]
    # position steps use the heading before the step: 0, then pi/2, then pi
    np.testing.assert_allclose(states, [[0, 0, 0], [1, 0, np.pi / 2], [1, 1, np.pi], [0, 1, 3 * np.pi / 2]],
                               atol=1e-12)


def test_obstacle_field_distance_by_hand():
    occ = np.zeros((5, 10), dtype=bool)
    occ[2, 3] = True                                # the cell covering x in [3, 4), y in [2, 3) (1 m cells)
    field = ObstacleField(occ, origin=(0.0, 0.0), cell=1.0)
    pts = np.array([[3.5, 2.5], [6.2, 2.9], [3.5, 0.1], [-0.5, 2.0], [20.0, 2.0]])
    np.testing.assert_allclose(field.distance(pts), [0.0, 3.0, 2.0, OFF_GRID_DISTANCE, OFF_GRID_DISTANCE])
    assert field.distance(pts.reshape(1, 5, 2)).shape == (1, 5)
    assert ObstacleField.empty().distance(np.zeros((3, 2))).min() >= OFF_GRID_DISTANCE


def test_reaches_a_goal_in_an_empty_room():
    goal = np.array([3.0, 1.0])
    mppi = Mppi(MppiConfig(), np.random.default_rng(1))
    poses = simulate(mppi, np.array([[0.0, 0.0], goal]), None, goal, steps=200, tol=0.2)
    assert np.hypot(*(poses[-1, :2] - goal)) < 0.2, poses[-1]
    k, t = mppi.config.samples, mppi.config.horizon
    assert mppi.last_rollouts.shape == (k, t + 1, 3)
    assert mppi.last_weights.shape == (k,) and np.isclose(mppi.last_weights.sum(), 1.0)


def test_avoids_a_box_on_the_path():
    field = box_field()
    goal = np.array([4.0, 0.0])
    path = np.array([[0.0, 0.0], goal])            # straight through the box
    mppi = Mppi(MppiConfig(), np.random.default_rng(2))
    poses = simulate(mppi, path, field, goal, steps=400, tol=0.3)
    assert np.hypot(*(poses[-1, :2] - goal)) < 0.3, poses[-1]
    clearance = field.distance(poses[:, :2])
    assert clearance.min() >= mppi.config.robot_radius, clearance.min()
    assert np.abs(poses[:, 1]).max() > 0.45         # it really went round the box


def _turn_round(heading_weight, steps=200):
    """Steps until a robot facing away from its path (0.9 pi off) is 4.6 m along it (None: never)."""
    mppi = Mppi(MppiConfig(heading_weight=heading_weight), np.random.default_rng(3))
    goal = np.array([5.0, 0.0])
    pose, dt = np.array([0.0, 0.0, 0.9 * np.pi]), mppi.config.dt
    for k in range(steps):
        v, w = mppi.command(pose, np.array([[0.0, 0.0], goal]))
        pose = pose + np.array([v * np.cos(pose[2]) * dt, v * np.sin(pose[2]) * dt, w * dt])
        if pose[0] > 4.6:
            return k
    return None


def test_turns_round_on_the_spot_to_a_path_behind_it():
    # turning 0.9 pi at w_max = 1.2 rad/s takes 2.4 s, then 4.6 m at <= 0.5 m/s: at least 116 steps
    k = _turn_round(MppiConfig().heading_weight)
    assert k is not None and 116 <= k <= 170, k
    # without the heading term nothing rewards rotating in place: it is much slower to get going
    slow = _turn_round(0.0)
    assert slow is None or slow > k + 40, (slow, k)


def test_commands_are_within_the_limits_and_the_nominal_is_shifted():
    cfg = MppiConfig()
    mppi = Mppi(cfg, np.random.default_rng(3))
    path = np.array([[0.0, 0.0], [0.0, 3.0]])      # to the robot's left: it must turn
    v, w = mppi.command((0.0, 0.0, 0.0), path, None)
    assert cfg.v_min <= v <= cfg.v_max and abs(w) <= cfg.w_max and w > 0
    np.testing.assert_array_equal(mppi.nominal[-1], mppi.nominal[-2])   # last step repeated by the shift
    mppi.reset()
    np.testing.assert_array_equal(mppi.nominal, 0.0)


def _commands(seed, n=5):
    mppi = Mppi(MppiConfig(), np.random.default_rng(seed))
    path = np.array([[0.0, 0.0], [2.0, 1.0]])
    return [mppi.command((0.1 * i, 0.0, 0.0), path, box_field()) for i in range(n)]


def test_same_seed_same_commands_different_seed_differs():
    assert _commands(7) == _commands(7)
    assert _commands(7) != _commands(8)


@pytest.mark.parametrize("field, value", [("samples", 0), ("horizon", 0), ("dt", 0.0), ("temperature", 0.0),
                                          ("noise_v", -0.1), ("noise_w", -1.0), ("v_min", 1.0), ("w_max", 0.0),
                                          ("robot_radius", 0.0), ("dt", float("nan")), ("smoothing", "sg")])
def test_bad_config_raises_one_line(field, value):
    with pytest.raises(FpreproError) as err:
        MppiConfig(**{field: value})
    msg = str(err.value)
    assert field in msg and "\n" not in msg


def test_bad_path_raises_one_line():
    with pytest.raises(FpreproError, match="path"):
        Mppi().command((0.0, 0.0, 0.0), np.zeros((0, 2)), None)


@pytest.mark.parametrize("with_box", [True, False])
def test_compiled_scores_equal_the_numpy_reference(with_box):
    """The numba pass (fprepro.navigation.mppi_kernels) scores every rollout as the numpy terms do, to 1e-12
    relative: obstacles (collisions, the inflation band, off the grid), heading near and far from the target,
    a curved path."""
    field = box_field() if with_box else None
    path = np.array([[0.0, 0.0], [1.5, 0.8], [3.0, 0.0], [4.0, -1.0]])
    for seed in range(3):
        fast, ref = (Mppi(MppiConfig(kernel=k), np.random.default_rng(seed)) for k in ("numba", "numpy"))
        for m in (fast, ref):
            m.nominal[:] = [0.3, 0.2]            # a nonzero nominal: the control term counts
        pose = np.array([1.2 * seed, 0.1, 0.3 * seed])
        a, b = (m.command(pose, path, field) for m in (fast, ref))
        np.testing.assert_allclose(fast.last_costs, ref.last_costs, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(a, b, rtol=1e-9)
        assert fast.last_costs.max() > 1e3 or not with_box or seed != 1


def test_compiled_and_numpy_drive_round_the_box_alike():
    """The same drive for 150 steps to a micrometre; the sums' other order (1e-16 per score) then grows, as
    any rounding does through the weights' exp(-S / lambda), so later the two drives only both arrive."""
    field, goal = box_field(), np.array([4.0, 0.0])
    path = np.array([[0.0, 0.0], goal])
    runs = [simulate(Mppi(MppiConfig(kernel=k), np.random.default_rng(2)), path, field, goal, 400, 0.3)
            for k in ("numba", "numpy")]
    np.testing.assert_allclose(runs[0][:150], runs[1][:150], atol=1e-6)
    assert all(np.hypot(*(r[-1, :2] - goal)) < 0.3 and field.distance(r[:, :2]).min() >= 0.2 for r in runs)


def test_savitzky_golay_smoothing_lowers_the_rotation_of_a_noisy_sequence_and_keeps_a_ramp():
    """A turn rate of 0.2 rad/s with +-0.5 rad/s of chatter: smoothed, far less rotation (sum |omega| dt) and
    far less change from step to step; a ramp with its own past passes unchanged away from the padded end."""
    t = np.arange(25)
    noisy = np.c_[np.full(25, 0.4), 0.2 + 0.5 * (-1.0) ** t]
    out = smoothed(noisy, noisy[:4])
    assert np.abs(out[:, 1]).sum() < 0.6 * np.abs(noisy[:, 1]).sum()
    assert np.abs(np.diff(out[:, 1])).sum() < 0.2 * np.abs(np.diff(noisy[:, 1])).sum()
    np.testing.assert_allclose(out[:, 0], 0.4)
    ramp = np.c_[0.1 + 0.01 * np.arange(-4, 25), -0.3 + 0.02 * np.arange(-4, 25)]
    np.testing.assert_allclose(smoothed(ramp[4:], ramp[:4])[:-4], ramp[4:-4], atol=1e-12)


def test_smoothing_drives_to_the_goal_with_less_turning():
    """The same seeded drive round the box: with savitzky-golay it still gets there, turning less per step."""
    goal = np.array([4.0, 0.0])
    turns = {}
    for smoothing in ("none", "savitzky-golay"):
        mppi = Mppi(MppiConfig(smoothing=smoothing), np.random.default_rng(2))
        poses = simulate(mppi, np.array([[0.0, 0.0], goal]), box_field(), goal, steps=400, tol=0.3)
        assert np.hypot(*(poses[-1, :2] - goal)) < 0.3, (smoothing, poses[-1])
        turns[smoothing] = np.abs(np.diff(poses[:, 2])).mean()
    assert turns["savitzky-golay"] < 0.8 * turns["none"], turns
