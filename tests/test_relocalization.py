"""Sensor resetting by hypothesis tracks (``FilterConfig.reset_rule="tracks"``, the kit's default; module
docstring of :mod:`fprepro.localization.particle_filter`): known answers on synthetic fits -- a kidnapping
with a look-alike room recovered, a one-frame outlier fit held, a known start not doubted before a fit
confirms it, a stale track forgotten, a fit the scale gate dropped still showing the cloud is right."""
import numpy as np
import pytest

from fprepro.errors import FpreproError
from fprepro.geometry import Pose2D
from fprepro.localization.particle_filter import FilterConfig, ParticleFilter, ScaleEstimator
from fprepro.stages import PoseHypothesis
from test_particle_filter import PPM, hyp, kidnapped, noisy, to_px, trajectory


def _still(pf, hyps, n=1, step_m=0.2):
    """``n`` updates with the same fits while the robot drives ``step_m`` a frame straight on (exact odometry)."""
    out = []
    for _ in range(n):
        pf.predict(Pose2D(step_m, 0.0, 0.0), PPM)
        pf.update(hyps(), PPM)
        out.append(pf.injected)
    return out


def _filter(**kw):
    pf = ParticleFilter(FilterConfig(particles=400, alpha1=0, alpha2=0, alpha3=0, alpha4=0, **kw),
                        rng=np.random.default_rng(3))
    pf.init_tracking(Pose2D(100.0, 100.0, 0.0), PPM)
    return pf


def _far_track(k0=0, step_m=0.2):
    """A place 12 m ahead of the cloud, moving on with the odometry (``step_m`` a frame): fresh fits per call."""
    k = [k0]
    def fits():
        k[0] += 1
        return [hyp(Pose2D(580.0 + step_m * PPM * k[0], 100.0, 0.0))]
    return fits


def _cloud_fit(pf):
    return lambda: [hyp(Pose2D(float(pf.particles[:, 0].mean()), 100.0, 0.0))]


def test_a_track_resets_after_track_updates_once_the_start_is_confirmed():
    pf = _filter()
    _still(pf, _cloud_fit(pf), 1)                                    # a fit confirms the known start
    assert _still(pf, _far_track(), 10) == [0] * 7 + [40, 0, 0]    # the 8th lost update: 10 % injected
    pf = _filter(track_updates=3, reset_travel_m=0.0)
    _still(pf, _cloud_fit(pf), 1)
    assert _still(pf, _far_track(), 4)[:3] == [0, 0, 40]            # the knobs


def test_a_track_resets_only_after_reset_travel_m_of_driving():
    """architectural_5005 (docs/traces.md): eight agreeing fits of a look-alike place over 0.5-1 m of slow
    driving reset the filter to it with the default ``reset_travel_m = 0.5``; 1.0 waits for a metre."""
    def injections(**kw):
        pf = _filter(**kw)
        _still(pf, _cloud_fit(pf), 1, step_m=0.09)
        return _still(pf, _far_track(step_m=0.09), 14, step_m=0.09)
    assert injections() == [0] * 7 + [40] + [0] * 6                # the 8th update, 0.63 m since the track began
    assert injections(reset_travel_m=1.0) == [0] * 12 + [40, 0]   # waits for 12 x 0.09 m = 1.08 m


def test_a_known_start_is_not_doubted_before_a_fit_confirms_it():
    assert _still(_filter(), _far_track(), 12) == [0] * 12          # a look-alike from the first frame on
    assert _still(_filter(reset_rule="cloud"), _far_track(), 12)[3] == 40     # the earlier trigger resets


def test_a_stale_track_is_forgotten():
    pf = _filter()
    _still(pf, _cloud_fit(pf), 1)
    far = _far_track()
    assert _still(pf, far, 6) == [0] * 6
    for _ in range(16):                                               # 16 updates without a fit (gap 15)
        _still(pf, lambda: [], 1)
        far()
    assert _still(pf, far, 6) == [0] * 6                             # 6 + 6 updates, never 8 in one track
    pf = _filter(track_gap_updates=20)
    _still(pf, _cloud_fit(pf), 1)
    far = _far_track()
    _still(pf, far, 6)
    for _ in range(16):
        _still(pf, lambda: [], 1)
        far()
    assert 40 in _still(pf, far, 6)                                   # the same gap within a longer memory


def test_a_fit_the_scale_gate_dropped_still_shows_the_cloud_is_right():
    def run(wrong_scale_fit_at_cloud: bool) -> int:
        pf = _filter()
        scale = ScaleEstimator()
        injected, k = 0, 0
        for i in range(40):
            hyps = [hyp(Pose2D(float(pf.particles[:, 0].mean()) + 0.2 * PPM, 100.0, 0.0))] if i < 12 else []
            if i >= 12:
                k += 1
                hyps = [hyp(Pose2D(float(pf.particles[:, 0].mean()) + 0.2 * PPM + 480.0, 100.0, 0.0))]
                if wrong_scale_fit_at_cloud and i % 3 == 0:          # the right place at a 30 % wrong scale
                    hyps.append(hyp(Pose2D(float(pf.particles[:, 0].mean()) + 0.2 * PPM, 100.0, 0.0), ppm=1.3 * PPM))
            pf.step(Pose2D(0.2, 0.0, 0.0), hyps, scale)
            injected += pf.injected
        return injected
    assert run(False) > 0                                             # 28 frames of one look-alike: reset
    assert run(True) == 0                                             # every third frame a gated fit at the cloud


@pytest.mark.parametrize("rule, travel_m, recovers", [("cloud", 0.5, False), ("tracks", 0.5, True),
                                                       ("cloud", 1.0, True), ("tracks", 1.0, True)])
def test_a_kidnapping_with_a_look_alike_room_is_recovered(rule, travel_m, recovers):
    """Kidnapped at step 20: a look-alike room 8.5 m on fits every frame and the right place every other
    frame at first, then (from step 28) the right place every frame and the look-alike two frames in three
    (as on the drawn flat of check-contracts).  With 0.5 m of travel the kidnap's first reset goes to the
    look-alike; tracks reset to both and the right place wins in the weights within 30 frames; the "cloud"
    trigger stays on the look-alike.  With a metre (``reset_travel_m = 1.0``) both recover here."""
    rng = np.random.default_rng(41)
    truth, deltas = trajectory(80, rng, start=(5.0, 5.0, 0.0))
    pf = ParticleFilter(FilterConfig(particles=1000, reset_rule=rule, reset_travel_m=travel_m),
                        rng=np.random.default_rng(42))
    pf.init_tracking(to_px(truth[0]), PPM)
    scale, errs = ScaleEstimator(), []
    for k, (d, t) in enumerate(zip(deltas, truth[1:])):
        hyps = [hyp(to_px(t))]
        if k >= 20:
            t = kidnapped(t, truth[21])
            look_alike = kidnapped(truth[1:][k], truth[21], to=(16.0, 8.0))
            right = [hyp(to_px(t))] if (k < 28 and k % 2 == 0) or (k >= 28) else []
            alike = [hyp(to_px(look_alike))] if k < 28 or k % 3 else []
            hyps = alike + right
        est = pf.step(noisy(d, rng), hyps, scale)
        errs.append(np.hypot(est.x - t.x * PPM, est.y - t.y * PPM))
    recovered = 20 + next(i for i in range(len(errs) - 20) if max(errs[20 + i:]) < 0.5 * PPM) \
        if max(errs[-5:]) < 0.5 * PPM else None
    assert max(errs[:20]) < 0.1 * PPM
    if recovers:
        assert recovered is not None and recovered - 20 <= 30
    else:
        assert min(errs[-20:]) > 3.0 * PPM


def test_a_one_frame_outlier_fit_is_held():
    rng = np.random.default_rng(51)
    truth, deltas = trajectory(40, rng)
    pf = ParticleFilter(FilterConfig(particles=1000), rng=np.random.default_rng(52))
    pf.init_tracking(to_px(truth[0]), PPM)
    scale, errs = ScaleEstimator(), []
    for k, (d, t) in enumerate(zip(deltas, truth[1:])):
        hyps = [hyp(Pose2D(t.x * PPM + 5.0 * PPM, t.y * PPM, t.theta))] if k == 25 else [hyp(to_px(t))]
        est = pf.step(noisy(d, rng), hyps, scale)                    # frame 25: only a fit 5 m away
        errs.append(np.hypot(est.x - t.x * PPM, est.y - t.y * PPM))
    assert max(errs) < 0.1 * PPM


@pytest.mark.parametrize("kw", [{"reset_rule": "nearest"}, {"track_updates": 0}, {"track_gap_updates": 0}])
def test_bad_reset_settings_raise_one_line(kw):
    with pytest.raises(FpreproError, match="FilterConfig"):
        FilterConfig(**kw)
