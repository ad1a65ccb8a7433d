"""The line-drawing reader: a CAD export -> binary free space (paper III-A.1, first step; beyond the paper).

The paper's plans are navmesh renderings, walls solid and dark, and "simple thresholding" (one global,
Otsu threshold: :func:`fprepro.floorplan.io.binarise`) reads them.  Plans as architects export them are
line drawings: every wall is two thin parallel lines a few pixels apart, in light grey or coloured
anti-aliased ink on white, with room numbers, door leaves and swing arcs, hatched stairs, atria "open to
below" and a site outside the building (terrain contours, site lines) -- and no solid band anywhere.  One
global threshold keeps the light lines as free space, the rooms merge, and the FTG runs through walls.
Learned parsers read such drawings (Liu et al., ICCV 2017; CubiCasa5k, Kalervo et al., SCIA 2019); this
module is the classical pipeline a kit without labelled drawings can run:

1. **ink by local contrast** (:func:`ink_mask`): a pixel is ink where it is darker than the paper round it by
   :data:`CONTRAST` grey levels, or :data:`NOISE_SIGMAS` times the paper's grain if more (an adaptive threshold against the local paper level: the brightest of the
   lightly smoothed image in a square of about 1/32 of the sheet's larger side, :func:`block_size`, far
   wider than any stroke -- unlike a local mean, dense hatching does not lower it; the lightness of a colour
   image is its darkest channel, so green, red or light-grey ink is ink);
2. **the drawing's own lengths** (:func:`measure_lines`): the stroke width ``s`` (the commonest length of an
   ink run along rows and columns) and the line spacing ``g`` (the commonest length of a free run between two
   ink runs: a wall's two lines, crossed by every scan line that crosses the wall); a wall band is
   ``t_b = 2 s + g`` wide.  Every later length is a multiple of these, never a scale;
3. **text and symbols removed** by their connected components: an ink component no longer than
   :data:`TEXT_BANDS` ``x t_b`` each way and nowhere as thick as a band (room numbers, dimension ticks, small
   symbols) is not ink;
4. **parallel line pairs closed into wall bands**: a morphological closing with a disk of diameter ``g + 2``
   fills the space between a wall's two lines (and between the treads of a hatched stair), then an opening
   with a disk of diameter ``(s + t_b) / 2`` keeps what is band-thick: the walls.  What it removes are
   single strokes -- **door leaves and swing arcs** (their doorways open), furniture outlines, the atrium's
   cross, terrain contours and site lines.  Both disks have odd diameters (centred: nothing shifts), and a
   band's faces are peeled down to its strokes' half-covered ink (:func:`half_covered`; the anti-aliased
   fringe and the paper the closing filled into room corners go), so a wall ends where its outline's stroke
   does and a doorway keeps its drawn width (the fringe and an even disk's one-pixel shift took 2 px off
   every door: 0.96 m doors read as 0.88 m at 0.04 m/px);
5. **the exterior cut away**: free space reached from the sheet's edge through passages wider than
   ``2 x`` :data:`DOOR_WALLS` ``x t_b`` (wider than a door) is outside the building's outer wall and not free;
   the building's outline need not be closed (exterior doors, entrances);
6. **atria and shafts** -- regions closed by walls with no door -- are kept out of the free space: only the
   largest free region (the floor the doors join) stays free.

:func:`choose_reader` decides between this reader and the solid-wall one (:mod:`fprepro.floorplan.cleanup`)
by a measured test, the **paired-stroke share**: the share of the ink (counted along rows and along columns)
in stroke-wide runs that are one of two parallel strokes a line spacing apart.  A line drawing's walls are
such pairs wherever a scan line crosses them (0.3 to 0.5 of its ink); a solid plan's walls are single thick
runs, and its hatching and text are a small share of its ink (under :data:`LINE_SHARE`).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError

CONTRAST = 12.0         # grey levels darker than the paper round it: ink ...
NOISE_SIGMAS = 5.0      # ... or this many times the paper's grain, if that is more
TEXT_BANDS = 6.0        # an ink component shorter than this x t_b each way, thin, closing no hole, is text
OBJECT_BANDS = 12.0     # a component shorter than this x t_b that closes a hole is a free-standing object
OUTLINE_BANDS = 6.0     # wall pieces at least this x t_b long make the building's outline
DOOR_WALLS = 4.0        # the exterior flood passes openings wider than 2 x this x t_b (wider than a door)
LINE_SHARE = 0.2        # paired-stroke share above which a drawing is read as a line drawing
READERS = ("auto", "solid", "line")


@dataclass(frozen=True)
class LineMeasures:
    """The drawing's own lengths (pixels) and the paired-stroke share (:func:`measure_lines`)."""

    stroke_px: int
    spacing_px: int
    paired_share: float

    @property
    def band_px(self) -> int:
        return 2 * self.stroke_px + self.spacing_px


@dataclass(frozen=True)
class LineDrawingReport:
    """What the line-drawing reader measured and changed (pixel counts)."""

    reader: str
    stroke_px: int
    spacing_px: int
    band_px: int
    paired_share: float
    text_removed: int
    strokes_removed: int
    outside_px: int
    closed_regions_px: int


def lightness(image: np.ndarray) -> np.ndarray:
    """A grey uint8 image of ``image`` (grey, BGR or BGRA): the darkest channel of a colour pixel."""
    img = np.asarray(image)
    return (img[..., :3].min(axis=2) if img.ndim == 3 else img).astype(np.uint8)


def block_size(shape: tuple[int, int]) -> int:
    """The adaptive threshold's neighbourhood: an odd side of about 1/32 of the larger image side, 15 at least."""
    return max(15, int(max(shape) / 32) | 1)


def paper_level(light: np.ndarray) -> np.ndarray:
    """The paper's grey level round each pixel: the brightest of the lightly smoothed image in the
    :func:`block_size` square (float32)."""
    smooth = cv2.GaussianBlur(light.astype(np.float32), (0, 0), 1.0)
    return cv2.dilate(smooth, np.ones((block_size(light.shape),) * 2, np.uint8))


def ink_mask(light: np.ndarray) -> np.ndarray:
    """Ink by local contrast: darker than the paper round it (:func:`paper_level`) by :data:`CONTRAST` grey
    levels, or :data:`NOISE_SIGMAS` times the paper's grain if more."""
    light = light.astype(np.float32)
    smooth = cv2.GaussianBlur(light, (0, 0), 1.0)
    paper = paper_level(light)
    residual = light - smooth
    noise = 1.4826 * float(np.median(np.abs(residual - np.median(residual))))     # the paper's grain (MAD)
    return light < paper - max(CONTRAST, NOISE_SIGMAS * noise)


def _runs(mask: np.ndarray, bounded: bool) -> np.ndarray:
    """Lengths of the runs of True along rows of ``mask``; ``bounded``: only runs not touching the image edge."""
    m = np.pad(mask, ((0, 0), (1, 1)))
    d = np.diff(m.astype(np.int8), axis=1)
    r0, c0 = np.nonzero(d == 1)
    _, c1 = np.nonzero(d == -1)
    keep = (c0 > 0) & (c1 < mask.shape[1]) if bounded else np.ones(c0.size, bool)
    return (c1 - c0)[keep]


def _mode(lengths: np.ndarray) -> int:
    return int(np.argmax(np.bincount(lengths))) if lengths.size else 1


def _disk(d: int) -> np.ndarray:
    """A disk of diameter ``d`` rounded up to odd: centred on its middle pixel, so a closing or an opening
    with it shifts nothing (OpenCV anchors an even kernel off-centre, moving every face one pixel)."""
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (max(1, d) | 1,) * 2)


def _bands(ink: np.ndarray, stroke: int, spacing: int) -> tuple[np.ndarray, np.ndarray]:
    """Step 4: the ink closed across a wall's two lines, and what of it is band-thick (the walls)."""
    closed = cv2.morphologyEx(ink.astype(np.uint8), cv2.MORPH_CLOSE, _disk(spacing + 2)).astype(bool)
    holes, n = ndimage.label(~closed)                # the voids a closing leaves where walls meet: band too
    area = np.bincount(holes.ravel(), minlength=n + 1)
    closed |= (area < (2 * stroke + spacing) ** 2)[holes] & (holes > 0)
    opened = cv2.morphologyEx(closed.astype(np.uint8), cv2.MORPH_OPEN,
                              _disk(int((3 * stroke + spacing) / 2 + 0.5))).astype(bool)
    return closed, opened


def half_covered(light: np.ndarray, ink: np.ndarray, stroke: int) -> np.ndarray:
    """The ink a stroke covers at least half: no lighter than halfway between the paper and the darkest ink
    within a stroke width (an anti-aliased line's fringe, a quarter covered, is not)."""
    light = light.astype(np.float32)
    darkest = cv2.erode(light, np.ones((2 * stroke + 1,) * 2, np.uint8))
    return ink & (light <= 0.5 * (paper_level(light) + darkest))


def _peel_faces(walls: np.ndarray, core: np.ndarray, layers: int) -> np.ndarray:
    """Step 4's bands down to their strokes: face pixels that are not half-covered ink (:func:`half_covered`:
    an anti-aliased fringe, or paper the closing filled into a room's corner) are free, up to ``layers``
    times.  The wall ends where its outline's stroke does: a doorway keeps its drawn width, a corner its
    square."""
    walls = walls.copy()
    for _ in range(layers):
        face = walls & ~cv2.erode(walls.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        peel = face & ~core
        if not peel.any():
            break
        walls &= ~peel
    return walls


def _run_table(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every run along the rows of ``mask``, in order: its row, its value and its length."""
    h, w = mask.shape
    change = np.ones((h, w + 1), bool)
    change[:, 1:w] = mask[:, 1:] != mask[:, :-1]
    rows, cols = np.nonzero(change)                       # run starts, then each row's end (col == w)
    ends = cols[1:]
    starts = cols[:-1]
    keep = starts < w
    rows, starts, ends = rows[:-1][keep], starts[keep], ends[keep]
    return rows, mask[rows, starts], ends - starts


def _pairs(mask: np.ndarray, stroke: int, spacing: int) -> int:
    """Ink pixels in stroke-wide runs along rows that are one of a pair: stroke, spacing, stroke (each +-1 px)."""
    rows, ink, length = _run_table(mask)
    strokes = ink & (np.abs(length - stroke) <= 1)
    same = (rows[2:] == rows[:-2])
    paired = strokes[:-2] & same & (np.abs(length[1:-1] - spacing) <= 1) & strokes[2:]
    return int(length[:-2][paired].sum() + length[2:][paired].sum())


def measure_lines(ink: np.ndarray) -> LineMeasures:
    """Stroke width (the commonest ink run along rows and columns), line spacing (the commonest free run
    between two ink runs no longer than three strokes) and the paired-stroke share: the ink, counted along rows
    and along columns, in stroke-wide runs that are one of two parallel strokes a line spacing apart."""
    stroke = _mode(np.concatenate([_runs(ink, False), _runs(ink.T, False)]))
    gaps = np.concatenate([_runs(~ink, True), _runs(~ink.T, True)])
    spacing = _mode(gaps[gaps <= 3 * stroke])
    paired = _pairs(ink, stroke, spacing) + _pairs(ink.T, stroke, spacing)
    return LineMeasures(stroke, spacing, round(paired / max(1, 2 * int(ink.sum())), 4))


def choose_reader(image: np.ndarray, reader: str = "auto") -> str:
    """``"line"`` or ``"solid"``: ``reader`` itself if forced, else the paired-stroke share's verdict."""
    if reader not in READERS:
        raise FpreproError(f"unknown reader {reader!r}; use {', '.join(READERS)}")
    if reader != "auto":
        return reader
    return "line" if measure_lines(ink_mask(lightness(image))).paired_share > LINE_SHARE else "solid"


def _component_extents(labels: np.ndarray, n: int) -> np.ndarray:
    """The longer side of each labelled component's bounding box (index 0: the background, 0)."""
    boxes = ndimage.find_objects(labels)
    return np.array([0] + [max(b[0].stop - b[0].start, b[1].stop - b[1].start) for b in boxes])


def _text_and_objects(ink: np.ndarray, band: int, open_d: int) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: the free-standing objects -- an ink component under OBJECT_BANDS x t_b that closes a hole of
    more than t_b^2 (a desk's or a table's outline, an atrium's inner wall line; not a glyph's counter), with
    its hole -- and the text: the other components under TEXT_BANDS x t_b each way, thinner than the opening's
    disk (room numbers, their glyphs touching or not; dimension ticks, small symbols)."""
    labels, n = ndimage.label(ink, np.ones((3, 3), bool))
    if n == 0:
        return np.zeros_like(ink), np.zeros_like(ink)
    extent = _component_extents(labels, n)
    small_ink = (extent < OBJECT_BANDS * band)[labels] & (labels > 0)
    holes, m = ndimage.label(ndimage.binary_fill_holes(small_ink) & ~small_ink)
    big = np.bincount(holes.ravel(), minlength=m + 1) > band ** 2
    big[0] = False
    inside = big[holes]
    rims = np.unique(labels[cv2.dilate(inside.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
                            & small_ink])
    objects = np.isin(labels, rims) | inside
    depth = ndimage.distance_transform_edt(np.pad(ink, 1))[1:-1, 1:-1]
    thick = np.zeros(n + 1)
    thick[1:] = np.asarray(ndimage.maximum(2 * depth, labels, np.arange(1, n + 1))).reshape(n)
    glyph = (extent < TEXT_BANDS * band) & (thick < open_d)
    glyph[0] = False
    return glyph[labels] & ~objects, objects


def _outside(walls: np.ndarray, band: int) -> np.ndarray:
    """Step 5: outside the building's outline -- its walls (pieces at least OUTLINE_BANDS x t_b long) closed across
    openings up to 2 x DOOR_WALLS x t_b wide (a closing by distance transforms), holes filled, the largest
    piece."""
    labels, n = ndimage.label(walls, np.ones((3, 3), bool))
    if n == 0:
        return np.zeros_like(walls)
    boxes = ndimage.find_objects(labels)
    extent = np.array([max(b[0].stop - b[0].start, b[1].stop - b[1].start) for b in boxes])
    long_walls = np.isin(labels, np.flatnonzero(extent >= OUTLINE_BANDS * band) + 1)
    r = DOOR_WALLS * band
    grown = ndimage.binary_fill_holes(ndimage.distance_transform_edt(~long_walls) <= r)
    inner = ndimage.distance_transform_edt(np.pad(grown, 1))[1:-1, 1:-1] > r
    pieces, m = ndimage.label(inner | long_walls)
    if m == 0:
        return np.zeros_like(walls)
    area = np.bincount(pieces.ravel(), minlength=m + 1)
    area[0] = 0
    return ~ndimage.binary_fill_holes(pieces == int(np.argmax(area)))


def read_line_drawing(image: np.ndarray) -> tuple[np.ndarray, LineDrawingReport]:
    """The free-space mask of a line drawing (grey or BGR image) and what the reader did (module docstring)."""
    light = lightness(image)
    ink = ink_mask(light)
    m = measure_lines(ink)
    open_d = int((3 * m.stroke_px + m.spacing_px) / 2 + 0.5)
    text, objects = _text_and_objects(ink, m.band_px, open_d)
    closed, walls = _bands((ink & ~text) | objects, m.stroke_px, m.spacing_px)
    walls = _peel_faces(walls, half_covered(light, ink, m.stroke_px), m.spacing_px + 2)    # the closing's reach
    outside = _outside(walls, m.band_px)
    free = ~walls & ~outside
    labels, n = ndimage.label(free)
    closed_px = 0
    if n > 1:
        area = np.bincount(labels.ravel(), minlength=n + 1)
        area[0] = 0
        closed_regions = (labels > 0) & (labels != int(np.argmax(area)))
        closed_px = int(closed_regions.sum())
        free &= ~closed_regions
    return free, LineDrawingReport("line", m.stroke_px, m.spacing_px, m.band_px, m.paired_share, int(text.sum()),
                                   int((closed & ~walls & ~outside).sum()), int((outside & ~walls).sum()), closed_px)


def read_plan_file(path, reader: str = "auto", threshold: float | None = None):
    """The line-drawing reader on an image file: ``(free, report)``, or None where the solid-wall reader reads it
    (:func:`choose_reader`; a ``threshold`` given asks for the solid reader's global threshold)."""
    if threshold is not None:
        if reader == "line":
            raise FpreproError("--threshold applies to the solid-wall reader only; the line reader's is local")
        return None
    data = np.fromfile(str(path), dtype=np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None or choose_reader(image, reader) != "line":
        return None
    return read_line_drawing(image)
