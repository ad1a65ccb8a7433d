"""Figures of paper III-D: Fig. 8 (the two layers, interlayer edges, a planned path) and Fig. 9 (one
augmentation step: nodes added, merged, removed).  Floorplan pixels (x = column, y = row).  ``overlays``:
what the evaluator knows and the plan does not draw (the furniture), :class:`fprepro.plotting.EvaluatorOverlay`
masks built on the evaluator side."""
from __future__ import annotations

import numpy as np

from fprepro.graph.hierarchical import FLOORPLAN, INTERLAYER, WAYPOINT, AugmentResult, HierarchicalGraph
from fprepro.plotting import EvaluatorOverlay, plan_view

STYLE = {FLOORPLAN: dict(color="tab:blue", lw=1.2), WAYPOINT: dict(color="tab:orange", lw=1.6),
         INTERLAYER: dict(color="0.55", lw=0.7, ls="--")}


def _segments(h: HierarchicalGraph, layer: str) -> np.ndarray:
    g = h.graph
    return np.array([[[g.nodes[a]["x"], g.nodes[a]["y"]], [g.nodes[b]["x"], g.nodes[b]["y"]]]
                     for a, b, d in g.edges(data=True) if d["layer"] == layer]).reshape(-1, 2, 2)


def draw_hierarchical(ax, free: np.ndarray, h: HierarchicalGraph, path: list | None = None,
                      focus: np.ndarray | None = None, margin: float = 60.0,
                      overlays: tuple[EvaluatorOverlay, ...] = ()) -> None:
    """Fig. 8: floorplan layer (blue), waypoint layer (orange), interlayer edges (dashed), a node path (red)."""
    from matplotlib.collections import LineCollection   # matplotlib only when drawing
    plan_view(ax, free, focus, margin, overlays)
    for layer in (INTERLAYER, FLOORPLAN, WAYPOINT):
        seg = _segments(h, layer)
        if len(seg):
            ax.add_collection(LineCollection(seg, **STYLE[layer], label=f"{layer} edges"))
    for layer, marker, size in ((FLOORPLAN, "o", 22), (WAYPOINT, "s", 10)):
        _, xy = h.layer_xy(layer)
        if len(xy):
            ax.scatter(*xy.T, s=size, marker=marker, color=STYLE[layer]["color"], zorder=3,
                       label=f"{layer} nodes ({len(xy)})")
    if path:
        xy = np.array([[h.graph.nodes[n]["x"], h.graph.nodes[n]["y"]] for n in path])
        ax.plot(*xy.T, "-", color="tab:red", lw=2.5, zorder=4, label="A* path on H")
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)


def draw_augmentation(ax, free: np.ndarray, before: HierarchicalGraph, after: HierarchicalGraph,
                      result: AugmentResult, subgraph_px: np.ndarray, margin: float = 50.0,
                      overlays: tuple[EvaluatorOverlay, ...] = ()) -> None:
    """Fig. 9: the subgraph in the floorplan frame (+), and the waypoint nodes added, merged, removed."""
    _, old = before.layer_xy(WAYPOINT)
    plan_view(ax, free, np.vstack([subgraph_px, old]) if len(old) else subgraph_px, margin, overlays)
    if len(old):
        ax.scatter(*old.T, s=14, marker="s", color="0.6", label=f"waypoint nodes before ({len(old)})")
    ax.scatter(*subgraph_px.T, s=30, marker="+", color="tab:purple", label=f"subgraph nodes ({len(subgraph_px)})")
    for ids, colour, label, graph in ((result.added, "tab:green", "added", after),
                                      (result.merged, "gold", "merged", after),
                                      (result.removed, "tab:red", "removed", before)):
        xy = np.array([[graph.graph.nodes[n]["x"], graph.graph.nodes[n]["y"]] for n in ids
                       if n in graph.graph]).reshape(-1, 2)
        if len(xy):
            ax.scatter(*xy.T, s=40, marker="s", facecolors="none", edgecolors=colour, linewidths=2,
                       label=f"{label} ({len(xy)})", zorder=4)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)
