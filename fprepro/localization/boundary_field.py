"""The outer boundary on the floorplan's walls, between SIFT fits (beyond the paper; III-B, III-C.3).

The paper's filter weights its particles only on frames with an accepted SIFT fit (III-C.2).  On a
stretch without one -- a corridor whose scans all look alike, a room the retrieval keeps missing -- the
cloud follows the odometry alone and drifts with it: on the gallery's architect's sheet 5008 about 350
frames in a row gave no fit and the route ended 1.1 m off.  Yet every frame still has the robot's outer
boundary (III-B: the farthest returns per direction, the building's walls with the furniture left out),
and the floorplan *is* those walls.  This model weights the particles on frames without a fit by how well
that boundary lies on the plan's walls at each particle: nav2's likelihood-field model (the one AMCL uses,
:mod:`fprepro.localization.amcl`), with the beam ends in floorplan pixels through the robot's **own** scale
estimate (``r_px = r_m * ppm``; the true scale is never read), once that estimate has settled
(``min_scale_values`` fits' scales, relative std below ``max_scale_rel_std``)::

    p_i = 1 + sum_b pz_b^3,   pz_b = z_hit exp(-d_b^2 / (2 sigma_px^2)) + z_rand / range_max

``d_b`` the distance (pixels) from beam ``b``'s end, placed by particle ``i``, to the plan's nearest wall
cell (the plan's edge counts as a wall: the world is closed there), ``sigma_px = sigma_hit_m * ppm``; the
particle's log weight grows by ``log p_i``.  As nav2's AMCL, the
field weighs again only after the robot has driven ``update_min_d_m`` or turned ``update_min_a`` since it
last did: consecutive frames see the same walls, and weighting each would count one view many times.  And it
is a local correction, not a global localizer (the walls of one room look like another's): it weighs only a
cloud whose particles lie within ``max_cloud_std_m`` of their weighted mean (RMS) (a global start or a lost cloud is left to the
fits and sensor resetting).  A beam of the
outer boundary without a return adds nothing.  A beam end off the plan counts as far from every wall.

The per-particle, per-beam loop is the AMCL kernel's (:func:`fprepro.localization.kernels.
likelihood_field_weights`, compiled), on a ``pz^3`` grid of the plan kept per ``sigma_px`` (rebuilt only when
the scale estimate moves it by more than ``sigma_tolerance``).  ``FilterConfig.boundary`` switches it:
``"likelihood-field"`` (the kit's default) or ``"none"`` (the paper's filter, ``FilterConfig.paper``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from fprepro.errors import FpreproError
from fprepro.localization import kernels
from fprepro.localization.amcl import beam_indices
from fprepro.scan import Scan


@dataclass(frozen=True)
class BoundaryFieldConfig:
    """nav2's likelihood-field parameters (metres through the robot's scale estimate) and when to apply them."""

    max_beams: int = 60                 # beams of the outer boundary used (evenly spaced), as nav2's max_beams
    sigma_hit_m: float = 0.2            # nav2's sigma_hit
    z_hit: float = 0.95
    z_rand: float = 0.05
    max_scale_rel_std: float = 0.05     # applied only once the scale estimate is this sure ...
    min_scale_values: int = 10          # ... and holds this many fits' scales
    sigma_tolerance: float = 0.05       # the pz^3 grid is rebuilt when sigma_px moves by more than this share
    update_min_d_m: float = 0.25        # nav2's update_min_d: weigh again only after this much travel ...
    update_min_a: float = 0.2           # ... or this much turning (rad) since the field last weighed
    max_cloud_std_m: float = 1.0        # a local correction: only a cloud this compact (RMS distance from its mean)

    def __post_init__(self):
        if int(self.max_beams) < 2:
            raise FpreproError(f"BoundaryFieldConfig.max_beams must be at least 2, got {self.max_beams!r}")
        for name in ("sigma_hit_m", "z_hit", "max_scale_rel_std", "sigma_tolerance", "update_min_d_m", "update_min_a",
                     "max_cloud_std_m"):
            if not float(getattr(self, name)) > 0:
                raise FpreproError(f"BoundaryFieldConfig.{name} must be positive, got {getattr(self, name)!r}")
        if float(self.z_rand) < 0:
            raise FpreproError(f"BoundaryFieldConfig.z_rand must not be negative, got {self.z_rand!r}")


@dataclass
class BoundaryField:
    """The plan's distance to its walls (pixels) and the ``pz^3`` grid of the current ``sigma_px``."""

    distance_px: np.ndarray             # (H + 2, W + 2): 0 on a wall cell (the plan's, or its one-pixel frame),
                                        # else the distance to one; cell (r + 1, c + 1) is the plan's (r, c)
    config: BoundaryFieldConfig = field(default_factory=BoundaryFieldConfig)
    _grid: tuple | None = field(default=None, repr=False)   # (sigma_px, range_max_px, pz3)

    @classmethod
    def from_free(cls, free: np.ndarray, config: BoundaryFieldConfig | None = None) -> "BoundaryField":
        free = np.asarray(free, bool)
        if free.ndim != 2 or free.all() or not free.any():
            raise FpreproError("a boundary field needs an (H, W) free mask with both free and wall cells")
        framed = np.pad(free, 1, constant_values=False)     # the plan's edge is a wall (the world is closed there)
        return cls(ndimage.distance_transform_edt(framed), config or BoundaryFieldConfig())

    def _pz_cubed(self, sigma_px: float, range_max_px: float) -> np.ndarray:
        g = self._grid
        if g is None or abs(sigma_px / g[0] - 1) > self.config.sigma_tolerance or g[1] != range_max_px:
            c, d = self.config, self.distance_px
            pz = c.z_hit * np.exp(-d * d / (2.0 * sigma_px ** 2)) + c.z_rand / range_max_px
            self._grid = g = (sigma_px, range_max_px, np.ascontiguousarray(pz ** 3))
        return g[2]

    def log_weights(self, particles_px: np.ndarray, outer: Scan, pixels_per_meter: float) -> np.ndarray:
        """``log p_i`` ``(N,)`` of the module docstring for particles ``(N, 3)`` (pixels, radians) and the
        robot's outer boundary ``outer`` (metres) at the estimated ``pixels_per_meter``."""
        if outer.unit != "m":
            raise FpreproError(f"the boundary field needs the robot's outer boundary in metres, got {outer.unit!r}")
        ppm = float(pixels_per_meter)
        idx = beam_indices(outer.beams, int(self.config.max_beams))      # nav2's subsampling, as AMCL's
        r, a, hit = outer.ranges[idx], outer.angles[idx], outer.hit[idx]
        ok = hit & np.isfinite(r) & (r > 0) & (r < outer.max_range)
        range_max_px = float(outer.max_range) * ppm
        pz3 = self._pz_cubed(self.config.sigma_hit_m * ppm, range_max_px)
        off = float((self.config.z_rand / range_max_px) ** 3)
        framed = np.array(particles_px, np.float64)          # in the framed grid's cells: one pixel on
        framed[:, :2] += 1.0
        p = kernels.likelihood_field_weights(framed,
                                             np.asarray(r[ok] * ppm, np.float64), np.asarray(a[ok], np.float64),
                                             pz3, off, 1.0)
        return np.log(p)
