"""Particle filter smoothing with the GPS-like Gaussian-mixture sensor model (paper III-C.3).

Monte Carlo localization [9] on the scaleless floorplan.  Particles
``(x, y, theta)`` live in the **floorplan frame** (pixels, radians); the
robot's odometry increments are in **metres**.  The floorplan's scale is never
given: :class:`ScaleEstimator` estimates floorplan pixels per metre online from
the scales of the accepted SIFT hypotheses (III-C.2), and that estimate
converts odometry translations and the sensor model's standard deviation from
metres to pixels.

Sensor model (the paper's equation).  The ``K`` accepted pose hypotheses
``mu_k`` are the means of equal-weight Gaussians with a predefined covariance
``Sigma = diag(sigma_xy^2, sigma_xy^2, sigma_theta^2)``::

    p(x) = sum_{k=1..K} 1/K * 1/sqrt((2 pi)^3 det Sigma_k)
                            * exp(-1/2 (x - mu_k)^T Sigma_k^-1 (x - mu_k))

with the heading residual wrapped to ``(-pi, pi]``.  :func:`mixture_log_density`
computes its logarithm with :func:`logsumexp` (``scipy.special.logsumexp``'s result); each update adds it to
the particles' log weights.

Motion model: the odometry model of Probabilistic Robotics (Table 5.6,
rot1-trans-rot2), sampled per particle in metres and radians.

Resampling: low-variance (systematic) resampling when the effective sample
size ``1 / sum w_i^2`` drops below ``resample_threshold * N``.  No update (and
no resampling) happens when there is no hypothesis.

Four extensions beyond the paper, each off in :meth:`FilterConfig.paper` / :meth:`SensorConfig.paper`
(the paper's filter), all on by default and reported beside it:

- **Supported fits feed the scale, and the scale gates the fits** (``FilterConfig.scale_from_supported``,
  ``scale_gate``): the scale estimate takes only the scales of the hypotheses the particle cloud
  supports (:meth:`ParticleFilter.supported`, within about three standard deviations of it) -- once it
  has a first value (before, the cloud cannot follow the robot's motion and every fit feeds it) when
  tracking from a known pose, after the first supported fit when started globally.  Once it holds ``scale_bootstrap`` (10) values, a fit whose scale is more than
  ``scale_gate`` (10 %) from the estimate is ignored altogether: a room that looks like this one at
  another size (matched again and again in an office of similar rooms) cannot pull the scale or, through
  sensor resetting, the pose.  Correct fits are within a few per cent (notebook 05).

- **Outlier floor** (``SensorConfig.outlier_sigmas``, default 3): the log-likelihood of a particle is
  never below that of a lone component ``outlier_sigmas`` standard deviations away.  A frame whose only
  accepted SIFT fits are wrong (a look-alike room metres away -- about one frame in fifty on the
  evaluation routes) then leaves the weights almost untouched, instead of pulling all the weight onto
  the particles nearest the wrong fit; particles well inside that distance are weighted as the paper's.
- **Sensor resetting** (``FilterConfig.injection``, Lenser & Veloso 2000; cf. Augmented MCL,
  Probabilistic Robotics Table 8.3): when the filter has lost track, a fraction ``injection`` of the
  particles is re-drawn from the current hypotheses' mixture before weighting.  This gives global
  localization and kidnap recovery.  *Lost* means: the weighted mean of the particles' likelihood,
  relative to the mixture's peak density, is below ``lost_likelihood`` (default ``exp(-9/2)``, a cloud
  on average three standard deviations from every hypothesis) on ``lost_updates`` consecutive
  updates **whose hypotheses agree with each other** -- each lies within ``agree_sigmas`` of one of
  the previous lost update's hypotheses moved on by the odometry since -- while the robot drove at
  least ``reset_travel_m``.  Scattered wrong fits never agree from frame to frame, so they never
  trigger a reset; a kidnapped robot's correct fits do.  The travel keeps a look-alike room that is
  matched again and again while the robot turns on the spot from taking over.  That is the trigger
  ``FilterConfig.reset_rule="cloud"``; the default, ``"tracks"`` (:meth:`ParticleFilter._follow_tracks`),
  follows each place of the lost updates' hypotheses as its own track (so a look-alike interleaved with
  the right place does not break the right place's streak), forgets a track unseen for
  ``track_gap_updates`` updates, resets after ``track_updates`` (8) to every track seen at least half as
  often, lets a fit the scale gate dropped still show the cloud is right, and does not doubt a known start
  before a first fit confirms it.  Traced (issue 31): the drawn flat of check-contracts has three alike
  rooms, and the kidnap's reset went to one 7.9 m away, which then kept supporting the cloud (102 frames to
  recover; 28 with tracks); on architectural_5007 four fits of a look-alike 14.5 m away (the right place's
  fits dropped by the scale gate) and one more 30 frames later reset the cloud there (ATE 3.65 m; 0.11 m).
- **The outer boundary between fits** (``FilterConfig.boundary``, :mod:`fprepro.localization.boundary_field`):
  a frame without an accepted fit weights the particles by how well the robot's outer boundary lies on the
  plan's walls at its own settled scale estimate (nav2's likelihood field); ``"none"`` leaves them, as the
  paper does.  Traced (issue 31): on architectural_5008 about 350 frames in a row had no fit and the route
  ended with ATE 1.08 m.

Everything is vectorised over particles; there is no global state and every
random draw uses the ``numpy.random.Generator`` passed in.

Kernels (``FilterConfig.kernel``): ``"numba"`` (default) runs the per-particle work -- the mixture over
particles x hypotheses, the supported-fit test, the weights' normalisation, the resampling, the motion
model's move and the estimate -- as compiled loops (:mod:`fprepro.localization.kernels`); ``"numpy"`` runs
the vectorised numpy code of this module, the tested reference.  Both take the same random draws from the
same generator in the same order; their results agree to a few units in the last place.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from fprepro.errors import FpreproError
from fprepro.kernels import check_kernel
from fprepro.geometry import Pose2D, step_turn, wrap_angle, wrap_residual
from fprepro.localization import kernels
from fprepro.localization.boundary_field import BoundaryField
from fprepro.scan import Scan
from fprepro.stages import PoseHypothesis, SensorModel

LOG_2PI = float(np.log(2.0 * np.pi))


def logsumexp(a: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """``log(sum(exp(a)))`` over ``axis`` (None: all) of a real array, bit for bit ``scipy.special.logsumexp``.

    The same arithmetic as SciPy's real-valued path -- the maxima ``a_max`` and their count ``m`` taken
    out of the sum, ``log1p(s / m) + log(m) + a_max``, and the plain ``log(sum(exp(a)))`` where that is
    not finite -- without its array-API dispatch, which costs more than the sum for the filter's sizes.
    """
    a = np.atleast_1d(np.asarray(a, np.float64))
    axis = tuple(range(a.ndim)) if axis is None else axis
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a_max = np.max(a, axis=axis, keepdims=True)
        is_max = a == a_max
        m = np.sum(is_max, axis=axis, keepdims=True, dtype=np.float64)
        s = np.sum(np.exp(np.where(is_max, -np.inf, a) - a_max), axis=axis, keepdims=True)
        s = np.where(s == 0, s, s / m)
        out = np.log1p(s) + np.log(m) + a_max
        bad = ~np.isfinite(out)
        if bad.any():
            out = np.where(bad, np.log(np.sum(np.exp(a), axis=axis, keepdims=True)), out)
    out = np.squeeze(out, axis=axis)
    return out[()] if out.ndim == 0 else out


def _positive(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        need = "non-negative" if allow_zero else "positive"
        raise FpreproError(f"{name} must be a {need} finite number, got {value!r}")
    return v


def _pose_rows(hypotheses: Sequence[PoseHypothesis]) -> np.ndarray:
    return np.array([h.pose.as_array() for h in hypotheses], dtype=float).reshape(-1, 3)



# ---------------------------------------------------------------------------- sensor model (III-C.3)

def squared_mahalanobis(x: np.ndarray, mu: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """``(N, K)`` squared Mahalanobis distances of poses ``x`` ``(N, 3)`` to ``mu`` ``(K, 3)`` under
    ``diag(sigma^2)`` (``sigma`` ``(3,)`` or ``(K, 3)``), heading residuals wrapped to ``(-pi, pi]``.

    Summed per coordinate as ``(x^2 + y^2) + theta^2``, the order of ``np.sum`` over the last axis."""
    s = np.broadcast_to(sigma, mu.shape)
    qx = ((x[:, None, 0] - mu[None, :, 0]) / s[None, :, 0]) ** 2
    qy = ((x[:, None, 1] - mu[None, :, 1]) / s[None, :, 1]) ** 2
    qt = (wrap_residual(x[:, None, 2] - mu[None, :, 2]) / s[None, :, 2]) ** 2
    return (qx + qy) + qt


def mixture_log_density(particles: np.ndarray, means: np.ndarray, sigma: np.ndarray,
                        kernel: str = "numba") -> np.ndarray:
    """``log p(x)`` of the paper's equal-weight ``K``-Gaussian mixture at each particle.

    ``particles`` ``(N, 3)`` and ``means`` ``(K, 3)`` are ``(x, y, theta)`` in pixels and radians;
    ``sigma`` ``(3,)`` (or ``(K, 3)``, one per component) are the standard deviations, so
    ``Sigma_k = diag(sigma^2)``.  Returns ``(N,)``, normalising constants included.  ``kernel``:
    ``"numba"`` (:func:`fprepro.localization.kernels.mixture_log_density`) or ``"numpy"`` (the reference).
    """
    x = np.asarray(particles, dtype=float).reshape(-1, 3)
    mu = np.asarray(means, dtype=float).reshape(-1, 3)
    if len(mu) == 0:
        raise FpreproError("the Gaussian mixture needs at least one mean (hypothesis)")
    s = np.broadcast_to(np.asarray(sigma, dtype=float), mu.shape)
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise FpreproError(f"mixture standard deviations must be positive, got {np.asarray(sigma).tolist()}")
    if check_kernel(kernel, "particle filter") == "numba":
        return kernels.mixture_log_density(np.ascontiguousarray(x), np.ascontiguousarray(mu), np.ascontiguousarray(s))
    maha = squared_mahalanobis(x, mu, s)                                   # (N, K)
    log_norm = -0.5 * (3 * LOG_2PI + np.sum(np.log(s ** 2), axis=-1))     # (K,) = -1/2 log((2pi)^3 det)
    return logsumexp(log_norm[None, :] - 0.5 * maha, axis=1) - np.log(len(mu))


@dataclass(frozen=True)
class SensorConfig:
    """The paper's "predefined" standard deviations of the GPS-like model.

    ``sigma_xy_m`` = 0.3 m: about the spread of SIFT position fits on a
    floorplan (a few pixels at typical 20-50 px/m, plus the scale error);
    ``sigma_theta`` = 0.15 rad (~9 deg): SIFT rotation fits are sharper than
    that, but the floorplan's walls are not exactly the scan's.
    """

    sigma_xy_m: float = 0.3
    sigma_theta: float = 0.15
    outlier_sigmas: float | None = 3.0     # the kit's outlier floor (module docstring); None: the paper's

    def __post_init__(self):
        _positive("sigma_xy_m", self.sigma_xy_m)
        _positive("sigma_theta", self.sigma_theta)
        if self.outlier_sigmas is not None:
            _positive("outlier_sigmas", self.outlier_sigmas)

    @classmethod
    def paper(cls, **kw) -> "SensorConfig":
        """The paper's model: the plain mixture, no outlier floor."""
        return cls(outlier_sigmas=None, **kw)


class GaussianMixtureSensorModel:
    """The paper's sensor model as a :class:`fprepro.stages.SensorModel`.

    ``sigma_xy_m`` is converted to pixels with the robot's scale estimate
    ``pixels_per_meter``; if that is ``None``, with the median scale of the
    hypotheses themselves.  Components have equal weights ``1/K`` (the paper's
    equation), whatever their IoU.
    """

    def __init__(self, config: SensorConfig | None = None):
        self.config = config or SensorConfig()

    def sigma(self, pixels_per_meter: float) -> np.ndarray:
        """``(sigma_x, sigma_y, sigma_theta)`` in pixels and radians."""
        ppm = _positive("pixels_per_meter", pixels_per_meter)
        s = self.config.sigma_xy_m * ppm
        return np.array([s, s, self.config.sigma_theta])

    def log_likelihood(self, particles: np.ndarray, hypotheses: Sequence[PoseHypothesis],
                       pixels_per_meter: float | None) -> np.ndarray:
        return self.log_likelihoods(particles, hypotheses, pixels_per_meter)[0]

    def log_likelihoods(self, particles: np.ndarray, hypotheses: Sequence[PoseHypothesis],
                        pixels_per_meter: float | None, kernel: str = "numba") -> tuple[np.ndarray, np.ndarray]:
        """:meth:`log_likelihood` and the plain mixture's log density it is floored from (the same
        array without an outlier floor), so the filter's lost test need not compute the mixture again.
        ``kernel``: :func:`mixture_log_density`'s."""
        n = len(np.asarray(particles).reshape(-1, 3))
        if not hypotheses:
            return np.zeros(n), np.zeros(n)
        if pixels_per_meter is None:
            pixels_per_meter = float(np.median([h.pixels_per_meter for h in hypotheses]))
        sigma = self.sigma(pixels_per_meter)
        log_p = mixture_log_density(particles, _pose_rows(hypotheses), sigma, kernel)
        c = self.config.outlier_sigmas
        if c is None:
            return log_p, log_p
        floor = -0.5 * (3 * LOG_2PI + np.sum(np.log(sigma ** 2))) - 0.5 * c * c - np.log(len(hypotheses))
        return np.maximum(log_p, floor), log_p


# ---------------------------------------------------------------------------- online scale estimate

def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The lower weighted median: the smallest value whose cumulative weight reaches half the total."""
    order = np.argsort(values)
    v, w = np.asarray(values, float)[order], np.asarray(weights, float)[order]
    c = np.cumsum(w)
    return float(v[np.searchsorted(c, 0.5 * c[-1])])


class ScaleEstimator:
    """The robot's online estimate of floorplan pixels per metre from accepted hypotheses.

    Keeps the log-scales of the most recent ``window`` accepted hypotheses,
    weighted by IoU (``weight_by_iou``); the estimate is ``exp`` of their
    weighted median, and its uncertainty is ``1.4826 * MAD / sqrt(n_eff)`` in log
    space, reported as a relative standard deviation.  The median ignores up to
    half of the fits being wrong (a scale off by 2x from a wrong SIFT match).

    ``n_eff`` counts *independent* fits.  The fits of one frame share its outer boundary, and those of
    consecutive frames the same view of the same room, so their errors (a piece of furniture against a
    wall, a door the drawing has and the world not) are common to all of them and do not average out.
    With ``block_updates`` (default 20 updates, 2 s at the LiDAR's 10 Hz, about a metre of the driver's
    path) the fits are grouped into blocks of that many consecutive updates and ``n_eff`` is at most the
    number of blocks the window spans (the batch-means idea of MCMC error estimates); ``None`` treats
    every fit as independent (``n_eff = (sum w)^2 / sum w^2``), which reported 0.1 % where the
    scale was 0.5 % off.
    """

    def __init__(self, window: int = 200, weight_by_iou: bool = True, block_updates: int | None = 20):
        if int(window) < 1:
            raise FpreproError(f"ScaleEstimator window must be at least 1, got {window!r}")
        if block_updates is not None and int(block_updates) < 1:
            raise FpreproError(f"ScaleEstimator block_updates must be at least 1 (or None), got {block_updates!r}")
        self.window = int(window)
        self.weight_by_iou = bool(weight_by_iou)
        self.block_updates = None if block_updates is None else int(block_updates)
        self._log_scales: deque[float] = deque(maxlen=self.window)
        self._weights: deque[float] = deque(maxlen=self.window)
        self._blocks: deque[int] = deque(maxlen=self.window)   # the block of updates each value came in
        self.count = 0                                  # accepted values ever seen
        self.updates = 0                                # calls of update, with or without a value
        self._cache: dict = {}                          # value / relative_std until the next update

    def update(self, hypotheses: Sequence[PoseHypothesis]) -> float | None:
        """Add the hypotheses' scales (non-finite or non-positive ones are skipped); return :attr:`value`."""
        block = self.updates // (self.block_updates or 1)
        self.updates += 1
        for h in hypotheses:
            s = float(h.pixels_per_meter)
            if not np.isfinite(s) or s <= 0:
                continue
            w = max(float(h.iou), 1e-6) if self.weight_by_iou else 1.0
            self._log_scales.append(np.log(s))
            self._weights.append(w)
            self._blocks.append(block)
            self.count += 1
            self._cache = {}
        return self.value

    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self._log_scales), np.array(self._weights)

    @property
    def value(self) -> float | None:
        """Pixels per metre, or ``None`` before any accepted hypothesis."""
        if not self._log_scales:
            return None
        if "value" not in self._cache:
            self._cache["value"] = float(np.exp(weighted_median(*self._arrays())))
        return self._cache["value"]

    @property
    def relative_std(self) -> float | None:
        """Relative standard deviation of :attr:`value`; ``None`` before any, ``inf`` with a single value."""
        if not self._log_scales:
            return None
        if "rel" not in self._cache:
            self._cache["rel"] = self._relative_std()
        return self._cache["rel"]

    def _relative_std(self) -> float:
        v, w = self._arrays()
        if len(v) < 2:
            return float("inf")
        mad = weighted_median(np.abs(v - weighted_median(v, w)), w)
        n_eff = w.sum() ** 2 / np.sum(w ** 2)
        if self.block_updates is not None:
            n_eff = min(n_eff, len(set(self._blocks)))
        s_log = 1.4826 * mad / np.sqrt(n_eff)
        return float(np.sqrt(np.expm1(s_log ** 2)))   # std / mean of a log-normal


# ---------------------------------------------------------------------------- the filter

RESET_RULES = ("tracks", "cloud")     # FilterConfig.reset_rule (module docstring)
BOUNDARY_MODELS = ("likelihood-field", "none")   # FilterConfig.boundary (fprepro.localization.boundary_field)


@dataclass
class HypothesisTrack:
    """Hypotheses of lost updates that agree from update to update (``reset_rule="tracks"``).

    ``poses`` ``(M, 3)`` px: the last agreeing hypotheses, moved on with the odometry (noise-free);
    ``count``: the lost updates that extended it; ``travel_m``: odometry travel since it began; ``last``:
    the update that last extended it."""

    poses: np.ndarray
    count: int
    travel_m: float
    last: int


@dataclass(frozen=True)
class FilterConfig:
    """Particle filter parameters; units are metres and radians unless named ``_px``.

    Motion noise (Probabilistic Robotics' odometry model, variance form as in
    ROS AMCL): ``std(rot) = sqrt(alpha1 rot^2 + alpha2 trans^2)``,
    ``std(trans) = sqrt(alpha3 trans^2 + alpha4 (rot1^2 + rot2^2))``.  Defaults
    0.1 / 0.05 / 0.1 / 0.05: a wheeled robot's odometry drifting ~30 % of a
    turn's angle and ~30 % of a step's length at 1-sigma per step -- pessimistic
    enough that the particle cloud covers the drift between SIFT fixes.

    ``prior_pixels_per_meter`` (20, i.e. 5 cm pixels) is a broad guess used only
    to size noise before any scale estimate exists (never to place particles):
    before the first hypothesis, :meth:`ParticleFilter.predict` applies only
    the rotation and diffuses positions by ``trans * prior_pixels_per_meter``.

    ``injection`` (0.1), ``lost_likelihood``, ``lost_updates`` (4), ``agree_sigmas``, ``reset_travel_m``
    (0.5 m), ``reset_rule`` (``"tracks"``; ``"cloud"``: the kit's earlier trigger), ``track_updates`` (8),
    ``track_gap_updates`` (15):
    sensor resetting, the labelled extension of the module docstring; ``injection=0`` (:meth:`paper`) is the paper.

    ``kernel``: ``"numba"`` (compiled per-particle loops) or ``"numpy"`` (the reference); module docstring.

    ``boundary``: what weights the particles on a frame without an accepted fit: ``"likelihood-field"`` (the
    robot's outer boundary on the plan's walls at its own scale estimate, :mod:`fprepro.localization.
    boundary_field`; needs :attr:`ParticleFilter.boundary_field`) or ``"none"`` (the paper: nothing).
    """

    particles: int = 1000
    alpha1: float = 0.1          # rotation noise from rotation (rad^2 / rad^2)
    alpha2: float = 0.05         # rotation noise from translation (rad^2 / m^2)
    alpha3: float = 0.1          # translation noise from translation (m^2 / m^2)
    alpha4: float = 0.05         # translation noise from rotation (m^2 / rad^2)
    resample_threshold: float = 0.5
    init_sigma_xy_m: float = 0.5
    init_sigma_theta: float = 0.2
    prior_pixels_per_meter: float = 20.0
    injection: float = 0.1
    lost_likelihood: float = float(np.exp(-4.5))
    lost_updates: int = 4
    agree_sigmas: float = 3.0        # hypotheses of consecutive lost updates agree within this many sigma
    reset_travel_m: float = 0.5      # ... and the robot drove this far (odometry) while they kept agreeing
    reset_rule: str = "tracks"          # sensor resetting's trigger: "tracks" (default) or "cloud" (module docstring)
    track_updates: int = 8              # "tracks": the lost updates a track needs before it resets the filter
    track_gap_updates: int = 15         # "tracks": a track not matched for this many updates is forgotten
    scale_from_supported: bool = True   # the scale estimate takes only fits the cloud supports
    scale_bootstrap: int = 10           # scale values before the scale gate applies
    scale_gate: float | None = 0.10     # then fits whose scale is this far (relative) from the estimate are ignored
    kernel: str = "numba"               # the per-particle loops: compiled ("numba") or the numpy reference
    boundary: str = "likelihood-field"  # frames without a fit: the outer boundary on the plan's walls, or "none"

    def __post_init__(self):
        if int(self.particles) < 1:
            raise FpreproError(f"FilterConfig.particles must be at least 1, got {self.particles!r}")
        for name in ("alpha1", "alpha2", "alpha3", "alpha4", "init_sigma_xy_m", "init_sigma_theta"):
            _positive(f"FilterConfig.{name}", getattr(self, name), allow_zero=True)
        _positive("FilterConfig.prior_pixels_per_meter", self.prior_pixels_per_meter)
        if not 0.0 <= float(self.resample_threshold) <= 1.0:
            raise FpreproError(f"FilterConfig.resample_threshold must be in [0, 1], got {self.resample_threshold!r}")
        if not 0.0 <= float(self.injection) <= 1.0:
            raise FpreproError(f"FilterConfig.injection must be in [0, 1], got {self.injection!r}")
        if not 0.0 < float(self.lost_likelihood) <= 1.0:
            raise FpreproError(f"FilterConfig.lost_likelihood must be in (0, 1], got {self.lost_likelihood!r}")
        if int(self.lost_updates) < 1:
            raise FpreproError(f"FilterConfig.lost_updates must be at least 1, got {self.lost_updates!r}")
        _positive("FilterConfig.agree_sigmas", self.agree_sigmas)
        _positive("FilterConfig.reset_travel_m", self.reset_travel_m, allow_zero=True)
        if self.reset_rule not in RESET_RULES:
            raise FpreproError(f"FilterConfig.reset_rule must be one of {', '.join(RESET_RULES)}, got {self.reset_rule!r}")
        if int(self.track_updates) < 1:
            raise FpreproError(f"FilterConfig.track_updates must be at least 1, got {self.track_updates!r}")
        if int(self.track_gap_updates) < 1:
            raise FpreproError(f"FilterConfig.track_gap_updates must be at least 1, got {self.track_gap_updates!r}")
        if self.scale_gate is not None:
            _positive("FilterConfig.scale_gate", self.scale_gate)
        if int(self.scale_bootstrap) < 1:
            raise FpreproError(f"FilterConfig.scale_bootstrap must be at least 1, got {self.scale_bootstrap!r}")
        check_kernel(self.kernel, "particle filter")
        if self.boundary not in BOUNDARY_MODELS:
            raise FpreproError(f"FilterConfig.boundary must be one of {', '.join(BOUNDARY_MODELS)}, got {self.boundary!r}")

    @classmethod
    def paper(cls, **kw) -> "FilterConfig":
        """The paper's filter: no sensor resetting, no scale gate, no weighting between fits; every accepted
        fit feeds the scale estimate."""
        return cls(injection=0.0, scale_from_supported=False, scale_gate=None, boundary="none", **kw)


def low_variance_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Low-variance (systematic) resampling: ``N`` indices drawn in proportion to ``weights``."""
    w = np.asarray(weights, dtype=float)
    n = len(w)
    c = np.cumsum(w / w.sum())
    positions = (rng.uniform(0.0, 1.0 / n) + np.arange(n) / n)
    return np.minimum(np.searchsorted(c, positions, side="right"), n - 1)


def circular_mean(angles: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Weighted circular mean ``atan2(sum w sin, sum w cos)`` in ``[-pi, pi)``."""
    a = np.asarray(angles, dtype=float)
    w = np.ones_like(a) if weights is None else np.asarray(weights, dtype=float)
    return float(wrap_angle(np.arctan2(np.sum(w * np.sin(a)), np.sum(w * np.cos(a)))))


def odometry_to_rtr(delta_m: Pose2D) -> tuple[float, float, float]:
    """An odometry increment (in the previous odometry pose's frame) as ``(rot1, trans, rot2)``."""
    trans = float(np.hypot(delta_m.x, delta_m.y))
    rot1 = float(np.arctan2(delta_m.y, delta_m.x)) if trans > 1e-9 else 0.0
    return rot1, trans, float(wrap_residual(delta_m.theta - rot1))


def _move(poses: np.ndarray, rot1, trans_px, rot2) -> None:
    """Apply ``rot1``, a translation (pixels) and ``rot2`` to ``(N, 3)`` poses in place (scalars or ``(N,)``)."""
    heading = poses[:, 2] + rot1
    poses[:, 0] += trans_px * np.cos(heading)
    poses[:, 1] += trans_px * np.sin(heading)
    poses[:, 2] = wrap_angle(heading + rot2)


class ParticleFilter:
    """MCL on the floorplan (III-C.3): odometry in metres, hypotheses and particles in pixels.

    ``particles`` ``(N, 3)`` are ``(x, y, theta)``; ``weights`` ``(N,)`` sum to one
    (kept internally as ``log_weights``).  Call :meth:`init_tracking` or
    :meth:`init_global` first.  ``rng`` defaults to ``default_rng(0)``, so a run
    is reproducible unless the caller passes another generator.
    """

    def __init__(self, config: FilterConfig | None = None, sensor_model: SensorModel | None = None,
                 rng: np.random.Generator | None = None):
        self.config = config or FilterConfig()
        self.sensor_model = sensor_model if sensor_model is not None else GaussianMixtureSensorModel()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.particles: np.ndarray | None = None
        self.log_weights: np.ndarray | None = None
        self.lost_count = 0
        self.injected = 0            # particles injected by the last update
        self._agreeing: np.ndarray | None = None   # (M, 3) px: hypotheses of the last lost update, moved on
        self._streak_m = 0.0                        # odometry travel since the agreeing lost updates began
        self._anchored = False                      # the cloud has supported a fit (a tracking start is anchored)
        self._tracks: list[HypothesisTrack] = []    # reset_rule "tracks": unsupported agreeing hypotheses
        self._updates = 0                           # calls of update, with or without hypotheses
        self._doubtable = True                      # "tracks": resets allowed (a tracking start: once confirmed)
        self.boundary_field: BoundaryField | None = None   # config.boundary "likelihood-field": the plan's walls
        self._since_boundary = [np.inf, np.inf]            # (m, rad) driven and turned since the field last weighed

    # -- state
    @property
    def weights(self) -> np.ndarray:
        self._check_ready()
        return np.exp(self.log_weights)

    @property
    def ess(self) -> float:
        """Effective sample size ``1 / sum w_i^2``."""
        return float(1.0 / np.sum(self.weights ** 2))

    def _check_ready(self):
        if self.particles is None:
            raise FpreproError("the particle filter is not initialised: call init_tracking or init_global first")

    def _set(self, particles: np.ndarray):
        particles[:, 2] = wrap_angle(particles[:, 2])
        self.particles = particles
        self.log_weights = np.full(len(particles), -np.log(len(particles)))
        self.lost_count = 0
        self._agreeing = None
        self._streak_m = 0.0
        self._tracks = []

    # -- initialisation
    def init_tracking(self, pose_px: Pose2D, pixels_per_meter_guess: float | None = None) -> None:
        """Particles Gaussian around a known start pose (pixels); the guess sizes ``init_sigma_xy_m``."""
        c = self.config
        ppm = c.prior_pixels_per_meter if pixels_per_meter_guess is None else \
            _positive("pixels_per_meter_guess", pixels_per_meter_guess)
        sd = np.array([c.init_sigma_xy_m * ppm, c.init_sigma_xy_m * ppm, c.init_sigma_theta])
        self._set(pose_px.as_array() + self.rng.normal(size=(c.particles, 3)) * sd)
        self._anchored, self._doubtable = True, False

    def init_global(self, free: np.ndarray, n: int | None = None) -> None:
        """Particles uniform over the free cells of an ``(H, W)`` bool mask, headings uniform."""
        free = np.asarray(free)
        if free.ndim != 2:
            raise FpreproError(f"init_global needs an (H, W) free mask, got shape {free.shape}")
        rows, cols = np.nonzero(free.astype(bool))
        if len(rows) == 0:
            raise FpreproError("init_global: the free mask has no free cell")
        n = self.config.particles if n is None else int(n)
        if n < 1:
            raise FpreproError(f"init_global: particles must be at least 1, got {n}")
        pick = self.rng.integers(len(rows), size=n)
        u = self.rng.uniform(size=(n, 2))
        theta = self.rng.uniform(-np.pi, np.pi, size=n)
        self._set(np.stack([cols[pick] + u[:, 0], rows[pick] + u[:, 1], theta], axis=1))
        self._anchored, self._doubtable = False, True

    # -- motion
    def predict(self, delta_m: Pose2D, pixels_per_meter: float | None, scale_rel_std: float = 0.0) -> None:
        """Sample the odometry motion model for every particle.

        Noise is drawn in metres and radians; the translation is converted to
        pixels with ``pixels_per_meter`` (optionally jittered per particle by a
        log-normal of relative std ``scale_rel_std``, the scale estimate's own
        uncertainty).  With ``pixels_per_meter=None`` only the rotation is
        applied and positions diffuse by ``trans * prior_pixels_per_meter``.
        """
        self._check_ready()
        c, n = self.config, len(self.particles)
        rot1, trans, rot2 = odometry_to_rtr(delta_m)
        r1n, r2n = step_turn(rot1), step_turn(rot2)      # backward motion: a reversed step, not a half turn
        sd_r1 = np.sqrt(c.alpha1 * r1n ** 2 + c.alpha2 * trans ** 2)
        sd_t = np.sqrt(c.alpha3 * trans ** 2 + c.alpha4 * (r1n ** 2 + r2n ** 2))
        sd_r2 = np.sqrt(c.alpha1 * r2n ** 2 + c.alpha2 * trans ** 2)
        self._since_boundary[0] += trans                 # for the boundary field's update_min_d / _a
        self._since_boundary[1] += abs(r1n) + abs(r2n)
        e = self.rng.normal(size=(n, 3))
        p = self.particles
        if pixels_per_meter is None:
            r1, r2 = rot1 + sd_r1 * e[:, 0], rot2 + sd_r2 * e[:, 2]
            p[:, :2] += self.rng.normal(size=(n, 2)) * (trans * c.prior_pixels_per_meter)
            p[:, 2] = wrap_angle(p[:, 2] + r1 + r2)
            self._agreeing, self._tracks = None, []
            return
        ppm = _positive("pixels_per_meter", pixels_per_meter)
        rel = _positive("scale_rel_std", scale_rel_std, allow_zero=True)
        jitter = self.rng.normal(size=n) if rel > 0 else np.zeros(0)
        if c.kernel == "numba":
            kernels.move_particles(p, e, rot1, trans, rot2, float(sd_r1), float(sd_t), float(sd_r2), ppm, rel, jitter)
        else:
            r1 = rot1 + sd_r1 * e[:, 0]
            t = trans + sd_t * e[:, 1]
            r2 = rot2 + sd_r2 * e[:, 2]
            ppm_i = ppm * np.ones(n)
            if rel > 0:
                ppm_i = ppm_i * np.exp(rel * jitter)
            _move(p, r1, t * ppm_i, r2)
        if self._agreeing is not None:                  # the lost update's hypotheses ride along, noise-free
            _move(self._agreeing, rot1, trans * pixels_per_meter, rot2)
            self._streak_m += trans
        for track in self._tracks:                      # so do the tracks'
            _move(track.poses, rot1, trans * pixels_per_meter, rot2)
            track.travel_m += trans

    # -- measurement
    def _spread(self, ppm: float) -> np.ndarray:
        """The sensor model's ``(sigma_x, sigma_y, sigma_theta)`` in pixels (another model: the default)."""
        gm = isinstance(self.sensor_model, GaussianMixtureSensorModel)
        return (self.sensor_model if gm else GaussianMixtureSensorModel()).sigma(ppm)

    def _lost(self, hypotheses: Sequence[PoseHypothesis], ppm: float, plain: np.ndarray | None = None) -> bool:
        """Whether the cloud is far from every hypothesis: the plain mixture (no outlier floor), averaged
        over the weighted particles, relative to its peak, below ``lost_likelihood``.  ``plain``: that
        mixture's log density at the particles, if already computed (with this ``ppm``'s spread)."""
        mu, sigma, kernel = _pose_rows(hypotheses), self._spread(ppm), self.config.kernel
        log_lik = mixture_log_density(self.particles, mu, sigma, kernel) if plain is None else plain
        peak = np.max(mixture_log_density(mu, mu, sigma, kernel))
        lw = self.log_weights + log_lik
        mean_ratio = (kernels.logsumexp(lw) if kernel == "numba" else logsumexp(lw)) - peak
        return bool(mean_ratio < np.log(self.config.lost_likelihood))

    def _track_lost(self, hypotheses: Sequence[PoseHypothesis], ppm: float, plain: np.ndarray | None = None) -> None:
        """Count consecutive lost updates whose hypotheses agree (module docstring)."""
        if not self._lost(hypotheses, ppm, plain):
            self.lost_count, self._agreeing, self._streak_m = 0, None, 0.0
            return
        mu = _pose_rows(hypotheses)
        agree = np.zeros(len(mu), bool)
        if self._agreeing is not None and len(self._agreeing):
            maha = squared_mahalanobis(mu, self._agreeing, self._spread(ppm)).min(axis=1)
            agree = maha <= self.config.agree_sigmas ** 2
        if agree.any():
            self.lost_count, self._agreeing = self.lost_count + 1, mu[agree]
        else:
            self.lost_count, self._agreeing, self._streak_m = 1, mu, 0.0

    def _follow_tracks(self, hypotheses: Sequence[PoseHypothesis], ppm: float, plain: np.ndarray | None = None,
                       support: Sequence[PoseHypothesis] = ()) -> np.ndarray | None:
        """``reset_rule="tracks"``: follow this update's hypotheses as tracks; the poses to reset to (None: none).

        An update whose hypotheses -- or ``support``, the fits the scale gate dropped: a fit at the cloud is
        evidence that the cloud is right, whatever its scale -- the cloud supports (:meth:`_lost` false) ends
        every track.  In a lost
        update, each hypothesis extends the first track (most updates first) one of whose poses it lies
        within ``agree_sigmas`` of; those that extend none begin new tracks (hypotheses that agree with each
        other, one).  A track not extended for ``track_gap_updates`` updates is forgotten: a look-alike seen
        again after a long gap is no evidence that the robot moved there.  Once a track has ``track_updates``
        updates over at least ``reset_travel_m`` of travel, the filter resets to it and to every other track
        with at least half as many (a kidnapped robot's correct fits and a look-alike's then compete in the
        weights, where the look-alike loses each frame it is missing), and forgets them all.  A known start
        (:meth:`init_tracking`) is not doubted before a first fit has confirmed it: a look-alike seen again
        and again before then (the start in a room whose own fits fail) is no kidnapping."""
        c, mu = self.config, _pose_rows(hypotheses)
        if not self._lost(hypotheses, ppm, plain) or (support and not self._lost(support, ppm)):
            self._tracks, self.lost_count, self._doubtable = [], 0, True
            return None
        if not self._doubtable:
            return None
        self._tracks = [t for t in self._tracks if self._updates - t.last <= c.track_gap_updates]
        free, sigma = np.ones(len(mu), bool), self._spread(ppm)
        for track in sorted(self._tracks, key=lambda t: -t.count):
            if not free.any():
                break
            near = np.zeros(len(mu), bool)
            near[free] = squared_mahalanobis(mu[free], track.poses, sigma).min(axis=1) <= c.agree_sigmas ** 2
            if near.any():
                track.poses, track.count, track.last = mu[near], track.count + 1, self._updates
                free &= ~near
        for k in np.flatnonzero(free):                  # new tracks; hypotheses that agree share one
            new = [t for t in self._tracks if t.count == 1 and t.last == self._updates and
                   squared_mahalanobis(mu[k:k + 1], t.poses, sigma).min() <= c.agree_sigmas ** 2]
            if new:
                new[0].poses = np.vstack([new[0].poses, mu[k:k + 1]])
            else:
                self._tracks.append(HypothesisTrack(mu[k:k + 1].copy(), 1, 0.0, self._updates))
        self.lost_count = max(t.count for t in self._tracks)
        if not any(t.count >= c.track_updates and t.travel_m >= c.reset_travel_m for t in self._tracks):
            return None
        means = np.vstack([t.poses for t in self._tracks if 2 * t.count >= c.track_updates])
        self._tracks, self.lost_count = [], 0
        return means

    def _inject(self, means: np.ndarray, hypotheses: Sequence[PoseHypothesis], ppm: float,
                log_lik: np.ndarray) -> None:
        """Sensor resetting: re-draw ``injection * N`` particles about ``means`` (the agreeing hypotheses)."""
        n = len(self.particles)
        m = int(round(self.config.injection * n))
        if m == 0:
            return
        idx = self.rng.choice(n, size=m, replace=False)
        new = means[self.rng.integers(len(means), size=m)] + self.rng.normal(size=(m, 3)) * self._spread(ppm)
        new[:, 2] = wrap_angle(new[:, 2])
        self.particles[idx] = new
        self.log_weights[idx] = logsumexp(self.log_weights) - np.log(n)   # the mean prior weight
        log_lik[idx] = self._log_likelihoods(new, hypotheses, ppm)[0]
        self.injected = m

    def _log_likelihoods(self, particles: np.ndarray, hypotheses: Sequence[PoseHypothesis],
                         pixels_per_meter: float | None) -> tuple[np.ndarray, np.ndarray | None]:
        """The sensor model's log-likelihoods at ``particles`` and, from the kit's own model (with this
        filter's kernel), the plain mixture the lost test needs (None from another model)."""
        if type(self.sensor_model) is GaussianMixtureSensorModel:
            return self.sensor_model.log_likelihoods(particles, hypotheses, pixels_per_meter, self.config.kernel)
        log_lik = self.sensor_model.log_likelihood(particles, hypotheses, pixels_per_meter)
        return np.asarray(log_lik, dtype=float), None

    def update(self, hypotheses: Sequence[PoseHypothesis], pixels_per_meter: float | None,
               support: Sequence[PoseHypothesis] = ()) -> None:
        """Weight by the sensor model, normalise, resample if ESS < ``resample_threshold * N``.

        Nothing happens without hypotheses.  ``support``: fits that do not weight the particles (those the
        scale gate dropped) but, under ``reset_rule="tracks"``, show the cloud is not lost when it is near one.
        """
        self._check_ready()
        self.injected = 0
        self._updates += 1
        tracks = self.config.injection > 0 and self.config.reset_rule == "tracks"
        if not hypotheses:
            if tracks and support and pixels_per_meter and not self._lost(support, pixels_per_meter):
                self._tracks, self.lost_count, self._doubtable = [], 0, True
            return
        log_lik, plain = self._log_likelihoods(self.particles, hypotheses, pixels_per_meter)
        if self.config.injection > 0:
            ppm = pixels_per_meter or float(np.median([h.pixels_per_meter for h in hypotheses]))
            if tracks:
                means = self._follow_tracks(hypotheses, ppm, plain, support)
                if means is not None:
                    self._inject(means, hypotheses, ppm, log_lik)
            else:
                self._track_lost(hypotheses, ppm, plain)
                if self.lost_count >= self.config.lost_updates and self._streak_m >= self.config.reset_travel_m:
                    self._inject(self._agreeing, hypotheses, ppm, log_lik)
                    self.lost_count, self._agreeing, self._streak_m = 0, None, 0.0
        self._weigh(log_lik)

    def _weigh(self, log_lik: np.ndarray) -> None:
        """Add ``log_lik`` to the log weights, normalise, resample if ESS < ``resample_threshold * N``."""
        if self.config.kernel == "numba":
            lw, total, ess = kernels.normalise_log_weights(self.log_weights, log_lik)
        else:
            lw = self.log_weights + log_lik
            total = logsumexp(lw)
            lw = lw - total
        if not np.isfinite(total):            # every particle impossible: keep the prior weights
            return
        self.log_weights = lw
        ess = self.ess if self.config.kernel == "numpy" else ess
        if ess < self.config.resample_threshold * len(self.particles):
            self.resample()

    def update_boundary(self, outer: Scan, scale: "ScaleEstimator") -> bool:
        """A frame without an accepted fit: weight by the outer boundary on the plan's walls
        (:mod:`fprepro.localization.boundary_field`) once the scale estimate has settled; whether it did."""
        bf = self.boundary_field
        if self.config.boundary == "none" or bf is None or scale.value is None or \
                scale.count < bf.config.min_scale_values:
            return False
        rel = scale.relative_std
        if rel is None or not rel <= bf.config.max_scale_rel_std:
            return False
        moved, turned = self._since_boundary
        if moved < bf.config.update_min_d_m and turned < bf.config.update_min_a:
            return False
        w = self.weights
        xy = self.particles[:, :2]
        spread_px = np.sqrt(w @ np.sum((xy - w @ xy) ** 2, axis=1))
        if spread_px > bf.config.max_cloud_std_m * scale.value:
            return False
        self._weigh(bf.log_weights(self.particles, outer, scale.value))
        self._since_boundary = [0.0, 0.0]
        return True

    def resample(self) -> None:
        """Low-variance resampling; weights become uniform."""
        self._check_ready()
        if self.config.kernel == "numba":
            idx = kernels.low_variance_indices(self.log_weights, self.rng.uniform(0.0, 1.0 / len(self.log_weights)))
        else:
            idx = low_variance_resample(self.weights, self.rng)
        self.particles = self.particles[idx].copy()
        self.log_weights = np.full(len(idx), -np.log(len(idx)))

    # -- output
    def estimate(self) -> Pose2D:
        """Weighted mean of x and y, circular mean of theta."""
        if self.config.kernel == "numba":
            self._check_ready()
            return Pose2D(*kernels.weighted_pose(self.log_weights, self.particles))
        w = self.weights
        return Pose2D(float(w @ self.particles[:, 0]), float(w @ self.particles[:, 1]),
                      circular_mean(self.particles[:, 2], w))

    def step(self, delta_m: Pose2D, hypotheses: Sequence[PoseHypothesis], scale: ScaleEstimator,
             outer: Scan | None = None) -> Pose2D:
        """Predict with the current scale estimate, update the scale with ``hypotheses``, then weight.

        The scale's ``relative_std`` (capped at 0.5; ``inf`` from a single value) jitters the
        translation per particle.  ``outer``: the frame's outer boundary (metres), which weights the
        particles when no fit does (``FilterConfig.boundary``).  Returns :meth:`estimate`.
        """
        rel = scale.relative_std
        rel = 0.0 if rel is None else min(rel, 0.5)
        self.predict(delta_m, scale.value, rel)
        c = self.config
        hyps, dropped = list(hypotheses), []
        if c.scale_gate is not None and scale.value is not None and scale.count >= c.scale_bootstrap:
            keep = [abs(np.log(h.pixels_per_meter / scale.value)) <= np.log1p(c.scale_gate) for h in hyps]
            hyps, dropped = [h for h, k in zip(hyps, keep) if k], [h for h, k in zip(hyps, keep) if not k]
        if c.scale_from_supported and hyps:
            supported = self.supported(hyps, scale.value)
            self._anchored = self._anchored or bool(supported)
            # no scale yet: the cloud cannot follow the robot, so it cannot judge fits; every fit feeds it
            scale.update(supported if self._anchored and scale.value is not None else hyps)
        else:
            scale.update(hyps)
        self.update(hyps, scale.value, dropped)
        if not hyps and outer is not None:
            self.update_boundary(outer, scale)
        return self.estimate()

    def supported(self, hypotheses: Sequence[PoseHypothesis], pixels_per_meter: float | None) -> list[PoseHypothesis]:
        """The hypotheses the particle cloud supports: each one's Gaussian, averaged over the weighted
        particles and relative to its peak, at least ``lost_likelihood`` (within ~3 sigma of the cloud)."""
        self._check_ready()
        if not hypotheses:
            return []
        ppm = pixels_per_meter or float(np.median([h.pixels_per_meter for h in hypotheses]))
        rel = self._support_log_mean(_pose_rows(hypotheses), ppm)
        return [h for h, r in zip(hypotheses, rel) if r >= np.log(self.config.lost_likelihood)]

    def _support_log_mean(self, mu: np.ndarray, ppm: float) -> np.ndarray:
        """``(K,)``: each hypothesis' Gaussian (peak 1) averaged over the weighted particles, in log."""
        sigma = self._spread(ppm)
        if self.config.kernel == "numba":
            return kernels.supported_log_mean(self.log_weights, self.particles, mu,
                                              np.broadcast_to(sigma, mu.shape).copy())
        maha = squared_mahalanobis(self.particles, mu, sigma)                   # (N, K)
        return logsumexp(self.log_weights[:, None] - 0.5 * maha, axis=0)        # (K,) log mean of exp(-maha/2)
