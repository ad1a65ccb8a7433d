"""Floorplan input (paper III-A.1, first step): image -> binary free-space mask.

"First, we obtain the binary image of the floorplan via simple thresholding."
Any OpenCV-readable image (colour or grey, at least 32 px each way) becomes a
:class:`Floorplan`: a boolean free-space mask in the floorplan pixel frame,
free = bright.  Otsu's threshold is the default; ``threshold`` overrides it.
There is no metric scale anywhere in a floorplan.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from fprepro.clearance import distance_to_occupied
from fprepro.errors import FpreproError
from fprepro.floorplan.cleanup import clean_floorplan
from fprepro.floorplan.line_drawing import read_plan_file

MIN_SIZE_PX = 32
MIN_CLEARANCE_PX = 2.0


@dataclass(frozen=True)
class Floorplan:
    """A scaleless floorplan: ``free[row, col]`` is True where space is free."""

    free: np.ndarray
    name: str = "floorplan"
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    @property
    def occupied(self) -> np.ndarray:
        return ~self.free

    def image(self) -> np.ndarray:
        """The plan as a uint8 image, free = 255, occupied = 0."""
        return np.where(self.free, 255, 0).astype(np.uint8)

    def is_free(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether continuous floorplan points ``(x, y)`` (pixels) lie in free cells."""
        col = np.floor(np.asarray(x, float)).astype(int)
        row = np.floor(np.asarray(y, float)).astype(int)
        h, w = self.free.shape
        inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        out = np.zeros(np.shape(col), bool)
        out[inside] = self.free[row[inside], col[inside]]
        return out


def clearance(free: np.ndarray) -> np.ndarray:
    """Euclidean distance (pixels) of each free cell to the nearest occupied cell or the image edge
    (:func:`fprepro.clearance.distance_to_occupied` of the plan padded with one occupied pixel)."""
    return distance_to_occupied(~np.pad(np.asarray(free, bool), 1))[1:-1, 1:-1]


def validate(free: np.ndarray, name: str, min_clearance_px: float = MIN_CLEARANCE_PX) -> np.ndarray:
    """Refuse plans the interpreter cannot work on, with a one-line reason."""
    free = np.asarray(free, bool)
    if free.ndim != 2 or min(free.shape) < MIN_SIZE_PX:
        raise FpreproError(f"{name}: the floorplan is {'x'.join(map(str, free.shape))} px; "
                           f"it must be at least {MIN_SIZE_PX} px each way")
    if free.all():
        raise FpreproError(f"{name}: the floorplan has no walls (every pixel is free); "
                           "check the image or pass --threshold")
    if not free.any():
        raise FpreproError(f"{name}: the floorplan has no free space (every pixel is occupied); "
                           "free space must be bright -- check the image or pass --threshold")
    if clearance(free).max() < min_clearance_px:
        raise FpreproError(f"{name}: no free region is wider than {2 * min_clearance_px:.0f} px, "
                           "too narrow for a robot; use a larger image or a lower --threshold")
    return free


def binarise(gray: np.ndarray, threshold: float | None = None) -> np.ndarray:
    """Free-space mask of a grey image: Otsu by default, else ``gray > threshold``."""
    gray = np.asarray(gray)
    if gray.dtype != np.uint8:
        g = gray.astype(np.float64)
        span = g.max() - g.min()
        gray = np.zeros(g.shape, np.uint8) if span == 0 else np.round(255 * (g - g.min()) / span).astype(np.uint8)
    if threshold is None:
        if gray.min() == gray.max():
            return np.full(gray.shape, gray.min() > 127)
        threshold, _ = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    elif not 0 <= threshold <= 255:
        raise FpreproError(f"threshold must be between 0 and 255, got {threshold}")
    return gray > threshold


def from_array(image: np.ndarray, name: str = "array", threshold: float | None = None,
               check: bool = True) -> Floorplan:
    """A :class:`Floorplan` from an image array (grey, BGR or BGRA) or a boolean mask."""
    img = np.asarray(image)
    if img.dtype == bool:
        free = img
    else:
        if img.ndim == 3:
            img = cv2.cvtColor(img[..., :3].astype(np.uint8), cv2.COLOR_BGR2GRAY)
        free = binarise(img, threshold)
    if check:
        validate(free, name)
    return Floorplan(np.ascontiguousarray(free, dtype=bool), name)


def read_gray(path: str | Path) -> np.ndarray:
    """Read an image file as grey uint8, or raise a one-line :class:`FpreproError`."""
    p = Path(path)
    if not p.exists():
        raise FpreproError(f"{p}: no such file; give the path of a floorplan image (PNG, JPG, ...)")
    if p.is_dir():
        raise FpreproError(f"{p}: is a directory; give the path of a floorplan image file")
    data = np.fromfile(str(p), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise FpreproError(f"{p}: not a readable image; give a PNG, JPG or other OpenCV-readable file")
    return img


def load_floorplan(path: str | Path, threshold: float | None = None, cleanup: bool = True,
                   reader: str = "auto") -> Floorplan:
    """Load a user's floorplan image (any OpenCV-readable file), cleaned up by default
    (:mod:`fprepro.floorplan.cleanup`: text, dimension lines, door leaves, fixtures, hatching; the
    report is in ``meta["cleanup"]``); a line drawing (double-line walls; ``reader`` ``auto`` decides, or
    ``line`` / ``solid`` force) is read by :mod:`fprepro.floorplan.line_drawing` instead."""
    name = Path(path).name
    raw = from_array(read_gray(path), name, threshold, check=False)
    if not cleanup:
        return Floorplan(validate(raw.free, name), name, {"cleanup": None})
    lined = read_plan_file(path, reader, threshold)
    if lined is not None:
        return Floorplan(validate(lined[0], name), name, {"cleanup": lined[1]})
    validate(raw.free, name)                 # the clean-up measures walls: the plan must have some
    free, report = clean_floorplan(raw.free)
    return Floorplan(validate(free, name), name, {"cleanup": report})
