"""Small matplotlib helpers shared by every stage's figures (axes in, nothing drawn at import)."""
from __future__ import annotations

import numpy as np


def bare(ax) -> None:
    """No ticks: images and plans, where the axes' numbers say nothing."""
    ax.set_xticks([])
    ax.set_yticks([])


def plan_view(ax, free: np.ndarray, focus: np.ndarray | None = None, margin: float = 40.0) -> None:
    """The floorplan's free mask in grey (image rows down), zoomed to ``focus`` points (pixels, x = column)
    with ``margin`` and kept inside the image; no ticks."""
    ax.imshow(free, cmap="gray", vmin=0, vmax=1.6)
    if focus is not None and len(focus):
        focus = np.asarray(focus, float).reshape(-1, 2)
        lo, hi = focus.min(0) - margin, focus.max(0) + margin
        ax.set_xlim(max(lo[0], 0), min(hi[0], free.shape[1]))
        ax.set_ylim(min(hi[1], free.shape[0]), max(lo[1], 0))
    bare(ax)
