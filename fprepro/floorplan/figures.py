"""Figures of the Floorplan Interpreter (paper Fig. 2 and Fig. 3)."""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from fprepro.floorplan.interpreter import Interpretation


def draw_ftg(ax, result: Interpretation, gvd: bool = True, labels: bool = False):
    """The plan, its GVD (red) and the FTG (nodes green, edges blue), like Fig. 2(b)."""
    ax.imshow(result.floorplan.image(), cmap="gray", interpolation="nearest")
    if gvd:
        rr, cc = np.nonzero(result.ftg.gvd)
        ax.plot(cc + 0.5, rr + 0.5, ",", color="red")
    g = result.graph
    for u, v, d in g.edges(data=True):
        p = np.array(d["polyline"]) if d["polyline"] else np.array([[g.nodes[u]["x"], g.nodes[u]["y"]],
                                                                     [g.nodes[v]["x"], g.nodes[v]["y"]]])
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:blue", lw=1)
    xy = result.ftg.node_xy()
    if len(xy):
        ax.plot(xy[:, 0], xy[:, 1], "o", color="tab:green", ms=4)
    if labels:
        for n, (x, y) in zip(g.nodes, xy):
            ax.annotate(str(n), (x, y), fontsize=6, color="darkgreen")
    ax.set_axis_off()
    return ax


def save_ftg_figure(result: Interpretation, path) -> None:
    h, w = result.floorplan.shape
    fig, ax = plt.subplots(figsize=(8, 8 * h / w), dpi=100)
    draw_ftg(ax, result)
    ax.set_title(f"{result.floorplan.name}: GVD and FTG ({result.graph.number_of_nodes()} nodes)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def draw_scan_pattern(ax, result: Interpretation, node, every: int = 4):
    """Beams of the virtual scan at ``node`` over the plan (Fig. 3a)."""
    xy = result.ftg.node_xy()
    i = list(result.graph.nodes).index(node)
    r = result.ranges[i]
    a = 2 * np.pi * np.arange(r.size) / r.size
    ends = xy[i] + np.stack([r * np.cos(a), r * np.sin(a)], 1)
    for e in ends[::every]:
        ax.plot([xy[i, 0], e[0]], [xy[i, 1], e[1]], "-", color="tab:blue", lw=0.4)
    ax.plot(*xy[i], "o", color="red", ms=5)
    return ax
