"""Floorplan Interpreter: GVD+FTG and all-node scans against scipy EDT and skimage skeletonize."""
from __future__ import annotations

from scipy import ndimage
from skimage.morphology import skeletonize

from fprepro.floorplan.ftg import extract_ftg
from fprepro.floorplan.gvd import DistanceMap
from fprepro.floorplan.hm3d import load_hm3d
from fprepro.floorplan.raycast import virtual_ranges
from fprepro.timing import median_time


def add_arguments(p) -> None:
    p.add_argument("--image", default="hm3d_1", help="HM3D-derived map to time on (default hm3d_1)")
    p.add_argument("--repeats", type=int, default=7, help="repeats per timing; medians are reported")


def run(args) -> dict:
    plan = load_hm3d(args.image)
    free = plan.free
    state = {}

    def gvd_ftg():
        state["dm"] = DistanceMap.from_free(free)
        state["ftg"] = extract_ftg(free, None, state["dm"])

    gvd_ftg()                              # state for the scans; median_time warms up as well
    gvd_ftg_s = median_time(gvd_ftg, args.repeats)
    xy = state["ftg"].node_xy()
    dist = state["dm"].distance
    scans_s = median_time(lambda: virtual_ranges(free, xy, 360, None, dist), args.repeats)
    edt_s = median_time(lambda: ndimage.distance_transform_edt(free), args.repeats)
    skel_s = median_time(lambda: skeletonize(free), args.repeats)
    return {"image": args.image, "nodes": int(len(xy)), "gvd_ftg_s": round(gvd_ftg_s, 5),
            "scans_all_nodes_s": round(scans_s, 5), "edt_s": round(edt_s, 5), "skeletonize_s": round(skel_s, 5),
            "gvd_ftg_over_skeletonize": round(gvd_ftg_s / skel_s, 3), "gvd_ftg_over_edt": round(gvd_ftg_s / edt_s, 3),
            "scans_over_edt": round(scans_s / edt_s, 3)}
