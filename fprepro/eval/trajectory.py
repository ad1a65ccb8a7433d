"""Trajectory metrics of Table II (paper IV-B.2): ATE and RPE, and TUM trajectory files.

Definitions are evo's (M. Grupp, *evo: Python package for the evaluation of
odometry and SLAM*, 2017; Sturm et al., IROS 2012), for planar SE(2) poses
``(x, y, theta)`` in metres and radians, estimate ``P_i`` and truth ``Q_i``
stamped alike (row ``i`` of both is the same instant):

- **ATE** (absolute trajectory error, translation part): the RMSE over ``i`` of
  ``|| trans(Q_i^-1 P_i) || = || t(P_i) - t(Q_i) ||``.
- **RPE** (relative pose error, translation part, ``delta`` steps): the RMSE
  over ``i`` of ``|| trans(E_i) ||`` with
  ``E_i = (Q_i^-1 Q_{i+delta})^-1 (P_i^-1 P_{i+delta})``.

**No alignment** (evo's ``-a``/``-s`` are off): the floorplan frame is the
reference frame, both trajectories are already in it (converted to metres with
the true scale by the evaluator), so aligning would hide exactly the global
error the paper measures.  A rigid offset of the whole estimate therefore
shows in ATE but not in RPE.

TUM format (one pose a line, ``#`` comments): ``timestamp tx ty tz qx qy qz qw``;
here ``tz = 0`` and the quaternion is the yaw's, ``(0, 0, sin(theta/2), cos(theta/2))``.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import wrap_angle


def _poses(a, name: str, cols: tuple[int, ...]) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] not in cols or p.shape[0] == 0:
        want = " or ".join(f"(n, {c})" for c in cols)
        raise FpreproError(f"{name} must be a non-empty {want} array of poses, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise FpreproError(f"{name} holds NaN or infinite values")
    return p


def _pair(est, truth, cols: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    p, q = _poses(est, "the estimate", cols), _poses(truth, "the ground truth", cols)
    if p.shape[0] != q.shape[0]:
        raise FpreproError(f"the estimate has {p.shape[0]} poses and the ground truth {q.shape[0]}; "
                           "associate them by timestamp first")
    return p, q


def position_errors(est, truth) -> np.ndarray:
    """``|| t(P_i) - t(Q_i) ||`` (metres) for ``(n, 2|3)`` estimate and truth."""
    p, q = _pair(est, truth, (2, 3))
    return np.hypot(p[:, 0] - q[:, 0], p[:, 1] - q[:, 1])


def ate_rmse(est, truth) -> float:
    """Absolute trajectory error: RMSE of the position error (metres), no alignment."""
    return float(np.sqrt(np.mean(position_errors(est, truth) ** 2)))


def relative_motion(poses: np.ndarray, delta: int) -> np.ndarray:
    """``X_i^-1 X_{i+delta}`` for SE(2) poses ``(n, 3)``: ``(n - delta, 3)`` rows ``(x, y, theta)``."""
    a, b = poses[:-delta], poses[delta:]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[:, 2] - a[:, 2])], axis=1)


def relative_pose_errors(est, truth, delta: int = 1) -> np.ndarray:
    """``|| trans((Q_i^-1 Q_{i+delta})^-1 (P_i^-1 P_{i+delta})) ||`` (metres), ``(n - delta,)``."""
    p, q = _pair(est, truth, (3,))
    if isinstance(delta, bool) or int(delta) != delta or delta < 1:
        raise FpreproError(f"RPE delta must be a positive whole number of poses, got {delta!r}")
    delta = int(delta)
    if p.shape[0] <= delta:
        raise FpreproError(f"RPE with delta={delta} needs more than {delta} poses, got {p.shape[0]}")
    mp, mq = relative_motion(p, delta), relative_motion(q, delta)
    # (mq)^-1 mp, translation part: R(-theta_q) (t_p - t_q)
    c, s = np.cos(mq[:, 2]), np.sin(mq[:, 2])
    dx, dy = mp[:, 0] - mq[:, 0], mp[:, 1] - mq[:, 1]
    return np.hypot(c * dx + s * dy, -s * dx + c * dy)


def rpe_rmse(est, truth, delta: int = 1) -> float:
    """Relative pose error (translation, metres): RMSE over all pose pairs ``delta`` apart."""
    return float(np.sqrt(np.mean(relative_pose_errors(est, truth, delta) ** 2)))


# ---------------------------------------------------------------------------- TUM files

def write_tum(path, stamps, poses) -> Path:
    """Write ``timestamp tx ty tz qx qy qz qw`` lines (``tz = 0``, yaw quaternion) atomically."""
    t = np.asarray(stamps, dtype=float)
    p = _poses(poses, "the poses", (3,))
    if t.shape != (p.shape[0],):
        raise FpreproError(f"write_tum needs one timestamp per pose: {t.shape} stamps for {p.shape[0]} poses")
    half = p[:, 2] / 2.0
    rows = np.column_stack([t, p[:, 0], p[:, 1], np.zeros_like(t), np.zeros_like(t), np.zeros_like(t),
                            np.sin(half), np.cos(half)])
    text = "# timestamp tx ty tz qx qy qz qw\n" + "".join(" ".join(f"{v:.9f}" for v in r) + "\n" for r in rows)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_tum(path) -> tuple[np.ndarray, np.ndarray]:
    """``(stamps (n,), poses (n, 3))`` from a TUM file; yaw from the quaternion, z ignored."""
    path = Path(path)
    if not path.is_file():
        raise FpreproError(f"no TUM trajectory file at {path}")
    rows = []
    for no, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            vals = [float(v) for v in line.replace(",", " ").split()]
        except ValueError:
            vals = []
        if len(vals) != 8:
            raise FpreproError(f"{path}:{no}: a TUM line needs 8 numbers "
                               f"(timestamp tx ty tz qx qy qz qw), got {line[:60]!r}")
        rows.append(vals)
    if not rows:
        raise FpreproError(f"{path} holds no poses")
    a = np.array(rows)
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return a[:, 0], np.column_stack([a[:, 1], a[:, 2], yaw])
