"""Particle filter smoothing (paper III-C.3): known answers for the mixture, resampling, scale and filter."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D, wrap_angle
from fprepro.localization.particle_filter import (FilterConfig, GaussianMixtureSensorModel, ParticleFilter,
                                                  ScaleEstimator, SensorConfig, circular_mean,
                                                  low_variance_resample, mixture_log_density, wrap_residual)
from fprepro.stages import PoseHypothesis, SensorModel

PPM = 40.0                      # true floorplan pixels per metre of the synthetic tests


def hyp(pose_px, ppm=PPM, iou=1.0):
    return PoseHypothesis(pose=pose_px, pixels_per_meter=ppm, iou=iou)


def trajectory(steps, rng, start=(2.0, 2.0, 0.0)):
    """A loop in a 5 m x 7.5 m room: true world poses (metres) and per-step true deltas (robot frame)."""
    poses, deltas = [Pose2D(*start)], []
    for k in range(steps):
        d = Pose2D(0.1, 0.0, 0.12 if (k // 15) % 2 else 0.04)
        p = poses[-1]
        c, s = np.cos(p.theta), np.sin(p.theta)
        poses.append(Pose2D(p.x + c * d.x - s * d.y, p.y + s * d.x + c * d.y, float(wrap_angle(p.theta + d.theta))))
        deltas.append(d)
    return poses, deltas


def noisy(d, rng):
    """Odometry as the robot reads it: the true increment with 3 % / 0.01 rad noise."""
    return Pose2D(d.x * (1 + 0.03 * rng.normal()), d.y + 0.003 * rng.normal(), d.theta + 0.01 * rng.normal())


def to_px(p):
    return Pose2D(p.x * PPM, p.y * PPM, p.theta)


def test_mixture_density_matches_the_papers_equation_by_hand():
    sx, st = 3.0, 0.2
    x = np.array([[10.0, 20.0, -3.0 + 2 * np.pi - 0.1]])     # heading residual to mean 1 is 2pi - 0.1 == -0.1
    means = np.array([[12.0, 18.0, -3.0], [10.5, 21.0, x[0, 2] + 0.3]])
    det = sx ** 2 * sx ** 2 * st ** 2
    norm = 1.0 / np.sqrt((2 * np.pi) ** 3 * det)
    g1 = norm * np.exp(-0.5 * ((10 - 12) ** 2 / sx ** 2 + (20 - 18) ** 2 / sx ** 2 + (-0.1) ** 2 / st ** 2))
    g2 = norm * np.exp(-0.5 * ((10 - 10.5) ** 2 / sx ** 2 + (20 - 21) ** 2 / sx ** 2 + (-0.3) ** 2 / st ** 2))
    expected = 0.5 * g1 + 0.5 * g2
    got = mixture_log_density(x, means, np.array([sx, sx, st]))
    assert got.shape == (1,)
    assert np.exp(got[0]) == pytest.approx(expected, rel=1e-12)


def test_heading_residual_pi_and_minus_pi_give_the_same_density():
    assert wrap_residual(np.pi) == pytest.approx(np.pi) and wrap_residual(-np.pi) == pytest.approx(np.pi)
    assert wrap_residual(2 * np.pi - 0.1) == pytest.approx(-0.1)
    mean = np.array([[0.0, 0.0, 0.0]])
    sigma = np.array([1.0, 1.0, 0.5])
    a, b = mixture_log_density(np.array([[0.3, 0.1, np.pi], [0.3, 0.1, -np.pi]]), mean, sigma)
    assert a == b


def test_sensor_model_converts_sigma_with_the_scale_estimate():
    model = GaussianMixtureSensorModel(SensorConfig(sigma_xy_m=0.3, sigma_theta=0.15))
    assert isinstance(model, SensorModel)
    assert model.sigma(40.0) == pytest.approx([12.0, 12.0, 0.15])
    parts = np.array([[100.0, 50.0, 0.2], [112.0, 50.0, 0.2]])
    ll = model.log_likelihood(parts, [hyp(Pose2D(100.0, 50.0, 0.2))], 40.0)
    assert ll[0] - ll[1] == pytest.approx(0.5)               # one sigma apart in x
    assert np.all(model.log_likelihood(parts, [], 40.0) == 0)


def test_low_variance_resampling_keeps_count_and_is_proportional():
    rng = np.random.default_rng(7)
    w = rng.gamma(1.0, size=500)
    w /= w.sum()
    idx = low_variance_resample(w, rng)
    assert idx.shape == (500,)
    counts = np.bincount(idx, minlength=500)
    assert np.all(np.abs(counts - 500 * w) < 1.0 + 1e-9)    # systematic: floor or ceil of N w_i
    w4 = np.array([0.1, 0.2, 0.3, 0.4])
    mean_counts = np.mean([np.bincount(low_variance_resample(w4, rng), minlength=4) for _ in range(4000)], axis=0)
    assert mean_counts == pytest.approx(4 * w4, abs=0.03)


def test_circular_mean_across_the_seam():
    m = circular_mean(np.array([np.pi - 0.1, -np.pi + 0.1, np.pi - 0.05, -np.pi + 0.05]))
    assert abs(wrap_residual(m - np.pi)) < 1e-12
    weighted = circular_mean(np.array([np.pi - 0.1, -np.pi + 0.1, 0.0]), np.array([1.0, 1.0, 0.0]))
    assert abs(wrap_residual(weighted - np.pi)) < 1e-12
    pf = ParticleFilter(FilterConfig(particles=2), rng=np.random.default_rng(0))
    pf.init_tracking(Pose2D(0.0, 0.0, 0.0), PPM)
    pf.particles[:, 2] = [np.pi - 0.1, -np.pi + 0.3]
    assert pf.estimate().theta == pytest.approx(-np.pi + 0.1, abs=1e-12)


def test_scale_estimator_is_robust_to_a_fifth_of_wrong_fits():
    rng = np.random.default_rng(3)
    est = ScaleEstimator(window=200)
    assert est.value is None and est.relative_std is None and est.count == 0
    for _ in range(300):
        s = PPM * np.exp(0.03 * rng.normal())
        if rng.uniform() < 0.2:
            s = PPM * rng.choice([2.0, 0.5])
        est.update([hyp(Pose2D(0, 0, 0), s, iou=rng.uniform(0.5, 1.0))])
    assert est.count == 300
    assert est.value == pytest.approx(PPM, rel=0.02)
    # one fit per update: the window's 200 fits span 10 blocks of 20 updates, so n_eff = 10
    assert 0.03 / np.sqrt(200) < est.relative_std < 2 * 0.03 / np.sqrt(10)
    est.update([hyp(Pose2D(0, 0, 0), -1.0)])                # invalid scales are skipped
    assert est.count == 300


def _place_correlated_run(rng, estimator: ScaleEstimator, places=10, updates=20, fits=5, sd=0.01) -> float:
    """Fits whose error is half common to a place (``updates`` consecutive updates) and half their own;
    returns the estimate's relative error."""
    for _ in range(places):
        common = sd * rng.normal()
        for _ in range(updates):
            estimator.update([hyp(Pose2D(0, 0, 0), PPM * np.exp(common + sd * rng.normal()))
                              for _ in range(fits)])
    return estimator.value / PPM - 1


def test_scale_uncertainty_covers_errors_common_to_a_place():
    # error of the median: the places' common errors average over 10 places only, sd ~ 0.01 / sqrt(10);
    # the independent-fits formula divides the fits' spread by sqrt(200) and is ~3x too small
    rng = np.random.default_rng(11)
    covered = {"blocks": 0, "independent": 0}
    runs = 100
    for _ in range(runs):
        for name, block in (("blocks", 20), ("independent", None)):
            est = ScaleEstimator(window=1000, block_updates=block)
            err = _place_correlated_run(rng, est)
            covered[name] += abs(err) <= 2 * est.relative_std
    assert covered["blocks"] >= 0.9 * runs            # 2 sigma covers ~95 % of a Gaussian error
    assert covered["independent"] <= 0.6 * runs


def test_no_update_without_hypotheses():
    pf = ParticleFilter(FilterConfig(particles=200), rng=np.random.default_rng(1))
    pf.init_tracking(Pose2D(100.0, 100.0, 0.0), PPM)
    pf.update([hyp(Pose2D(110.0, 100.0, 0.0))], PPM)
    before_p, before_w = pf.particles.copy(), pf.weights.copy()
    pf.update([], PPM)
    assert np.array_equal(pf.particles, before_p) and np.array_equal(pf.weights, before_w)


def test_tracking_with_exact_hypotheses_converges():
    rng = np.random.default_rng(11)
    truth, deltas = trajectory(80, rng)
    pf = ParticleFilter(FilterConfig(particles=1000, injection=0.0), rng=np.random.default_rng(12))
    pf.init_tracking(Pose2D(truth[0].x * PPM + 10, truth[0].y * PPM - 10, truth[0].theta + 0.1), PPM)
    scale = ScaleEstimator()
    for d, t in zip(deltas, truth[1:]):
        est = pf.step(noisy(d, rng), [hyp(to_px(t))], scale)
    err_px = np.hypot(est.x - truth[-1].x * PPM, est.y - truth[-1].y * PPM)
    assert err_px < 0.1 * PPM
    assert abs(wrap_residual(est.theta - truth[-1].theta)) < 0.05
    assert scale.value == pytest.approx(PPM)


def test_global_init_with_injection_recovers():
    free = np.zeros((1000, 1000), bool)                      # 25 m x 25 m at 40 px/m, walls around
    free[10:990, 10:990] = True
    injected = 0
    for seed in (22, 23, 24):
        rng = np.random.default_rng(seed)
        truth, deltas = trajectory(40, rng, start=(12.0, 9.0, 1.0))
        pf = ParticleFilter(FilterConfig(particles=500, injection=0.1), rng=np.random.default_rng(seed + 1))
        pf.init_global(free)
        scale = ScaleEstimator()
        errs = []
        for d, t in zip(deltas, truth[1:]):
            est = pf.step(noisy(d, rng), [hyp(to_px(t))], scale)
            errs.append(np.hypot(est.x - t.x * PPM, est.y - t.y * PPM))
            injected += pf.injected
        assert max(errs[-10:]) < 0.5 * PPM
    assert injected > 0


def kidnapped(t, pivot, rot=2.0, to=(10.0, 2.0)):
    """``t`` moved rigidly: ``pivot`` goes to ``to`` (metres), headings turn by ``rot``."""
    c, s = np.cos(rot), np.sin(rot)
    dx, dy = t.x - pivot.x, t.y - pivot.y
    return Pose2D(to[0] + c * dx - s * dy, to[1] + s * dx + c * dy, float(wrap_angle(t.theta + rot)))


@pytest.mark.parametrize("injection", [0.0, 0.1])
def test_kidnap_recovery_needs_injection(injection):
    rng = np.random.default_rng(31)
    truth, deltas = trajectory(60, rng, start=(5.0, 5.0, 0.0))
    pf = ParticleFilter(FilterConfig(particles=1000, injection=injection), rng=np.random.default_rng(32))
    pf.init_tracking(to_px(truth[0]), PPM)
    scale = ScaleEstimator()
    errs = []
    for k, (d, t) in enumerate(zip(deltas, truth[1:])):
        t = kidnapped(t, truth[21]) if k >= 20 else t          # carried ~8 m away and turned at step 20
        est = pf.step(noisy(d, rng), [hyp(to_px(t))], scale)
        errs.append(np.hypot(est.x - t.x * PPM, est.y - t.y * PPM))
    assert max(errs[:20]) < 0.1 * PPM
    if injection:                  # reset after 4 agreeing lost updates and 0.5 m of travel
        assert max(errs[-20:]) < 0.1 * PPM
    else:                                                    # the paper's filter stays lost
        assert min(errs[-20:]) > 3.0 * PPM


def test_outlier_floor_by_hand_and_the_papers_model_without_it():
    sigma = GaussianMixtureSensorModel().sigma(PPM)                   # 12 px, 12 px, 0.15 rad
    mu = Pose2D(100.0, 100.0, 0.0)
    near, far = np.array([[100.0 + sigma[0], 100.0, 0.0]]), np.array([[1000.0, 100.0, 0.0]])
    log_norm = -0.5 * (3 * np.log(2 * np.pi) + np.sum(np.log(sigma ** 2)))
    kit = GaussianMixtureSensorModel(SensorConfig(outlier_sigmas=3.0))
    paper = GaussianMixtureSensorModel(SensorConfig.paper())
    assert kit.log_likelihood(near, [hyp(mu)], PPM)[0] == pytest.approx(log_norm - 0.5)       # inside: the paper's
    assert kit.log_likelihood(far, [hyp(mu)], PPM)[0] == pytest.approx(log_norm - 4.5)        # floor: 3 sigma away
    assert paper.log_likelihood(far, [hyp(mu)], PPM)[0] == pytest.approx(log_norm - 0.5 * (900 / sigma[0]) ** 2)


def test_scattered_wrong_fits_do_not_reset_but_agreeing_ones_do():
    def filt(**kw):                                      # the "cloud" trigger (tests/test_relocalization.py: "tracks")
        pf = ParticleFilter(FilterConfig(particles=400, alpha1=0, alpha2=0, alpha3=0, alpha4=0, reset_rule="cloud", **kw),
                            rng=np.random.default_rng(3))
        pf.init_tracking(Pose2D(100.0, 100.0, 0.0), PPM)
        return pf
    pf = filt()
    for far in ((600.0, 100.0), (100.0, 700.0), (900.0, 900.0), (300.0, 800.0)):   # wrong, never twice alike
        pf.predict(Pose2D(0.0, 0.0, 0.0), PPM)
        pf.update([hyp(Pose2D(*far, 1.0))], PPM)
        assert pf.injected == 0
    assert np.hypot(*(pf.particles[:, :2].mean(0) - 100.0)) < 0.5 * PPM            # the cloud stayed put
    def agreeing(step_m, updates=6, **kw):
        pf, injected = filt(**kw), []
        for k in range(updates):                          # one place, moving on with the odometry
            pf.predict(Pose2D(step_m, 0.0, 0.0), PPM)
            pf.update([hyp(Pose2D(600.0 + step_m * PPM * (k + 1), 100.0, 0.0))], PPM)
            injected.append(pf.injected)
        return injected
    # four agreeing lost updates over at least 0.5 m of travel (0.2 m steps: 0.6 m), then 10 % injected
    assert agreeing(0.2) == [0, 0, 0, 40, 0, 0]
    assert agreeing(0.0) == [0] * 6                      # the same look-alike while turning on the spot: no reset
    assert agreeing(0.1, lost_updates=2, reset_travel_m=0.0)[:2] == [0, 40]     # the two knobs


def test_paper_variant_without_injection_does_not_inject():
    pf = ParticleFilter(FilterConfig(particles=300, injection=0.0), rng=np.random.default_rng(5))
    pf.init_global(np.ones((100, 100), bool))
    for _ in range(3):
        pf.update([hyp(Pose2D(50.0, 50.0, 0.0))], PPM)
        assert pf.injected == 0


def test_predict_without_scale_applies_only_rotation():
    pf = ParticleFilter(FilterConfig(particles=500, alpha1=0.0, alpha2=0.0, alpha3=0.0, alpha4=0.0),
                        rng=np.random.default_rng(2))
    pf.init_tracking(Pose2D(50.0, 50.0, 0.0), PPM)
    pf.particles[:] = [50.0, 50.0, 0.0]
    pf.predict(Pose2D(0.0, 0.0, 0.5), None)
    assert np.allclose(pf.particles, [50.0, 50.0, 0.5])      # no translation: no diffusion
    pf.predict(Pose2D(1.0, 0.0, 0.0), None)
    assert np.allclose(pf.particles[:, 2], 0.5)
    assert abs(pf.particles[:, 0].mean() - 50.0) < 2.0       # diffused around, not moved by a guessed scale
    assert pf.particles[:, 0].std() == pytest.approx(FilterConfig().prior_pixels_per_meter, rel=0.15)
    pf.particles[:] = [50.0, 50.0, 0.5]
    pf.predict(Pose2D(1.0, 0.0, 0.0), PPM)
    assert np.allclose(pf.particles[:, :2], [50.0 + PPM * np.cos(0.5), 50.0 + PPM * np.sin(0.5)])


def test_same_seed_gives_identical_particles():
    def run(seed):
        rng = np.random.default_rng(99)
        truth, deltas = trajectory(15, rng)
        pf = ParticleFilter(FilterConfig(particles=300), rng=np.random.default_rng(seed))
        pf.init_global(np.ones((300, 200), bool))
        scale = ScaleEstimator()
        for d, t in zip(deltas, truth[1:]):
            pf.step(noisy(d, rng), [hyp(to_px(t))], scale)
        return pf.particles
    assert np.array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))


@pytest.mark.parametrize("make", [
    lambda: FilterConfig(particles=0),
    lambda: FilterConfig(alpha1=-0.1),
    lambda: SensorConfig(sigma_xy_m=-0.3),
    lambda: SensorConfig(sigma_theta=0.0),
    lambda: ParticleFilter(rng=np.random.default_rng(0)).init_global(np.zeros((5, 5), bool)),
    lambda: ParticleFilter(rng=np.random.default_rng(0)).update([hyp(Pose2D(0, 0, 0))], PPM),
    lambda: mixture_log_density(np.zeros((1, 3)), np.zeros((1, 3)), np.array([1.0, -1.0, 0.1])),
    lambda: ScaleEstimator(window=0),
])
def test_bad_parameters_raise_one_line(make):
    with pytest.raises(FpreproError) as err:
        make()
    assert "\n" not in str(err.value)
