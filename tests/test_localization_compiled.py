"""The compiled localization step (fprepro.localization.kernels) against its numpy reference (paper III-C.3, IV-B.2).

The particle filter's kernels take the same random draws as the numpy path, in the same order, but sum in
order and use the C library's exp/log (numpy's SIMD ones differ in the last bit): particles, weights and
estimates agree within RTOL = 1e-9 relative (measured: poses within 1.5e-12 px over the 155 frames of a
closed loop's recorded localizer inputs).  AMCL's
likelihood field and KLD stop are bit for bit the reference.
"""
import numpy as np
import pytest
from helpers import gen_1_setup

from fprepro.errors import FpreproError
from fprepro.eval.localization import replay_amcl, replay_ours
from fprepro.geometry import Pose2D, wrap_angle, wrap_residual
from fprepro.localization import kernels
from fprepro.localization.amcl import AmclConfig, LikelihoodField, bin_keys, kld_count, likelihood_field_weights
from fprepro.localization.encoder import load_encoder
from fprepro.localization.localizer import LocalizerConfig
from fprepro.localization.particle_filter import (FilterConfig, GaussianMixtureSensorModel, ParticleFilter,
                                                  ScaleEstimator, logsumexp, mixture_log_density)

RTOL = 1e-9          # relative, particle filter (module docstring)
ATOL_PX = 1e-9       # absolute floor for coordinates near zero (pixels / radians)


@pytest.fixture(scope="module")
def setup():
    return gen_1_setup()


@pytest.fixture(scope="module")
def hypotheses(setup):
    return setup.hypotheses(load_encoder())


def test_angle_wraps_and_sums_are_the_references_bit_for_bit():
    a = np.concatenate([np.random.default_rng(0).normal(0, 8, 2000), [np.pi, -np.pi, 0.0, 3 * np.pi, -3 * np.pi]])
    assert np.array_equal([kernels.wrap_angle(v) for v in a], wrap_angle(a))
    assert np.array_equal([kernels.wrap_residual(v) for v in a], wrap_residual(a))
    rng = np.random.default_rng(1)
    for n in list(range(1, 300)) + [1000, 4099]:
        x = rng.normal(size=n) ** 3
        assert kernels.pairwise_sum(x, 0, n) == np.sum(x), n


def test_logsumexp_kernel_matches_the_reference_and_its_special_cases():
    rng = np.random.default_rng(2)
    for n in (1, 2, 7, 1000):
        a = rng.normal(0, 30, n)
        assert kernels.logsumexp(a) == pytest.approx(logsumexp(a), rel=1e-14)
    a = np.array([3.0, 3.0, -1.0])                                  # tied maxima are counted
    assert kernels.logsumexp(a) == pytest.approx(logsumexp(a), rel=1e-15)
    for special in ([-np.inf, -np.inf], [np.inf, 1.0], [np.nan, 1.0], [-np.inf, 2.0]):
        a = np.array(special)
        assert np.array_equal(kernels.logsumexp(a), logsumexp(a), equal_nan=True), special


def test_mixture_density_compiled_matches_numpy_on_real_hypotheses(hypotheses):
    rng = np.random.default_rng(3)
    frames = [h for h in hypotheses if h]
    assert len(frames) > 10
    for hyps in frames[::5]:
        mu = np.array([h.pose.as_array() for h in hyps])
        x = mu[rng.integers(len(mu), size=500)] + rng.normal(size=(500, 3)) * [15.0, 15.0, 2.0]
        sigma = GaussianMixtureSensorModel().sigma(hyps[0].pixels_per_meter)
        got, ref = mixture_log_density(x, mu, sigma, "numba"), mixture_log_density(x, mu, sigma, "numpy")
        np.testing.assert_allclose(got, ref, rtol=RTOL)


def run_filter(kernel: str, hypotheses, increments, config: FilterConfig, start=None, free=None):
    """A particle filter driven through a recording's real frames; its state after each step."""
    pf = ParticleFilter(FilterConfig(**{**config.__dict__, "kernel": kernel}), GaussianMixtureSensorModel(),
                        np.random.default_rng(11))
    pf.init_tracking(start) if start is not None else pf.init_global(free)
    scale, states = ScaleEstimator(), []
    for hyps, inc in zip(hypotheses, increments):
        est = pf.step(inc.delta, hyps, scale)
        states.append((pf.particles.copy(), pf.log_weights.copy(), est.as_array(), pf.lost_count, pf.injected,
                       scale.value))
    return states


@pytest.mark.parametrize("variant", ["kit", "paper", "global"])
def test_filter_steps_compiled_give_the_numpy_particles_and_weights(setup, hypotheses, variant):
    rec = setup.rec
    config = FilterConfig.paper() if variant == "paper" else FilterConfig()
    start = None if variant == "global" else rec.truth.frame.pose_to_floorplan_px(Pose2D(*rec.truth.poses_m[0]))
    incs = [rec.robot.increment(i) for i in range(len(rec.robot))]
    a = run_filter("numba", hypotheses, incs, config, start, setup.plan.free)
    b = run_filter("numpy", hypotheses, incs, config, start, setup.plan.free)
    resampled = 0
    for (pa, wa, ea, la, ia, sa), (pb, wb, eb, lb, ib, sb) in zip(a, b):
        np.testing.assert_allclose(pa, pb, rtol=RTOL, atol=ATOL_PX)
        np.testing.assert_allclose(wa, wb, rtol=RTOL)
        np.testing.assert_allclose(ea, eb, rtol=RTOL, atol=ATOL_PX)
        assert (la, ia) == (lb, ib) and sa == sb
        resampled += bool(np.all(wb == wb[0]))
    assert resampled > 0            # the sequence went through resampling, not only weighting


def test_replay_trajectory_compiled_matches_numpy(setup):
    enc = load_encoder()
    runs = {k: replay_ours(setup, enc, seed=5, filter_config=LocalizerConfig(filter=FilterConfig(kernel=k)))
            for k in ("numba", "numpy")}
    np.testing.assert_allclose(runs["numba"].estimates_px, runs["numpy"].estimates_px, rtol=RTOL, atol=ATOL_PX)
    assert runs["numba"].summary()["ate_m"] == runs["numpy"].summary()["ate_m"]


def test_amcl_likelihood_field_compiled_is_the_reference_bit_for_bit(setup):
    rec, free = setup.rec, setup.plan.free
    res = rec.truth.meters_per_pixel
    field = LikelihoodField(free, res, 2.0)
    rng = np.random.default_rng(4)
    h, w = free.shape
    p = np.c_[rng.uniform(-5, (w + 5) * res, 3000), rng.uniform(-5, (h + 5) * res, 3000), rng.uniform(-4, 4, 3000)]
    for i in (0, len(rec.robot) // 2, len(rec.robot) - 1):
        scan = rec.robot.slice_scan(i)
        got = likelihood_field_weights(p, scan, field, AmclConfig(kernel="numba"))
        ref = likelihood_field_weights(p, scan, field, AmclConfig(kernel="numpy"))
        assert np.array_equal(got, ref)


def test_kld_count_compiled_is_the_reference():
    rng = np.random.default_rng(5)
    for spread in (0.2, 2.0, 20.0):
        p = np.c_[rng.normal(0, spread, 2000), rng.normal(0, spread, 2000), rng.uniform(-np.pi, np.pi, 2000)]
        keys = bin_keys(p)
        assert kld_count(keys, AmclConfig(kernel="numba")) == kld_count(keys, AmclConfig(kernel="numpy"))


def test_amcl_replay_compiled_is_the_reference(setup):
    eps = {k: replay_amcl(setup.rec, setup.plan, 1.0, seed=2, config=AmclConfig(kernel=k))
           for k in ("numba", "numpy")}
    assert np.array_equal(eps["numba"].estimates_px, eps["numpy"].estimates_px)


def test_unknown_kernels_are_refused():
    with pytest.raises(FpreproError, match="kernel"):
        FilterConfig(kernel="c")
    with pytest.raises(FpreproError, match="kernel"):
        AmclConfig(kernel="cuda")
    with pytest.raises(FpreproError, match="kernel"):
        mixture_log_density(np.zeros((1, 3)), np.zeros((1, 3)), np.ones(3), kernel="fortran")
