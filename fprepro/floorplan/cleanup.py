"""Clean-up of a real floorplan before the interpreter (beyond the paper; on by default for user images).

The paper's plans are navmesh renderings: walls and free space, nothing else.  A real plan also draws
things a robot never sees as walls -- room names and other text, dimension lines, door leaves and swing
arcs -- and things that enclose space a robot cannot use: sanitary fixtures, counters and closets as
closed outlines, hatching.  Left in, every closed outline is a free region of its own with its own FTG
nodes (distractors for retrieval, dead ends for planning), and a hatched area is a comb of parallel edges.

Every length here is relative to the plan's own **wall thickness** ``t_w`` (:func:`wall_thickness`: the
typical ink thickness along the skeleton of the occupied pixels), so the clean-up is scaleless:

1. *isolated thin ink* -- an occupied component no thicker than ``thin_fraction x t_w`` anywhere (text,
   dimension lines, swing arcs, loose strokes) becomes free;
2. *small or narrow free regions* -- a free component whose largest clearance is under
   ``narrow_fraction x t_w`` (the gaps of hatching, a window's glazing lines) or whose area is under
   ``(small_walls x t_w)^2`` (a fixture's or closet's inside) becomes occupied: what it encloses is
   an obstacle;
3. *thin ink attached to walls* -- parts of the occupied mask that a morphological opening with a disk
   of diameter ``thin_fraction x t_w`` removes (door leaves, stray strokes) become free when they touch
   the thick walls at one place only and are strokes (at least ``t_w`` pixels, not the corners an
   opening rounds off); a thin wall, joined to walls at both ends, stays.

A plan with thin walls only (``t_w`` of a pixel or two) is left almost as it is: nothing is thinner than
its walls.  The HM3D maps and generated plans are navmesh-like and never cleaned
(:func:`fprepro.floorplan.sources.open_floorplan`); ``--no-cleanup`` turns it off for an image.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from skimage.morphology import disk, skeletonize

from fprepro.errors import FpreproError


@dataclass(frozen=True)
class CleanupConfig:
    """The clean-up's three thresholds, each a multiple of the plan's own wall thickness."""

    thin_fraction: float = 0.5       # ink no thicker than this x t_w is not a wall
    narrow_fraction: float = 1.0     # a free region whose clearance never reaches this x t_w is not a passage
    small_walls: float = 6.0         # a free region smaller than (this x t_w)^2 is not a room

    def __post_init__(self):
        for name in ("thin_fraction", "narrow_fraction", "small_walls"):
            if not float(getattr(self, name)) > 0:
                raise FpreproError(f"CleanupConfig.{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class CleanupReport:
    """What the clean-up changed (pixel counts) and the wall thickness it measured (pixels)."""

    wall_thickness_px: float
    thin_ink_removed: int
    regions_filled: int
    filled_px: int
    attached_ink_removed: int


def wall_thickness(occupied: np.ndarray) -> float:
    """The plan's typical wall thickness in pixels: the 75th percentile, weighted by skeleton length, of
    twice the distance to free space along the skeleton of the occupied pixels (walls dominate the
    skeleton's length; text and hatching are short or thin)."""
    occupied = np.asarray(occupied, bool)
    if not occupied.any():
        return 0.0
    depth = ndimage.distance_transform_edt(np.pad(occupied, 1, constant_values=False))[1:-1, 1:-1]
    ridge = skeletonize(occupied)
    return float(np.percentile(2.0 * depth[ridge], 75)) if ridge.any() else float(2.0 * depth.max())


def _thickest(labels: np.ndarray, n: int, depth: np.ndarray) -> np.ndarray:
    return np.asarray(ndimage.maximum(2.0 * depth, labels, np.arange(1, n + 1)), float).reshape(n)


def clean_floorplan(free: np.ndarray, config: CleanupConfig = CleanupConfig()) -> tuple[np.ndarray, CleanupReport]:
    """The cleaned free mask of a real plan and a report of what changed (see the module docstring)."""
    free = np.asarray(free, bool).copy()
    t_w = wall_thickness(~free)
    if t_w <= 0:
        return free, CleanupReport(0.0, 0, 0, 0, 0)
    eight = np.ones((3, 3), bool)
    # 1. isolated thin ink
    occ_labels, n_occ = ndimage.label(~free, eight)
    depth = ndimage.distance_transform_edt(np.pad(~free, 1, constant_values=False))[1:-1, 1:-1]
    thin = np.flatnonzero(_thickest(occ_labels, n_occ, depth) <= config.thin_fraction * t_w) + 1
    thin_mask = np.isin(occ_labels, thin)
    free |= thin_mask
    # 2. small or narrow free regions
    free_labels, n_free = ndimage.label(free)
    clearance = ndimage.distance_transform_edt(np.pad(free, 1, constant_values=False))[1:-1, 1:-1]
    widest = np.asarray(ndimage.maximum(clearance, free_labels, np.arange(1, n_free + 1)), float).reshape(n_free)
    area = np.bincount(free_labels.ravel(), minlength=n_free + 1)[1:]
    drop = (widest < config.narrow_fraction * t_w) | (area < (config.small_walls * t_w) ** 2)
    if drop.all():
        drop[np.argmax(area)] = False            # never fill the whole plan: keep its largest region
    filled = np.isin(free_labels, np.flatnonzero(drop) + 1)
    free &= ~filled
    # 3. thin ink attached to walls at one place only (a thin wall joins walls at two: it stays)
    d = max(1, int(round(config.thin_fraction * t_w)))
    opened = ndimage.binary_opening(~free, structure=disk(d // 2)) if d >= 2 else ~free
    attached = ~free & ~opened
    att_labels, n_att = ndimage.label(attached, eight)
    contact_labels, n_contact = ndimage.label(attached & ndimage.binary_dilation(opened, eight), eight)
    first = np.asarray(ndimage.maximum(att_labels, contact_labels, np.arange(1, n_contact + 1)), int).reshape(n_contact)
    contacts = np.bincount(first, minlength=n_att + 1)
    size = np.bincount(att_labels.ravel(), minlength=n_att + 1)
    strokes = (contacts[1:] <= 1) & (size[1:] >= t_w)      # not the corners an opening rounds off
    removed = np.isin(att_labels, np.flatnonzero(strokes) + 1)
    free |= removed
    return free, CleanupReport(round(t_w, 2), int(thin_mask.sum()), int(drop.sum()), int(filled.sum()),
                               int(removed.sum()))
