"""Outer boundary of a LiDAR frame (paper III-B.2, Fig. 5), and the raw slice it is compared with.

"The outer boundary is extracted by projecting the 3D LiDAR point cloud onto
the XY plane and recording the largest distance at each angle."  For beam
``i`` of ``n`` (angle ``2*pi*i/n``, the layout of the floorplan's virtual scans,
:mod:`fprepro.scan`) the bin holds every return whose azimuth
``atan2(y, x)`` lies within half a beam spacing of it, and

    r_i = max { sqrt(x^2 + y^2) : (x, y, z) in bin i,  h_min <= z + h_sensor <= h_max }

(``estimator="max"``; the kit's default estimates the same wall without the maximum's noise excess, below).

Returns from the ground (below ``h_min`` above the floor) and from the
ceiling (above ``h_max``) are left out first: they are not the walls the
floorplan draws, and a ground return's XY distance only depends on the beam's
elevation.  Walls reach from the floor to the ceiling, so over a low piece of
furniture some ring still reaches the wall behind it and the maximum is the
wall; a tall piece hides the wall from every ring.  The floorplan's virtual
scan sees the walls only, so the outer boundary is what it should be compared
with.

The *raw slice* is what a 2D laser at the sensor's height would report: the
returns of the rings within ``slice_max_elevation`` of the horizon, nearest per
bin -- it stops at any furniture.

Bins with no return keep ``hit = False`` and take the range interpolated
(circularly, over the angle) from the nearest bins that have one, so that one
empty bin does not throw a spike to the sensor's range into the scan image.
Both are :class:`fprepro.scan.Scan` objects with ``unit = "m"``.

A return's bin is that of its ray's azimuth step (:func:`cloud_bins`): the range noise lies along
the ray, so ``atan2(y, x)`` of a point is its ray's azimuth, and the bin of each of the sensor's
``azimuth_steps`` directions is computed once.

**The far-cluster median (beyond the paper, the kit's default; ``estimator="max"`` is the paper's).**
Under range noise of standard deviation ``sigma`` the largest of ``n`` returns of one wall lies about
``sigma * E[max of n standard normals]`` beyond it (1.6 sigma for n = 12, 2.1 sigma for n = 35: 5-7 cm
for the VLP-16's 3 cm), and of the bin's azimuth steps it takes the farthest, which at an oblique wall
is not the range at the beam's angle.  So every room looks larger than drawn, by a few per cent at a few
metres, and the SIFT scale with it.  The kit estimates the wall where the maximum only bounds it:

1. per azimuth step ``s``, the *far cluster* -- the returns within ``far_window`` of the step's farthest
   (the wall's own returns, which all lie at one XY distance up to the noise, while furniture in front of
   it lies nearer) -- and its median ``m_s``;
2. per beam, the same over its steps' ``m_s``: the median of those within ``far_window`` of the
   farthest step (a step that only sees a tall piece of furniture drops out, as it would from the max).

The median of a cluster that holds the wall's returns symmetrically is unbiased, and across a beam's
steps the range varies about linearly, so the median is the range at the beam's centre.  A window of
``far_window >= 3 sigma`` above the wall's median keeps its returns; ``sim.config`` checks it against
the sensor's noise.  Low furniture is still seen over: the rings that pass it hit the wall, and the
wall's returns are the far cluster.

The far-median's two passes and the raw slice run as compiled kernels (:mod:`fprepro.perception.kernels`,
``kernel="numba"``, bit-identical); the numpy code here is their reference (``"numpy"``).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.perception import kernels
from fprepro.scan import DEFAULT_BEAMS, Scan
from fprepro.sensors import PerceptionSpec, PointCloud


def angle_bins(x: np.ndarray, y: np.ndarray, beams: int) -> np.ndarray:
    """Beam index (nearest beam angle) of each XY direction."""
    a = np.arctan2(y, x)
    return np.floor(a * (beams / (2 * np.pi)) + 0.5).astype(np.int64) % beams


@lru_cache(maxsize=16)
def azimuth_bins(azimuth_steps: int, beams: int) -> np.ndarray:
    """Beam index of each of a spinning sensor's azimuth steps (step ``k`` at ``2*pi*k/steps``)."""
    a = 2 * np.pi * np.arange(azimuth_steps) / azimuth_steps
    return angle_bins(np.cos(a), np.sin(a), beams)


def cloud_bins(cloud: PointCloud, keep: np.ndarray, beams: int) -> np.ndarray:
    """Beam index of each kept return of a cloud, from its azimuth step."""
    return azimuth_bins(int(cloud.azimuth_steps), int(beams))[cloud.azimuth[keep]]


def _fill_empty(r: np.ndarray, hit: np.ndarray) -> np.ndarray:
    """Circular linear interpolation of the bins without a return."""
    if hit.all() or not hit.any():
        return r if hit.any() else np.zeros_like(r)
    n = r.size
    idx = np.flatnonzero(hit)
    xp = np.concatenate([idx - n, idx, idx + n])
    fp = np.tile(r[idx], 3)
    out = r.copy()
    out[~hit] = np.interp(np.flatnonzero(~hit), xp, fp)
    return out


def _scan(r: np.ndarray, hit: np.ndarray, max_range: float) -> Scan:
    r = np.where(hit, r, 0.0)
    return Scan(np.minimum(_fill_empty(r, hit), max_range), float(max_range), "m", 0.0, hit)


BOUNDARY_ESTIMATORS = ("far-median", "max")     # the kit's default, the paper's largest distance


def _sorted_groups(values: np.ndarray, groups: np.ndarray, n: int):
    """``values`` sorted by (group, value), their groups, and each group's start and count (``n`` groups)."""
    order = np.lexsort((values, groups))
    counts = np.bincount(groups, minlength=n)
    return values[order], groups[order], np.cumsum(counts) - counts, counts


def far_cluster_median(values: np.ndarray, groups: np.ndarray, n: int, window: float) -> np.ndarray:
    """``(n,)`` per group: the median of its values within ``window`` of its largest (NaN: an empty group)."""
    v, g, start, count = _sorted_groups(np.asarray(values, np.float64), np.asarray(groups, np.int64), n)
    far = np.full(n, -np.inf)
    has = count > 0
    far[has] = v[start[has] + count[has] - 1]
    near = v >= far[g] - window
    v, g = v[near], g[near]                        # still sorted by (group, value)
    count = np.bincount(g, minlength=n)
    start = np.cumsum(count) - count
    out = np.full(n, np.nan)
    has = count > 0
    lo, hi = start[has] + (count[has] - 1) // 2, start[has] + count[has] // 2
    out[has] = 0.5 * (v[lo] + v[hi])
    return out


def xy_ranges(points: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The XY distance (float64) of each kept return."""
    return np.hypot(points[keep, 0].astype(np.float64), points[keep, 1].astype(np.float64))


def _far_median_ranges(cloud: PointCloud, keep: np.ndarray, beams: int,
                       window: float, kernel: str) -> tuple[np.ndarray, np.ndarray]:
    """Per beam: the far-cluster median over its azimuth steps' far-cluster medians, and whether it has one."""
    steps = int(cloud.azimuth_steps)
    bins = azimuth_bins(steps, int(beams))
    if kernel == "numba":
        per_beam = kernels.far_median_ranges(cloud.points, keep, cloud.azimuth, bins, steps, int(beams), float(window))
    else:
        per_step = far_cluster_median(xy_ranges(cloud.points, keep), cloud.azimuth[keep], steps, window)
        seen = np.flatnonzero(np.isfinite(per_step))
        per_beam = far_cluster_median(per_step[seen], bins[seen], beams, window)
    hit = np.isfinite(per_beam)
    return np.where(hit, per_beam, 0.0), hit


def outer_boundary(cloud: PointCloud, beams: int = DEFAULT_BEAMS, min_height: float = 0.15, max_height: float = 2.2,
                   estimator: str = "far-median", far_window: float = PerceptionSpec.boundary_far_window,
                   kernel: str = PerceptionSpec.kernel) -> Scan:
    """The outer boundary per angle bin, ground and ceiling returns left out: ``estimator="max"`` the
    paper's largest XY distance, ``"far-median"`` the kit's far-cluster median (module docstring), by the
    compiled ``kernel`` (``"numba"``) or the numpy reference (``"numpy"``)."""
    if estimator not in BOUNDARY_ESTIMATORS:
        raise FpreproError(f"unknown outer-boundary estimator {estimator!r}; use one of "
                           f"{', '.join(BOUNDARY_ESTIMATORS)}")
    check_kernel(kernel, "perception")
    p = cloud.points
    z = p[:, 2] + cloud.sensor_height
    keep = (z >= min_height) & (z <= max_height)
    if estimator == "far-median":
        ranges, hit = _far_median_ranges(cloud, keep, beams, far_window, kernel)
        return _scan(ranges, hit, cloud.max_range)
    b = cloud_bins(cloud, keep, beams)
    ranges = np.zeros(beams)
    np.maximum.at(ranges, b, xy_ranges(p, keep))
    return _scan(ranges, np.bincount(b, minlength=beams) > 0, cloud.max_range)


def outer_boundary_of(cloud: PointCloud, spec: PerceptionSpec) -> Scan:
    """:func:`outer_boundary` with the robot's ``[perception]`` settings (beams, heights, estimator, kernel)."""
    return outer_boundary(cloud, spec.beams, spec.boundary_min_height, spec.boundary_max_height,
                          spec.boundary_estimator, spec.boundary_far_window, spec.kernel)


def raw_slice(cloud: PointCloud, beams: int = DEFAULT_BEAMS, max_elevation_deg: float = 1.5,
              kernel: str = PerceptionSpec.kernel) -> Scan:
    """The horizontal slice at sensor height: nearest return per bin of the near-horizontal rings (by the
    compiled ``kernel``, ``"numba"``, or the numpy reference, ``"numpy"``)."""
    horizontal = np.abs(cloud.elevations) <= np.deg2rad(max_elevation_deg) + 1e-9
    if kernel == "numba":
        r = kernels.nearest_per_beam(cloud.points, cloud.ring, horizontal, cloud.azimuth,
                                     azimuth_bins(int(cloud.azimuth_steps), int(beams)), int(beams))
        return _scan(r, np.isfinite(r), cloud.max_range)
    keep = np.isin(cloud.ring, np.flatnonzero(horizontal))
    x, y = cloud.points[keep, 0].astype(np.float64), cloud.points[keep, 1].astype(np.float64)
    b = cloud_bins(cloud, keep, beams)
    r = np.full(beams, np.inf)
    np.minimum.at(r, b, np.hypot(x, y))
    hit = np.isfinite(r)
    return _scan(r, hit, cloud.max_range)
