"""The line-drawing reader (fprepro.floorplan.line_drawing) and wall respect on CAD sheets with known answers."""
import json

import cv2
import networkx as nx
import numpy as np
import pytest
from scipy import ndimage

from fprepro.__main__ import main
from fprepro.eval.recording import RouteSpec, recording_key
from fprepro.floorplan.cleanup import clean_floorplan
from fprepro.floorplan.drawing import architectural_image, cad_plans, cad_sheet
from fprepro.floorplan.generator import generated_plans
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.io import Floorplan, from_array
from fprepro.floorplan.line_drawing import choose_reader, read_line_drawing
from fprepro.floorplan.sources import open_floorplan, reader_source
from fprepro.floorplan.wall_respect import wall_respect
from fprepro.sim.config import ClutterSpec, load_environment

SEED = 6003


@pytest.fixture(scope="module")
def sheet():
    c = cad_sheet(cad_plans([SEED])[0], SEED)
    return c, read_line_drawing(c.image)[0]


def test_a_double_line_wall_is_a_wall(sheet):
    c, free = sheet
    walls = ~c.free & ~ndimage.binary_dilation(c.free, iterations=2)       # wall cores, away from their faces
    bx0, by0, bx1, by1 = c.building
    inside = np.zeros_like(walls)
    inside[by0:by1 + 1, bx0:bx1 + 1] = True
    assert not (free & walls & inside).any()


def test_a_swing_arc_leaves_its_doorway_open(sheet):
    c, free = sheet
    bx0, by0, bx1, by1 = c.building
    for x0, y0, x1, y1 in c.doors:
        cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
        if bx0 < x0 and x1 <= bx1 and by0 < y0 and y1 <= by1:          # interior doors (exterior: the cut)
            assert free[cy - 2:cy + 3, cx - 2:cx + 3].all(), f"door {x0, y0, x1, y1} closed"


def test_a_doorway_keeps_its_drawn_width(sheet):
    """The read walls end where their strokes do (no anti-aliased fringe, no one-pixel shift): every interior
    doorway as wide as the sheet's known free space has it, and the free space as a whole within 1 % of it."""
    c, free = sheet
    bx0, by0, bx1, by1 = c.building
    width_true, width_read = (2 * ndimage.distance_transform_edt(f) for f in (c.free, free))
    for x0, y0, x1, y1 in c.doors:
        cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
        if bx0 < x0 and x1 <= bx1 and by0 < y0 and y1 <= by1:
            window = np.s_[cy - 1:cy + 2, cx - 1:cx + 2]
            assert width_read[window].max() >= width_true[window].max() - 0.5, f"door {x0, y0, x1, y1} narrowed"
    assert (free ^ c.free).sum() <= 0.01 * c.free.sum()


def test_a_room_number_leaves_no_obstacle(sheet):
    c, free = sheet
    for x0, y0, x1, y1 in c.labels:
        floor = c.free[y0:y1, x0:x1]                 # the box's floor (a box may reach a wall or a door's arc)
        assert free[y0:y1, x0:x1][floor].mean() > 0.98


def test_a_contour_outside_is_not_a_room(sheet):
    c, free = sheet
    bx0, by0, bx1, by1 = c.building
    w = c.gap + 2 * c.stroke                         # beyond the outer wall's face
    outside = np.ones_like(free)
    outside[by0 - w:by1 + w + 1, bx0 - w:bx1 + w + 1] = False
    assert not (free & outside).any()
    g = interpret(Floorplan(free)).graph
    assert nx.number_connected_components(g) == 1


def test_an_atrium_is_not_floor(sheet):
    c, free = sheet
    x0, y0, x1, y1 = c.atrium
    assert not free[y0:y1, x0:x1].any()


def test_the_auto_choice_keeps_solid_plans_on_the_present_reader(tmp_path):
    for s in (5003, 5006, 1):
        plan = generated_plans([s])[0]
        assert choose_reader(architectural_image(plan, s)) == "solid"
        assert choose_reader(plan.image()) == "solid"
    path = tmp_path / "arch.png"
    plan = generated_plans([5004])[0]
    cv2.imwrite(str(path), architectural_image(plan, 5004))
    read = open_floorplan(str(path))
    assert np.array_equal(read.free, clean_floorplan(from_array(cv2.imread(str(path), 0)).free)[0])
    cad = tmp_path / "cad.png"
    cv2.imwrite(str(cad), cad_sheet(cad_plans([SEED])[0], SEED).image)
    assert open_floorplan(str(cad)).meta["cleanup"].reader == "line"
    assert not hasattr(open_floorplan(f"solid:{cad}").meta["cleanup"], "reader")


@pytest.mark.parametrize("seed", [6001, 6002, 6003, 6004])
def test_targets_on_a_cad_sheet(seed):
    """Issue 33's targets: at most 2 % of FTG edges through the drawing's walls, the largest free region at
    least 95 % of the building's floor."""
    c = cad_sheet(cad_plans([seed])[0], seed)
    free = read_line_drawing(c.image)[0]
    g = interpret(Floorplan(free)).graph
    respect = wall_respect(c.image, g)
    labels, n = ndimage.label(free)
    largest = np.bincount(labels.ravel())[1:].max()
    print(f"edges through walls {respect.crossing}/{respect.edges}; largest free region "
          f"{largest / c.free.sum():.3f} of the building's free area")
    assert respect.crossing_share <= 0.02
    assert largest >= 0.95 * c.free.sum()


def test_a_recording_of_a_line_or_solid_source_follows_its_file(tmp_path):
    """An edited plan is never replayed from a stale recording, whichever reader prefix names it."""
    path = tmp_path / "plan.png"
    env = load_environment()
    keys = {}
    for content in (0, 1):
        cv2.imwrite(str(path), np.full((64, 64), 255 - 100 * content, np.uint8))
        for prefix in ("", "raw:", "line:", "solid:"):
            spec = RouteSpec("r", f"{prefix}{path}", ((1.0, 1.0), (2.0, 2.0)), 0.05, ClutterSpec())
            keys[prefix, content] = recording_key(spec, env)
    assert all(keys[p, 0] != keys[p, 1] for p in ("", "raw:", "line:", "solid:"))


def test_interpret_writes_the_wall_respect_and_takes_a_reader(tmp_path, capsys):
    """interpret on a CAD sheet: graph.json's graph.wall_respect as printed; --reader with --no-cleanup: exit 2,
    nothing written; run and interpret name a plan the same way (sources.reader_source)."""
    c = cad_sheet(cad_plans([SEED], height=340, width=480, rooms=5)[0], SEED)       # small: 0/22 edges through walls
    path = tmp_path / "cad.png"
    cv2.imwrite(str(path), c.image)
    assert main(["interpret", str(path), "--out", str(tmp_path / "a"), "--beams", "8"]) == 0
    respect = json.loads((tmp_path / "a" / "graph.json").read_text())["graph"]["wall_respect"]
    assert f"{respect['crossing']}/{respect['edges']} edges" in capsys.readouterr().out
    assert respect["crossing_share"] <= 0.02
    assert main(["interpret", str(path), "--out", str(tmp_path / "b"), "--no-cleanup", "--reader", "line"]) == 2
    assert not (tmp_path / "b").exists()
    assert [reader_source("p.png", *a) for a in ((True, "auto"), (True, "line"), (True, "solid"), (False, "auto"))] \
        == ["p.png", "line:p.png", "solid:p.png", "raw:p.png"]
