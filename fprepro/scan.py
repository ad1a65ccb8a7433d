"""The 360° scan shared by every stage (paper III-A.2, III-B.2, III-C).

A :class:`Scan` is a planar range scan with ``n`` beams evenly spaced over a full
turn, beam ``i`` at angle ``angle_min + 2*pi*i/n`` in the scan's own frame
(counter-clockwise from +x towards +y, see :mod:`fprepro.geometry`).  Virtual
scans of the floorplan are in pixels (``unit="px"``); the robot's outer boundary
is in metres (``unit="m"``).  Beams with no return hold ``max_range`` and
``hit = False``.

Two functions serve every later stage:

- :func:`scan_image` renders a scan as the 2D *scan image* that the encoder
  (III-C.1) and SIFT (III-C.2) use.  Resolution: ``size x size`` pixels
  (default 128), float32 in ``[0, 1]``, the scan origin at the image centre
  ``(size/2, size/2)``, image axes parallel to the scan frame's x (column) and
  y (row).  The scan's free area (the polygon through the beam end points) is
  filled with 1, everything else is 0.  Normalisation: ranges are scaled by
  ``pixels_per_unit = radius_fraction * size / q``, where ``q`` is the
  ``quantile`` (default 0.9) of the hit ranges, so a scan's typical extent
  fills the same share of the image whatever its unit or scale; points beyond
  the image are clipped.  The factor is returned, so an image-to-image
  similarity transform can be turned back into units.
- :func:`scan_iou` computes the intersection over union of the free areas of
  two scans placed at two poses in a common frame (IV-B.1's pair labels).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D

DEFAULT_BEAMS = 360
SCAN_IMAGE_SIZE = 128


@dataclass(frozen=True)
class Scan:
    """A 360° range scan; ``ranges`` in ``unit`` ("px" or "m")."""

    ranges: np.ndarray
    max_range: float
    unit: str = "px"
    angle_min: float = 0.0
    hit: np.ndarray | None = None

    def __post_init__(self):
        r = np.asarray(self.ranges, dtype=np.float64)
        if r.ndim != 1 or r.size < 8:
            raise FpreproError(f"a scan needs a 1-D array of at least 8 ranges, got shape {r.shape}")
        if self.unit not in ("px", "m"):
            raise FpreproError(f"scan unit must be 'px' or 'm', got {self.unit!r}")
        object.__setattr__(self, "ranges", r)
        hit = np.isfinite(r) & (r < self.max_range) if self.hit is None else np.asarray(self.hit, bool)
        object.__setattr__(self, "hit", hit)

    @property
    def beams(self) -> int:
        return int(self.ranges.size)

    @property
    def angles(self) -> np.ndarray:
        return beam_angles(self.beams, self.angle_min)

    def points(self) -> np.ndarray:
        """Beam end points ``(n, 2)`` in the scan frame (no-return beams at ``max_range``)."""
        r = np.minimum(self.ranges, self.max_range)
        a = self.angles
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)

    def scaled(self, factor: float, unit: str | None = None) -> "Scan":
        """The same scan with every range multiplied by ``factor`` (a unit change)."""
        return Scan(self.ranges * factor, self.max_range * factor, unit or self.unit, self.angle_min, self.hit)

    def rotated(self, angle: float) -> "Scan":
        """The scan seen from a frame rotated by ``-angle``: beam layout kept, contents shifted."""
        k = int(np.round(angle / (2 * np.pi) * self.beams))
        return Scan(roll_beams(self.ranges, k), self.max_range, self.unit, self.angle_min, roll_beams(self.hit, k))


def beam_angles(beams: int = DEFAULT_BEAMS, angle_min: float = 0.0) -> np.ndarray:
    """Angles (radians) of ``beams`` evenly spaced beams over a full turn."""
    return angle_min + 2.0 * np.pi * np.arange(beams) / beams


@dataclass(frozen=True)
class ScanImage:
    """A rendered scan: ``image`` (size x size float32 in [0, 1]) and its scale."""

    image: np.ndarray
    pixels_per_unit: float


def roll_beams(ranges: np.ndarray, shift) -> np.ndarray:
    """Beams moved ``shift`` places round the turn (a rotation of the scan frame by ``-2*pi*shift/n``).

    ``ranges`` is one scan ``(n,)`` with an integer ``shift``, or a batch ``(b, n)`` with one shift per
    row; beam ``i`` of the result is beam ``i - shift`` of the input (``np.roll``'s convention).
    """
    r = np.asarray(ranges)
    n = r.shape[-1]
    shift = np.asarray(shift)
    idx = (np.arange(n) - shift[..., None]) % n
    return np.take_along_axis(r, np.broadcast_to(idx, r.shape), -1)


def normalisation_ranges(ranges: np.ndarray, hit: np.ndarray, quantile: float = 0.9) -> np.ndarray:
    """The range :func:`scan_image` maps to ``radius_fraction * size``, per scan of a batch ``(b, n)``.

    The ``quantile`` of the hit ranges; 1 where a scan has no hit (or the quantile is not positive).
    Bit for bit ``np.nanquantile`` of the hit ranges (its default linear method), vectorised over the
    batch: each row's hits sorted, then numpy's virtual index ``(n - 1) q`` and its ``_lerp``.
    """
    r = np.atleast_2d(np.asarray(ranges, np.float64))
    valid = np.atleast_2d(np.asarray(hit, bool)) & ~np.isnan(r)
    n = np.count_nonzero(valid, axis=1)
    s = np.sort(np.where(valid, r, np.nan), axis=1)                  # hits first, ascending (NaN last)
    v = (n - 1) * float(quantile)
    prev = np.floor(v)
    above = v >= n - 1                                                # numpy takes the last hit twice
    lo = np.where(above, n - 1, prev).astype(np.intp)
    hi = np.where(above, n - 1, prev + 1).astype(np.intp)
    gamma = v - np.where(above, -1.0, prev)
    rows = np.arange(len(r))
    a, b = s[rows, lo], s[rows, hi]
    with np.errstate(invalid="ignore"):
        diff = b - a
        q = np.where(gamma >= 0.5, b - diff * (1 - gamma), a + diff * gamma)
        q = np.where(n > 0, q, np.nan)
        return np.where(np.isfinite(q) & (q > 0), q, 1.0)


def normalisation_range(scan: Scan, quantile: float = 0.9) -> float:
    """:func:`normalisation_ranges` of one scan."""
    return float(normalisation_ranges(scan.ranges[None], scan.hit[None], quantile)[0])


def scan_image(scan: Scan, size: int = SCAN_IMAGE_SIZE, radius_fraction: float = 0.4,
               quantile: float = 0.9, pixels_per_unit: float | None = None) -> ScanImage:
    """Render ``scan`` as a filled free-area image (see the module docstring)."""
    if pixels_per_unit is None:
        pixels_per_unit = radius_fraction * size / normalisation_range(scan, quantile)
    pts = scan.points() * pixels_per_unit + size / 2.0
    img = np.zeros((size, size), np.uint8)
    poly = np.round(pts * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(img, [poly], 255, lineType=cv2.LINE_AA, shift=4)
    return ScanImage(img.astype(np.float32) / 255.0, float(pixels_per_unit))


def scan_images(scans: list[Scan], size: int = SCAN_IMAGE_SIZE, **kw) -> np.ndarray:
    """Stack of :func:`scan_image` images, shape ``(n, size, size)``.

    Scans of one beam count get their normalisation (:func:`normalisation_ranges`) in one batch."""
    if not scans:
        return np.zeros((0, size, size), np.float32)
    if kw.get("pixels_per_unit") is None and len({s.beams for s in scans}) == 1:
        q = normalisation_ranges(np.stack([s.ranges for s in scans]), np.stack([s.hit for s in scans]),
                                 kw.get("quantile", 0.9))
        ppu = kw.get("radius_fraction", 0.4) * size / q
        kw = {k: v for k, v in kw.items() if k not in ("pixels_per_unit", "quantile")}
        return np.stack([scan_image(s, size, pixels_per_unit=float(p), **kw).image for s, p in zip(scans, ppu)])
    return np.stack([scan_image(s, size, **kw).image for s in scans])


def scan_polygon(scan: Scan, pose: Pose2D) -> np.ndarray:
    """The scan's free-area polygon ``(n, 2)`` in the frame of ``pose``."""
    pts = scan.points()
    c, s = np.cos(pose.theta), np.sin(pose.theta)
    return pts @ np.array([[c, s], [-s, c]]) + np.array([pose.x, pose.y])


def scan_iou(a: Scan, pose_a: Pose2D, b: Scan, pose_b: Pose2D, grid: int = 256) -> float:
    """IoU of the free areas of scans ``a`` and ``b`` at their poses in one frame.

    Both scans must be in the same unit as the poses.  The polygons are
    rasterised on a ``grid x grid`` raster over their joint bounding box.
    """
    if a.unit != b.unit:
        raise FpreproError(f"scan_iou needs scans in one unit, got {a.unit!r} and {b.unit!r}")
    pa, pb = scan_polygon(a, pose_a), scan_polygon(b, pose_b)
    lo = np.minimum(pa.min(0), pb.min(0))
    hi = np.maximum(pa.max(0), pb.max(0))
    k = (grid - 2) / max(float((hi - lo).max()), 1e-9)
    masks = []
    for p in (pa, pb):
        m = np.zeros((grid, grid), np.uint8)
        cv2.fillPoly(m, [np.round(((p - lo) * k + 1) * 16).astype(np.int32).reshape(-1, 1, 2)], 1, shift=4)
        masks.append(m.astype(bool))
    union = np.count_nonzero(masks[0] | masks[1])
    return float(np.count_nonzero(masks[0] & masks[1]) / union) if union else 0.0
