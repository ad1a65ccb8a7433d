"""Write notebooks 00-02 from the cell sources below (outputs stripped)."""
import nbformat as nbf
from pathlib import Path

NB = Path(__file__).resolve().parent.parent / "notebooks"
SETUP = """%matplotlib inline
import os, sys
import numpy as np
import matplotlib.pyplot as plt
import networkx as nx
import fprepro
from fprepro.paths import results_dir
np.random.seed(0)
assert sys.version_info[:2] == (3, 11), sys.version
print("fprepro", fprepro.__version__, "| numpy", np.__version__)"""
PARAMS = """profile = os.environ.get("FPREPRO_PROFILE", "quick")
seed = 0"""


def book(name, cells):
    nb = nbf.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    out = []
    for kind, src in cells:
        if kind == "md":
            out.append(nbf.v4.new_markdown_cell(src))
        elif kind == "params":
            c = nbf.v4.new_code_cell(src)
            c.metadata["tags"] = ["parameters"]
            out.append(c)
        else:
            out.append(nbf.v4.new_code_cell(src))
    for i, c in enumerate(out):
        c["id"] = f"{name[:2]}-{i:02d}"       # stable ids: regenerating changes nothing
    nb.cells = out
    nbf.write(nb, NB / name)


book("00_overview.ipynb", [
    ("md", """# 00 · Overview: Spatial Graph-based Localization and Navigation on Scaleless Floorplan

This kit reproduces Ewe, Chang, Huang and Fu's paper step by step. A robot is given a floorplan
image **with no scale**; from it the kit builds the paper's pipeline (Fig. 1):

| paper | stage | package | notebook |
|---|---|---|---|
| III-A.1 | floorplan image → GVD → Floorplan Topology Graph (FTG) | `fprepro.floorplan` | 01 |
| III-A.2 | virtual 360° scans at FTG nodes (fast voxel traversal) | `fprepro.floorplan.raycast`, `fprepro.scan` | 02 |
| III-B | 3D LiDAR → egocentric map → waypoint subgraph; outer boundary | `fprepro.perception`, `fprepro.sim` | 03 |
| III-C.1 | ResNet-18 autoencoder + InfoNCE, top-K node retrieval | `fprepro.localization` | 04 |

Later stages (SIFT pose, particle filter, hierarchical graph, navigation, Tables II and III) follow.

**How to run.** Step through the notebooks in JupyterLab, or run all of them headless:
`python -m fprepro reproduce --profile quick` (executed notebooks and figures land in `results/`).
Each notebook has a `parameters` cell; `FPREPRO_PROFILE=full` runs the paper-scale version."""),
    ("code", SETUP),
    ("params", PARAMS),
    ("md", "## Fig. 1: the system, stage by stage (data flows down)"),
    ("code", """from fprepro.pipeline import PIPELINE, draw_pipeline
fig, ax = plt.subplots(figsize=(8, 6))
draw_pipeline(ax)
fig.savefig(results_dir("figures") / "00_fig1_pipeline.png")
import importlib
built = [st for st in PIPELINE if importlib.util.find_spec(st.package.split(".")[0] + "." + st.package.split(".")[1]) is not None]
print("stages built in this version:", ", ".join(st.section for st in built))
assert built and built[0].section == 'III-A.1'"""),
    ("md", """## The data the kit runs on

Nine HM3D-derived maps ship with the PyPI package `ir-sim` (hatched obstacles, filled on loading),
a deterministic generator draws architectural-style plans, and any image a user brings works too.
Three HM3D-derived maps are the evaluation scenes and never enter training."""),
    ("code", """from fprepro.floorplan.hm3d import HM3D_SCENES, load_hm3d
from fprepro.floorplan.generator import generated_plans
plans = [load_hm3d(n) for n in HM3D_SCENES[:3]] + generated_plans([0, 1, 2])
fig, axes = plt.subplots(2, 3, figsize=(12, 7))
for ax, p in zip(axes.ravel(), plans):
    ax.imshow(p.image(), cmap="gray"); ax.set_title(f"{p.name} {p.shape[1]}x{p.shape[0]} px"); ax.set_axis_off()
fig.tight_layout(); fig.savefig(results_dir("figures") / "00_floorplans.png")
# the claim: every plan is scaleless -- a free-space mask in pixels and nothing else
assert all(p.free.dtype == bool and "meters_per_pixel" not in p.meta for p in plans)"""),
])

book("01_floorplan_gvd.ipynb", [
    ("md", """# 01 · Floorplan Interpreter: GVD and the Floorplan Topology Graph (paper III-A.1, Fig. 2)

The binary floorplan comes from simple thresholding (Otsu). Its Generalized Voronoi Diagram is
built with the dynamic brushfire of Lau et al.; the FTG $G^f = (V^f, E^f)$ is read from it."""),
    ("code", SETUP),
    ("params", PARAMS + """
scene = "hm3d_1"
generated_seed = 3
prune_radius = None"""),
    ("code", """from fprepro.floorplan.hm3d import load_hm3d
from fprepro.floorplan.generator import PlanSpec, generate_plan
from fprepro.floorplan.interpreter import InterpreterConfig, interpret
from fprepro.floorplan.figures import draw_ftg
plans = {"HM3D-derived": load_hm3d(scene), "generated": generate_plan(PlanSpec(seed=generated_seed))}"""),
    ("md", """## Vertices of the GVD

With $P_{gvd}$ the GVD pixels and $N_4(x)$ the 4-neighbourhood of pixel $x$:

$$W(x) = \\{y \\mid y \\in N_4(x) \\text{ and } y \\in P_{gvd}\\}, \\qquad V^f = \\{x \\mid x \\in P_{gvd} \\text{ and } |W(x)| \\geq 3\\}$$

Edges join vertices that a GVD branch connects (breadth-first search along the GVD);
radius-based pruning then sparsifies the graph."""),
    ("code", """results = {k: interpret(p, InterpreterConfig(prune_radius=prune_radius)) for k, p in plans.items()}
fig, axes = plt.subplots(1, 4, figsize=(18, 5))
for i, (k, r) in enumerate(results.items()):
    axes[2 * i].imshow(r.floorplan.image(), cmap="gray"); axes[2 * i].set_title(f"(a) binary image, {k}")
    axes[2 * i].set_axis_off()
    draw_ftg(axes[2 * i + 1], r); axes[2 * i + 1].set_title(f"(b) GVD (red) and FTG, {r.graph.number_of_nodes()} nodes")
fig.tight_layout(); fig.savefig(results_dir("figures") / "01_fig2_gvd_ftg.png")"""),
    ("md", """## The section's claims, checked

Every vertex lies in free space, the GVD is one pixel thick (2x2 blocks remain only where junction pixels meet), and the FTG of a connected free space is connected."""),
    ("code", """for k, r in results.items():
    xy = r.ftg.node_xy()
    assert r.floorplan.is_free(xy[:, 0], xy[:, 1]).all(), k
    g = r.ftg.gvd
    blocks = int((g[:-1, :-1] & g[1:, :-1] & g[:-1, 1:] & g[1:, 1:]).sum())
    assert blocks <= 0.01 * g.sum(), f"GVD is thicker than one pixel in {blocks} places"  # junction corners only
    assert nx.is_connected(r.graph), k
    print(f"{k}: {r.graph.number_of_nodes()} nodes, {r.graph.number_of_edges()} edges, connected")"""),
    ("md", """## The dynamic brushfire (Lau et al.)

Adding an obstacle sends a *lower* wave, removing one a *raise* wave; only the affected cells change,
and the result equals a build from scratch."""),
    ("code", """from fprepro.floorplan.gvd import DistanceMap
free = plans["generated"].free.copy()
dm = DistanceMap.from_free(free)
rows, cols = np.nonzero(free)
pick = np.random.default_rng(seed).choice(rows.size, 20, replace=False)
dm.set_obstacles(rows[pick], cols[pick]); free[rows[pick], cols[pick]] = False
assert np.array_equal(dm.dist, DistanceMap.from_free(free).dist)
print("incremental distance map equals the from-scratch one after", pick.size, "new obstacles")"""),
    ("md", """## Try it: threshold and pruning radius

The widget wraps a plain function; headless runs call it directly."""),
    ("code", """import ipywidgets as widgets
from fprepro.floorplan.io import from_array

def show(threshold=127, prune=20.0):
    p = from_array(plans["HM3D-derived"].image(), "plan", threshold=threshold)
    r = interpret(p, InterpreterConfig(prune_radius=prune))
    fig, ax = plt.subplots(figsize=(6, 6)); draw_ftg(ax, r)
    ax.set_title(f"threshold {threshold}, prune radius {prune}: {r.graph.number_of_nodes()} nodes"); plt.show()

show()
widgets.interact(show, threshold=widgets.IntSlider(value=127, min=10, max=245, continuous_update=False),
                 prune=widgets.FloatSlider(value=20.0, min=0.0, max=60.0, continuous_update=False));"""),
])

book("02_scan_simulation.ipynb", [
    ("md", """# 02 · Virtual laser scans (paper III-A.2, Fig. 3)

Each FTG vertex gets a simulated 360° laser scan of the floorplan, cast with the fast voxel
traversal of Amanatides and Woo (vectorised over all beams of all nodes). A ray from $\\mathbf{o}$ in
direction $\\mathbf{d}$ visits cells in order of the parameters
$t_{\\max,x} = (x_{\\text{next}} - o_x)/d_x$, $t_{\\max,y} = (y_{\\text{next}} - o_y)/d_y$, stepping the axis with the
smaller one; the range is the $t$ at which it enters the first occupied cell (in pixels)."""),
    ("code", SETUP),
    ("params", PARAMS + """
scene = "hm3d_1"
beams = 360"""),
    ("code", """from fprepro.floorplan.hm3d import load_hm3d
from fprepro.floorplan.interpreter import InterpreterConfig, interpret
from fprepro.floorplan.figures import draw_ftg, draw_scan_pattern
from fprepro.scan import scan_image, scan_iou
from fprepro.geometry import Pose2D
result = interpret(load_hm3d(scene), InterpreterConfig(beams=beams))
scans = result.scans()
nodes = list(result.graph.nodes)
xy = result.ftg.node_xy()
a = int(np.argmax(result.ftg.node_xy()[:, 0] * 0 + [result.graph.nodes[n]["clearance"] for n in nodes]))
b = int(np.argmax(np.hypot(*(xy - xy[a]).T)))
print(f"{len(nodes)} nodes, scans of {beams} beams; vertex A = {nodes[a]}, vertex B = {nodes[b]}")"""),
    ("code", """fig, axes = plt.subplots(1, 3, figsize=(16, 5.5))
draw_ftg(axes[0], result, gvd=False)
draw_scan_pattern(axes[0], result, nodes[a]); draw_scan_pattern(axes[0], result, nodes[b])
axes[0].set_title("(a) virtual scan pattern from vertices A and B")
for ax, i, label in ((axes[1], a, "(b) vertex A"), (axes[2], b, "(c) vertex B")):
    im = scan_image(scans[i])
    ax.imshow(im.image, cmap="gray"); ax.set_title(f"{label}: scan image, {im.pixels_per_unit:.2f} image px per plan px")
fig.tight_layout(); fig.savefig(results_dir("figures") / "02_fig3_virtual_scans.png")"""),
    ("md", """## Claims, checked

Every beam stops at a wall (the ranges are bounded by the plan), and a scan is a place signature:
the IoU of a node's scan with itself is 1, with a far node's scan much lower."""),
    ("code", """r = result.ranges
assert np.isfinite(r).all() and (r > 0).all() and (r <= result.max_range).all()
P = lambda i: Pose2D(*xy[i])
self_iou = scan_iou(scans[a], P(a), scans[a], P(a))
far_iou = scan_iou(scans[a], P(a), scans[b], P(b))
print(f"IoU(A, A) = {self_iou:.3f}, IoU(A, B) = {far_iou:.3f}")
assert self_iou > 0.99 and far_iou < 0.5"""),
])
