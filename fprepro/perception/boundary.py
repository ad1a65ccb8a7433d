"""Outer boundary of a LiDAR frame (paper III-B.2, Fig. 5), and the raw slice it is compared with.

"The outer boundary is extracted by projecting the 3D LiDAR point cloud onto
the XY plane and recording the largest distance at each angle."  For beam
``i`` of ``n`` (angle ``2*pi*i/n``, the layout of the floorplan's virtual scans,
:mod:`fprepro.scan`) the bin holds every return whose azimuth
``atan2(y, x)`` lies within half a beam spacing of it, and

    r_i = max { sqrt(x^2 + y^2) : (x, y, z) in bin i,  h_min <= z + h_sensor <= h_max }.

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
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from fprepro.scan import DEFAULT_BEAMS, Scan
from fprepro.sensors import PointCloud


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


def outer_boundary(cloud: PointCloud, beams: int = DEFAULT_BEAMS, min_height: float = 0.15,
                   max_height: float = 2.2) -> Scan:
    """The outer boundary (largest XY distance per angle bin, ground and ceiling returns left out)."""
    p = cloud.points
    z = p[:, 2] + cloud.sensor_height
    keep = (z >= min_height) & (z <= max_height)
    x, y = p[keep, 0].astype(np.float64), p[keep, 1].astype(np.float64)
    b = cloud_bins(cloud, keep, beams)
    r = np.zeros(beams)
    np.maximum.at(r, b, np.hypot(x, y))
    hit = np.bincount(b, minlength=beams) > 0
    return _scan(r, hit, cloud.max_range)


def raw_slice(cloud: PointCloud, beams: int = DEFAULT_BEAMS, max_elevation_deg: float = 1.5) -> Scan:
    """The horizontal slice at sensor height: nearest return per bin of the near-horizontal rings."""
    rings = np.flatnonzero(np.abs(cloud.elevations) <= np.deg2rad(max_elevation_deg) + 1e-9)
    keep = np.isin(cloud.ring, rings)
    x, y = cloud.points[keep, 0].astype(np.float64), cloud.points[keep, 1].astype(np.float64)
    b = cloud_bins(cloud, keep, beams)
    r = np.full(beams, np.inf)
    np.minimum.at(r, b, np.hypot(x, y))
    hit = np.isfinite(r)
    return _scan(r, hit, cloud.max_range)
