"""Small matplotlib helpers shared by every stage's figures (axes in, nothing drawn at import).

An :class:`EvaluatorOverlay` is what the evaluator knows of the world and the floorplan does not draw (the
furniture; the as-built walls where they differ from the drawing), as a mask in floorplan pixels.  The
robot-side figure modules take overlays as an argument and never build them: the evaluator side
(:func:`fprepro.eval.figures.furniture_overlay`) does.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fprepro.errors import FpreproError


@dataclass(frozen=True)
class EvaluatorOverlay:
    """A mask ``(H, W)`` bool in floorplan pixels (x = column, y = row), drawn over the plan with its label."""

    mask: np.ndarray
    label: str
    color: tuple[float, float, float] = (0.55, 0.35, 0.15)     # furniture brown
    alpha: float = 0.6


def draw_overlays(ax, overlays: Sequence[EvaluatorOverlay], shape: tuple[int, int]) -> None:
    """Each overlay's cells in its colour over the plan, and a legend entry for it."""
    for o in overlays:
        if o.mask.shape != tuple(shape):
            raise FpreproError(f"overlay {o.label!r} is {o.mask.shape} pixels, the plan {tuple(shape)}; build it "
                               "on the plan it is drawn over")
        rgba = np.zeros(o.mask.shape + (4,))
        rgba[o.mask] = (*o.color, o.alpha)
        ax.imshow(rgba, interpolation="nearest")
        ax.fill([], [], color=o.color, alpha=o.alpha, label=o.label)


def bare(ax) -> None:
    """No ticks: images and plans, where the axes' numbers say nothing."""
    ax.set_xticks([])
    ax.set_yticks([])


def plan_view(ax, free: np.ndarray, focus: np.ndarray | None = None, margin: float = 40.0,
              overlays: Sequence[EvaluatorOverlay] = ()) -> None:
    """The floorplan's free mask in grey (image rows down) with ``overlays`` over it, zoomed to ``focus``
    points (pixels, x = column) with ``margin`` and kept inside the image; no ticks."""
    ax.imshow(free, cmap="gray", vmin=0, vmax=1.6)
    draw_overlays(ax, overlays, free.shape)
    if focus is not None and len(focus):
        focus = np.asarray(focus, float).reshape(-1, 2)
        lo, hi = focus.min(0) - margin, focus.max(0) + margin
        ax.set_xlim(max(lo[0], 0), min(hi[0], free.shape[1]))
        ax.set_ylim(min(hi[1], free.shape[0]), max(lo[1], 0))
    bare(ax)
