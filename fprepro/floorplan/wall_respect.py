"""Wall respect: the share of FTG edges that cross a wall of the drawing, measured without the reader (issue 33).

The FTG (paper III-A.1) is only as good as the free space it was read from: where a reader keeps a wall's
thin lines as free space, rooms merge and FTG edges run through walls.  This check looks at the drawing
itself, independently of whichever reader made the free mask:

1. ink by local contrast -- OpenCV's adaptive threshold (a pixel darker than the Gaussian-weighted mean of
   its :func:`stroke_kernel` neighbourhood by :data:`CONTRAST` grey levels), on the image's darkest channel;
2. the drawing's **long straight strokes**: morphological openings of the ink with a horizontal and a vertical
   line kernel of :func:`stroke_kernel` pixels -- about 1/32 of the sheet's larger side, odd (31 px on a
   sheet 1000 px wide, 15 at least), longer than any letter, swing arc or short door leaf, shorter than any
   wall between two doors;
3. an FTG edge **crosses a wall** when its polyline, rasterised, touches one of those strokes.

:func:`wall_respect` returns the share of edges that do (0 is a graph that respects every wall).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import networkx as nx
import numpy as np

CONTRAST = 12


@dataclass(frozen=True)
class WallRespect:
    """FTG edges, those crossing one of the drawing's long straight strokes, and their share."""

    edges: int
    crossing: int
    kernel_px: int

    @property
    def crossing_share(self) -> float:
        return self.crossing / self.edges if self.edges else 0.0


def stroke_kernel(shape: tuple[int, int]) -> int:
    """The line kernels' length: about 1/32 of the larger image side, odd, 15 px at least."""
    return max(15, int(max(shape) / 32) | 1)


def long_strokes(image: np.ndarray) -> np.ndarray:
    """The drawing's long horizontal and vertical strokes (bool), from the image alone (module docstring)."""
    img = np.asarray(image)
    light = (img[..., :3].min(axis=2) if img.ndim == 3 else img).astype(np.uint8)
    k = stroke_kernel(light.shape)
    ink = cv2.adaptiveThreshold(light, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C, cv2.THRESH_BINARY_INV, k, CONTRAST)
    across = cv2.morphologyEx(ink, cv2.MORPH_OPEN, np.ones((1, k), np.uint8))
    down = cv2.morphologyEx(ink, cv2.MORPH_OPEN, np.ones((k, 1), np.uint8))
    return (across | down) > 0


def wall_respect(image: np.ndarray, graph: nx.Graph) -> WallRespect:
    """How many FTG edges of ``graph`` (pixels, x = column) touch the drawing's long strokes."""
    strokes = long_strokes(image)
    crossing = 0
    for u, v, d in graph.edges(data=True):
        line = d.get("polyline") or [[graph.nodes[n]["x"], graph.nodes[n]["y"]] for n in (u, v)]
        pts = np.floor(np.asarray(line, float)).astype(np.int32)
        lo = pts.min(axis=0)
        hi = np.minimum(pts.max(axis=0) + 1, strokes.shape[::-1])
        mask = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), np.uint8)        # the edge's bounding box only
        cv2.polylines(mask, [pts - lo], False, 1, 1)
        crossing += bool((strokes[lo[1]:hi[1], lo[0]:hi[0]] & (mask > 0)).any())
    return WallRespect(graph.number_of_edges(), crossing, stroke_kernel(strokes.shape))
