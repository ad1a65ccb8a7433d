"""``localize --tum FILE`` writes the pair evo reads (issue 19): the estimate and, beside it, the evaluator's truth;
the same run checks the command's JSON contract (its bad input: tests/test_localization_replay.py)."""
import json

import numpy as np

from fprepro.commands.localize import truth_tum_path
from helpers import run_cli


def _tum_rows(path) -> np.ndarray:
    rows = [line.split() for line in path.read_text().splitlines() if line and not line.startswith("#")]
    assert rows and all(len(r) == 8 for r in rows), path
    return np.array(rows, dtype=float)


def _evo_ape_translation_rmse(truth: np.ndarray, est: np.ndarray) -> float:
    """evo_ape tum TRUTH EST (no -a, no -s, translation part): RMSE of ||trans(Q_i^-1 P_i)|| = ||R_q^T (t_p - t_q)||,
    from the files' own quaternions, written here apart from the kit's fprepro.eval.trajectory."""
    x, y, z, w = truth[:, 4], truth[:, 5], truth[:, 6], truth[:, 7]
    rot = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                    np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                    np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)
    d = np.einsum("nji,nj->ni", rot, est[:, 1:4] - truth[:, 1:4])
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def test_localize_tum_writes_the_truth_beside_it_and_its_ate_is_the_kits(tmp_path):
    tum = tmp_path / "amcl.tum"
    p = run_cli("localize", "--scene", "hm3d_9", "--method", "amcl", "--scale", "0.5", "--json", "--tum", tum)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    for key in ("method", "frames", "route_m", "ate_m", "rpe_m", "final_error_m", "scale_estimate", "scale_true"):
        assert key in out, key
    assert out["method"] == "amcl" and abs(out["scale_estimate"] - 0.5 * out["scale_true"]) < 1e-9
    truth_file = truth_tum_path(tum)
    assert truth_file == tmp_path / "amcl.tum.truth.tum" and truth_file.is_file()
    est, truth = _tum_rows(tum), _tum_rows(truth_file)
    assert len(est) == len(truth) == out["frames"]
    assert np.array_equal(est[:, 0], truth[:, 0]), "the estimate and the truth share every timestamp"
    assert not np.allclose(est[:, 1:3], truth[:, 1:3]), "the truth file is not a copy of the estimate"
    # the kit rounds ate_m to 1e-4 m
    assert abs(_evo_ape_translation_rmse(truth, est) - out["ate_m"]) <= 1e-4, out["ate_m"]
