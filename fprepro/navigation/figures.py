"""Figures of paper III-E / IV-C: MPPI rollouts around an obstacle, episode trajectories over the plan, a
replanning event.  ``overlays``: what the evaluator knows and the plan does not draw (the furniture), as
:class:`fprepro.plotting.EvaluatorOverlay` masks in floorplan pixels, built on the evaluator side."""
from __future__ import annotations

import numpy as np

from fprepro.navigation.mppi import Mppi, ObstacleField
from fprepro.plotting import EvaluatorOverlay, plan_view


def draw_rollouts(ax, mppi: Mppi, field: ObstacleField, path: np.ndarray, trajectory: np.ndarray) -> None:
    """The last call's sampled rollouts, darker for higher weight, over the obstacle grid (metres)."""
    h, w = field.occupied.shape
    x0, y0 = field.origin
    ax.imshow(~field.occupied, cmap="gray", origin="lower", vmin=0, vmax=1.3,
              extent=(x0, x0 + w * field.cell, y0, y0 + h * field.cell))
    order = np.argsort(mppi.last_weights)
    wmax = float(mppi.last_weights.max()) or 1.0
    for k in order[-120:]:
        a = float(0.1 + 0.9 * mppi.last_weights[k] / wmax)
        ax.plot(*mppi.last_rollouts[k, :, :2].T, "-", color=(0.1, 0.3, 0.8, a), lw=0.8)
    ax.plot(*path.T, "--", color="tab:red", lw=1.5, label="global path")
    ax.plot(*trajectory[:, :2].T, "-", color="tab:green", lw=2.5, label="driven")
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=8)


def draw_episodes(ax, free: np.ndarray, trajectories: dict[str, np.ndarray], start_px, goal_px,
                  margin: float = 60.0, overlays: tuple[EvaluatorOverlay, ...] = ()) -> None:
    """Each method's driven trajectory (floorplan pixels) from start (circle) to goal (star)."""
    ends = np.array([start_px, goal_px], float)
    plan_view(ax, free, np.vstack([ends] + [xy for xy in trajectories.values() if len(xy)]), margin, overlays)
    for label, xy in trajectories.items():
        if len(xy):
            ax.plot(*xy.T, "-", lw=1.8, label=label)
    ax.plot(*start_px, "ko", ms=8)
    ax.plot(*goal_px, "k*", ms=14)
    ax.legend(loc="upper left", fontsize=8)


def _path_change(a: np.ndarray, b: np.ndarray) -> float:
    """How far apart two polylines are (px): the largest distance of ``b``'s points to ``a``'s."""
    return float(np.max(np.min(np.hypot(*(b[:, None, :] - a[None, :, :]).transpose(2, 0, 1)), axis=1)))


def biggest_replan(replans: list) -> int | None:
    """The index of the replan (``(t, path_px)`` list) whose path differs most from the one before it."""
    if len(replans) < 2:
        return None
    change = [_path_change(replans[i - 1][1], replans[i][1]) for i in range(1, len(replans))]
    return 1 + int(np.argmax(change))


def draw_replanning(ax, free: np.ndarray, trajectory_px: np.ndarray, replans: list, i: int,
                    margin: float = 60.0, overlays: tuple[EvaluatorOverlay, ...] = ()) -> None:
    """Replan ``i``: the path before (dashed) and after (solid), and where the robot was (floorplan px)."""
    (t0, before), (t1, after) = replans[i - 1], replans[i]
    plan_view(ax, free, np.vstack([before, after, trajectory_px]), margin, overlays)
    ax.plot(*trajectory_px.T, "-", color="0.4", lw=1.2, label="driven")
    ax.plot(*before.T, "--", color="tab:orange", lw=2, label=f"plan at t = {t0:.1f} s")
    ax.plot(*after.T, "-", color="tab:blue", lw=2, label=f"replanned at t = {t1:.1f} s")
    ax.plot(*after[0], "ko", ms=7)
    ax.legend(loc="upper left", fontsize=8)
