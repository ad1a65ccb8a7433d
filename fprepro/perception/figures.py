"""Figures of paper III-B: Fig. 4 (local map and waypoint subgraph) and Fig. 5 (outer boundary)."""
from __future__ import annotations

import numpy as np

from fprepro.perception.occupancy import FREE, OCCUPIED
from fprepro.scan import Scan


def draw_local_map(ax, result, axis_length: float = 1.0) -> None:
    """Fig. 4: the flattened egocentric map, its GVD, the waypoint subgraph and the robot's axes (odometry frame)."""
    flat, wp, odom = result.flat, result.waypoints, result.odom
    rows, cols = flat.state.shape
    img = np.full((rows, cols, 3), 0.6)
    img[flat.state == FREE] = 1.0
    img[flat.state == OCCUPIED] = 0.1
    x0, y0 = flat.origin
    extent = (x0, x0 + cols * flat.cell, y0, y0 + rows * flat.cell)
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
    if wp is not None and len(wp):
        gy, gx = np.nonzero(wp.gvd)
        ax.scatter(x0 + (gx + 0.5) * flat.cell, y0 + (gy + 0.5) * flat.cell, s=1, c="tab:orange", lw=0)
        for a, b in wp.graph.edges:
            na, nb = wp.graph.nodes[a], wp.graph.nodes[b]
            ax.plot([na["x"], nb["x"]], [na["y"], nb["y"]], "-", c="tab:blue", lw=1.5)
        xy = wp.node_xy()
        ax.scatter(xy[:, 0], xy[:, 1], s=25, c="tab:blue", zorder=3)
    c, s = np.cos(odom.theta), np.sin(odom.theta)
    ax.arrow(odom.x, odom.y, axis_length * c, axis_length * s, color="red", width=0.05, zorder=4)
    ax.arrow(odom.x, odom.y, -axis_length * s, axis_length * c, color="green", width=0.05, zorder=4)
    ax.set_xlabel("x (m, odometry frame)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def draw_boundaries(ax, cloud, scans: dict[str, Scan], colours=None) -> None:
    """Fig. 5: the cloud projected on the XY plane (by height) with scans drawn as closed outlines (sensor frame)."""
    p = cloud.points
    z = p[:, 2] + cloud.sensor_height
    order = np.argsort(z)
    ax.scatter(p[order, 0], p[order, 1], c=z[order], s=0.3, cmap="viridis", lw=0, vmin=0, vmax=2.6)
    colours = colours or {}
    for name, scan in scans.items():
        q = _closed(scan.points())
        ax.plot(q[:, 0], q[:, 1], lw=1.5, label=name, c=colours.get(name))
    ax.plot(0, 0, "k^", ms=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, sensor frame)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right", fontsize=8)
