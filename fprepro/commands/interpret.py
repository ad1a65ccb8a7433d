"""``python -m fprepro interpret``: the Floorplan Interpreter on any image (III-A)."""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import cv2
import networkx as nx
import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.interpreter import InterpreterConfig, interpret
from fprepro.floorplan.sources import SOURCE_HELP, add_reader_argument, open_floorplan, reader_source
from fprepro.floorplan.wall_respect import WallRespect, wall_respect


def add_commands(sub) -> None:
    p = sub.add_parser("interpret", help="floorplan image -> GVD, FTG and virtual scans (paper III-A)",
                       description="Build the Floorplan Topology Graph of a floorplan image and a 360-degree "
                                   "virtual scan at each node. Writes DIR/graph.json (networkx node-link JSON, "
                                   "nodes with x, y in pixels, x = column, y = row; edges with length in pixels; for an image file, "
                                   "graph.wall_respect: edges, crossing, crossing_share, kernel_px), "
                                   "DIR/graph.png (GVD and FTG over the plan) and DIR/scans.npz.")
    p.add_argument("image", help=SOURCE_HELP)
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write graph.json, graph.png, scans.npz")
    p.add_argument("--threshold", type=float, default=None, metavar="T",
                   help="grey level 0-255 above which a pixel is free (default: Otsu's threshold)")
    p.add_argument("--no-cleanup", dest="cleanup", action="store_false",
                   help="read an image file as it is (default: remove text, dimension lines and door leaves, fill "
                        "fixtures and hatching; fprepro.floorplan.cleanup)")
    add_reader_argument(p)
    p.add_argument("--prune-radius", type=float, default=None, metavar="R",
                   help="merge FTG vertices closer than R pixels (default: 3%% of the larger image side)")
    p.add_argument("--beams", type=int, default=360, metavar="N", help="beams per virtual scan (default 360)")
    p.set_defaults(func=run_interpret)


OUTPUTS = ("graph.json", "scans.npz", "graph.png")


def _write_outputs(result, folder: Path, respect: WallRespect | None) -> None:
    data = nx.node_link_data(result.graph, edges="edges")
    if respect is not None:                   # graph.json's "graph": the wall respect of the FTG
        data["graph"] = {**data.get("graph", {}), "wall_respect": {
            "edges": respect.edges, "crossing": respect.crossing,
            "crossing_share": round(respect.crossing_share, 4), "kernel_px": respect.kernel_px}}
    (folder / "graph.json").write_text(json.dumps(data))
    np.savez_compressed(folder / "scans.npz", ranges=result.ranges.astype(np.float32),
                        nodes=np.array(list(result.graph.nodes)), xy=result.ftg.node_xy(),
                        max_range=result.max_range, unit="px")
    from fprepro.floorplan.figures import save_ftg_figure   # matplotlib: only when a figure is drawn, not for --help
    save_ftg_figure(result, folder / "graph.png")


def run_interpret(args) -> int:
    if args.beams < 8:
        raise FpreproError(f"--beams must be at least 8, got {args.beams}")
    plan = open_floorplan(reader_source(args.image, args.cleanup, args.reader), args.threshold)
    result = interpret(plan, InterpreterConfig(prune_radius=args.prune_radius, beams=args.beams))
    if result.graph.number_of_nodes() == 0:
        raise FpreproError(f"{args.image}: the plan gave no FTG nodes; check the image or --threshold")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".interpret-", dir=out))
    except OSError as err:
        raise FpreproError(f"{out}: cannot write the output folder ({err.strerror})")
    g = result.graph
    w = wall_respect(cv2.imread(args.image, cv2.IMREAD_COLOR), g) if Path(args.image).is_file() else None
    try:
        _write_outputs(result, staging, w)
        for name in OUTPUTS:                      # all three appear together, or none
            os.replace(staging / name, out / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    respect = "" if w is None else \
        f", {w.crossing}/{w.edges} edges ({100 * w.crossing_share:.1f} %) through the drawing's walls"
    print(f"{plan.name}: {plan.shape[1]}x{plan.shape[0]} px, GVD {int(result.ftg.gvd.sum())} px, "
          f"FTG {g.number_of_nodes()} nodes, {g.number_of_edges()} edges, "
          f"{nx.number_connected_components(g)} component(s){respect}, {args.beams}-beam scans -> {out}")
    return 0
