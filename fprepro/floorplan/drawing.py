"""Generated plans drawn like an architect's sheet, to test the kit on plans it never saw (paper IV-B.1).

The paper's floorplans are drawings, not clean occupancy masks.  This module
takes a plan of :mod:`fprepro.floorplan.generator` and draws over it what such
a sheet has beside the walls: room names, door leaves with dashed swing arcs,
windows (three thin lines where the exterior wall is broken), a dimension line
with its text in the margin, anti-aliased strokes on slightly grey paper.  The
result is an image that goes through the normal loader (Otsu threshold), like
a user's own file; every mark is thin, so a door stays passable and no room is
closed off.
"""
from __future__ import annotations

import cv2
import numpy as np

from fprepro.errors import FpreproError
from fprepro.floorplan.generator import generated_plans
from fprepro.floorplan.io import Floorplan, from_array

ROOM_NAMES = ("LIVING", "KITCHEN", "BED", "BATH", "OFFICE", "STORE", "HALL", "DINING", "STUDY", "WC", "LAUNDRY")
INK, PAPER = 30, 246


def _door_leaf(img: np.ndarray, gap: tuple[int, int, int, int], rng: np.random.Generator) -> None:
    """A 1-px door leaf at one jamb, opened 90 degrees to a random side, and its dashed swing arc."""
    x0, y0, x1, y1 = gap
    along_y = (x1 - x0) < (y1 - y0)                  # the gap runs along y: the wall is vertical
    side = 1 if rng.random() < 0.5 else -1           # which room the door opens into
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
    cv2.line(img, centre, tuple(np.round(leaf).astype(int)), INK, 1, cv2.LINE_AA)
    a = np.degrees(np.arctan2(*(leaf - hinge)[::-1]))           # image frame: y down, angles clockwise
    b = np.degrees(np.arctan2(*(closed - hinge)[::-1]))
    if abs(b - a) > 180:
        b += 360 if b < a else -360
    lo, hi = sorted((a, b))
    for t in np.arange(lo, hi, 18.0):                # dashes of 9 degrees, gaps of 9 degrees
        cv2.ellipse(img, centre, (int(width), int(width)), 0, float(t), float(min(t + 9, hi)), INK, 1, cv2.LINE_AA)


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
