"""AMCL as ROS 2 nav2 runs it, in numpy: the Table II baselines AMCL (s = 1.0 / 0.5 / 2.0) (paper IV-B.2).

Adaptive Monte Carlo Localization is a particle filter over robot poses
``(x, y, theta)`` in a known occupancy map: the odometry motion model spreads
the particles, a laser likelihood field weights them, KLD-sampling resamples
them with an adaptive count, and the published pose is the weighted mean of
the heaviest particle cluster.  This module follows nav2_amcl
(``amcl_node.cpp``, ``differential_motion_model.cpp``,
``likelihood_field_model.cpp``, ``pf/pf.c``, ``pf/pf_kdtree.c``) step by step,
vectorised over particles and beams; its two hottest loops, the likelihood field and
the KLD stop, also compiled (``AmclConfig.kernel``, :mod:`fprepro.localization.kernels`).

References: S. Thrun, W. Burgard, D. Fox, *Probabilistic Robotics* (MIT Press,
2005): Table 5.6 ``sample_motion_model_odometry``, Table 6.3
``likelihood_field_range_finder_model``, Table 8.3 Augmented MCL (recovery),
Table 8.4 KLD-sampling MCL; D. Fox, "Adapting the sample size in particle
filters through KLD-sampling", IJRR 22(12), 2003.

The map.  AMCL is given a free mask (rows = y, cols = x) and a resolution in
metres per pixel and trusts both: the experiment harness passes ``s`` times the
true resolution, which is how the paper's wrong-scale baselines arise.  Map
frame: metres, ``x = col * res``, ``y = row * res``, pixel ``(col, row)``
covers ``[col, col+1) * res`` (the kit's floorplan frame scaled, no reflection).
Poses, odometry and scans are in metres.  The odometry increments of
:meth:`Amcl.update` are in the previous odometry pose's frame (as
:class:`fprepro.sim.observation.OdometryIncrement`).  The laser sits at the
robot's origin.

Parameters (:class:`AmclConfig`), nav2's names and defaults::

    min_particles, max_particles   500, 2000      KLD-sampling bounds on the particle count
    alpha1 .. alpha4               0.2            nav2_amcl::DifferentialMotionModel noise
    laser_likelihood_max_dist      2.0 m          the likelihood field's distance cap
    laser_max_range                None           nav2's -1: the scan's own max range
    max_beams                      60             beams used per scan
    z_hit, z_rand, sigma_hit       0.5, 0.5, 0.2 m  likelihood field mixture
    update_min_d, update_min_a     0.25 m, 0.2 rad  motion that triggers a filter update
    resample_interval              1              filter updates per resampling
    recovery_alpha_slow, _fast     0.0, 0.0       Augmented-MCL averages (0: recovery off)
    pf_err, pf_z                   0.05, 0.99     the KLD bound's error and quantile
    initial_std                    0.5 m, 0.5 m, pi/12  nav2's init_cov_ (0.5^2, 0.5^2, (pi/12)^2)
    map_obstacles                  "surface"      the kit's: how the floorplan becomes the map (LikelihoodField)
    kernel                         "numba"        the kit's: the likelihood field and the KLD stop compiled
                                                  (fprepro.localization.kernels), or "numpy" (the reference)

KLD bins are nav2's hard-coded 0.5 m x 0.5 m x 10 deg (:data:`KLD_BIN`).

One :meth:`Amcl.update` (nav2's ``laserReceived``):

1. The odometry increment is accumulated into the odometry pose (odom frame =
   the robot frame at construction).
2. A filter update runs only when, since the last one, ``|dx|`` or ``|dy|`` in
   the odom frame exceeds ``update_min_d`` or ``|dtheta|`` exceeds
   ``update_min_a`` (nav2 tests each axis, not the Euclidean distance), or when
   it is the first update after ``init_pose``/``init_global`` (nav2 sets
   ``pf_init_ = false`` on a new initial pose).  Then: the motion model with
   the whole motion since the last update, the sensor model, and every
   ``resample_interval``-th time KLD resampling; the estimate is recomputed.
3. Between updates the particles stay put and the published pose is the last
   estimate composed with the odometry since then (nav2 publishes a fixed
   map->odom transform).

Where this differs from nav2, on purpose: map lookups use the kit's pixel
convention exactly (nav2's ``MAP_GXWX`` rounds, a half-cell shift); particle
headings are wrapped to ``[-pi, pi)`` and the theta bins are circular (nav2
bins the unwrapped heading); random poses are free-cell centres with uniform
heading (as nav2's ``uniformPoseGenerator``); recovery needs both alphas > 0.
nav2 passes ``pf_z`` (0.99) as the normal quantile itself, and so does this;
nav2's mean weight for ``w_slow``/``w_fast`` is that of the prior-weighted
factors, ``mean(p) / N`` after a resampling, and so is this one's.

What to expect: nav2's factor ``1 + sum pz^3`` is flat (a pose 0.3 m off still
scores about two thirds of the true one), so with the default alphas of 0.2 the
cloud stays some 0.3 m wide and the estimate wanders by 0.1-0.2 m even with a
perfect laser and exact odometry -- the size of Table II's AMCL (s = 1.0) ATE.

Determinism: every draw uses the ``numpy.random.Generator`` given
(``np.random.default_rng(0)`` when none is), no global state.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.geometry import Pose2D, wrap_angle
from fprepro.localization import kernels
from fprepro.scan import Scan

KLD_BIN = (0.5, 0.5, float(np.deg2rad(10.0)))   # pf_kdtree.c: size[] = 0.5 m, 0.5 m, 10 deg
THETA_BINS = int(round(2.0 * np.pi / KLD_BIN[2]))
MIN_TRANS_FOR_BEARING = 0.01                    # m; nav2 sets delta_rot1 = 0 below this
NEIGHBOURS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if i or j or k])


@dataclass(frozen=True)
class AmclConfig:
    """nav2_amcl's parameters (names and defaults of nav2, see the module docstring); metres, radians."""

    min_particles: int = 500
    max_particles: int = 2000
    alpha1: float = 0.2
    alpha2: float = 0.2
    alpha3: float = 0.2
    alpha4: float = 0.2
    laser_likelihood_max_dist: float = 2.0
    laser_max_range: float | None = None
    max_beams: int = 60
    z_hit: float = 0.5
    z_rand: float = 0.5
    sigma_hit: float = 0.2
    update_min_d: float = 0.25
    update_min_a: float = 0.2
    resample_interval: int = 1
    recovery_alpha_slow: float = 0.0
    recovery_alpha_fast: float = 0.0
    pf_err: float = 0.05
    pf_z: float = 0.99
    initial_std: tuple[float, float, float] = (0.5, 0.5, float(np.pi / 12.0))
    map_obstacles: str = "surface"         # how the floorplan becomes the occupancy map (LikelihoodField)
    kernel: str = "numba"                  # likelihood field and KLD stop: compiled, or "numpy" (the reference)

    def __post_init__(self):
        if not (1 <= int(self.min_particles) <= int(self.max_particles)):
            raise FpreproError(f"AMCL needs 1 <= min_particles <= max_particles, got "
                               f"{self.min_particles} and {self.max_particles}")
        if int(self.max_beams) < 2 or int(self.resample_interval) < 1:
            raise FpreproError(f"AMCL needs max_beams >= 2 and resample_interval >= 1, got "
                               f"{self.max_beams} and {self.resample_interval}")
        nonneg = dict(alpha1=self.alpha1, alpha2=self.alpha2, alpha3=self.alpha3, alpha4=self.alpha4,
                      z_hit=self.z_hit, z_rand=self.z_rand, update_min_d=self.update_min_d,
                      update_min_a=self.update_min_a, recovery_alpha_slow=self.recovery_alpha_slow,
                      recovery_alpha_fast=self.recovery_alpha_fast)
        positive = dict(laser_likelihood_max_dist=self.laser_likelihood_max_dist, sigma_hit=self.sigma_hit,
                        pf_err=self.pf_err, pf_z=self.pf_z)
        if self.laser_max_range is not None:
            positive["laser_max_range"] = self.laser_max_range
        for name, v in nonneg.items():
            if not np.isfinite(v) or v < 0:
                raise FpreproError(f"AMCL parameter {name} must be a non-negative number, got {v!r}")
        for name, v in positive.items():
            if not np.isfinite(v) or v <= 0:
                raise FpreproError(f"AMCL parameter {name} must be a positive number, got {v!r}")
        if len(self.initial_std) != 3 or any(not np.isfinite(v) or v < 0 for v in self.initial_std):
            raise FpreproError(f"AMCL initial_std must be three non-negative numbers, got {self.initial_std!r}")
        check_kernel(self.kernel, "AMCL")

    @property
    def alphas(self) -> tuple[float, float, float, float]:
        return (self.alpha1, self.alpha2, self.alpha3, self.alpha4)


# ---------------------------------------------------------------------------- map

def _check_free(free) -> np.ndarray:
    free = np.asarray(free)
    if free.ndim != 2 or free.size == 0 or not free.astype(bool).any():
        raise FpreproError(f"AMCL needs a 2-D free mask with free cells, got shape {free.shape} "
                           f"with {int(np.count_nonzero(free))} free")
    return free.astype(bool)


def _check_resolution(res) -> float:
    r = float(res)
    if not np.isfinite(r) or r <= 0:
        raise FpreproError(f"AMCL map resolution must be a positive number of metres per pixel, got {res!r}")
    return r


MAP_OBSTACLES = ("surface", "filled")


def wall_surface(free: np.ndarray) -> np.ndarray:
    """The occupied cells a laser can see: non-free cells with a free 8-neighbour (the walls' faces)."""
    return ~free & ndimage.binary_dilation(free, structure=np.ones((3, 3), bool))


class LikelihoodField:
    """Distance (m) from each cell to the nearest occupied cell, capped at ``max_dist`` (nav2's ``occ_dist``).

    ``obstacles`` says how the floorplan becomes nav2's occupancy map.  ``"surface"`` (default): the
    walls' faces are occupied (:func:`wall_surface`) and everything else that is not free is *unknown*,
    as in a map a SLAM run would save, so nav2's field (the distance to the nearest *occupied* cell)
    is low only near a face.  ``"filled"``: every non-free cell is occupied, as map_server reads a
    black-filled image -- then a beam that ends anywhere inside a thick black region (a wall mass, the
    outside of the building) scores as a perfect hit, particles that wander into walls score as well
    as the true pose and AMCL drifts off on the HM3D-derived plans (measured on hm3d_9: 8 m after 25 m
    with a perfect laser).
    """

    def __init__(self, free: np.ndarray, resolution_m_per_px: float, max_dist: float = 2.0,
                 obstacles: str = "surface"):
        self.free = _check_free(free)
        self.resolution = _check_resolution(resolution_m_per_px)
        self.max_dist = float(max_dist)
        if obstacles not in MAP_OBSTACLES:
            raise FpreproError(f"AMCL map obstacles must be one of {MAP_OBSTACLES}, got {obstacles!r}")
        occupied = wall_surface(self.free) if obstacles == "surface" else ~self.free
        if not occupied.any():
            d = np.full(self.free.shape, self.max_dist)
        else:
            d = ndimage.distance_transform_edt(~occupied) * self.resolution
        self.distance = np.minimum(d, self.max_dist)
        self._pz_cubed: dict = {}

    def pz_cubed(self, config: "AmclConfig", range_max: float) -> tuple[np.ndarray, float]:
        """``pz^3`` of every cell and of an end point off the map (``d = max_dist``), ``pz`` the beam factor
        of :func:`likelihood_field_weights` (numpy's arithmetic, computed once per parameters and range)."""
        key = (config.z_hit, config.sigma_hit, config.z_rand, range_max)
        if key not in self._pz_cubed:
            d = np.append(self.distance.ravel(), self.max_dist)
            pz3 = (config.z_hit * np.exp(-d * d / (2.0 * config.sigma_hit ** 2)) + config.z_rand / range_max) ** 3
            self._pz_cubed[key] = (pz3[:-1].reshape(self.shape), float(pz3[-1]))
        return self._pz_cubed[key]

    @property
    def shape(self) -> tuple[int, int]:
        return self.free.shape

    def cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(row, col, inside)`` of metre points ``(..., 2)``; rows/cols are 0 where ``inside`` is False."""
        p = np.asarray(points, dtype=float)
        colf = np.floor(p[..., 0] / self.resolution)
        rowf = np.floor(p[..., 1] / self.resolution)
        h, w = self.shape
        inside = (colf >= 0) & (colf < w) & (rowf >= 0) & (rowf < h)
        return np.where(inside, rowf, 0).astype(np.intp), np.where(inside, colf, 0).astype(np.intp), inside

    def lookup(self, points: np.ndarray) -> np.ndarray:
        """Distances (m) at metre points ``(..., 2)``; points off the map get ``max_dist``."""
        row, col, inside = self.cells(points)
        return np.where(inside, self.distance[row, col], self.max_dist)


def uniform_free_poses(free: np.ndarray, resolution: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` poses at centres of uniformly drawn free cells, headings uniform in ``[-pi, pi)`` (metres)."""
    cells = np.flatnonzero(free)
    pick = cells[rng.integers(0, cells.size, size=n)]
    row, col = np.divmod(pick, free.shape[1])
    theta = rng.random(n) * 2.0 * np.pi - np.pi
    return np.stack([(col + 0.5) * resolution, (row + 0.5) * resolution, theta], axis=1)


# ---------------------------------------------------------------------------- motion model

def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a ⊕ b`` for poses ``(3,)``."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap_angle(a[2] + b[2]))])


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The motion ``d`` with ``b ⊕ d = a``."""
    c, s = np.cos(b[2]), np.sin(b[2])
    dx, dy = a[0] - b[0], a[1] - b[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, float(wrap_angle(a[2] - b[2]))])


def _noise_angle(rot: float) -> float:
    """nav2: ``min(|rot|, |pi - rot|)`` (wrapped), so backward motion is as noisy as forward."""
    return float(min(abs(wrap_angle(rot)), abs(wrap_angle(rot - np.pi))))


def sample_motion_odometry(particles: np.ndarray, delta: Pose2D, alphas, rng: np.random.Generator) -> np.ndarray:
    """Move ``particles`` ``(N, 3)`` by the odometry motion ``delta`` (previous pose's frame), with noise.

    Probabilistic Robotics Table 5.6 as nav2's ``DifferentialMotionModel``: ``rot1 = atan2(dy, dx)``
    (0 when the translation is under 1 cm), ``rot2 = dtheta - rot1``; each of ``rot1``, ``trans``,
    ``rot2`` loses a zero-mean Gaussian with standard deviation ``sqrt(a1 rot1'^2 + a2 trans^2)``,
    ``sqrt(a3 trans^2 + a4 rot1'^2 + a4 rot2'^2)``, ``sqrt(a1 rot2'^2 + a2 trans^2)`` where
    ``rot' = min(|rot|, |pi - rot|)``.  Headings come back wrapped to ``[-pi, pi)``.
    """
    p = np.asarray(particles, dtype=float)
    a1, a2, a3, a4 = (float(a) for a in alphas)
    trans = float(np.hypot(delta.x, delta.y))
    rot1 = float(np.arctan2(delta.y, delta.x)) if trans >= MIN_TRANS_FOR_BEARING else 0.0
    rot2 = float(wrap_angle(delta.theta - rot1))
    r1n, r2n = _noise_angle(rot1), _noise_angle(rot2)
    noise = rng.standard_normal((3, p.shape[0]))
    rot1_h = wrap_angle(rot1 - noise[0] * np.sqrt(a1 * r1n ** 2 + a2 * trans ** 2))
    trans_h = trans - noise[1] * np.sqrt(a3 * trans ** 2 + a4 * r1n ** 2 + a4 * r2n ** 2)
    rot2_h = wrap_angle(rot2 - noise[2] * np.sqrt(a1 * r2n ** 2 + a2 * trans ** 2))
    heading = p[:, 2] + rot1_h
    return np.stack([p[:, 0] + trans_h * np.cos(heading), p[:, 1] + trans_h * np.sin(heading),
                     wrap_angle(heading + rot2_h)], axis=1)


# ---------------------------------------------------------------------------- sensor model

def beam_indices(beams: int, max_beams: int) -> np.ndarray:
    """nav2's beam subsampling: every ``max(1, (beams - 1) // (max_beams - 1))``-th beam from beam 0."""
    step = max(1, (beams - 1) // (max_beams - 1))
    return np.arange(0, beams, step)


def laser_range_max(scan: Scan, config: AmclConfig) -> float:
    """nav2: ``min(scan max range, laser_max_range)`` when ``laser_max_range`` is set."""
    return float(scan.max_range if config.laser_max_range is None else min(scan.max_range, config.laser_max_range))


def likelihood_field_weights(particles: np.ndarray, scan: Scan, field: LikelihoodField,
                             config: AmclConfig) -> np.ndarray:
    """nav2's ``LikelihoodFieldModel`` factor ``p = 1 + sum_beams pz^3`` for each particle ``(N,)``.

    ``pz = z_hit exp(-d^2 / (2 sigma_hit^2)) + z_rand / range_max`` with ``d`` the likelihood field at
    the beam's end point.  Beams without a return, at or beyond ``range_max``, NaN or non-positive
    are skipped (they add nothing).  ``config.kernel`` ``"numba"``: one end point at a time
    (:func:`fprepro.localization.kernels.likelihood_field_weights`); ``"numpy"``: all at once, the reference.
    """
    _check_metres(scan)
    p = np.asarray(particles, dtype=float)
    range_max = laser_range_max(scan, config)
    idx = beam_indices(scan.beams, config.max_beams)
    r, a, hit = scan.ranges[idx], scan.angles[idx], scan.hit[idx]
    ok = hit & np.isfinite(r) & (r > 0) & (r < range_max)
    r, a = r[ok], a[ok]
    if config.kernel == "numba":
        pz3, off = field.pz_cubed(config, range_max)
        return kernels.likelihood_field_weights(np.ascontiguousarray(p), np.asarray(r, np.float64),
                                                np.asarray(a, np.float64), pz3, off, field.resolution)
    heading = p[:, 2:3] + a[None, :]
    ends = np.stack([p[:, 0:1] + r * np.cos(heading), p[:, 1:2] + r * np.sin(heading)], axis=-1)
    d = field.lookup(ends)
    pz = config.z_hit * np.exp(-d * d / (2.0 * config.sigma_hit ** 2)) + config.z_rand / range_max
    return 1.0 + np.sum(pz ** 3, axis=1)


def _check_metres(scan: Scan) -> None:
    if scan.unit != "m":
        raise FpreproError(f"AMCL needs the robot's laser scan in metres, got unit {scan.unit!r}; "
                           "pass the raw slice of the LiDAR, not a floorplan virtual scan")


# ---------------------------------------------------------------------------- KLD sampling and clusters

def kld_sample_limit(k, config: AmclConfig) -> np.ndarray:
    """nav2's ``pf_resample_limit``: particles needed for ``k`` occupied bins (Fox 2003), clipped.

    ``n = ceil((k - 1) / (2 pf_err) * (1 - 2/(9(k-1)) + sqrt(2/(9(k-1))) pf_z)^3)``, within
    ``[min_particles, max_particles]``; ``k <= 1`` gives ``max_particles`` as in nav2.
    """
    k = np.asarray(k, dtype=float)
    km1 = np.maximum(k - 1.0, 1.0)
    b = 2.0 / (9.0 * km1)
    x = 1.0 - b + np.sqrt(b) * config.pf_z
    n = np.ceil(km1 / (2.0 * config.pf_err) * x ** 3)
    n = np.clip(n, config.min_particles, config.max_particles)
    return np.where(k <= 1, config.max_particles, n).astype(np.int64)


def bin_keys(particles: np.ndarray) -> np.ndarray:
    """KLD bin indices ``(N, 3)``: ``floor(x / 0.5)``, ``floor(y / 0.5)``, heading bin in ``0..35``."""
    p = np.asarray(particles, dtype=float)
    ix = np.floor(p[:, 0] / KLD_BIN[0])
    iy = np.floor(p[:, 1] / KLD_BIN[1])
    it = np.mod(np.floor((wrap_angle(p[:, 2]) + np.pi) / KLD_BIN[2]), THETA_BINS)
    return np.stack([ix, iy, it], axis=1).astype(np.int64)


def _encoder(keys: np.ndarray):
    """A function of bin keys to int64 codes that keeps every +-1 neighbour of ``keys`` distinct."""
    x0, y0 = keys[:, 0].min() - 1, keys[:, 1].min() - 1
    ny = int(keys[:, 1].max() - y0) + 2
    return lambda ix, iy, it: ((ix - x0) * ny + (iy - y0)) * THETA_BINS + np.mod(it, THETA_BINS)


def kld_count(keys: np.ndarray, config: AmclConfig) -> int:
    """How many of the drawn samples (bins ``keys``, in draw order) nav2's KLD loop keeps.

    nav2 inserts samples one by one and stops as soon as ``count > limit(occupied bins)``; here the
    occupied-bin count after each sample is a cumulative sum over first occurrences (``config.kernel``
    ``"numba"``: nav2's loop itself, :func:`fprepro.localization.kernels.kld_count`; the same count).
    """
    code = _encoder(keys)(keys[:, 0], keys[:, 1], keys[:, 2])
    if config.kernel == "numba":
        return int(kernels.kld_count(code, kld_sample_limit(np.arange(1, code.size + 1), config)))
    _, first = np.unique(code, return_index=True)
    new = np.zeros(code.size, bool)
    new[first] = True
    count = np.arange(1, code.size + 1)
    stop = np.flatnonzero(count > kld_sample_limit(np.cumsum(new), config))
    return int(stop[0] + 1) if stop.size else int(code.size)


def kld_resample(particles: np.ndarray, weights: np.ndarray, config: AmclConfig, rng: np.random.Generator,
                 random_poses=None, w_diff: float = 0.0) -> np.ndarray:
    """nav2's ``pf_update_resample``: draw by weight (with replacement) until the KLD bound is met.

    ``max_particles`` candidates are drawn at once; each is, with probability ``w_diff``, replaced
    by ``random_poses(k)`` (recovery); the first :func:`kld_count` of them are kept.
    """
    w = np.asarray(weights, dtype=float)
    cdf = np.cumsum(w)
    m = config.max_particles
    idx = np.minimum(np.searchsorted(cdf / cdf[-1], rng.random(m), side="right"), w.size - 1)
    cand = np.asarray(particles, dtype=float)[idx]
    if w_diff > 0 and random_poses is not None:
        replace = rng.random(m) < w_diff
        if replace.any():
            cand[replace] = random_poses(int(np.count_nonzero(replace)))
    return cand[:kld_count(bin_keys(cand), config)]


def cluster_labels(particles: np.ndarray) -> np.ndarray:
    """Cluster index of each particle: connected occupied KLD bins (26-neighbourhood, circular heading)."""
    keys = bin_keys(particles)
    enc = _encoder(keys)
    codes, inv = np.unique(enc(keys[:, 0], keys[:, 1], keys[:, 2]), return_inverse=True)
    bins = keys[np.unique(inv, return_index=True)[1]]          # one key per code, in code order
    nb = enc(*(bins[:, None, j] + NEIGHBOURS[None, :, j] for j in range(3)))     # (bins, 26) neighbour codes
    pos = np.minimum(np.searchsorted(codes, nb), codes.size - 1)
    found = codes[pos] == nb
    src = np.broadcast_to(np.arange(codes.size)[:, None], nb.shape)[found]
    graph = coo_matrix((np.ones(src.size), (src, pos[found])), shape=(codes.size, codes.size))
    _, label = connected_components(graph, directed=False)
    return label[inv.ravel()]


def best_cluster_mean(particles: np.ndarray, weights: np.ndarray) -> Pose2D:
    """Weighted mean (circular for theta) of the cluster of largest total weight (nav2's published pose)."""
    p = np.asarray(particles, dtype=float)
    w = np.asarray(weights, dtype=float)
    label = cluster_labels(p)
    best = int(np.argmax(np.bincount(label, weights=w)))
    sel = label == best
    ws = w[sel] / w[sel].sum()
    q = p[sel]
    theta = np.arctan2(ws @ np.sin(q[:, 2]), ws @ np.cos(q[:, 2]))
    return Pose2D(float(ws @ q[:, 0]), float(ws @ q[:, 1]), float(theta))


# ---------------------------------------------------------------------------- the filter

class Amcl:
    """nav2's AMCL on a free mask at a given resolution (the map is trusted; see the module docstring)."""

    def __init__(self, free: np.ndarray, resolution_m_per_px: float, config: AmclConfig = AmclConfig(),
                 rng: np.random.Generator | None = None):
        self.config = config
        self.field = LikelihoodField(free, resolution_m_per_px, config.laser_likelihood_max_dist,
                                     config.map_obstacles)
        self.rng = np.random.default_rng(0) if rng is None else rng
        self._particles = np.zeros((0, 3))
        self._weights = np.zeros(0)
        self._odom = np.zeros(3)              # odometry pose in the odom frame
        self._odom_at_update = np.zeros(3)    # nav2's pf_odom_pose_
        self._estimate: Pose2D | None = None  # map pose at the last filter update
        self._force = False
        self._resample_count = 0
        self._w_slow = self._w_fast = 0.0

    # -- state
    @property
    def resolution(self) -> float:
        return self.field.resolution

    @property
    def particles(self) -> np.ndarray:
        """``(N, 3)`` poses ``(x, y, theta)`` in the map frame (metres), read-only."""
        v = self._particles.view()
        v.flags.writeable = False
        return v

    @property
    def weights(self) -> np.ndarray:
        """``(N,)`` normalised weights, read-only."""
        v = self._weights.view()
        v.flags.writeable = False
        return v

    @property
    def count(self) -> int:
        return int(self._particles.shape[0])

    # -- initialisation (nav2: initial pose / global localization service)
    def init_pose(self, pose_m: Pose2D, std: tuple[float, float, float] | None = None) -> None:
        """``max_particles`` Gaussian particles about ``pose_m`` (metres); ``std`` defaults to ``initial_std``."""
        s = np.asarray(self.config.initial_std if std is None else std, dtype=float)
        if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s < 0):
            raise FpreproError(f"AMCL init_pose std must be three non-negative numbers, got {std!r}")
        n = self.config.max_particles
        p = pose_m.as_array() + self.rng.standard_normal((n, 3)) * s
        p[:, 2] = wrap_angle(p[:, 2])
        self._reset(p, Pose2D(pose_m.x, pose_m.y, float(wrap_angle(pose_m.theta))))

    def init_global(self) -> None:
        """``max_particles`` particles uniform over the free cells, uniform heading."""
        p = uniform_free_poses(self.field.free, self.resolution, self.config.max_particles, self.rng)
        self._reset(p, None)

    def _reset(self, particles: np.ndarray, estimate: Pose2D | None) -> None:
        self._particles = particles
        self._weights = np.full(particles.shape[0], 1.0 / particles.shape[0])
        self._estimate = best_cluster_mean(particles, self._weights) if estimate is None else estimate
        self._odom_at_update = self._odom.copy()
        self._w_slow = self._w_fast = 0.0
        self._resample_count = 0
        self._force = True

    # -- one scan
    def update(self, odom_delta_m: Pose2D, scan: Scan) -> bool:
        """Add the odometry increment; run a filter update if due (see the module docstring). True if it ran."""
        _check_metres(scan)
        if self.count == 0:
            raise FpreproError("AMCL has no particles yet; call init_pose() or init_global() first")
        self._odom = _compose(self._odom, odom_delta_m.as_array())
        if not (self._force or self._moved_enough()):
            return False
        motion = _relative(self._odom, self._odom_at_update)
        self._particles = sample_motion_odometry(self._particles, Pose2D(*motion), self.config.alphas, self.rng)
        self._sensor_update(likelihood_field_weights(self._particles, scan, self.field, self.config))
        self._resample_count += 1
        if self._resample_count % self.config.resample_interval == 0:
            self._resample()
        self._estimate = best_cluster_mean(self._particles, self._weights)
        self._odom_at_update = self._odom.copy()
        self._force = False
        return True

    def _moved_enough(self) -> bool:
        d = self._odom - self._odom_at_update
        return bool(abs(d[0]) > self.config.update_min_d or abs(d[1]) > self.config.update_min_d
                    or abs(float(wrap_angle(d[2]))) > self.config.update_min_a)

    def _sensor_update(self, p: np.ndarray) -> None:
        """nav2's ``pf_update_sensor``: weights times ``p``, normalised; running averages w_slow, w_fast."""
        w = self._weights * p
        total = float(w.sum())
        if not (total > 0 and np.isfinite(total)):
            self._weights = np.full(w.size, 1.0 / w.size)
            return
        w_avg = total / w.size
        self._weights = w / total
        c = self.config
        self._w_slow = w_avg if self._w_slow == 0 else self._w_slow + c.recovery_alpha_slow * (w_avg - self._w_slow)
        self._w_fast = w_avg if self._w_fast == 0 else self._w_fast + c.recovery_alpha_fast * (w_avg - self._w_fast)

    def _resample(self) -> None:
        c = self.config
        w_diff = 0.0
        if c.recovery_alpha_slow > 0 and c.recovery_alpha_fast > 0 and self._w_slow > 0:
            w_diff = max(0.0, 1.0 - self._w_fast / self._w_slow)
        self._particles = kld_resample(self._particles, self._weights, c, self.rng,
                                       lambda k: uniform_free_poses(self.field.free, self.resolution, k, self.rng),
                                       w_diff)
        self._weights = np.full(self.count, 1.0 / self.count)
        if w_diff > 0:
            self._w_slow = self._w_fast = 0.0

    # -- output
    def estimate(self) -> Pose2D:
        """The published pose (map frame, metres): last estimate composed with the odometry since."""
        if self._estimate is None:
            raise FpreproError("AMCL has no estimate yet; call init_pose() or init_global() first")
        since = _relative(self._odom, self._odom_at_update)
        x, y, th = _compose(self._estimate.as_array(), since)
        return Pose2D(float(x), float(y), float(th))
