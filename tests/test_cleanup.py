"""The interpreter's clean-up of real plans (fprepro.floorplan.cleanup) on a drawn plan with known answers."""
import cv2
import networkx as nx
import numpy as np
import pytest
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.cleanup import CleanupConfig, clean_floorplan, wall_thickness
from fprepro.floorplan.interpreter import interpret
from fprepro.floorplan.io import Floorplan
from fprepro.floorplan.sources import open_floorplan

WALL = 8


def drawn_plan():
    """Two rooms joined by a door, walls 8 px; a closed fixture outline against a wall, a hatched area,
    text, a door leaf, and a thin dimension line outside: ink as a real sheet draws it (1 px lines)."""
    img = np.full((220, 320), 255, np.uint8)
    cv2.rectangle(img, (20, 20), (299, 199), 0, WALL)                     # outer walls
    cv2.rectangle(img, (156, 20), (163, 199), 0, -1)                      # the wall between the rooms
    img[90:130, 156:164] = 255                                            # its door
    cv2.line(img, (164, 90), (184, 90), 0, 1)                             # the door leaf, from the jamb
    cv2.rectangle(img, (24, 24), (60, 70), 0, 1)                          # a fixture outline on two walls
    cv2.rectangle(img, (24, 70), (60, 71), 0, -1)
    for x in range(200, 296, 3):                                          # hatching between two walls
        cv2.line(img, (x, 24), (x, 60), 0, 1)
    cv2.line(img, (200, 60), (296, 60), 0, 1)
    cv2.putText(img, "KITCHEN", (60, 150), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 0, 1)
    cv2.line(img, (20, 8), (299, 8), 0, 1)                                # a dimension line
    cv2.putText(img, "12.40", (140, 6), cv2.FONT_HERSHEY_SIMPLEX, 0.25, 0, 1)
    return img > 127


def test_wall_thickness_is_the_walls_not_the_ink():
    assert abs(wall_thickness(~drawn_plan()) - WALL) <= 2


def test_clean_up_removes_text_and_leaves_fills_fixtures_and_hatching():
    raw = drawn_plan()
    free, report = clean_floorplan(raw)
    assert free[140:152, 60:130].all(), "text is not a wall"
    assert free[91:95, 166:184].all(), "a door leaf is not a wall"
    assert free[6:10, 40:280].all(), "a dimension line is not a wall"
    assert not free[30:60, 30:55].any(), "a fixture's inside is an obstacle"
    assert not free[30:55, 205:290].any(), "a hatched area is an obstacle"
    assert not free[30:190, 157:162][np.r_[0:55, 105:160]].any(), "the wall between the rooms stays"
    assert free[95:125, 150:170].all(), "the door stays open"
    assert ndimage.label(free[20:200, 20:300])[1] == 1, "the inside is one free region"
    assert report.regions_filled >= 2 and report.thin_ink_removed > 0 and report.attached_ink_removed > 0


def _inside(graph, x0, x1, y0, y1):
    return [n for n, d in graph.nodes(data=True) if x0 < d["x"] < x1 and y0 < d["y"] < y1]


def test_clean_up_gives_the_building_fewer_nodes_in_one_component():
    raw, (clean, _) = drawn_plan(), clean_floorplan(drawn_plan())
    before, after = interpret(Floorplan(raw)).graph, interpret(Floorplan(clean)).graph
    building = (24, 296, 24, 196)        # the outside margin is a free region of its own in both
    assert nx.number_connected_components(before.subgraph(_inside(before, *building))) > 1
    assert nx.number_connected_components(after.subgraph(_inside(after, *building))) == 1
    assert after.number_of_nodes() < before.number_of_nodes()
    assert not _inside(after, 24, 60, 24, 70) and not _inside(after, 200, 296, 24, 60), "no node in a fixture"


def test_a_navmesh_like_plan_is_left_alone():
    free = np.zeros((120, 200), bool)
    free[10:110, 10:190] = True
    free[10:110, 95:103] = False
    free[50:70, 95:103] = True
    out, report = clean_floorplan(free)
    assert np.array_equal(out, free) and report.regions_filled == 0


def test_files_are_cleaned_unless_raw(tmp_path):
    path = tmp_path / "sheet.png"
    cv2.imwrite(str(path), np.where(drawn_plan(), 255, 0).astype(np.uint8))
    cleaned, raw = open_floorplan(str(path)), open_floorplan(f"raw:{path}")
    assert cleaned.meta["cleanup"].regions_filled >= 2 and raw.meta["cleanup"] is None
    assert not np.array_equal(cleaned.free, raw.free)
    assert open_floorplan("hm3d_1").meta.get("cleanup") is None, "the HM3D maps are never cleaned"


def test_bad_cleanup_parameters_are_refused():
    with pytest.raises(FpreproError, match="thin_fraction"):
        CleanupConfig(thin_fraction=0)
