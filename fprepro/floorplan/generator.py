"""A deterministic procedural generator of indoor floorplans.

For training data and tests (paper IV-B.1 trains on many scenes): a building
rectangle inside an open outside margin, an optional corridor, rooms by binary
space partitioning, walls of a given thickness, a door gap in every wall of a
spanning tree of the room adjacency (plus a few extra), an exterior door, and
small fixtures (counters, columns) against walls.  The same parameters and seed
give the same plan, pixel for pixel.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan, validate


@dataclass(frozen=True)
class PlanSpec:
    """Parameters of a generated plan; sizes in pixels."""

    seed: int = 0
    height: int = 300
    width: int = 400
    rooms: int = 7
    wall: int = 3
    door: int = 16
    corridor: bool = True
    outside: int = 20
    exterior_doors: int = 1
    fixtures: int = 4


Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 (inclusive wall centre lines)


def _split(rect: Rect, n: int, rng: np.random.Generator, min_side: int) -> list[Rect]:
    x0, y0, x1, y1 = rect
    if n <= 1:
        return [rect]
    w, h = x1 - x0, y1 - y0
    vertical = w > h if abs(w - h) > 0.2 * max(w, h) else rng.random() < 0.5
    side = w if vertical else h
    if side < 2 * min_side:
        vertical, side = (not vertical), (h if vertical else w)
        if side < 2 * min_side:
            return [rect]
    cut = int(rng.uniform(0.35, 0.65) * side)
    cut = int(np.clip(cut, min_side, side - min_side))
    n1 = max(1, int(round(n * cut / side)))
    n1 = min(n1, n - 1)
    if vertical:
        a, b = (x0, y0, x0 + cut, y1), (x0 + cut, y0, x1, y1)
    else:
        a, b = (x0, y0, x1, y0 + cut), (x0, y0 + cut, x1, y1)
    return _split(a, n1, rng, min_side) + _split(b, n - n1, rng, min_side)


def _shared_wall(a: Rect, b: Rect, min_len: int):
    """The wall segment two rooms share, as ((x0, y0), (x1, y1)), or None."""
    for axis in (0, 1):
        lo, hi = (0, 2) if axis == 0 else (1, 3)
        olo, ohi = (1, 3) if axis == 0 else (0, 2)
        if a[hi] == b[lo] or b[hi] == a[lo]:
            c = a[hi] if a[hi] == b[lo] else a[lo]
            s0, s1 = max(a[olo], b[olo]), min(a[ohi], b[ohi])
            if s1 - s0 >= min_len:
                return ((c, s0), (c, s1)) if axis == 0 else ((s0, c), (s1, c))
    return None


def _cut_door(img: np.ndarray, seg, spec: PlanSpec, rng: np.random.Generator) -> tuple[int, int, int, int]:
    """Open a door gap in wall ``seg``; return the gap as ``(x0, y0, x1, y1)`` px (exclusive upper bounds)."""
    (x0, y0), (x1, y1) = seg
    margin = spec.wall + 2
    if x0 == x1:
        c = int(rng.integers(min(y0, y1) + margin, max(y0, y1) - margin - spec.door + 1))
        gap = (x0 - spec.wall, c, x0 + spec.wall + 1, c + spec.door)
    else:
        c = int(rng.integers(min(x0, x1) + margin, max(x0, x1) - margin - spec.door + 1))
        gap = (c, y0 - spec.wall, c + spec.door, y0 + spec.wall + 1)
    img[gap[1]:gap[3], gap[0]:gap[2]] = 255
    return gap


def _outer_segments(rect: Rect, building: Rect, min_len: int):
    x0, y0, x1, y1 = rect
    bx0, by0, bx1, by1 = building
    segs = []
    if x0 == bx0: segs.append(((x0, y0), (x0, y1)))
    if x1 == bx1: segs.append(((x1, y0), (x1, y1)))
    if y0 == by0: segs.append(((x0, y0), (x1, y0)))
    if y1 == by1: segs.append(((x0, y1), (x1, y1)))
    return [s for s in segs if max(abs(s[1][0] - s[0][0]), abs(s[1][1] - s[0][1])) >= min_len]


def _add_fixtures(img: np.ndarray, rooms: list[Rect], spec: PlanSpec, rng: np.random.Generator) -> None:
    base = ndimage.label(img > 127)[1]
    for _ in range(spec.fixtures):
        x0, y0, x1, y1 = rooms[int(rng.integers(len(rooms)))]
        w, h = x1 - x0, y1 - y0
        if min(w, h) < 8 * spec.wall:
            continue
        fw, fh = int(rng.uniform(0.1, 0.25) * w), int(rng.uniform(0.1, 0.25) * h)
        side = int(rng.integers(4))
        fx = x0 + spec.wall + (int(rng.integers(0, max(1, w - fw - 2 * spec.wall))))
        fy = y0 + spec.wall + (int(rng.integers(0, max(1, h - fh - 2 * spec.wall))))
        if side == 0: fx = x0 + spec.wall
        elif side == 1: fx = x1 - spec.wall - fw
        elif side == 2: fy = y0 + spec.wall
        trial = img.copy()
        if rng.random() < 0.3:  # a column
            r = max(2, min(fw, fh) // 3)
            cv2.circle(trial, (x0 + w // 2, y0 + h // 2), r, 0, -1)
        else:
            trial[fy:fy + fh, fx:fx + fw] = 0
        if ndimage.label(trial > 127)[1] <= base:   # never cut a room off
            img[:] = trial


def generate_plan(spec: PlanSpec = PlanSpec()) -> Floorplan:
    """Draw the plan described by ``spec`` (free = 255)."""
    if spec.height < 64 or spec.width < 64:
        raise FpreproError(f"a generated plan must be at least 64x64 px, got {spec.width}x{spec.height}")
    if spec.rooms < 1 or spec.wall < 1 or spec.door < 2 * spec.wall or spec.outside < 0:
        raise FpreproError(f"inconsistent plan parameters: {spec}")
    rng = np.random.default_rng(spec.seed)
    img = np.full((spec.height, spec.width), 255, np.uint8)
    m = spec.outside + spec.wall
    building = (m, m, spec.width - 1 - m, spec.height - 1 - m)
    min_side = max(spec.door + 4 * spec.wall, min(spec.height, spec.width) // 8)
    x0, y0, x1, y1 = building
    if spec.corridor and spec.rooms >= 3:
        horiz = (x1 - x0) >= (y1 - y0)
        span = (y1 - y0) if horiz else (x1 - x0)
        cw = max(spec.door + 2 * spec.wall, int(span * rng.uniform(0.12, 0.18)))
        c0 = int((y0 if horiz else x0) + span * rng.uniform(0.35, 0.55))
        if horiz:
            corridor, parts = (x0, c0, x1, c0 + cw), [(x0, y0, x1, c0), (x0, c0 + cw, x1, y1)]
        else:
            corridor, parts = (c0, y0, c0 + cw, y1), [(x0, y0, c0, y1), (c0 + cw, y0, x1, y1)]
        n0 = (spec.rooms - 1) // 2
        rooms = _split(parts[0], max(1, n0), rng, min_side) + _split(parts[1], max(1, spec.rooms - 1 - n0), rng, min_side)
        rooms.append(corridor)
    else:
        rooms = _split(building, spec.rooms, rng, min_side)
    for (a0, b0, a1, b1) in rooms:
        cv2.rectangle(img, (a0, b0), (a1, b1), 0, spec.wall)
    min_len = spec.door + 2 * spec.wall + 6
    pairs = [(i, j, s) for i in range(len(rooms)) for j in range(i + 1, len(rooms))
             if (s := _shared_wall(rooms[i], rooms[j], min_len)) is not None]
    order = rng.permutation(len(pairs))
    parent = list(range(len(rooms)))
    doors = []

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for k in order:
        i, j, seg = pairs[k]
        ri, rj = find(i), find(j)
        if ri != rj or rng.random() < 0.15:
            parent[ri] = rj
            doors.append({"gap": _cut_door(img, seg, spec, rng), "exterior": False})
    outer = [s for r in rooms for s in _outer_segments(r, building, min_len)]
    for k in rng.permutation(len(outer))[:spec.exterior_doors]:
        doors.append({"gap": _cut_door(img, outer[k], spec, rng), "exterior": True})
    _add_fixtures(img, [r for r in rooms], spec, rng)
    free = img > 127
    name = f"generated_{spec.seed}"
    validate(free, name)
    return Floorplan(free, name, {"source": "generator", "spec": asdict(spec), "building": building,
                                  "rooms": [tuple(map(int, r)) for r in rooms], "doors": doors})


def generated_plans(seeds, **overrides) -> list[Floorplan]:
    """Plans for a list of seeds, other parameters varied from the seed in a fixed way."""
    plans = []
    for s in seeds:
        rng = np.random.default_rng(10_000 + int(s))
        kw = dict(seed=int(s), height=int(rng.integers(240, 420)), width=int(rng.integers(300, 520)),
                  rooms=int(rng.integers(4, 11)), wall=int(rng.integers(2, 6)), door=int(rng.integers(14, 24)),
                  corridor=bool(rng.random() < 0.7), fixtures=int(rng.integers(0, 7)))
        kw.update(overrides)
        plans.append(generate_plan(PlanSpec(**kw)))
    return plans
