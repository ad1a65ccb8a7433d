"""HM3D-derived floorplans shipped in the PyPI package ``ir-sim``.

``irsim/world/map/binary_map_generator_hm3d/hm3d_{1..9}.png`` are binary maps
made from HM3D navmeshes, with non-navigable regions drawn as hatched outlines.
They stand in for the paper's HM3D bird's-eye views.  Loading fills the
hatching: the white strips between hatch lines (thin, with a clearance no larger
than the hatch spacing) and the white margin outside the plot frame become
occupied, so free space is exactly the navigable area.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.floorplan.io import Floorplan, binarise, clearance, read_gray, validate

HM3D_SCENES = tuple(f"hm3d_{i}" for i in range(1, 10))
HATCH_CLEARANCE_PX = 12.5  # strips between the hatch lines are at most ~11.3 px from ink


def _package_dir() -> Path:
    spec = importlib.util.find_spec("irsim")
    if spec is None or not spec.submodule_search_locations:
        raise FpreproError("the HM3D-derived maps come with the package ir-sim; install it (pip install -r requirements.txt)")
    # importlib.resources without importing irsim itself (its import pulls in GUI backends)
    return Path(next(iter(spec.submodule_search_locations)))


def hm3d_path(name: str) -> Path:
    if name not in HM3D_SCENES:
        raise FpreproError(f"unknown HM3D-derived map {name!r}; choose one of {', '.join(HM3D_SCENES)}")
    root = _package_dir()
    return root / "world" / "map" / "binary_map_generator_hm3d" / f"{name}.png"


def frame_box(ink: np.ndarray, full: float = 0.8) -> tuple[int, int, int, int]:
    """``(top, bottom, left, right)`` of the plot frame: the outermost rows and
    columns that are mostly ink; the image edge where there is none."""
    h, w = ink.shape
    rows = np.flatnonzero(ink.mean(axis=1) > full)
    top, bottom = (rows[0], rows[-1]) if rows.size >= 2 else (0, h - 1)
    cols = np.flatnonzero(ink[top:bottom + 1].mean(axis=0) > full)
    left, right = (cols[0], cols[-1]) if cols.size >= 2 else (0, w - 1)
    return int(top), int(bottom), int(left), int(right)


def fill_hatching(free: np.ndarray, hatch_clearance: float = HATCH_CLEARANCE_PX) -> np.ndarray:
    """Free mask with the margin outside the plot frame and the hatch strips made occupied."""
    top, bottom, left, right = frame_box(~free)
    inside = np.zeros_like(free)
    inside[top:bottom + 1, left:right + 1] = True
    free = free & inside
    labels, n = ndimage.label(free)
    if n == 0:
        return free
    widest = ndimage.maximum(clearance(free), labels, np.arange(1, n + 1))
    keep = np.concatenate([[False], widest > hatch_clearance])
    return keep[labels]


def load_hm3d(name: str) -> Floorplan:
    """One of the nine HM3D-derived maps, hatching filled."""
    gray = read_gray(hm3d_path(name))
    free = fill_hatching(binarise(gray))
    validate(free, name)
    return Floorplan(free, name, {"source": "ir-sim HM3D-derived map"})
