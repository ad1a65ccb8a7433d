"""Generated plans drawn like an architect's sheet, to test the kit on plans it never saw (paper IV-B.1).

The paper's floorplans are drawings, not clean occupancy masks.  This module
takes a plan of :mod:`fprepro.floorplan.generator` and draws over it what such
a sheet has beside the walls: room names, door leaves with dashed swing arcs,
windows (three thin lines where the exterior wall is broken), a dimension line
with its text in the margin, anti-aliased strokes on slightly grey paper.  The
result is an image that goes through the normal loader (Otsu threshold), like
a user's own file; every mark is thin, so a door stays passable and no room is
closed off.

:func:`cad_sheet` draws the same kind of plan as an architect's CAD export instead (issue 33): every wall
as its two outlines, 1-2 px anti-aliased strokes 2-5 px apart in grey or coloured ink on white, no solid
band anywhere; room numbers clear of other ink; door leaves (three to four walls long, as a 0.9 m door is in
0.2-0.3 m walls) with solid swing arcs; a hatched stair (treads closer than the
wall's two lines are apart); an atrium (a square closed by walls, with no door, "open to below" crossed by
its diagonals); furniture outlines at their real sizes in walls; and a site outside -- terrain contours and the site's boundary lines,
the building's outline open at its exterior doors.  Each element comes from the generator's known plan,
so :class:`CadSheet` carries the answers: the free space a reader should find (the building's rooms and
corridors; the stair, the atrium, the furniture -- obstacles on the floor, as the solid reader fills fixtures --
and everything outside the outer wall not free).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.generator import PlanSpec, generate_plan, generated_plans
from fprepro.floorplan.io import Floorplan, from_array

ROOM_NAMES = ("LIVING", "KITCHEN", "BED", "BATH", "OFFICE", "STORE", "HALL", "DINING", "STUDY", "WC", "LAUNDRY")
INK, PAPER = 30, 246


def _door_leaf(img: np.ndarray, gap: tuple[int, int, int, int], rng: np.random.Generator, ink=INK, stroke: int = 1,
               dash: float | None = 9.0, corridor: tuple | None = None) -> None:
    """A door leaf at one jamb, opened 90 degrees to a random side -- never into ``corridor`` (a rectangle
    ``x0, y0, x1, y1``): doors on an escape route open into the rooms -- and its swing arc (dashes of ``dash``
    degrees with gaps as long, or solid with ``dash=None``), ``stroke`` px wide in ``ink``."""
    x0, y0, x1, y1 = gap
    along_y = (x1 - x0) < (y1 - y0)                  # the gap runs along y: the wall is vertical
    side = 1 if rng.random() < 0.5 else -1           # which room the door opens into
    if corridor is not None:
        cx0, cy0, cx1, cy1 = corridor
        px, py = ((x1 if side > 0 else x0 - 1), (y0 + y1) // 2) if along_y else \
            ((x0 + x1) // 2, (y1 if side > 0 else y0 - 1))
        side = -side if cx0 <= px <= cx1 and cy0 <= py <= cy1 else side
    first = rng.random() < 0.5                       # which jamb holds the hinge
    if along_y:
        width = y1 - y0
        hinge = np.array([(x1 - 1) if side > 0 else x0, y0 if first else y1 - 1], float)
        leaf = hinge + [side * width, 0]
        closed = np.array([hinge[0], y1 - 1 if first else y0], float)
    else:
        width = x1 - x0
        hinge = np.array([x0 if first else x1 - 1, (y1 - 1) if side > 0 else y0], float)
        leaf = hinge + [0, side * width]
        closed = np.array([x1 - 1 if first else x0, hinge[1]], float)
    centre = tuple(np.round(hinge).astype(int))
    cv2.line(img, centre, tuple(np.round(leaf).astype(int)), ink, stroke, cv2.LINE_AA)
    a = np.degrees(np.arctan2(*(leaf - hinge)[::-1]))           # image frame: y down, angles clockwise
    b = np.degrees(np.arctan2(*(closed - hinge)[::-1]))
    if abs(b - a) > 180:
        b += 360 if b < a else -360
    lo, hi = sorted((a, b))
    if dash is None:
        cv2.ellipse(img, centre, (int(width), int(width)), 0, float(lo), float(hi), ink, stroke, cv2.LINE_AA)
        return
    for t in np.arange(lo, hi, 2 * dash):            # dashes and gaps of ``dash`` degrees
        cv2.ellipse(img, centre, (int(width), int(width)), 0, float(t), float(min(t + dash, hi)), ink, stroke,
                    cv2.LINE_AA)


def _windows(img: np.ndarray, building: tuple[int, int, int, int], wall: int, doors, rng: np.random.Generator,
             count: int) -> None:
    """Break the exterior wall at ``count`` places and draw the window's three thin lines there."""
    bx0, by0, bx1, by1 = building
    occupied = np.zeros(img.shape, bool)
    for d in doors:
        x0, y0, x1, y1 = d["gap"]
        occupied[max(0, y0 - 3 * wall):y1 + 3 * wall, max(0, x0 - 3 * wall):x1 + 3 * wall] = True
    for _ in range(count):
        side = int(rng.integers(4))
        horizontal = side < 2
        span = (bx0, bx1) if horizontal else (by0, by1)
        length = int(rng.uniform(0.08, 0.18) * (span[1] - span[0]))
        c = int(rng.integers(span[0] + 4 * wall, max(span[0] + 4 * wall + 1, span[1] - 4 * wall - length)))
        at = (by0, by1, bx0, bx1)[side]
        if horizontal:
            box = (c, at - wall, c + length, at + wall + 1)
        else:
            box = (at - wall, c, at + wall + 1, c + length)
        x0, y0, x1, y1 = box
        if occupied[y0:y1, x0:x1].any():
            continue
        img[y0:y1, x0:x1] = PAPER
        for t in (0.0, 0.5, 1.0):                   # outer face, glazing, inner face
            if horizontal:
                y = int(round(y0 + t * (y1 - 1 - y0)))
                cv2.line(img, (x0, y), (x1 - 1, y), INK, 1)
            else:
                x = int(round(x0 + t * (x1 - 1 - x0)))
                cv2.line(img, (x, y0), (x, y1 - 1), INK, 1)
        for a, b in (((x0, y0), (x0, y1 - 1)), ((x1 - 1, y0), (x1 - 1, y1 - 1))) if horizontal else \
                (((x0, y0), (x1 - 1, y0)), ((x0, y1 - 1), (x1 - 1, y1 - 1))):
            cv2.line(img, a, b, INK, 1)              # the window's ends
        occupied[y0:y1, x0:x1] = True


def _labels(img: np.ndarray, rooms, wall: int, rng: np.random.Generator) -> None:
    """A room name, centred, as large as fits half the room's width."""
    for x0, y0, x1, y1 in rooms:
        name = ROOM_NAMES[int(rng.integers(len(ROOM_NAMES)))]
        w, h = x1 - x0 - 4 * wall, y1 - y0 - 4 * wall
        (tw, th), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, 1.0, 1)
        scale = min(0.5 * w / tw, 0.12 * h / th, 0.6)
        if scale < 0.25:
            continue
        (tw, th), _ = cv2.getTextSize(name, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        org = (int((x0 + x1) / 2 - tw / 2), int((y0 + y1) / 2 + th / 2))
        cv2.putText(img, name, org, cv2.FONT_HERSHEY_SIMPLEX, scale, INK, 1, cv2.LINE_AA)


def _dimension(img: np.ndarray, building: tuple[int, int, int, int], outside: int, rng: np.random.Generator) -> None:
    """A dimension line over the top wall, with end ticks and a length written in the margin."""
    bx0, by0, bx1, _ = building
    y = by0 - max(4, outside // 2)
    if y < 3:
        return
    cv2.line(img, (bx0, y), (bx1, y), INK, 1)
    for x in (bx0, bx1):
        cv2.line(img, (x - 2, y + 2), (x + 2, y - 2), INK, 1)
    text = f"{rng.uniform(8, 20):.2f}"
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.3, 1)
    cv2.putText(img, text, ((bx0 + bx1 - tw) // 2, y - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.3, INK, 1, cv2.LINE_AA)


def architectural_image(plan: Floorplan, seed: int = 0, windows: int = 4) -> np.ndarray:
    """The generated ``plan`` drawn as an architect's sheet: a uint8 grey image (paper bright, ink dark)."""
    meta = plan.meta
    if meta.get("source") != "generator" or "rooms" not in meta:
        raise FpreproError(f"{plan.name}: only plans of fprepro.floorplan.generator can be drawn (they know "
                           "their rooms and doors)")
    rng = np.random.default_rng(seed)
    spec = meta["spec"]
    img = np.where(plan.free, PAPER, INK).astype(np.uint8)
    for d in meta["doors"]:
        if not d["exterior"]:
            _door_leaf(img, d["gap"], rng)
    _windows(img, meta["building"], spec["wall"], meta["doors"], rng, windows)
    _labels(img, meta["rooms"], spec["wall"], rng)
    _dimension(img, meta["building"], spec["outside"], rng)
    noise = rng.normal(0.0, 4.0, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def architectural_plans(seeds, **overrides) -> list[Floorplan]:
    """Generated plans for ``seeds`` drawn as sheets and read back through the loader (Otsu threshold)."""
    out = []
    for plan in generated_plans(seeds, **overrides):
        s = int(plan.meta["spec"]["seed"])
        out.append(from_array(architectural_image(plan, s), f"architectural_{s}"))
    return out


# --- CAD line drawings (issue 33) ---------------------------------------------------------------------------

CAD_INKS = ((70, 70, 70), (40, 140, 40), (150, 150, 150), (170, 90, 30), (190, 190, 190), (60, 60, 200))  # BGR
TEXT_INK = (40, 40, 40)


@dataclass(frozen=True)
class CadSheet:
    """A generated plan drawn as a CAD export and its known answers (pixels; rectangles ``(x0, y0, x1, y1)``
    with exclusive upper bounds)."""

    image: np.ndarray           # (H, W, 3) uint8 BGR, white paper
    free: np.ndarray            # (H, W) bool: what a reader should find free (the building's floor only)
    building: tuple             # the outer wall's centre-line rectangle (generator's, inclusive)
    atrium: tuple               # the atrium's inside
    stair: tuple                # the stair's outline
    doors: tuple                # the door gaps (generator's)
    labels: tuple               # the room numbers' boxes
    stroke: int                 # stroke width, px
    gap: int                    # free space between a wall's two lines, px


def cad_plans(seeds, **overrides) -> list[Floorplan]:
    """The generator's plans for CAD sheets: 800-1100 px wide by default (the sizes of real CAD exports), walls
    4-7 px (two lines 2-5 px apart), doors three to four walls wide (a 0.9 m door in 0.2-0.3 m walls), a site
    margin, no solid fixtures."""
    plans = []
    for s in seeds:
        rng = np.random.default_rng(20_000 + int(s))
        wall = int(rng.integers(4, 8))
        kw = dict(seed=int(s), height=int(rng.integers(560, 800)), width=int(rng.integers(800, 1100)),
                  rooms=int(rng.integers(7, 13)), wall=wall, door=int(rng.integers(3 * wall, 4 * wall + 1)), corridor=True,
                  outside=int(rng.integers(60, 90)), exterior_doors=2, fixtures=0)
        kw.update(overrides)
        plans.append(generate_plan(PlanSpec(**kw)))
    return plans


def _inside(room: tuple, wall: int) -> tuple:
    x0, y0, x1, y1 = room
    h = wall // 2 + 1
    return x0 + h, y0 + h, x1 - h + 1, y1 - h + 1


def _place_atrium(rooms, wall: int, rng: np.random.Generator) -> tuple:
    """A square in the middle of the largest room, a third of its shorter side (passages all round)."""
    x0, y0, x1, y1 = _inside(max(rooms[:-1] if len(rooms) > 1 else rooms,
                                 key=lambda r: (r[2] - r[0]) * (r[3] - r[1])), wall)
    side = int(min(x1 - x0, y1 - y0) * rng.uniform(0.28, 0.36))
    cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
    return cx - side // 2, cy - side // 2, cx - side // 2 + side, cy - side // 2 + side


def _place_stair(rooms, atrium: tuple, wall: int, doors, free: np.ndarray, rng: np.random.Generator) -> tuple:
    """A stair in a corner of a room without the atrium, clear of every doorway, never cutting a room off."""
    base = ndimage.label(free)[1]
    for k in rng.permutation(len(rooms)):
        x0, y0, x1, y1 = _inside(rooms[k], wall)
        if x0 < atrium[0] < x1 and y0 < atrium[1] < y1:
            continue
        w, h = int(0.3 * (x1 - x0)), int(0.3 * (y1 - y0))
        if min(w, h) < 6 * wall:
            continue
        sx = x0 if rng.random() < 0.5 else x1 - w
        sy = y0 if rng.random() < 0.5 else y1 - h
        box = (sx, sy, sx + w, sy + h)
        trial = free.copy()
        trial[sy:sy + h, sx:sx + w] = False
        near_door = any(box[0] < g[2] + 2 * wall and g[0] - 2 * wall < box[2] and box[1] < g[3] + 2 * wall
                        and g[1] - 2 * wall < box[3] for g in (d["gap"] for d in doors))
        if not near_door and ndimage.label(trial)[1] == base:
            return box
    raise FpreproError("no room of the plan has space for a stair")


def _hatch_stair(img: np.ndarray, box: tuple, ink, stroke: int, pitch: int) -> None:
    """The stair's outline and its treads, ``pitch`` px apart across its longer side."""
    x0, y0, x1, y1 = box
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), ink, stroke, cv2.LINE_AA)
    if x1 - x0 >= y1 - y0:
        for x in range(x0 + pitch, x1 - 1, pitch):
            cv2.line(img, (x, y0), (x, y1 - 1), ink, stroke, cv2.LINE_AA)
    else:
        for y in range(y0 + pitch, y1 - 1, pitch):
            cv2.line(img, (x0, y), (x1 - 1, y), ink, stroke, cv2.LINE_AA)


def _site(img: np.ndarray, building: tuple, wall: int, ink, rng: np.random.Generator) -> None:
    """Terrain contours (wavy lines) in the margin round the building and the site's boundary lines near the
    sheet's edge, none touching the building."""
    h, w = img.shape[:2]
    bx0, by0, bx1, by1 = building
    for top in (True, False):
        band = (4 * wall, by0 - 4 * wall) if top else (by1 + 4 * wall, h - 4 * wall)
        lines = min(3, (band[1] - band[0]) // (5 * wall) - 1)          # contours 5 walls apart at least
        for k in range(max(0, lines)):
            y = band[0] + (k + 1) * (band[1] - band[0]) / (lines + 1)
            amp = 0.05 * (band[1] - band[0])                 # contours never cross
            xs = np.arange(0, w, 4, dtype=float)
            ys = y + amp * np.sin(2 * np.pi * xs / rng.uniform(0.3, 0.6) / w + rng.uniform(0, 6.3))
            pts = np.stack([xs, ys], 1).round().astype(np.int32)
            cv2.polylines(img, [pts], False, ink, 1, cv2.LINE_AA)
    m = 2 * wall
    cv2.rectangle(img, (m, m), (w - 1 - m, h - 1 - m), ink, 1, cv2.LINE_AA)          # the site boundary
    x = (bx1 + w) // 2
    cv2.line(img, (x, m), (x, h - 1 - m), ink, 1, cv2.LINE_AA)                       # a site line


def _overlaps(a: tuple, b: tuple) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _room_numbers(img: np.ndarray, rooms, wall: int, skip: list, rng: np.random.Generator) -> list:
    """A room number in each room's upper left quarter (clear of the boxes ``skip``: the atrium, the doors'
    swings); their boxes."""
    boxes = []
    floor = int(rng.integers(0, 4))
    for i, room in enumerate(rooms):
        x0, y0, x1, y1 = _inside(room, wall)
        text = f"{floor}.{i + 1:02d}"
        scale = 0.45
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        org = (x0 + (x1 - x0) // 5, y0 + (y1 - y0) // 5 + th)
        box = (org[0], org[1] - th, org[0] + tw, org[1] + 2)
        if box[2] >= x1 - 2 * wall or box[3] >= y1 - 2 * wall or any(_overlaps(box, b) for b in skip):
            continue
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, TEXT_INK, 1, cv2.LINE_AA)
        boxes.append(box)
    return boxes


def _furniture(img: np.ndarray, rooms, wall: int, keep_out: list, ink, rng: np.random.Generator) -> np.ndarray:
    """Desks (rectangles, 6 x 3 walls: 1.5 x 0.75 m in 0.25 m walls) and round tables (4 walls across) as thin
    outlines, free-standing in some rooms; what they cover (bool: obstacles on the floor)."""
    covered = np.zeros(img.shape[:2], np.uint8)
    for room in rooms:
        x0, y0, x1, y1 = _inside(room, wall)
        if rng.random() < 0.5 or min(x1 - x0, y1 - y0) < 20 * wall:
            continue
        cx, cy = int(x0 + 0.7 * (x1 - x0)), int(y0 + 0.65 * (y1 - y0))
        r = int(1.5 * wall)
        if any(b[0] - 2 * r < cx < b[2] + 2 * r and b[1] - r < cy < b[3] + r for b in keep_out):
            continue
        if rng.random() < 0.5:
            r = 2 * wall
            cv2.circle(img, (cx, cy), r, ink, 1, cv2.LINE_AA)
            cv2.circle(covered, (cx, cy), r, 1, -1)
        else:
            cv2.rectangle(img, (cx - 2 * r, cy - r), (cx + 2 * r, cy + r), ink, 1, cv2.LINE_AA)
            cv2.rectangle(covered, (cx - 2 * r, cy - r), (cx + 2 * r, cy + r), 1, -1)
    return covered > 0


def cad_sheet(plan: Floorplan, seed: int = 0) -> CadSheet:
    """The generated ``plan`` drawn as a CAD line drawing, with its known answers (the module docstring)."""
    meta = plan.meta
    if meta.get("source") != "generator" or "rooms" not in meta:
        raise FpreproError(f"{plan.name}: only plans of fprepro.floorplan.generator can be drawn (they know "
                           "their rooms and doors)")
    rng = np.random.default_rng(seed)
    wall, rooms, doors, building = meta["spec"]["wall"], meta["rooms"], meta["doors"], meta["building"]
    stroke = 1 if wall < 6 or rng.random() < 0.5 else 2
    ink = CAD_INKS[int(rng.integers(len(CAD_INKS)))]
    walls = ~plan.free
    atrium = _place_atrium(rooms, wall, rng)
    ax0, ay0, ax1, ay1 = atrium
    walls[ay0 - wall:ay1 + wall, ax0 - wall:ax1 + wall] = True                  # the atrium's walls ...
    walls[ay0:ay1, ax0:ax1] = False                                            # ... round its void
    free = ~walls
    bx0, by0, bx1, by1 = building
    outside = np.ones(free.shape, bool)
    outside[by0:by1 + 1, bx0:bx1 + 1] = False
    free &= ~outside
    free[ay0:ay1, ax0:ax1] = False
    stair = _place_stair(rooms, atrium, wall, doors, free, rng)
    free[stair[1]:stair[3], stair[0]:stair[2]] = False
    img = np.full(free.shape + (3,), 255, np.uint8)
    contours, _ = cv2.findContours(walls.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.polylines(img, contours, True, ink, stroke, cv2.LINE_AA)               # every wall's two outlines
    faces = np.zeros(free.shape, np.uint8)
    cv2.polylines(faces, contours, True, 1, stroke)
    free &= faces == 0                           # a 2-px outline reaches into the room: its ink is wall
    cv2.line(img, (ax0, ay0), (ax1 - 1, ay1 - 1), ink, 1, cv2.LINE_AA)         # "open to below"
    cv2.line(img, (ax0, ay1 - 1), (ax1 - 1, ay0), ink, 1, cv2.LINE_AA)
    corridor = rooms[-1] if meta["spec"]["corridor"] and len(rooms) >= 3 else None
    for d in doors:
        _door_leaf(img, d["gap"], rng, ink, stroke, dash=None, corridor=corridor)
    gap = wall - 2 * stroke
    _hatch_stair(img, stair, ink, stroke, pitch=gap + 2 * stroke)
    _site(img, building, wall, ink, rng)
    swings = [(g[0] - (g[3] - g[1]), g[1] - (g[2] - g[0]), g[2] + (g[3] - g[1]), g[3] + (g[2] - g[0]))
              for g in (d["gap"] for d in doors)]                                # a door's gap and its swing
    labels = _room_numbers(img, rooms, wall, [atrium, stair, *swings], rng)
    free &= ~_furniture(img, rooms, wall, [atrium, stair, *labels, *swings], ink, rng)
    return CadSheet(img, free, tuple(building), atrium, stair, tuple(d["gap"] for d in doors), tuple(labels),
                    stroke, gap)


def cad_image(plan: Floorplan, seed: int = 0) -> np.ndarray:
    """The generated ``plan`` drawn as a CAD line drawing: a BGR uint8 image (:func:`cad_sheet`)."""
    return cad_sheet(plan, seed).image
