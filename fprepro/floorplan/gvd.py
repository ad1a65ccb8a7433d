"""Generalised Voronoi Diagram of a grid (paper III-A.1, after Lau et al. [12]).

The brushfire distance map stores, for every cell, the distance to and the
position of its nearest occupied cell (the image border counts as occupied).
Lau et al. keep it up to date under map changes with two waves:

- a *lower* wave from a newly occupied cell ``p``: every cell ``q`` with
  ``|q - p| < d(q)`` takes ``p`` as its nearest obstacle;
- a *raise* wave from a cleared cell ``p``: every cell whose nearest obstacle
  was ``p`` is invalidated and filled again from the obstacles around it.

:class:`DistanceMap` implements both waves exactly and vectorised over the
affected region (a window around the edit, grown until no obstacle outside it
could be nearer), so an incremental update equals a from-scratch build cell for
cell.  The from-scratch build is one vectorised Euclidean feature transform.

Voronoi cells (Lau et al.): a free cell ``s`` and its 4-neighbour ``n`` whose
nearest obstacles ``o_s``, ``o_n`` lie far apart (not the same wall point:
``|o_s - o_n| > sqrt(8)``) straddle the bisector; the one of the two nearer to
it is a Voronoi cell.  :func:`one_pixel_gvd` thins them to the one-pixel-thick,
4-connected GVD ``P_gvd``, and :func:`prune_spurs` removes the short dead-end
spurs that rough walls grow, leaving every branch between junctions intact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph
from skimage.morphology import skeletonize

SEPARATION_MIN_SQ = 8.0   # nearest obstacles closer than 2*sqrt(2) px are the same wall
SPUR_FACTOR = 1.2          # a dead end shorter than 1.2 x its clearance is a spur
SPUR_KAPPA = 0.5           # ... or one whose two sides are mostly one wall (< ~30 degrees apart)


def _sqrt_dist(dr: np.ndarray, dc: np.ndarray) -> np.ndarray:
    return np.sqrt((dr.astype(np.int64) ** 2 + dc.astype(np.int64) ** 2).astype(np.float64))


@dataclass
class DistanceMap:
    """Brushfire distance map with Lau et al.'s dynamic update.

    Arrays are over the image padded by one occupied cell on every side;
    :attr:`distance`, :attr:`voronoi` and :attr:`free` give image-frame views.
    """

    occ: np.ndarray        # (H+2, W+2) bool
    dist: np.ndarray       # (H+2, W+2) float, 0 on obstacles
    near_r: np.ndarray     # (H+2, W+2) int row of the nearest obstacle
    near_c: np.ndarray     # (H+2, W+2) int col of the nearest obstacle
    voro: np.ndarray       # (H+2, W+2) bool Voronoi cells

    # ----------------------------------------------------------- construction
    @classmethod
    def from_free(cls, free: np.ndarray) -> "DistanceMap":
        """From-scratch build, vectorised (no Python loop over cells)."""
        occ = np.ones((free.shape[0] + 2, free.shape[1] + 2), bool)
        occ[1:-1, 1:-1] = ~np.asarray(free, bool)
        dm = cls(occ, *_feature_transform(occ), np.zeros_like(occ))
        dm.voro = voronoi_cells(dm.occ, dm.dist, dm.near_r, dm.near_c)
        return dm

    @property
    def distance(self) -> np.ndarray:
        """Clearance of each image cell (pixels)."""
        return self.dist[1:-1, 1:-1]

    @property
    def voronoi(self) -> np.ndarray:
        return self.voro[1:-1, 1:-1]

    @property
    def free(self) -> np.ndarray:
        return ~self.occ[1:-1, 1:-1]

    # ------------------------------------------------------------ the two waves
    def set_obstacles(self, rows, cols) -> None:
        """Occupy image cells ``(rows, cols)``; lower wave from each."""
        rows, cols = np.atleast_1d(rows) + 1, np.atleast_1d(cols) + 1
        new = ~self.occ[rows, cols]
        rows, cols = rows[new], cols[new]
        if not rows.size:
            return
        self.occ[rows, cols] = True
        reach = int(np.ceil(self.dist.max())) + 1
        box = _Box.around(rows, cols, reach, self.occ.shape)
        for r, c in zip(rows, cols):
            b = _Box.around(np.array([r]), np.array([c]), reach, self.occ.shape)
            rr, cc = b.grid()
            d = _sqrt_dist(rr - r, cc - c)
            win = b.slices()
            better = d < self.dist[win]
            self.dist[win][better] = d[better]
            self.near_r[win][better] = r
            self.near_c[win][better] = c
        self._refresh_voronoi(box.grow(2, self.occ.shape))

    def clear_obstacles(self, rows, cols) -> None:
        """Free image cells ``(rows, cols)``; raise wave, then refill exactly."""
        rows, cols = np.atleast_1d(rows) + 1, np.atleast_1d(cols) + 1
        inner = (rows > 0) & (rows < self.occ.shape[0] - 1) & (cols > 0) & (cols < self.occ.shape[1] - 1)
        rows, cols = rows[inner], cols[inner]
        keep = self.occ[rows, cols]
        rows, cols = rows[keep], cols[keep]
        if not rows.size:
            return
        self.occ[rows, cols] = False
        reach = int(np.ceil(self.dist.max())) + 1
        box = _Box.around(rows, cols, reach, self.occ.shape)
        win = box.slices()
        cleared = np.zeros(self.occ.shape, bool)
        cleared[rows, cols] = True
        raised = cleared[self.near_r[win], self.near_c[win]]          # the raise wave
        rr, cc = box.grid()
        self._refill(rr[raised], cc[raised])
        self._refresh_voronoi(box.grow(2, self.occ.shape))

    def _refill(self, rr: np.ndarray, cc: np.ndarray) -> None:
        """Exact nearest obstacle for cells ``(rr, cc)`` from a growing window."""
        if not rr.size:
            return
        margin = 2 * int(np.ceil(self.dist[rr, cc].max())) + 2
        todo = np.ones(rr.size, bool)
        while todo.any():
            b = _Box.around(rr[todo], cc[todo], margin, self.occ.shape)
            d, nr, nc = _feature_transform(self.occ[b.slices()])
            lr, lc = rr[todo] - b.r0, cc[todo] - b.c0
            dd = d[lr, lc]
            # an obstacle outside the window is at least this far from the cell
            edge = np.minimum.reduce([lr + 1 if b.r0 > 0 else np.full_like(lr, 1 << 30),
                                      b.r1 - b.r0 - lr if b.r1 < self.occ.shape[0] else np.full_like(lr, 1 << 30),
                                      lc + 1 if b.c0 > 0 else np.full_like(lc, 1 << 30),
                                      b.c1 - b.c0 - lc if b.c1 < self.occ.shape[1] else np.full_like(lc, 1 << 30)])
            ok = dd <= edge
            idx = np.flatnonzero(todo)[ok]
            self.dist[rr[idx], cc[idx]] = dd[ok]
            self.near_r[rr[idx], cc[idx]] = nr[lr[ok], lc[ok]] + b.r0
            self.near_c[rr[idx], cc[idx]] = nc[lr[ok], lc[ok]] + b.c0
            todo[idx] = False
            margin *= 2

    def _refresh_voronoi(self, box: "_Box") -> None:
        big = box.grow(1, self.occ.shape)
        win = big.slices()
        v = voronoi_cells(self.occ[win], self.dist[win], self.near_r[win], self.near_c[win], (big.r0, big.c0))
        self.voro[box.slices()] = v[box.r0 - big.r0:box.r1 - big.r0, box.c0 - big.c0:box.c1 - big.c0]


@dataclass(frozen=True)
class _Box:
    r0: int
    r1: int
    c0: int
    c1: int

    @staticmethod
    def around(rows, cols, margin: int, shape) -> "_Box":
        return _Box(max(0, int(rows.min()) - margin), min(shape[0], int(rows.max()) + margin + 1),
                    max(0, int(cols.min()) - margin), min(shape[1], int(cols.max()) + margin + 1))

    def grow(self, m: int, shape) -> "_Box":
        return _Box(max(0, self.r0 - m), min(shape[0], self.r1 + m), max(0, self.c0 - m), min(shape[1], self.c1 + m))

    def slices(self):
        return np.s_[self.r0:self.r1, self.c0:self.c1]

    def grid(self):
        return np.mgrid[self.r0:self.r1, self.c0:self.c1]


def _feature_transform(occ: np.ndarray):
    """Exact Euclidean distance and nearest occupied cell of every cell of ``occ``."""
    if not occ.any():
        big = np.full(occ.shape, np.inf)
        return big, np.zeros(occ.shape, np.int64), np.zeros(occ.shape, np.int64)
    # scipy's distances are sqrt(dr^2 + dc^2) of the feature transform, bit for bit _sqrt_dist's
    dist, idx = ndimage.distance_transform_edt(~occ, return_distances=True, return_indices=True)
    return dist, idx[0].astype(np.int64), idx[1].astype(np.int64)


def voronoi_cells(occ, dist, near_r, near_c, origin=(0, 0)) -> np.ndarray:
    """Voronoi cells of a window (top-left at ``origin``) of a distance map,
    vectorised over all 4-neighbour pairs (array slices, no loop over cells)."""
    h, w = occ.shape
    voro = np.zeros(occ.shape, bool)
    nr, nc = near_r.astype(np.int32), near_c.astype(np.int32)
    d2 = dist * dist
    rows = np.arange(h, dtype=np.int32)[:, None] + origin[0]
    cols = np.arange(w, dtype=np.int32)[None, :] + origin[1]
    for (a, b), (sr, sc) in (((np.s_[:-1, :], np.s_[1:, :]), (1, 0)), ((np.s_[:, :-1], np.s_[:, 1:]), (0, 1))):
        dr, dc = nr[a] - nr[b], nc[a] - nc[b]
        sep = dr * dr + dc * dc
        ra, ca = np.nonzero((sep > SEPARATION_MIN_SQ) & ~occ[a] & ~occ[b])
        rb, cb = ra + sr, ca + sc                         # the neighbour one row down / one column right
        gr_a, gc_a = rows[ra, 0], cols[0, ca]
        gr_b, gc_b = rows[rb, 0], cols[0, cb]
        gap_a = (gr_a - nr[rb, cb]) ** 2 + (gc_a - nc[rb, cb]) ** 2 - d2[ra, ca]
        gap_b = (gr_b - nr[ra, ca]) ** 2 + (gc_b - nc[ra, ca]) ** 2 - d2[rb, cb]
        voro[ra[gap_a <= gap_b], ca[gap_a <= gap_b]] = True
        voro[rb[gap_b <= gap_a], cb[gap_b <= gap_a]] = True
    return voro


def four_connected(skeleton: np.ndarray, free: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """A one-pixel skeleton (8-connected lines, e.g. from skimage's thinning) made 4-connected.

    Each diagonal-only step gets the bridging cell (of the two) with the larger
    clearance, so the 4-neighbourhood criterion of the paper sees the lines as
    connected; then one pixel of each 2x2 block is opened.  Vectorised over the
    skeleton's pixels.  Any :class:`fprepro.stages.GVDMethod` can finish with it.
    """
    skel = np.pad(np.asarray(skeleton, bool) & free, 1)
    clear = np.pad(np.where(free, distance, 0.0), 1)
    rr, cc = np.nonzero(skel)
    for dc in (1, -1):
        diag = skel[rr + 1, cc + dc] & ~skel[rr + 1, cc] & ~skel[rr, cc + dc]
        r, c = rr[diag], cc[diag]
        d1, d2 = clear[r + 1, c], clear[r, c + dc]
        first = d1 >= d2
        skel[r[first] + 1, c[first]] = True
        skel[r[~first], c[~first] + dc] = True
    return _open_blocks(skel[1:-1, 1:-1] & free)


def one_pixel_gvd(voronoi: np.ndarray, free: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Thin Voronoi cells (skimage's thinning) to a one-pixel-thick GVD that is 4-connected."""
    return four_connected(skeletonize(voronoi & free), free, distance)


def brushfire_gvd(distance_map: DistanceMap) -> np.ndarray:
    """The kit's :class:`fprepro.stages.GVDMethod`: Lau et al.'s Voronoi cells, thinned to one pixel."""
    return one_pixel_gvd(distance_map.voronoi, distance_map.free, distance_map.distance)


def _open_blocks(g: np.ndarray, rounds: int = 4) -> np.ndarray:
    """Remove one pixel from each 2x2 block of GVD pixels -- one whose only
    4-neighbours are in the block, so connectivity is kept."""
    g = np.pad(g, 1)
    for _ in range(rounds):
        rr, cc = np.nonzero(g)
        block = g[rr + 1, cc] & g[rr, cc + 1] & g[rr + 1, cc + 1]
        if not block.any():
            break
        br, bc = rr[block], cc[block]
        done = np.zeros(br.size, bool)
        for dr, dc in ((0, 0), (0, 1), (1, 0), (1, 1)):
            r, c = br + dr, bc + dc
            deg = g[r - 1, c].astype(np.int8) + g[r + 1, c] + g[r, c - 1] + g[r, c + 1]
            cand = ~done & (deg == 2) & g[r, c]
            g[r[cand], c[cand]] = False
            done |= cand
    return g[1:-1, 1:-1]


def wide_angle(gvd: np.ndarray, dm: DistanceMap, kappa: float = SPUR_KAPPA) -> np.ndarray:
    """GVD pixels whose nearest obstacles and a 4-neighbour's are far apart for
    their clearance (``|o_s - o_n| > kappa d``): the two sides are different walls.
    Along a spur that a staircase wall grows, they are two steps of one wall."""
    rr, cc = np.nonzero(gvd)
    pr, pc = rr + 1, cc + 1
    best = np.zeros(rr.size)
    for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        sep = np.hypot(dm.near_r[pr, pc] - dm.near_r[pr + dr, pc + dc], dm.near_c[pr, pc] - dm.near_c[pr + dr, pc + dc])
        best = np.maximum(best, sep)
    out = np.zeros_like(gvd)
    out[rr, cc] = best > kappa * np.maximum(dm.dist[pr, pc], 1.0)
    return out


def prune_spurs(gvd: np.ndarray, dm: DistanceMap, min_length: float,
                spur_factor: float = SPUR_FACTOR) -> np.ndarray:
    """Remove dead-end spurs, whole branches at a time (vectorised).

    A dead-end branch (the pixels from a tip to the nearest junction) is a spur
    if it is shorter than ``min_length`` or than ``spur_factor`` times its
    largest clearance (spurs that rough walls grow run straight to the wall,
    length ~ clearance, while a branch into a room corner is about sqrt(2)
    times longer), or if most of it is not :func:`wide_angle` (a staircase
    wall's spur).  Repeated until no spur is left; branches between two
    junctions never have a tip, so they always stay.
    """
    rr, cc = np.nonzero(gvd)
    n = rr.size
    ids = -np.ones((gvd.shape[0] + 2, gvd.shape[1] + 2), np.int64)
    ids[rr + 1, cc + 1] = np.arange(n)
    nbrs = np.stack([ids[rr + 1 + dr, cc + 1 + dc] for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))], 1)
    has = nbrs >= 0
    nbrs = np.where(has, nbrs, 0)
    clearance = dm.distance[rr, cc]
    wide = wide_angle(gvd, dm)[rr, cc]
    alive = np.ones(n, bool)
    for _ in range(8):
        link = has & alive[nbrs] & alive[:, None]
        deg = link.sum(1)
        plain = alive & (deg <= 2)
        i = np.repeat(np.arange(n), 4).reshape(n, 4)
        keep = link & plain[:, None] & plain[nbrs]
        graph = sparse.coo_matrix((np.ones(keep.sum()), (i[keep], nbrs[keep])), shape=(n, n))
        _, lab = csgraph.connected_components(graph, directed=False)
        m = lab.max() + 1
        length = np.bincount(lab[plain], minlength=m)
        tips = np.bincount(lab[plain & (deg <= 1)], minlength=m)
        widest = np.zeros(m)
        np.maximum.at(widest, lab[plain], clearance[plain])
        wide_share = np.bincount(lab[plain], weights=wide[plain], minlength=m) / np.maximum(length, 1)
        junction = alive & (deg >= 3)
        touch = link & junction[:, None] & plain[nbrs]
        touches_junction = np.bincount(lab[nbrs[touch]], minlength=m) > 0
        spur = (tips > 0) & touches_junction & ((length < min_length) | (length < spur_factor * widest)
                                                | (wide_share < 0.5))
        gone = plain & spur[lab]
        if not gone.any():
            break
        alive &= ~gone
    out = np.zeros_like(gvd)
    out[rr[alive], cc[alive]] = True
    return out
