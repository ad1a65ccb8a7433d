"""Known-answer tests of the Floorplan Interpreter (paper III-A)."""
import json

import networkx as nx
import numpy as np
import pytest
from helpers import run_cli

from fprepro.errors import FpreproError
from fprepro.floorplan.ftg import extract_ftg
from fprepro.floorplan.generator import PlanSpec, generate_plan, generated_plans
from fprepro.floorplan.gvd import DistanceMap
from fprepro.floorplan.hm3d import HM3D_SCENES, load_hm3d
from fprepro.floorplan.io import from_array, load_floorplan
from fprepro.floorplan.raycast import virtual_ranges
from fprepro.floorplan.interpreter import interpret


def corridor(h=40, w=200, top=10, bottom=30):
    free = np.zeros((h, w), bool)
    free[top:bottom, :] = True
    return free


def test_straight_corridor_gvd_is_centre_line():
    free = corridor()
    ftg = extract_ftg(free, prune_radius=0)
    rows, cols = np.nonzero(ftg.gvd)
    inner = (cols > 15) & (cols < 185)          # away from the open ends
    assert inner.sum() > 150
    # corridor rows 10..29: the centre line lies between rows 19 and 20
    assert set(rows[inner]) <= {19, 20}


def test_plus_junction_has_vertex_at_centre():
    free = np.zeros((121, 121), bool)
    free[50:71, :] = True
    free[:, 50:71] = True
    ftg = extract_ftg(free)
    xy = ftg.node_xy()
    d = np.hypot(xy[:, 0] - 60.5, xy[:, 1] - 60.5)
    assert d.min() <= 2.0


def test_rectangular_room_scan_matches_analytic_distances():
    free = np.zeros((100, 160), bool)
    free[10:90, 20:140] = True                  # walls: x < 20, x >= 140, y < 10, y >= 90
    ox, oy = 70.5, 40.5
    beams = 360
    r = virtual_ranges(free, np.array([[ox, oy]]), beams)[0]
    a = 2 * np.pi * np.arange(beams) / beams
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-12, (140 - ox) / c, np.where(c < -1e-12, (20 - ox) / c, np.inf))
        ty = np.where(s > 1e-12, (90 - oy) / s, np.where(s < -1e-12, (10 - oy) / s, np.inf))
    analytic = np.minimum(tx, ty)
    assert np.abs(r - analytic).max() <= 1.0


def test_scan_from_inside_obstacle_is_refused():
    free = corridor()
    with pytest.raises(FpreproError, match="inside an obstacle"):
        virtual_ranges(free, np.array([[5.5, 2.5]]))


def test_incremental_gvd_equals_from_scratch():
    rng = np.random.default_rng(7)
    free = generate_plan(PlanSpec(seed=2, height=96, width=128, rooms=4, wall=2, door=10, outside=6)).free.copy()
    dm = DistanceMap.from_free(free)
    for k in range(30):
        r, c = rng.integers(0, free.shape[0], 4), rng.integers(0, free.shape[1], 4)
        if k % 2:
            dm.set_obstacles(r, c)
            free[r, c] = False
        else:
            dm.clear_obstacles(r, c)
            free[r, c] = True
        ref = DistanceMap.from_free(free)
        assert np.array_equal(dm.occ, ref.occ)
        assert np.array_equal(dm.dist, ref.dist), f"distance map differs after edit {k}"
        # each stored nearest obstacle is occupied and at the stored distance
        assert dm.occ[dm.near_r, dm.near_c].all()
        rr, cc = np.indices(dm.occ.shape)
        assert np.array_equal(np.sqrt((rr - dm.near_r) ** 2 + (cc - dm.near_c) ** 2), dm.dist)
        # Voronoi cells agree wherever the nearest obstacle is unique up to ties:
        # a cell whose own or 4-neighbours' nearest obstacle differs only by a tie may differ
        tie = (dm.near_r != ref.near_r) | (dm.near_c != ref.near_c)
        near_tie = tie.copy()
        near_tie[1:] |= tie[:-1]; near_tie[:-1] |= tie[1:]; near_tie[:, 1:] |= tie[:, :-1]; near_tie[:, :-1] |= tie[:, 1:]
        assert np.array_equal(dm.voro & ~near_tie, ref.voro & ~near_tie), f"Voronoi cells differ after edit {k}"


@pytest.mark.parametrize("name", HM3D_SCENES)
def test_hm3d_ftg_connected_and_in_free_space(name):
    plan = load_hm3d(name)
    result = interpret(plan)
    g = result.graph
    assert g.number_of_nodes() > 10
    xy = result.ftg.node_xy()
    assert plan.is_free(xy[:, 0], xy[:, 1]).all()
    from scipy import ndimage
    labels, n = ndimage.label(plan.free)
    # nodes of one free region form one connected FTG component
    for comp in nx.connected_components(g):
        regions = {labels[int(g.nodes[v]["y"]), int(g.nodes[v]["x"])] for v in comp}
        assert len(regions) == 1
    regions_with_nodes = {labels[int(y), int(x)] for x, y in xy}
    assert nx.number_connected_components(g) == len(regions_with_nodes)


@pytest.mark.parametrize("plan", generated_plans(range(5)), ids=lambda p: p.name)
def test_generated_plans_give_connected_ftg(plan):
    g = interpret(plan).graph
    assert g.number_of_nodes() >= 4
    assert nx.is_connected(g)


@pytest.mark.parametrize("seed", [5003, 5004])
def test_architectural_sheet_keeps_every_room_reachable(seed):
    from scipy import ndimage
    from fprepro.floorplan.drawing import architectural_image, architectural_plans
    plan = generated_plans([seed])[0]
    sheet = architectural_plans([seed])[0]
    assert np.array_equal(architectural_image(plan, seed), architectural_image(plan, seed))
    marks = plan.free & ~sheet.free
    assert marks.sum() > 200                                   # labels, door leaves, windows were drawn
    labels, _ = ndimage.label(sheet.free)
    w = plan.meta["spec"]["wall"]
    inside = {labels[y0 + 3 * w, x0 + 3 * w] for x0, y0, x1, y1 in plan.meta["rooms"]}
    assert len(inside) == 1 and 0 not in inside                # thin marks never close a room off
    g = interpret(sheet).graph
    xy = np.array([[g.nodes[v]["x"], g.nodes[v]["y"]] for v in g.nodes])
    region = labels[xy[:, 1].astype(int), xy[:, 0].astype(int)]
    main = g.subgraph([v for v, r in zip(g.nodes, region) if r in inside])
    assert main.number_of_nodes() >= len(plan.meta["rooms"]) and nx.is_connected(main)


def test_generator_is_deterministic():
    a = generate_plan(PlanSpec(seed=11)).free
    b = generate_plan(PlanSpec(seed=11)).free
    c = generate_plan(PlanSpec(seed=12)).free
    assert np.array_equal(a, b) and not np.array_equal(a, c)


@pytest.mark.parametrize("img,msg", [
    (np.full((64, 64), 255, np.uint8), "no walls"),
    (np.zeros((64, 64), np.uint8), "no free space"),
    (np.full((20, 64), 255, np.uint8), "at least 32"),
])
def test_bad_plans_are_refused(img, msg):
    with pytest.raises(FpreproError, match=msg):
        from_array(img)


def test_narrow_plan_is_refused():
    img = np.zeros((64, 64), np.uint8)
    img[::4, :] = 255
    with pytest.raises(FpreproError, match="too narrow"):
        from_array(img)


def test_colour_image_loads(tmp_path):
    import cv2
    img = np.zeros((80, 90, 3), np.uint8)
    img[10:70, 10:80] = (200, 255, 230)
    cv2.imwrite(str(tmp_path / "c.jpg"), img)
    plan = load_floorplan(tmp_path / "c.jpg")
    assert plan.free[40, 40] and not plan.free[2, 2]


def test_cli_interpret_writes_outputs(tmp_path):
    import cv2
    path = tmp_path / "plan.png"
    cv2.imwrite(str(path), generate_plan(PlanSpec(seed=4)).image())
    p = run_cli("interpret", path, "--out", tmp_path / "out", "--beams", "90")
    assert p.returncode == 0, p.stderr
    data = json.loads((tmp_path / "out" / "graph.json").read_text())
    assert data["nodes"] and all("x" in n and "y" in n for n in data["nodes"])
    assert all("length" in e for e in data["edges"])
    scans = np.load(tmp_path / "out" / "scans.npz")
    assert scans["ranges"].shape == (len(data["nodes"]), 90)
    assert (tmp_path / "out" / "graph.png").stat().st_size > 1000


@pytest.mark.parametrize("content", [None, b"not an image"])
def test_cli_refuses_bad_files_with_one_line(tmp_path, content):
    path = tmp_path / "bad.png"
    if content is not None:
        path.write_bytes(content)
    p = run_cli("interpret", path, "--out", tmp_path / "out")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_cli_accepts_a_shipped_hm3d_name(tmp_path):
    p = run_cli("interpret", "hm3d_9", "--out", tmp_path / "o", "--beams", "36")
    assert p.returncode == 0, p.stderr
    assert "1 component(s)" in p.stdout


def test_cli_refuses_bad_parameters(tmp_path):
    p = run_cli("interpret", "hm3d_9", "--out", tmp_path / "o", "--beams", "3")
    assert p.returncode == 2 and "beams" in p.stderr and not (tmp_path / "o").exists()


def test_edge_polylines_run_between_their_nodes():
    g = interpret(load_hm3d("hm3d_9")).graph
    for u, v, d in g.edges(data=True):
        p = np.array(d["polyline"])
        if not len(p):
            continue
        ends = np.array([[g.nodes[u]["x"], g.nodes[u]["y"]], [g.nodes[v]["x"], g.nodes[v]["y"]]])
        gap = min(np.hypot(*(p[0] - ends[0])) + np.hypot(*(p[-1] - ends[1])),
                  np.hypot(*(p[0] - ends[1])) + np.hypot(*(p[-1] - ends[0])))
        assert gap < 3.0, (u, v, gap)


def test_compiled_ray_cast_equals_the_numpy_reference_bit_for_bit():
    """Virtual scans of every shipped scene's plan and of a generated one (jumps in open rooms, grazing rays
    along walls, axis-aligned beams, long corridors): the numba kernel and the numpy reference agree exactly."""
    from fprepro.floorplan.generator import generated_plans
    from fprepro.floorplan.hm3d import load_hm3d
    from fprepro.floorplan.io import clearance
    from fprepro.floorplan.raycast import cast_rays
    rng = np.random.default_rng(3)
    for plan in [load_hm3d("hm3d_1"), load_hm3d("hm3d_9"), generated_plans([2000])[0]]:
        free = plan.free
        cells = np.argwhere(free)
        xy = cells[rng.integers(len(cells), size=40)][:, ::-1] + rng.random((40, 2))
        angles = np.r_[np.linspace(0, 2 * np.pi, 360, endpoint=False), [0.0, np.pi / 2, np.pi, 1.5 * np.pi]]
        origins = np.repeat(xy, angles.size, axis=0)
        a = np.tile(angles, len(xy))
        c = clearance(free)
        fast = cast_rays(free, origins, a, 400.0, c, kernel="numba")
        ref = cast_rays(free, origins, a, 400.0, c, kernel="numpy")
        assert np.array_equal(fast, ref), np.abs(fast - ref).max()
        assert (fast < 400.0).mean() > 0.9
    with pytest.raises(FpreproError, match="unknown ray-cast kernel"):
        cast_rays(free, origins[:1], a[:1], 10.0, kernel="gpu")
