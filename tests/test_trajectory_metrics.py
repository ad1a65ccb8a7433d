"""Known-answer tests of the trajectory metrics (ATE, RPE) and TUM files (paper IV-B.2, Table II)."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.eval.trajectory import (ate_rmse, position_errors, read_tum, relative_pose_errors, rpe_rmse,
                                     write_tum)

H = np.pi / 2
TRUTH = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, H], [2.0, 1.0, H]])
EST = np.array([[0.0, 0.0, 0.0], [1.0, 0.3, 0.0], [2.4, 0.0, H], [2.0, 1.0, H]])


def test_ate_by_hand():
    # position errors 0, 0.3, 0.4, 0 -> sqrt((0 + 0.09 + 0.16 + 0) / 4) = sqrt(0.0625) = 0.25
    assert np.allclose(position_errors(EST, TRUTH), [0.0, 0.3, 0.4, 0.0])
    assert ate_rmse(EST, TRUTH) == pytest.approx(0.25, abs=1e-12)
    assert ate_rmse(EST[:, :2], TRUTH) == pytest.approx(0.25, abs=1e-12)   # (n, 2) positions work too


def test_rpe_by_hand_delta_1():
    # truth motions Q_i^-1 Q_i+1: (1, 0, 0), (1, 0, pi/2), (1, 0, 0)
    # estimate motions P_i^-1 P_i+1: (1, 0.3, 0), (1.4, -0.3, pi/2), (1, 0.4, 0)
    # E_i translation = R(-theta_Qmotion) (t_P - t_Q): (0, 0.3) | R(-pi/2)(0.4, -0.3) = (-0.3, -0.4) | (0, 0.4)
    # norms 0.3, 0.5, 0.4 -> sqrt((0.09 + 0.25 + 0.16) / 3) = sqrt(1/6) = 0.4082483
    assert np.allclose(relative_pose_errors(EST, TRUTH, 1), [0.3, 0.5, 0.4])
    assert rpe_rmse(EST, TRUTH) == pytest.approx(np.sqrt(1 / 6), abs=1e-12)


def test_rpe_by_hand_delta_2():
    # truth: Q0^-1 Q2 = (2, 0, pi/2), Q1^-1 Q3 = (1, 1, pi/2); estimate: (2.4, 0, pi/2), (1, 0.7, pi/2)
    # E: R(-pi/2)(0.4, 0) = (0, -0.4), R(-pi/2)(0, -0.3) = (-0.3, 0) -> sqrt((0.16 + 0.09) / 2) = 0.3535534
    assert np.allclose(relative_pose_errors(EST, TRUTH, 2), [0.4, 0.3])
    assert rpe_rmse(EST, TRUTH, delta=2) == pytest.approx(np.sqrt(0.125), abs=1e-12)


def test_rigid_offset_has_zero_rpe_but_not_zero_ate():
    rng = np.random.default_rng(4)
    truth = np.cumsum(rng.normal(0, 0.3, (30, 3)), axis=0)
    ox, oy, oth = 1.5, -2.0, 0.7                      # T ∘ Q_i: a constant offset composed on the left
    c, s = np.cos(oth), np.sin(oth)
    est = np.column_stack([ox + c * truth[:, 0] - s * truth[:, 1], oy + s * truth[:, 0] + c * truth[:, 1],
                           truth[:, 2] + oth])
    for delta in (1, 3, 29):
        assert rpe_rmse(est, truth, delta) == pytest.approx(0.0, abs=1e-9)
    assert ate_rmse(est, truth) > 0.5
    assert ate_rmse(truth, truth) == 0.0


def test_tum_round_trip_and_yaw_quaternion(tmp_path):
    stamps = np.array([0.0, 0.1, 0.25])
    poses = np.array([[1.0, 2.0, np.pi / 2], [-3.5, 0.25, -2.0], [0.0, 0.0, 3.0]])
    path = write_tum(tmp_path / "sub" / "est.tum", stamps, poses)
    rows = [line.split() for line in path.read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == 3 and all(len(r) == 8 for r in rows)
    t, tx, ty, tz, qx, qy, qz, qw = map(float, rows[0])
    assert (t, tx, ty, tz) == (0.0, 1.0, 2.0, 0.0)
    assert np.allclose([qx, qy, qz, qw], [0.0, 0.0, 0.7071068, 0.7071068], atol=1e-7)
    s2, p2 = read_tum(path)
    assert np.allclose(s2, stamps, atol=1e-9)
    assert np.allclose(p2, poses, atol=1e-8)
    assert [p.name for p in path.parent.iterdir()] == ["est.tum"]      # no temp file left behind


@pytest.mark.parametrize("call", [
    lambda: ate_rmse(np.zeros((3, 3)), np.zeros((4, 3))),
    lambda: ate_rmse(np.zeros((3, 4)), np.zeros((3, 4))),
    lambda: ate_rmse(np.zeros((0, 2)), np.zeros((0, 2))),
    lambda: rpe_rmse(np.zeros((3, 2)), np.zeros((3, 2))),
    lambda: rpe_rmse(np.zeros((3, 3)), np.zeros((3, 3)), delta=3),
    lambda: rpe_rmse(np.zeros((3, 3)), np.zeros((3, 3)), delta=0),
    lambda: write_tum("/tmp/never.tum", np.zeros(2), np.zeros((3, 3))),
])
def test_bad_shapes_are_refused(call):
    with pytest.raises(FpreproError):
        call()


def test_bad_tum_files_are_refused(tmp_path):
    with pytest.raises(FpreproError):
        read_tum(tmp_path / "missing.tum")
    bad = tmp_path / "bad.tum"
    bad.write_text("0 1 2 3\n")
    with pytest.raises(FpreproError, match="8 numbers"):
        read_tum(bad)
